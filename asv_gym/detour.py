"""The detour geometry: a reference that goes round an obstacle blocking the path.

A CBF shield around a nominal that drives straight at its reference can stop the ferry for
good in front of an obstacle that blocks the path: the nominal force points through the
obstacle, the shield removes its component into the obstacle, and what is left (with the
current and the tracking law's pull back towards the path) cancels. The reference point
then runs away behind the obstacle. No change to the shield's barrier removes this; it is
the nominal's goal that must go around. :func:`detour_reference` changes only the reference
eta_d a tracking law follows, never a command (a shield stays the only safety layer):

- **blocked**: the straight segment from the ferry p to the preview point
  p_d + :attr:`DetourParams.preview` (cos psi_d, sin psi_d) (the reference point moved on
  along the path tangent, so that a detour starts before the shield has to brake) passes
  within r_j + :attr:`DetourParams.margin` of an obstacle centre c_j that lies ahead along
  the segment ((c_j - p) . (p_d - p) > 0: an obstacle abeam or behind has been passed) and
  within :attr:`DetourParams.lookahead` of the ferry; of several, the first along the
  segment.
  Once blocked by obstacle j the detour holds until the segment clears r_j + margin +
  :attr:`DetourParams.release` (hysteresis, no chattering at the boundary). The margin
  must exceed the stand-off the shield's robust barrier keeps (the "full+lag" shield held
  a DP law pushing at an obstacle at d = 9-10 m), or the shield fights the detour.
- **side**: chosen once when the detour starts and kept: the side of the line through c_j
  along the segment on which the ferry already is (the shorter way round); a ferry exactly
  behind the centre turns to port. The side the current pushes to would be better still, but
  no controller here knows the current (only the shield's bound U_c_hat).
- **detour point**: w = c_j + R rot(q / |q|, sigma (beta + lead)) on the circle of radius
  R = r_j + margin, q = p - c_j, beta = acos(min(R / |q|, 1)) the angle of the tangent
  point seen from c_j, lead = :attr:`DetourParams.lead` beyond it, sigma = +-1 the side. The
  reference passed on is the carrot p + min(|w - p|, carrot) (w - p) / |w - p| with the
  velocity k u_d (w - p) / |w - p| (u_d the path speed of (38), k =
  :attr:`DetourParams.speed`) and zero acceleration; the heading rows of eta_d are unchanged
  (milliAmpere is fully actuated). A tracking law adds its own pull towards the carrot to
  that velocity (a PD law of natural frequency omega about omega carrot / (2 zeta) in steady
  state), so k < 1 keeps the ferry from running ahead of p_d along the detour.

:class:`Detour` keeps the state (active obstacle, side) from one call to the next. It is
used by ``baselines.detour.DetourPolicy`` (around any plant policy) and by
:class:`asv_gym.residual.ResidualActions` with ``detour=True`` (the residual's base law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from asv_gym.errors import ConfigError
from asv_gym.state import POS, U_D

__all__ = ["Detour", "DetourParams", "detour_reference"]


@dataclass(frozen=True)
class DetourParams:
    """Settings of :class:`DetourPolicy` (lengths in m, angles in rad)."""

    margin: float = 15.0  # m, clearance of the detour circle beyond r_obs
    preview: float = 30.0  # m, the blocking test looks this far beyond p_d along the path
    release: float = 3.0  # m, extra clearance of the segment that ends a detour
    lead: float = math.radians(20.0)  # rad, detour point beyond the tangent point
    carrot: float = 8.0  # m, largest distance of the passed-on reference point from the ferry
    lookahead: float = 80.0  # m, obstacles with centres farther from the ferry are ignored
    speed: float = 1.0  # (1), reference speed along the detour as a multiple of u_d of (38)

    def __post_init__(self) -> None:
        for name in ("margin", "preview", "release", "lead", "carrot", "lookahead", "speed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"detour {name} must be a finite number, got {v!r}")
        if min(self.margin, self.preview, self.release) < 0.0:
            raise ConfigError(
                f"detour margin, preview and release must be >= 0 m, got {self.margin!r}, "
                f"{self.preview!r}, {self.release!r}"
            )
        if not 0.0 <= self.lead < math.pi / 2:
            raise ConfigError(f"detour lead must be in [0, pi/2) rad, got {self.lead!r}")
        if self.speed < 0.0:
            raise ConfigError(f"detour speed must be >= 0 (times u_d), got {self.speed!r}")
        if self.carrot <= 0.0 or self.lookahead <= 0.0:
            raise ConfigError(
                f"detour carrot and lookahead must be > 0 m, got {self.carrot!r}, "
                f"{self.lookahead!r}"
            )


def _clearance(p: np.ndarray, p_d: np.ndarray, c: np.ndarray) -> tuple[float, float]:
    """(distance of c from the segment p -> p_d, distance along it to the closest point)."""
    seg = p_d - p
    L2 = float(seg @ seg)
    tau = 0.0 if L2 < 1e-12 else min(max(float((c - p) @ seg) / L2, 0.0), 1.0)
    closest = p + tau * seg
    return float(np.hypot(*(closest - c))), tau * math.sqrt(L2)


def detour_reference(
    s: np.ndarray,
    eta_d: np.ndarray,
    obstacles: np.ndarray,
    params: DetourParams,
    active: int = -1,
    side: float = 0.0,
) -> tuple[np.ndarray, int, float]:
    """(eta_d passed on, blocking obstacle index or -1, side sigma) at plant state ``s``
    (13,) with reference ``eta_d`` (3, 3) and obstacle rows (n, 3) (x, y, r_obs m); ``active``
    and ``side`` are the previous call's (see the module docstring)."""
    p = s[POS]
    psi_d = eta_d[0, 2]
    p_d = eta_d[0, 0:2] + params.preview * np.array([math.cos(psi_d), math.sin(psi_d)])
    hit, first = -1, math.inf
    for j in range(obstacles.shape[0]):
        c, r = obstacles[j, 0:2], obstacles[j, 2]
        if math.hypot(*(c - p)) > params.lookahead + r:
            continue
        if float((c - p) @ (p_d - p)) <= 0.0:
            continue  # abeam or behind: passed, or not in the way
        gap, along = _clearance(p, p_d, c)
        limit = r + params.margin + (params.release if j == active else 0.0)
        if gap < limit and along < first:
            hit, first = j, along
    if hit < 0:
        return eta_d, -1, 0.0
    c, r = obstacles[hit, 0:2], obstacles[hit, 2]
    q = p - c
    rho = max(math.hypot(*q), 1e-9)
    if hit != active or side == 0.0:  # a new detour: the side the ferry is on
        d = p_d - p
        cross = d[0] * q[1] - d[1] * q[0]
        side = -1.0 if cross > 0.0 else 1.0  # rotate q towards d; a tie turns to port
    R = r + params.margin
    angle = side * (math.acos(min(R / rho, 1.0)) + params.lead)
    ca, sa = math.cos(angle), math.sin(angle)
    w = c + (R / rho) * np.array([ca * q[0] - sa * q[1], sa * q[0] + ca * q[1]])
    to_w = w - p
    dist = max(math.hypot(*to_w), 1e-9)
    e = to_w / dist
    out = eta_d.copy()
    out[0, 0:2] = p + min(dist, params.carrot) * e
    out[1, 0:2] = params.speed * max(float(s[U_D]), 0.0) * e  # k u_d of (38) along the detour
    out[2, 0:2] = 0.0
    return out, hit, side


class Detour:
    """:func:`detour_reference` with its state: the blocking obstacle and the side of the
    previous call (reset for a new episode); ``active_steps`` counts the calls with a
    detour."""

    def __init__(self, params: DetourParams | None = None) -> None:
        if params is not None and not isinstance(params, DetourParams):
            raise ConfigError(f"params must be DetourParams or None, got {params!r}")
        self.params = params if params is not None else DetourParams()
        self.reset()

    def reset(self) -> None:
        """No detour (a new episode)."""
        self.active, self.side, self.active_steps = -1, 0.0, 0

    def __call__(self, s: np.ndarray, eta_d: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
        """The reference (3, 3) to track at plant state ``s`` (13,) with the path reference
        ``eta_d`` (3, 3) and obstacle rows (n, 3) (x, y, r_obs m)."""
        eta, self.active, self.side = detour_reference(
            s, eta_d, obstacles, self.params, self.active, self.side
        )
        self.active_steps += self.active >= 0
        return eta
