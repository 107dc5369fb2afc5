"""The start set the falsifier searches: one obstacle, start state, current, radius.

A candidate is a point of the unit cube; :func:`decode_scenario` maps its first
:data:`SCENARIO_DIM` coordinates to a physical start (the rest parameterise the nominal
policy, :mod:`benchmarks.falsify.policies`). Layout of the scenario coordinates:

=====  ======================================================================  ============
index  quantity                                                                range
=====  ======================================================================  ============
0      bearing theta of the ferry seen from the obstacle centre                [-pi, pi) rad
1      margin beyond the barrier's boundary along that bearing                 [0, 30] m
2      heading psi                                                             [-pi, pi) rad
3-5    body velocities u, v (m/s), yaw rate r (rad/s)                          :class:`StartBox`
6-7    actual thruster forces mu1, mu2                                         [-293, 500] N
8-9    actual azimuths alpha1, alpha2                                          [-pi, pi) rad
10     current speed, sqrt-mapped so the current is uniform over the disc      :class:`StartBox`
11     current direction beta_c                                                [-pi, pi) rad
12     obstacle radius                                                         [1, 30] m
=====  ======================================================================  ============

The obstacle is at the origin. The start distance along the bearing is the boundary's
(the smallest distance with h >= 0 and d > 0, found per candidate by
:func:`benchmarks.falsify.episode.boundary_distance`) plus the margin, so every candidate is
a start in the barrier's safe set and the hardest starts (on the boundary) have margin 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from asv_gym.params import ThrusterParams
from benchmarks.falsify.errors import FalsifyError
from safety_filter.params import RobustParams

__all__ = ["SCENARIO_DIM", "ScenarioDraw", "StartBox", "decode_scenario"]

SCENARIO_DIM = 13

_THR = ThrusterParams()  # Table I


@dataclass(frozen=True)
class StartBox:
    """Ranges of the start set (SI units; see the module docstring for the layout).

    The velocity ranges cover the ferry's steady speeds through the water under full thrust
    (force balance of (13) with Set A's damping: about 2.9 m/s ahead, 2.2 m/s astern, 2.7 m/s
    sideways, 1.4 rad/s yaw at 2 x 500 N x 1.8 m) to the extent a start may plausibly hold.
    """

    margin: tuple[float, float] = (0.0, 30.0)  # m, distance beyond the barrier's boundary
    u: tuple[float, float] = (-2.0, 3.0)  # m/s, surge
    v: tuple[float, float] = (-1.5, 1.5)  # m/s, sway
    r: tuple[float, float] = (-1.0, 1.0)  # rad/s, yaw rate
    mu: tuple[float, float] = (_THR.mu_min, _THR.mu_max)  # N, actual thruster force (Table I)
    U_c_max: float = field(default=RobustParams().U_c_hat)  # m/s, current disc radius
    U_c_min: float = 0.0  # m/s, inner radius (the current is uniform over the annulus)
    radius: tuple[float, float] = (1.0, 30.0)  # m, obstacle radius

    def __post_init__(self) -> None:
        for name in ("margin", "u", "v", "r", "mu", "radius"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise FalsifyError(f"start box {name} must be a finite (low, high), got {(lo, hi)}")
        if self.margin[0] < 0.0 or self.radius[0] <= 0.0:
            raise FalsifyError(
                f"start box margin must be >= 0 m and radius > 0 m, got {self.margin}, "
                f"{self.radius}"
            )
        if not (math.isfinite(self.U_c_max) and 0.0 <= self.U_c_min <= self.U_c_max):
            raise FalsifyError(
                f"start box needs 0 <= U_c_min <= U_c_max (m/s), got {self.U_c_min!r}, "
                f"{self.U_c_max!r}"
            )


@dataclass(frozen=True)
class ScenarioDraw:
    """A decoded scenario candidate, before the boundary search fixes the start distance."""

    bearing: float  # rad, of the ferry seen from the obstacle centre
    margin: float  # m, beyond the barrier's boundary
    psi: float  # rad
    nu: tuple[float, float, float]  # u m/s, v m/s, r rad/s
    mu: tuple[float, float]  # N
    alpha: tuple[float, float]  # rad
    U_c: float  # m/s
    beta_c: float  # rad
    radius: float  # m


def _lin(x: float, lo: float, hi: float) -> float:
    return float(lo + (hi - lo) * x)


def _angle(x: float) -> float:
    return float(2.0 * math.pi * x - math.pi)


def _speed(x: float, box: StartBox) -> float:
    """Current speed (m/s) uniform over the annulus U_c_min <= |V_c| <= U_c_max."""
    if box.U_c_min == 0.0:
        return float(box.U_c_max * math.sqrt(x))
    lo2 = box.U_c_min**2
    return float(math.sqrt(lo2 + (box.U_c_max**2 - lo2) * x))


def decode_scenario(z: np.ndarray, box: StartBox) -> ScenarioDraw:
    """The scenario of unit-cube coordinates ``z[:SCENARIO_DIM]`` (clipped to [0, 1])."""
    z = np.asarray(z, dtype=float)
    if z.ndim != 1 or z.shape[0] < SCENARIO_DIM or not np.all(np.isfinite(z)):
        raise FalsifyError(
            f"a candidate needs >= {SCENARIO_DIM} finite unit-cube coordinates, got {z!r}"
        )
    c = np.clip(z[:SCENARIO_DIM], 0.0, 1.0)
    return ScenarioDraw(
        bearing=_angle(c[0]),
        margin=_lin(c[1], *box.margin),
        psi=_angle(c[2]),
        nu=(_lin(c[3], *box.u), _lin(c[4], *box.v), _lin(c[5], *box.r)),
        mu=(_lin(c[6], *box.mu), _lin(c[7], *box.mu)),
        alpha=(_angle(c[8]), _angle(c[9])),
        U_c=_speed(c[10], box),
        beta_c=_angle(c[11]),
        radius=_lin(c[12], *box.radius),
    )
