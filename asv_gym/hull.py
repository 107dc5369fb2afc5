"""The hull's footprint and its clearance from circular obstacles.

The reference point of eq. (57) is the body-frame origin; the hull around it is a rectangle
of the vessel's ``length`` x ``beam`` (:class:`asv_gym.params.VesselParams`) centred on the
origin (milliAmpere is double-ended, thrusters at l_x = +-1.8 m), with its long side along
the body x axis (forward). It contains the drawn outline of :func:`asv_gym.render.hull_outline`.

The clearance of obstacle j is the signed distance from its centre c_j to the rectangle,
minus r_j: > 0 apart, 0 touching, < 0 overlapping. With a zero footprint it is d_j of (57).
:meth:`Footprint.circumradius` is the radius of the smallest disc about the origin that
holds the rectangle (a disc footprint for shields that want one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from asv_gym.errors import ConfigError
from asv_gym.validate import real_number

__all__ = [
    "Footprint", "hull_clearance", "hull_clearance_path", "hull_clearances", "rectangle_clearance",
]  # fmt: skip


@dataclass(frozen=True)
class Footprint:
    """A rectangle footprint centred on the body-frame origin (x forward, y starboard)."""

    half_length: float  # m, along body x
    half_beam: float  # m, along body y

    def __post_init__(self) -> None:
        for name in ("half_length", "half_beam"):
            value = real_number(f"footprint {name}", getattr(self, name))
            if value < 0.0:
                raise ConfigError(f"footprint {name} must be >= 0 m, got {value}")
            object.__setattr__(self, name, value)

    @classmethod
    def of(cls, vessel: object) -> Footprint:
        """The footprint of a :class:`~asv_gym.params.VesselParams` (its length and beam)."""
        return cls(0.5 * vessel.length, 0.5 * vessel.beam)

    @property
    def circumradius(self) -> float:
        """Radius (m) of the disc about the origin that circumscribes the rectangle."""
        return math.hypot(self.half_length, self.half_beam)

    def array(self) -> np.ndarray:
        """(half_length, half_beam) (m) as float64 for the compiled kernels."""
        return np.array([self.half_length, self.half_beam], dtype=np.float64)


@njit(cache=True)
def rectangle_clearance(
    half_length: float, half_beam: float, x: float, y: float, psi: float,
    cx: float, cy: float, r: float,
) -> float:  # fmt: skip
    """Signed distance (m) from the circle (cx, cy, r) (NED, m) to the rectangle footprint
    at the pose (x, y, psi): the centre in body axes q = R(psi)^T (c - p), then the distance
    to the box |q_x| <= half_length, |q_y| <= half_beam (negative inside), minus r."""
    dx, dy = cx - x, cy - y
    c, s = math.cos(psi), math.sin(psi)
    ex = abs(c * dx + s * dy) - half_length
    ey = abs(-s * dx + c * dy) - half_beam
    outside = math.hypot(max(ex, 0.0), max(ey, 0.0))
    inside = min(max(ex, ey), 0.0)
    return outside + inside - r


@njit(cache=True)
def hull_clearance(obstacles: np.ndarray, eta: np.ndarray, footprint: np.ndarray) -> float:
    """min over the obstacle rows (x, y, r) of :func:`rectangle_clearance` at the pose
    eta = (x, y, psi) (m, m, rad); ``footprint`` = :meth:`Footprint.array`. inf without
    obstacles."""
    best = math.inf
    for j in range(obstacles.shape[0]):
        cj = rectangle_clearance(footprint[0], footprint[1], eta[0], eta[1], eta[2],
                                 obstacles[j, 0], obstacles[j, 1], obstacles[j, 2])  # fmt: skip
        best = min(best, cj)
    return best


@njit(cache=True)
def hull_clearance_path(
    obstacles: np.ndarray, eta: np.ndarray, footprint: np.ndarray
) -> np.ndarray:
    """:func:`hull_clearance` at each row of the poses eta (n, 3) (m, m, rad)."""
    out = np.empty(eta.shape[0])
    for i in range(eta.shape[0]):
        out[i] = hull_clearance(obstacles, eta[i], footprint)
    return out


def hull_clearances(obstacles: np.ndarray, eta: np.ndarray, footprint: Footprint) -> np.ndarray:
    """The clearance (m) of each obstacle row (x, y, r) from the hull at eta = (x, y, psi)."""
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    a, b = footprint.half_length, footprint.half_beam
    return np.array(
        [rectangle_clearance(a, b, eta[0], eta[1], eta[2], o[0], o[1], o[2]) for o in obs]
    )
