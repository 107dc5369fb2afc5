"""Obstacle geometry behind the barrier rows: one compiled function per obstacle kind.

A kind is a compiled function ``point(row, x, y) -> ObstaclePoint`` of the obstacle's row
(its parameters, m) and the position p = (x_N, y_E) (m) of the reference point: the point q
of the obstacle closest to p, its velocity q_dot and the clearance radius r. Every barrier
quantity of (57)-(60) follows from these (:func:`safety_filter.cbf.barrier_row`):

    d = |p - q| - r (57),  n = (p - q) / |p - q|,  n_dot = (I - n n^T)(p_dot - q_dot) / rho.

:func:`static_circle` is today's only kind: q = the centre, q_dot = 0, r = its radius, rows
(x_N, y_E, r) of :func:`asv_gym.obstacles.obstacle_array`; it reproduces the arithmetic of
the circle barrier exactly. :func:`closest_point` is the kind the compiled filter uses.
Another kind is another function of this signature (see ``docs/extending.md``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["ObstaclePoint", "closest_point", "static_circle"]


class ObstaclePoint(NamedTuple):
    """The obstacle as a barrier row sees it from one position (SI units)."""

    qx: float  # m, North coordinate of the closest point q
    qy: float  # m, East coordinate of q
    qdx: float  # m/s, North velocity of q
    qdy: float  # m/s, East velocity of q
    r: float  # m, clearance radius around q


@njit(cache=True, inline="always")
def static_circle(row: np.ndarray, x: float, y: float) -> ObstaclePoint:
    """A static circle, row = (x_N, y_E, r) (m): q = its centre, q_dot = 0, r its radius."""
    return ObstaclePoint(row[0], row[1], 0.0, 0.0, row[2])


@njit(cache=True, inline="always")
def closest_point(row: np.ndarray, x: float, y: float) -> ObstaclePoint:
    """The obstacle kind of the compiled filter's rows (a static circle)."""
    return static_circle(row, x, y)
