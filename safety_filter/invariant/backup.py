"""The backup manoeuvre: damp the yaw, point both thrust vectors away, full thrust.

A pure state feedback pi_b(z) (no timers, no memory), so that the rollout of pi_b from a
later state of a backup run is the tail of the earlier rollout (the property the invariance
argument of ``docs/invariance.md`` rests on). It reads only the position, heading, yaw rate
and the thruster state, never the velocity through the water (which depends on the unknown
current).

With e the unit vector from the nearest obstacle's centre to the ferry (NED) and
e_b = R(psi)^T e, the manoeuvre asks for the body force F e_b and the yaw moment
N_d = clip(-k_r r, +-N_cap) (yaw first, N_cap = yaw_share x the largest moment). Thruster
i gets the force vector f_i = F e_b / 2 +- (0, q), q = N_d / (l_x1 - l_x2) (the moment of
thruster i is l_xi f_yi for l_y = 0, eq. (16)), F the largest value with |f_i| <= the force
limit of the weaker of the two thrusters' modes (mu_max forward, -mu_min in reverse). Each
thruster slews to the faster of "azimuth to f_i, forward thrust" and "azimuth opposite,
reverse thrust" (time to slew at the azimuth rate or to reach the force at the force rate),
and its force command is f_i projected on its present azimuth,
mu_i = |f_i| cos(theta_i - alpha_i) (the plant clips it to [mu_min, mu_max]): a thruster
still slewing pushes only along the wanted direction, forward or in reverse.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from asv_gym.model import wrap_angle
from asv_gym.params import ALPHA_RATE, L_X, MU_MAX, MU_MIN, MU_RATE
from asv_gym.state import ALPHA1, MU1, PSI, X_N, Y_E, YAW_RATE

__all__ = ["backup_along", "backup_command", "escape_direction", "nearest_obstacle"]


@njit(cache=True)
def nearest_obstacle(x: float, y: float, obstacles: np.ndarray) -> int:
    """Index of the obstacle with the smallest centre distance minus radius."""
    best, j_best = math.inf, 0
    for j in range(obstacles.shape[0]):
        g = math.hypot(x - obstacles[j, 0], y - obstacles[j, 1]) - obstacles[j, 2]
        if g < best:
            best, j_best = g, j
    return j_best


@njit(cache=True)
def escape_direction(z: np.ndarray, obstacles: np.ndarray) -> tuple[float, float]:
    """The unit vector e (NED) from the nearest obstacle's centre to the ferry at z; (1, 0)
    at the centre itself."""
    j = nearest_obstacle(z[X_N], z[Y_E], obstacles)
    ex, ey = z[X_N] - obstacles[j, 0], z[Y_E] - obstacles[j, 1]
    n = math.hypot(ex, ey)
    if n > 0.0:
        return ex / n, ey / n
    return 1.0, 0.0


@njit(cache=True)
def backup_command(
    z: np.ndarray,
    obstacles: np.ndarray,
    thr: np.ndarray,
    k_r: float,
    yaw_share: float,
    cmd: np.ndarray,
) -> None:
    """Write pi_b(z) = (mu1, mu2, alpha1, alpha2) (N, N, rad, rad) into cmd (4,).

    k_r (N m s/rad): yaw damping gain of N_d = -k_r r; yaw_share: |N_d| is capped at this
    fraction of the largest moment mu_max (l_x1 - l_x2), leaving the rest for translation.
    """
    ex, ey = escape_direction(z, obstacles)
    backup_along(z, ex, ey, thr, k_r, yaw_share, cmd)


@njit(cache=True)
def backup_along(
    z: np.ndarray, ex: float, ey: float, thr: np.ndarray, k_r: float, yaw_share: float,
    cmd: np.ndarray,
) -> None:  # fmt: skip
    """:func:`backup_command` for the unit escape direction (ex, ey) (NED), given: pi_b(z)
    with e the direction from the nearest obstacle's centre to the ferry ((1, 0) at the
    centre), as :func:`backup_command` computes it."""
    psi, r = z[PSI], z[YAW_RATE]
    c, s = math.cos(psi), math.sin(psi)
    eb0 = c * ex + s * ey
    eb1 = -s * ex + c * ey
    mu_min, mu_max, mu_rate, alpha_rate = thr[MU_MIN], thr[MU_MAX], thr[MU_RATE], thr[ALPHA_RATE]
    lever = thr[L_X] - thr[L_X + 1]
    n_max = yaw_share * mu_max * abs(lever)
    n_d = min(max(-k_r * r, -n_max), n_max)
    q0 = n_d / lever  # exact for l_x1 + l_x2 = 0, l_y = 0 (milliAmpere, ThrusterParams)
    # pass 1 chooses each thruster's mode (forward / reverse) for the full force limit;
    # pass 2 splits with the force limit of the weaker mode, so both give the same F / 2
    # and the yaw moment stays N_d
    lim = mu_max
    rev0 = False
    rev1 = False
    for p in range(2):
        q = min(max(q0, -lim), lim)
        rad = lim * lim - q * q * (1.0 - eb1 * eb1)
        half = max(-abs(q * eb1) + math.sqrt(max(rad, 0.0)), 0.0)
        for i in range(2):
            sign = 1.0 if i == 0 else -1.0
            fx = half * eb0
            fy = half * eb1 + sign * q
            m = math.hypot(fx, fy)
            a_now = z[ALPHA1 + i]
            if m <= 1e-9:
                cmd[i] = 0.0
                cmd[2 + i] = a_now
                continue
            th = math.atan2(fy, fx)
            err_f = wrap_angle(th - a_now)
            if p == 0:
                m_rev = min(m, -mu_min)
                err_r = wrap_angle(th + math.pi - a_now)
                t_f = max(abs(err_f) / alpha_rate, abs(m - z[MU1 + i]) / mu_rate)
                t_r = max(abs(err_r) / alpha_rate, abs(-m_rev - z[MU1 + i]) / mu_rate)
                if i == 0:
                    rev0 = t_r < t_f
                else:
                    rev1 = t_r < t_f
            rev = rev0 if i == 0 else rev1
            cmd[2 + i] = wrap_angle(th + math.pi) if rev else th
            # the desired force projected on the thruster's present axis (reverse if < 0)
            cmd[i] = m * math.cos(err_f)
        if not (rev0 or rev1):
            break
        lim = min(mu_max, -mu_min)
