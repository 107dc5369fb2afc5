"""The run-time check: roll the exact plant forward under a candidate and the backup.

:func:`rollout_value` is the one kernel the safe set S, its margin and the shield share: for
one current V it simulates, with :func:`plant_step` (the env's plant), ``n_hold`` samples of
the held command ``cmd_hold`` followed by the backup pi_b (:func:`backup_command`) until a
terminal set is reached, and returns the smallest sampled clearance of the hull, less the
inter-sample motion bound. :func:`candidate_margin` (the margin of S) takes its minimum over
the cover in the cover's order, :func:`ordered_margin` (the shield's decisions) in a
remembered order that puts the last failing current first.

Terminal sets: T (:func:`is_terminal`: yaw damped, both thrust vectors pointing away, moving
away; the clearance is taken not to decrease afterwards, (A-T)), and the far terminal set
T_far: clearance(z) - Delta(z) >= max(stop_below, far_exit), Delta the far-field closing
bound (:func:`far_closing`, table of :mod:`safety_filter.invariant.farfield`, (A-F)); there
the value clearance - Delta enters the minimum as the bound on the rest of the trajectory.
It returns ``-inf`` if a rollout reaches neither within the horizon, and stops early
(returning the first value below ``stop_below``) once a rollout is worse than the caller
needs. The kernels read the plant, obstacles, far-field table and settings from the record
:class:`~safety_filter.invariant.records.Rollout`.

Clearance of the hull at a sample: min_j |p - c_j| - r_j - R_hull, the hull taken as its
circumscribed disc of radius R_hull about the reference point (eq. (57) with the footprint).
Inter-sample bound: the hull moves at most T (|v_g| + |r| R_hull) (1 + 0.1) between samples.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from asv_gym.params import MU_MAX, MU_MIN
from asv_gym.state import ALPHA1, MU1, PSI, SURGE, SWAY, X_N, Y_E, YAW_RATE
from safety_filter.invariant.backup import backup_along, nearest_obstacle
from safety_filter.invariant.plant import plant_step
from safety_filter.invariant.records import Rollout, Scratch

__all__ = [
    "A_BAR", "R_DOT_BAR", "candidate_margin", "far_certificate", "far_closing", "hull_clearance",
    "is_terminal", "ordered_margin", "rollout_value",
]  # fmt: skip

#: Bounds (I2) on the ground acceleration (m/s^2) and yaw acceleration (rad/s^2) for ground
#: speeds <= 4 m/s and |r| <= 1.75 rad/s (the far-field table's range), |V_c| <= 1.1 m/s,
#: any thruster state (docs/invariance.md, Section 6).
A_BAR = 9.5
R_DOT_BAR = 2.5


@njit(cache=True)
def far_closing(z: np.ndarray, roll: Rollout) -> float:
    """Delta(z) (m): the far-field table's bound on how much the backup can close in (A-F).

    roll.far[i, j] bounds the closing for ground speed <= (i + 1) v_bin and |r| <= (j + 1)
    r_bin; inf outside the table.
    """
    far = roll.far
    i = int(math.hypot(z[SURGE], z[SWAY]) / roll.v_bin)
    j = int(abs(z[YAW_RATE]) / roll.r_bin)
    if i >= far.shape[0] or j >= far.shape[1]:
        return math.inf
    return far[i, j]


@njit(cache=True)
def hull_clearance(z: np.ndarray, obstacles: np.ndarray, r_hull: float) -> float:
    """min_j |p - c_j| - r_j - R_hull (m): the hull disc's clearance from every obstacle."""
    best = math.inf
    for j in range(obstacles.shape[0]):
        g = math.hypot(z[X_N] - obstacles[j, 0], z[Y_E] - obstacles[j, 1]) - obstacles[j, 2]
        best = min(best, g)
    return best - r_hull


