"""An allocation-free twin of :func:`asv_gym.state.step_plant` for backup rollouts.

The shield's check simulates the plant hundreds of samples ahead, so the per-sample cost
matters: :func:`asv_gym.state.step_plant` allocates small arrays in every RK4 stage. This
module repeats the *same arithmetic in the same order* on scalars: thruster step (rate and
magnitude limits, azimuth slew, :func:`asv_gym.thrusters.thruster_step`), the produced force
with the deadband (15) (:func:`asv_gym.model.tau_thrusters`), RK4 of (13) with the force held
(:func:`asv_gym.integrator.rk4_step`, :func:`asv_gym.model.nu_dot`). ``tests/test_invariant.py``
checks that it reproduces the env's physics to the last bits over long random runs, so a
rollout here *is* the plant of the env, zero-order hold and deadband included.

State layout z (10,): x_N, y_E, psi, u, v, r, mu1, mu2, alpha1, alpha2 (the first 10 entries
of :mod:`asv_gym.state`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.core import Plant
from asv_gym.model import wrap_angle
from asv_gym.params import (
    ALPHA_RATE,
    D_NRR,
    D_NRV,
    D_NVR,
    D_NVV,
    D_XUU,
    D_XUUU,
    D_YRR,
    D_YRV,
    D_YVR,
    D_YVV,
    D_YVVV,
    DEADBAND,
    L_X,
    L_Y,
    MU_MAX,
    MU_MIN,
    MU_RATE,
)

__all__ = ["Rates", "plant_step"]


class Rates(NamedTuple):
    """(eta_dot, nu_dot) of (13a)-(13b) at one state (SI units)."""

    x_dot: float  # m/s, north
    y_dot: float  # m/s, east
    psi_dot: float  # rad/s
    u_dot: float  # m/s^2
    v_dot: float  # m/s^2
    r_dot: float  # rad/s^2


@njit(cache=True, inline="always")
def _deriv(psi: float, u: float, v: float, r: float, tau: tuple, V_c: tuple, plant: Plant) -> Rates:
    """(eta_dot, nu_dot) of (13a)-(13b) at (psi, u, v, r) (rad, m/s, m/s, rad/s) with the
    force tau = (t0, t1, t2) (N, N, N m) held and the current V_c = (V0, V1) (m/s, NED); the
    arithmetic of asv_gym.model."""
    t0, t1, t2 = tau
    V0, V1 = V_c
    M, Mi, Dl, d = plant.M, plant.M_inv, plant.D_l, plant.d
    c, s = math.cos(psi), math.sin(psi)
    e0 = c * u - s * v
    e1 = s * u + c * v
    u_c = c * V0 + s * V1
    v_c = -s * V0 + c * V1
    ur, vr = u - u_c, v - v_c
    au, av, ar = abs(ur), abs(vr), abs(r)
    c13 = -M[1, 1] * vr - M[1, 2] * r
    c23 = M[0, 0] * ur
    f0 = t0 - c13 * r
    f1 = t1 - c23 * r
    f2 = t2 + c13 * ur + c23 * vr
    d00 = Dl[0, 0] - d[D_XUU] * au - d[D_XUUU] * ur * ur
    d11 = Dl[1, 1] - d[D_YVV] * av - d[D_YRV] * ar - d[D_YVVV] * vr * vr
    d12 = Dl[1, 2] - d[D_YVR] * av - d[D_YRR] * ar
    d21 = Dl[2, 1] - d[D_NVV] * av - d[D_NRV] * ar
    d22 = Dl[2, 2] - d[D_NVR] * av - d[D_NRR] * ar
    f0 -= d00 * ur
    f1 -= d11 * vr + d12 * r
    f2 -= d21 * vr + d22 * r
    n0 = r * v_c + Mi[0, 0] * f0 + Mi[0, 1] * f1 + Mi[0, 2] * f2
    n1 = -r * u_c + Mi[1, 0] * f0 + Mi[1, 1] * f1 + Mi[1, 2] * f2
    n2 = Mi[2, 0] * f0 + Mi[2, 1] * f1 + Mi[2, 2] * f2
    return Rates(e0, e1, r, n0, n1, n2)


@njit(cache=True)
def plant_step(z: np.ndarray, cmd: np.ndarray, V_c: np.ndarray, dt: float, plant: Plant) -> None:
    """Advance z (10,) by one sample dt (s) in place under cmd = (mu1, mu2, alpha1, alpha2)
    and the current V_c (2,) (m/s, NED)."""
    thr = plant.thr
    mu_min, mu_max, mu_rate, alpha_rate, db = (
        thr[MU_MIN],
        thr[MU_MAX],
        thr[MU_RATE],
        thr[ALPHA_RATE],
        thr[DEADBAND],
    )
    dmu_max, dal_max = mu_rate * dt, alpha_rate * dt
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for i in range(2):
        target = min(max(cmd[i], mu_min), mu_max)
        step = min(max(target - z[6 + i], -dmu_max), dmu_max)
        m = min(max(z[6 + i] + step, mu_min), mu_max)
        da = wrap_angle(cmd[2 + i] - z[8 + i])
        da = min(max(da, -dal_max), dal_max)
        al = wrap_angle(z[8 + i] + da)
        z[6 + i] = m
        z[8 + i] = al
        f = m if abs(m) >= db else 0.0
        ca, sa = math.cos(al), math.sin(al)
        t0 += ca * f
        t1 += sa * f
        t2 += (-thr[L_Y + i] * ca + thr[L_X + i] * sa) * f
    tau = (t0, t1, t2)
    V = (V_c[0], V_c[1])
    x0, x1, x2, x3, x4, x5 = z[0], z[1], z[2], z[3], z[4], z[5]
    a = _deriv(x2, x3, x4, x5, tau, V, plant)  # the RK4 stages k1 ... k4
    h = 0.5 * dt
    b = _deriv(
        x2 + h * a.psi_dot, x3 + h * a.u_dot, x4 + h * a.v_dot, x5 + h * a.r_dot, tau, V, plant
    )
    c = _deriv(
        x2 + h * b.psi_dot, x3 + h * b.u_dot, x4 + h * b.v_dot, x5 + h * b.r_dot, tau, V, plant
    )
    g = _deriv(
        x2 + dt * c.psi_dot, x3 + dt * c.u_dot, x4 + dt * c.v_dot, x5 + dt * c.r_dot, tau, V, plant
    )
    w = dt / 6.0
    z[0] = x0 + w * (a.x_dot + 2.0 * b.x_dot + 2.0 * c.x_dot + g.x_dot)
    z[1] = x1 + w * (a.y_dot + 2.0 * b.y_dot + 2.0 * c.y_dot + g.y_dot)
    z[2] = wrap_angle(x2 + w * (a.psi_dot + 2.0 * b.psi_dot + 2.0 * c.psi_dot + g.psi_dot))
    z[3] = x3 + w * (a.u_dot + 2.0 * b.u_dot + 2.0 * c.u_dot + g.u_dot)
    z[4] = x4 + w * (a.v_dot + 2.0 * b.v_dot + 2.0 * c.v_dot + g.v_dot)
    z[5] = x5 + w * (a.r_dot + 2.0 * b.r_dot + 2.0 * c.r_dot + g.r_dot)
