"""Shared argument handling of the controllers and the filter (validation, one place)."""

from __future__ import annotations

import math

import numpy as np

from asv_gym.params import ThrusterParams, VesselParams
from safety_filter.errors import ParameterError
from safety_filter.params import RobustParams
from safety_filter.robust import RobustTerm, make_robust

__all__ = ["check_T", "obstacle_rows", "resolve_robust"]


def check_T(T: float) -> float:
    """The sample time T (s), validated."""
    if not isinstance(T, int | float | np.floating) or not math.isfinite(T) or T <= 0.0:
        raise ParameterError(f"sample time T must be a finite number > 0 s, got {T!r}")
    return float(T)


def obstacle_rows(obstacles: object) -> np.ndarray:
    """(n, 3) contiguous float rows (x m, y m, r_obs m) from an array or Circle objects."""
    if obstacles is None:
        return np.zeros((0, 3))
    if isinstance(obstacles, list | tuple) and obstacles and hasattr(obstacles[0], "radius"):
        obstacles = [[o.x, o.y, o.radius] for o in obstacles]
    try:
        arr = np.asarray(obstacles, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"obstacles must be (n, 3) rows (x, y, r), got {obstacles!r}") from exc
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ParameterError(f"obstacles must have shape (n, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr[:, 2] <= 0.0):
        raise ParameterError(f"obstacles must be finite with r_obs > 0, got {arr.tolist()}")
    return np.ascontiguousarray(arr)


def resolve_robust(
    robust: RobustParams | RobustTerm | str,
    vessel: VesselParams,
    thrusters: ThrusterParams | None = None,
    T: float = 0.01,
) -> RobustTerm:
    """A robust strategy from a name, a :class:`RobustParams`, or a strategy object."""
    if isinstance(robust, str | RobustParams):
        return make_robust(robust, vessel, thrusters, T)
    if isinstance(robust, RobustTerm):
        return robust
    raise ParameterError(f"robust must be a name, RobustParams or RobustTerm, got {robust!r}")