@njit(cache=True)
def far_certificate(z: np.ndarray, n_hold: int, roll: Rollout) -> float:
    """Lower bound (m) of every candidate's value at z from the far field alone, or -inf.

    Over the hold t_h = n_hold T the ground speed grows by at most A_BAR t_h and |r| by at
    most R_DOT_BAR t_h ((I2), docs/invariance.md), i.e. by at most k_v speed bins and k_r
    yaw bins, and the position moves at most t_h (|v| + A_BAR t_h / 2); so after the hold,
    for any command and current, the state lies in bins <= (i + k_v, j + k_r) of the table
    (which is monotone), and its clearance less Delta is at least the value returned.
    """
    far = roll.far
    if far.size == 0:
        return -math.inf
    t_h = n_hold * roll.dt
    k_v = math.ceil(A_BAR * t_h / roll.v_bin)
    k_r = math.ceil(R_DOT_BAR * t_h / roll.r_bin)
    speed = math.hypot(z[SURGE], z[SWAY])
    i = int(speed / roll.v_bin) + k_v
    j = int(abs(z[YAW_RATE]) / roll.r_bin) + k_r
    if i >= far.shape[0] or j >= far.shape[1]:
        return -math.inf
    move = t_h * (speed + 0.5 * A_BAR * t_h)
    return hull_clearance(z, roll.obstacles, roll.r_hull) - move - far[i, j]


@njit(cache=True)
def is_terminal(z: np.ndarray, roll: Rollout) -> bool:
    """The terminal condition T of the backup (docs/invariance.md, (T)).

    |r| <= r_T; each thruster's force vector mu_i (cos alpha_i, sin alpha_i) has a component
    >= mu_T min(mu_max, -mu_min) along the direction e_b away from the nearest obstacle and
    lies within acos(cos_T) of it (forward or reverse thrust); the ground speed along e is
    >= v_T.
    """
    if abs(z[YAW_RATE]) > roll.r_T:
        return False
    obstacles = roll.obstacles
    j = nearest_obstacle(z[X_N], z[Y_E], obstacles)
    ex, ey = z[X_N] - obstacles[j, 0], z[Y_E] - obstacles[j, 1]
    n = math.hypot(ex, ey)
    if n <= 0.0:
        return False
    return _terminal_along(z, ex / n, ey / n, roll)


@njit(cache=True, inline="always")
def _terminal_along(z: np.ndarray, ex: float, ey: float, roll: Rollout) -> bool:
    """The rest of :func:`is_terminal` for |r| <= r_T and the unit direction (ex, ey) from
    the nearest obstacle's centre to the ferry."""
    thr = roll.plant.thr
    c, s = math.cos(z[PSI]), math.sin(z[PSI])
    eb0 = c * ex + s * ey
    eb1 = -s * ex + c * ey
    f_min = roll.mu_T * min(thr[MU_MAX], -thr[MU_MIN])
    for i in range(2):
        mu = z[MU1 + i]
        along = mu * (math.cos(z[ALPHA1 + i]) * eb0 + math.sin(z[ALPHA1 + i]) * eb1)
        if along < f_min or along < roll.cos_T * abs(mu):
            return False
    vx = c * z[SURGE] - s * z[SWAY]
    vy = s * z[SURGE] + c * z[SWAY]
    return ex * vx + ey * vy >= roll.v_T


@njit(cache=True, inline="always")
def _nearest(z: np.ndarray, obstacles: np.ndarray) -> tuple[float, float, float, float]:
    """(min_j |p - c_j| - r_j, and for the j attaining it: p - c_j and |p - c_j|) in one
    pass, with the arithmetic of :func:`hull_clearance` and :func:`nearest_obstacle`."""
    best, bx, by, bn = math.inf, 0.0, 0.0, 0.0
    for j in range(obstacles.shape[0]):
        ex, ey = z[X_N] - obstacles[j, 0], z[Y_E] - obstacles[j, 1]
        n = math.hypot(ex, ey)
        g = n - obstacles[j, 2]
        if g < best:
            best, bx, by, bn = g, ex, ey, n
    return best, bx, by, bn


@njit(cache=True, inline="always")
def _inter(z: np.ndarray, roll: Rollout) -> float:
    """Bound (m) on the hull's motion between two samples: 1.1 T (|v_g| + |r| R_hull)."""
    return 1.1 * roll.dt * (math.hypot(z[SURGE], z[SWAY]) + abs(z[YAW_RATE]) * roll.r_hull)


