"""The backup with its escape direction frozen, in the ground frame and in the water frame.

The analysis of ``docs/invariance.md`` (Section 9, item 1, and Section 10) asks what of a
backup rollout is free of the current V once the escape direction e is frozen at the start
of the backup. :func:`frozen_rollout` simulates pi_b with a fixed e (:func:`backup_along`)
from a state z0 under V, either on the plant F_V itself (``water=False``) or in the water
frame: the plant with no current from the water-relative state (x, y, psi, nu - R(psi)^T V,
thrusters), the drift V t added to the position afterwards (``water=True``). Both record
the ground-frame quantities the check tests at every sample, with the same arithmetic as
:func:`~safety_filter.invariant.check.rollout_value` (sampled clearance, T with the frozen e,
T_far), so the two can be compared sample by sample. Used by ``python -m
benchmarks.bench_invariant --part frozen`` and ``tests/test_invariant_frozen.py``; the
shield does not use it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from asv_gym.state import PSI, SURGE, SWAY
from safety_filter.invariant.backup import backup_along, nearest_obstacle
from safety_filter.invariant.check import _inter, _terminal_along, far_closing, hull_clearance
from safety_filter.invariant.plant import plant_step
from safety_filter.invariant.records import Rollout

__all__ = ["COLUMNS", "EXIT_FAR", "EXIT_T", "frozen_rollout", "path_value"]

#: the columns of the path :func:`frozen_rollout` writes, one row per sample
COLUMNS = (
    "x", "y", "g_s", "v_e", "far_value", "exit", "u_r", "v_r", "psi", "alpha1", "alpha2", "r",
    "half",
)  # fmt: skip
EXIT_T = 1.0  # ``exit`` column: the sample lies in T (frozen e)
EXIT_FAR = 2.0  # ``exit`` column: the sample lies in T_far


@njit(cache=True)
def frozen_rollout(
    z0: np.ndarray, V: np.ndarray, e: np.ndarray, water: bool, roll: Rollout, path: np.ndarray
) -> int:
    """pi_b with the escape direction e (2,) (unit, NED) frozen, from z0 (10,) under the
    current V (2,) (m/s, NED), until T (the frozen e) or T_far; returns the last sample's
    index N (-1 if neither is reached within roll.n_max samples).

    path (roll.n_max + 1, len(COLUMNS)) receives, per sample k <= N and in the ground frame:
    x, y (m), the sampled margin g_s (m), the ground speed along e (m/s), clearance - Delta
    (m), the exit code (0, EXIT_T, EXIT_FAR), the water-relative velocity (u_r, v_r) (m/s),
    psi (rad), the two azimuths (rad), r (rad/s) and the half-plane clearance
    e . (p - c) - r_obs - R_hull (m) of the obstacle nearest z0 (a lower bound of the hull's
    clearance from it while the ground speed along e stays >= 0). ``water``: integrate the
    water-frame closed loop (the plant with V = 0 from nu_r) and add V t to the position.
    """
    dt = roll.dt
    thr = roll.plant.thr
    z = z0.copy()
    g = np.empty(10)
    cmd = np.empty(4)
    V0, V1 = V[0], V[1]
    j0 = nearest_obstacle(z0[0], z0[1], roll.obstacles)
    ob = roll.obstacles[j0]
    still = np.zeros(2)
    if water:
        c, s = math.cos(z[PSI]), math.sin(z[PSI])
        z[SURGE] -= c * V0 + s * V1
        z[SWAY] -= -s * V0 + c * V1
    for k in range(roll.n_max + 1):
        for i in range(10):
            g[i] = z[i]
        c, s = math.cos(g[2]), math.sin(g[2])
        u_c, v_c = c * V0 + s * V1, -s * V0 + c * V1
        if water:
            g[0] += V0 * (k * dt)
            g[1] += V1 * (k * dt)
            g[3] += u_c
            g[4] += v_c
        cl = hull_clearance(g, roll.obstacles, roll.r_hull)
        far_value = cl - far_closing(g, roll)
        row = path[k]
        row[0], row[1] = g[0], g[1]
        row[2] = cl - _inter(g, roll)
        row[3] = e[0] * (c * g[3] - s * g[4]) + e[1] * (s * g[3] + c * g[4])
        row[4] = far_value
        row[5] = 0.0
        row[6], row[7] = g[3] - u_c, g[4] - v_c
        row[8], row[9], row[10], row[11] = g[2], g[8], g[9], g[5]
        row[12] = e[0] * (g[0] - ob[0]) + e[1] * (g[1] - ob[1]) - ob[2] - roll.r_hull
        if abs(g[5]) <= roll.r_T and _terminal_along(g, e[0], e[1], roll):
            row[5] = EXIT_T
            return k
        if far_value >= roll.far_exit:
            row[5] = EXIT_FAR
            return k
        if k == roll.n_max:
            break
        backup_along(z, e[0], e[1], thr, roll.k_r, roll.yaw_share, cmd)
        plant_step(z, cmd, still if water else V, dt, roll.plant)
    return -1


def path_value(path: np.ndarray, n: int, half_plane: bool = True) -> float:
    """The value (S) of a recorded rollout ending at sample n: the smallest sampled margin,
    with clearance - Delta at an exit into T_far, and (``half_plane``) the half-plane
    clearance at an exit into T (the frozen e's terminal bound: the hull's distance from the
    obstacle may fall after T, its distance along e may not); -inf if it ended in neither."""
    if n < 0:
        return -math.inf
    m = float(path[: n + 1, 2].min())
    if path[n, 5] == EXIT_FAR:
        m = min(m, float(path[n, 4]))
    elif half_plane:
        m = min(m, float(path[n, 12]))
    return m
