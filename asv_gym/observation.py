"""The observation vector of ``ASVFerry-v0``: path-relative, body-frame, bounded, float32.

Everything a learning policy needs to track the path and avoid obstacles, and nothing about the
current (the policy has to cope with it). Each feature is scaled by a documented constant and
clipped to [-1, 1]; the thruster forces are scaled so that they lie in [-1, 1] by construction.

With K = ``n_obstacles`` the vector has ``18 + 5 K`` entries (``obs_size``):

=====  ==========================  ===========================================  ==========
index  feature                     definition (SI units before scaling)          scale
=====  ==========================  ===========================================  ==========
0-1    e_b = (e_x, e_y)            R(psi)^T (p - p_d), position error, body (m)  POS_SCALE
2-3    sin e_psi, cos e_psi        e_psi = psi - psi_d wrapped (rad), eq. (36)    1
4-6    u, v, r                     body velocities (m/s, m/s, rad/s)            SPEED / YAW
7-9    u_d^b, v_d^b, r_d           R(psi)^T (x_d_dot, y_d_dot), psi_d_dot (39)   SPEED / YAW
10-11  mu_1, mu_2                  actual forces mu_i / mu_max (N / N)           1
12-15  sin a1, cos a1, sin a2,     actual azimuth angles alpha_i (rad)          1
       cos a2
16     u_d                         speed reference of (38) (m/s)                SPEED
17     theta / L                   reference's path progress (m / m)            1
18+5j  x_j^b, y_j^b                R(psi)^T (p_obs_j - p), obstacle j (m)        OBS_RANGE
20+5j  d_j                         distance of eq. (57) (m)                     OBS_RANGE
21+5j  d_dot_j                     time derivative of d_j (m/s)                 SPEED
22+5j  present_j                   1 for a real obstacle, 0 for padding         1
=====  ==========================  ===========================================  ==========

Obstacle slots are sorted by d_j (nearest first). Padding slots (fewer than K obstacles) are
(0, 0, 1, 0, 0): far away, not moving, absent.

:func:`track_projection` also lives here: it keeps theta_p, the path parameter of the point of
the path nearest to the vessel, by a few Newton steps from the previous value; the cross-track
distance and the progress speed of the reward are taken there.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from numba import njit

from asv_gym.model import wrap_angle
from asv_gym.params import MU_MAX
from asv_gym.path import path_point
from asv_gym.state import ALPHA1, ALPHA2, MU1, MU2, PSI, SURGE, SWAY, THETA, U_D, X_N, Y_E, YAW_RATE

__all__ = [
    "BASE_SIZE",
    "OBSTACLE_FEATURES",
    "OBS_RANGE",
    "POS_SCALE",
    "SPEED_SCALE",
    "YAW_RATE_SCALE",
    "feature_names",
    "obs_size",
    "observation_space",
    "observe",
    "track_projection",
]

POS_SCALE = 50.0  # m, position error scale
SPEED_SCALE = 4.0  # m/s, velocity scale (ferry top speed 2.5-2.9 m/s plus a 1 m/s current)
YAW_RATE_SCALE = 0.5  # rad/s, yaw rate scale
OBS_RANGE = 100.0  # m, obstacle sensing scale (relative positions and d saturate beyond it)

BASE_SIZE = 18
OBSTACLE_FEATURES = 5


def obs_size(n_obstacles: int) -> int:
    """Length of the observation vector with ``n_obstacles`` obstacle slots."""
    return BASE_SIZE + OBSTACLE_FEATURES * n_obstacles


def feature_names(n_obstacles: int) -> list[str]:
    """Names of the observation entries, in order (see the module table)."""
    names = [
        "e_x", "e_y", "sin_e_psi", "cos_e_psi", "u", "v", "r", "u_d_b", "v_d_b", "r_d",
        "mu_1", "mu_2", "sin_alpha_1", "cos_alpha_1", "sin_alpha_2", "cos_alpha_2",
        "u_d", "progress",
    ]  # fmt: skip
    for j in range(n_obstacles):
        names += [f"obs{j}_x", f"obs{j}_y", f"obs{j}_d", f"obs{j}_d_dot", f"obs{j}_present"]
    return names


def observation_space(n_obstacles: int) -> spaces.Box:
    """The float32 Box [-1, 1]^(18 + 5 K) of the observation."""
    n = obs_size(n_obstacles)
    return spaces.Box(low=-1.0, high=1.0, shape=(n,), dtype=np.float32)


@njit(cache=True)
def _clip1(x: float) -> float:
    return min(max(x, -1.0), 1.0)


@njit(cache=True)
def track_projection(
    breaks: np.ndarray, coef: np.ndarray, p: np.ndarray, theta_p: float, iters: int
) -> float:
    """theta of the path point nearest to p by Newton steps on |p_d(theta) - p|^2 / 2 from
    theta_p (m). Steps are limited to 10 m and theta stays in [0, L]."""
    L = breaks[-1]
    th = theta_p
    for _ in range(iters):
        q = path_point(breaks, coef, th)
        ex, ey = q.x - p[0], q.y - p[1]
        g = ex * q.x1 + ey * q.y1
        s2 = q.x1 * q.x1 + q.y1 * q.y1
        H = s2 + ex * q.x2 + ey * q.y2
        if H < 0.1 * s2:
            H = s2
        step = min(max(-g / H, -10.0), 10.0)
        th = min(max(th + step, 0.0), L)
    return th


@njit(cache=True)
def observe(
    s: np.ndarray,
    eta_d: np.ndarray,
    obstacles: np.ndarray,
    dist: np.ndarray,
    thr: np.ndarray,
    path_length: float,
    out: np.ndarray,
) -> None:
    """Write the observation into ``out`` (float32, length 18 + 5 K, K = (len(out) - 18) / 5).

    ``dist`` holds d_j of eq. (57) for every row (x, y, r) of ``obstacles``.
    """
    psi = s[PSI]
    c, sn = math.cos(psi), math.sin(psi)
    ex, ey = s[X_N] - eta_d[0, 0], s[Y_E] - eta_d[0, 1]
    out[0] = _clip1((c * ex + sn * ey) / POS_SCALE)
    out[1] = _clip1((-sn * ex + c * ey) / POS_SCALE)
    e_psi = wrap_angle(psi - eta_d[0, 2])
    out[2] = math.sin(e_psi)
    out[3] = math.cos(e_psi)
    out[4] = _clip1(s[SURGE] / SPEED_SCALE)
    out[5] = _clip1(s[SWAY] / SPEED_SCALE)
    out[6] = _clip1(s[YAW_RATE] / YAW_RATE_SCALE)
    xd, yd = eta_d[1, 0], eta_d[1, 1]
    out[7] = _clip1((c * xd + sn * yd) / SPEED_SCALE)
    out[8] = _clip1((-sn * xd + c * yd) / SPEED_SCALE)
    out[9] = _clip1(eta_d[1, 2] / YAW_RATE_SCALE)
    mu_max = thr[MU_MAX]
    out[10] = _clip1(s[MU1] / mu_max)
    out[11] = _clip1(s[MU2] / mu_max)
    out[12] = math.sin(s[ALPHA1])
    out[13] = math.cos(s[ALPHA1])
    out[14] = math.sin(s[ALPHA2])
    out[15] = math.cos(s[ALPHA2])
    out[16] = _clip1(s[U_D] / SPEED_SCALE)
    out[17] = min(max(s[THETA] / path_length, 0.0), 1.0)
    # world-frame ground velocity for d_dot
    xdot = c * s[SURGE] - sn * s[SWAY]
    ydot = sn * s[SURGE] + c * s[SWAY]
    n_obs = obstacles.shape[0]
    K = (out.shape[0] - BASE_SIZE) // OBSTACLE_FEATURES
    used = np.zeros(n_obs, dtype=np.bool_)
    for k in range(K):
        i0 = BASE_SIZE + OBSTACLE_FEATURES * k
        best = -1
        for j in range(n_obs):
            if not used[j] and (best < 0 or dist[j] < dist[best]):
                best = j
        if best < 0:
            out[i0], out[i0 + 1], out[i0 + 2], out[i0 + 3], out[i0 + 4] = 0.0, 0.0, 1.0, 0.0, 0.0
            continue
        used[best] = True
        dx, dy = obstacles[best, 0] - s[X_N], obstacles[best, 1] - s[Y_E]
        rho = math.sqrt(dx * dx + dy * dy)
        d_dot = -(dx * xdot + dy * ydot) / rho if rho > 1e-9 else 0.0
        out[i0] = _clip1((c * dx + sn * dy) / OBS_RANGE)
        out[i0 + 1] = _clip1((-sn * dx + c * dy) / OBS_RANGE)
        out[i0 + 2] = _clip1(dist[best] / OBS_RANGE)
        out[i0 + 3] = _clip1(d_dot / SPEED_SCALE)
        out[i0 + 4] = 1.0