@njit(cache=True)
def rollout_value(
    z0: np.ndarray,
    cmd_hold: np.ndarray,
    n_hold: int,
    V: np.ndarray,
    roll: Rollout,
    stop_below: float,
    work: Scratch,
) -> float:
    """The value (m) of one rollout under the current V (2,): ``n_hold`` samples of cmd_hold,
    then pi_b until T or T_far; its smallest sampled clearance, with clearance - Delta at the
    exit into T_far; -inf if neither is reached within roll.n_max backup samples.

    Returns the first value < stop_below as soon as the running minimum drops below it (the
    caller rejects then). ``work`` holds the scratch arrays (z (10,), cmd (4,)). The hull
    clearance of each sample is computed once and serves both the sampled margin and the
    T_far test.
    """
    z, cmd = work.z, work.cmd
    plant, obstacles = roll.plant, roll.obstacles
    thr = plant.thr
    dt = roll.dt
    r_hull = roll.r_hull
    n_max = roll.n_max
    for k in range(10):
        z[k] = z0[k]
    exit_far = max(stop_below, roll.far_exit)
    r_T = roll.r_T
    c = hull_clearance(z, obstacles, r_hull)
    m = c - _inter(z, roll)
    for _ in range(n_hold):
        plant_step(z, cmd_hold, V, dt, plant)
        c = hull_clearance(z, obstacles, r_hull)
        m = min(m, c - _inter(z, roll))
    if m < stop_below:
        return m
    if is_terminal(z, roll):
        return m
    # each backup sample: the nearest obstacle once, for the clearance, the T_far test, the
    # escape direction of pi_b and the terminal test (the same values as hull_clearance,
    # backup_command and is_terminal compute)
    g_min, ex, ey, n = _nearest(z, obstacles)
    for _ in range(n_max):
        c = g_min - r_hull
        if c - far_closing(z, roll) >= exit_far:  # T_far: the future stays >= (A-F)
            return min(m, c - far_closing(z, roll))
        if n > 0.0:
            backup_along(z, ex / n, ey / n, thr, roll.k_r, roll.yaw_share, cmd)
        else:
            backup_along(z, 1.0, 0.0, thr, roll.k_r, roll.yaw_share, cmd)
        plant_step(z, cmd, V, dt, plant)
        g_min, ex, ey, n = _nearest(z, obstacles)
        m = min(m, (g_min - r_hull) - _inter(z, roll))
        if m < stop_below:
            return m
        if abs(z[YAW_RATE]) <= r_T and n > 0.0 and _terminal_along(z, ex / n, ey / n, roll):
            return m
    return -math.inf


@njit(cache=True)
def candidate_margin(
    z0: np.ndarray,
    cmd_hold: np.ndarray,
    n_hold: int,
    covers: np.ndarray,
    roll: Rollout,
    stop_below: float,
) -> float:
    """min over the cover's currents of the smallest sampled clearance (m) of the candidate.

    covers (K, 2): NED currents (m/s), tried in their order. -inf if a rollout misses the
    terminal set within roll.n_max backup samples. Stops at the first rollout whose value
    is < stop_below (:func:`rollout_value`).
    """
    order = np.arange(covers.shape[0])  # the cover's own order (the reordering is dropped)
    work = Scratch(np.empty(10), np.empty(4))
    return ordered_margin(z0, cmd_hold, n_hold, covers, order, roll, stop_below, work)


@njit(cache=True)
def ordered_margin(
    z0: np.ndarray,
    cmd_hold: np.ndarray,
    n_hold: int,
    covers: np.ndarray,
    order: np.ndarray,
    roll: Rollout,
    stop_below: float,
    work: Scratch,
) -> float:
    """:func:`candidate_margin` with the cover tried in the order ``order`` (K,) (indices
    into covers), which it updates: the current that failed, else the one with the smallest
    value, moves to the front (the likeliest to fail at the next check).

    Whether the value is >= stop_below does not depend on the order (it is so iff every
    rollout's value is); only the cost of a rejection does.
    """
    worst = math.inf
    i_worst = 0
    for i in range(order.shape[0]):
        m = rollout_value(z0, cmd_hold, n_hold, covers[order[i]], roll, stop_below, work)
        if m < worst:
            worst, i_worst = m, i
        if m < stop_below:
            break
    j = order[i_worst]
    for i in range(i_worst, 0, -1):
        order[i] = order[i - 1]
    order[0] = j
    return worst
