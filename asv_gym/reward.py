"""The reward of ``ASVFerry-v0``: path tracking, progress along the path, effort (bounded).

Per physics step::

    r = w_p   exp(-(|e_p| / l_p)^2)              position tracking, e_p = p - p_d  (m)
      + w_psi exp(-(e_psi / l_psi)^2)            heading tracking, e_psi wrapped (rad)
      + w_prog clip(v_t / U_r, -1, 1)            progress: v_t = p_dot . t(theta_p) (m/s)
      - w_u   mean_i(mu_i / mu_lim_i)^2          effort, mu_lim = mu_max (mu >= 0), |mu_min|
      - w_col [d_min < 0]                        collision penalty (0 by default)

p_d and psi_d are the reference of eq. (36); t(theta_p) is the unit path tangent at the point
of the path nearest to the vessel, so v_t is the ground speed along the path; U_r is the
scenario's reference speed (the progress term is 0 when U_r = 0). The safety signal is kept
apart in ``info["cost"]`` (safe-RL convention); ``w_col`` lets unconstrained RL see it.

Bounds (with non-negative weights): ``-(w_prog + w_u + w_col) <= r <= w_p + w_psi + w_prog``
(:meth:`RewardWeights.bounds`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from numba import njit

from asv_gym.errors import ConfigError

__all__ = ["RewardTerms", "RewardWeights", "reward"]


class RewardTerms(NamedTuple):
    """The weights of :class:`RewardWeights` as the compiled :func:`reward` reads them."""

    w_p: float  # position tracking weight (1)
    w_psi: float  # heading tracking weight (1)
    w_prog: float  # progress weight (1)
    w_u: float  # effort weight (1)
    w_col: float  # collision penalty per step (1)
    l_p: float  # m, position error scale
    l_psi: float  # rad, heading error scale


@dataclass(frozen=True)
class RewardWeights:
    """Weights and length scales of the reward (see the module docstring)."""

    position: float = 1.0  # w_p (1)
    heading: float = 0.5  # w_psi (1)
    progress: float = 0.5  # w_prog (1)
    effort: float = 0.1  # w_u (1)
    collision: float = 0.0  # w_col (1), per step with d_min < 0
    l_p: float = 5.0  # m, position error scale
    l_psi: float = 0.5  # rad, heading error scale

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0.0:
                raise ConfigError(f"reward weight {name} must be finite and >= 0, got {v!r}")
        if self.l_p <= 0.0 or self.l_psi <= 0.0:
            raise ConfigError(
                f"reward scales l_p and l_psi must be positive, got {self.l_p}, {self.l_psi}"
            )

    def terms(self) -> RewardTerms:
        """The weights as the record of the compiled :func:`reward`."""
        return RewardTerms(*(float(x) for x in (self.position, self.heading, self.progress,
                                                self.effort, self.collision, self.l_p,
                                                self.l_psi)))  # fmt: skip

    def bounds(self) -> tuple[float, float]:
        """(lowest, highest) possible reward of one step."""
        return (
            -(self.progress + self.effort + self.collision),
            self.position + self.heading + self.progress,
        )


@njit(cache=True)
def reward(
    w: RewardTerms,
    err: tuple[float, float],
    v_t: float,
    U_r: float,
    mu: tuple[float, float],
    mu_lim: tuple[float, float],
    collision: bool,
) -> float:
    """One step's reward from the errors err = (e_p m, e_psi rad), the progress speed v_t
    (m/s), the reference speed U_r (m/s), the actual thruster forces mu (N) and their limits
    mu_lim = (mu_min, mu_max) (N)."""
    e_p, e_psi = err
    mu1, mu2 = mu
    mu_min, mu_max = mu_lim
    r = w.w_p * math.exp(-((e_p / w.l_p) ** 2)) + w.w_psi * math.exp(-((e_psi / w.l_psi) ** 2))
    if U_r > 0.0:
        r += w.w_prog * min(max(v_t / U_r, -1.0), 1.0)
    n1 = min(mu1 / mu_max if mu1 >= 0.0 else mu1 / mu_min, 1.0)
    n2 = min(mu2 / mu_max if mu2 >= 0.0 else mu2 / mu_min, 1.0)
    r -= w.w_u * 0.5 * (n1 * n1 + n2 * n2)
    if collision:
        r -= w.w_col
    return r
