"""The plant: milliAmpere's 3-DOF equations of motion in a constant irrotational current.

Pure functions of arrays, compiled with numba (``cache=True``): the hot path of the
environment and of the controllers calls them once per 0.01 s step. Every function is also a
plain Python-callable reference implementation for tests.

Conventions (``docs/model.md``): NED, eta = (x_N, y_E, psi), nu = (u, v, r) in the body frame,
V_c = U_c (cos beta_c, sin beta_c) in NED, nu_c = R(psi)^T V_c, nu_r = nu - nu_c.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.core import Plant
from asv_gym.params import (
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
)

__all__ = [
    "B_matrix",
    "C_matrix",
    "D_matrix",
    "R",
    "Rates",
    "current_body",
    "eta_dot",
    "nu_dot",
    "plant_derivative",
    "rates",
    "tau_thrusters",
    "thrust_forces",
    "wrap_angle",
]


@njit(cache=True)
def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi] (rad)."""
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


@njit(cache=True)
def R(psi: float) -> np.ndarray:
    """Rotation body -> NED about the down axis, 3x3."""
    c, s = math.cos(psi), math.sin(psi)
    out = np.zeros((3, 3))
    out[0, 0], out[0, 1], out[1, 0], out[1, 1], out[2, 2] = c, -s, s, c, 1.0
    return out


@njit(cache=True)
def current_body(psi: float, V_c: np.ndarray) -> np.ndarray:
    """nu_c = R(psi)^T V_c: the current in the body frame, (u_c, v_c, 0) (Assumption 1)."""
    c, s = math.cos(psi), math.sin(psi)
    out = np.zeros(3)
    out[0] = c * V_c[0] + s * V_c[1]
    out[1] = -s * V_c[0] + c * V_c[1]
    return out


@njit(cache=True)
def C_matrix(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Coriolis-centripetal matrix incl. added mass; skew-symmetric, linear in nu."""
    c13 = -M[1, 1] * nu[1] - M[1, 2] * nu[2]
    c23 = M[0, 0] * nu[0]
    out = np.zeros((3, 3))
    out[0, 2], out[1, 2], out[2, 0], out[2, 1] = c13, c23, -c13, -c23
    return out


@njit(cache=True)
def D_matrix(D_l: np.ndarray, d: np.ndarray, nu_r: np.ndarray) -> np.ndarray:
    """D(nu_r) = D_l + D_n(nu_r), eq. (14), plus the optional cubic diagonal terms."""
    au, av, ar = abs(nu_r[0]), abs(nu_r[1]), abs(nu_r[2])
    out = D_l.copy()
    out[0, 0] -= d[D_XUU] * au + d[D_XUUU] * nu_r[0] * nu_r[0]
    out[1, 1] -= d[D_YVV] * av + d[D_YRV] * ar + d[D_YVVV] * nu_r[1] * nu_r[1]
    out[1, 2] -= d[D_YVR] * av + d[D_YRR] * ar
    out[2, 1] -= d[D_NVV] * av + d[D_NRV] * ar
    out[2, 2] -= d[D_NVR] * av + d[D_NRR] * ar
    return out


@njit(cache=True)
def B_matrix(thr: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Actuator configuration matrix B(alpha), 3x2, columns of eq. (16)."""
    out = np.zeros((3, 2))
    for i in range(2):
        ca, sa = math.cos(alpha[i]), math.sin(alpha[i])
        out[0, i] = ca
        out[1, i] = sa
        out[2, i] = -thr[L_Y + i] * ca + thr[L_X + i] * sa
    return out


@njit(cache=True, inline="always")
def thrust_forces(thr: np.ndarray, mu: np.ndarray, alpha: np.ndarray) -> tuple[float, float, float]:
    """tau = B(alpha) f(mu) of eq. (15) as (X, Y, N) (N, N, N m), where f zeroes forces
    inside the deadband; mu (2,) N, alpha (2,) rad (no temporaries)."""
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    db = thr[DEADBAND]
    for i in range(2):
        f = mu[i] if abs(mu[i]) >= db else 0.0
        ca, sa = math.cos(alpha[i]), math.sin(alpha[i])
        t0 += ca * f
        t1 += sa * f
        t2 += (-thr[L_Y + i] * ca + thr[L_X + i] * sa) * f
    return t0, t1, t2


@njit(cache=True)
def tau_thrusters(thr: np.ndarray, mu: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """tau = B(alpha) f(mu), eq. (15), as a new (3,) array (:func:`thrust_forces`)."""
    t0, t1, t2 = thrust_forces(thr, mu, alpha)
    tau = np.empty(3)
    tau[0], tau[1], tau[2] = t0, t1, t2
    return tau


@njit(cache=True)
def eta_dot(psi: float, nu: np.ndarray) -> np.ndarray:
    """eta_dot = R(psi) nu, eq. (13a)."""
    c, s = math.cos(psi), math.sin(psi)
    out = np.empty(3)
    out[0] = c * nu[0] - s * nu[1]
    out[1] = s * nu[0] + c * nu[1]
    out[2] = nu[2]
    return out


class Rates(NamedTuple):
    """(eta_dot, nu_dot) of (13a)-(13b) at one state (SI units)."""

    x_dot: float  # m/s, north
    y_dot: float  # m/s, east
    psi_dot: float  # rad/s
    u_dot: float  # m/s^2
    v_dot: float  # m/s^2
    r_dot: float  # rad/s^2


@njit(cache=True, inline="always")
def rates(psi: float, nu: tuple, tau: tuple, V_c: tuple, plant: Plant) -> Rates:
    """(eta_dot, nu_dot) of eq. (13) at heading psi (rad) and nu = (u, v, r) (m/s, m/s,
    rad/s) with the force tau = (X, Y, N) (N, N, N m) held and the current V_c = (V_N, V_E)
    (m/s): eta_dot = R(psi) nu (13a) and nu_dot = R_dot^T(psi, r) V_c + M^-1 (tau -
    C(nu_r) nu_r - D(nu_r) nu_r) (13b), with D = D_l + D_n(nu_r) of (14) (``plant``'s M,
    M_inv, D_l, d). Scalars only: the one implementation of (13) the plant steps with."""
    u, v, r = nu
    t0, t1, t2 = tau
    V0, V1 = V_c
    M, Mi, Dl, d = plant.M, plant.M_inv, plant.D_l, plant.d
    c, s = math.cos(psi), math.sin(psi)
    e0 = c * u - s * v  # (13a)
    e1 = s * u + c * v
    u_c = c * V0 + s * V1  # nu_c = R(psi)^T V_c
    v_c = -s * V0 + c * V1
    ur, vr = u - u_c, v - v_c
    au, av, ar = abs(ur), abs(vr), abs(r)
    # C(nu_r) nu_r
    c13 = -M[1, 1] * vr - M[1, 2] * r
    c23 = M[0, 0] * ur
    f0 = t0 - c13 * r
    f1 = t1 - c23 * r
    f2 = t2 + c13 * ur + c23 * vr
    # D(nu_r) nu_r with D = D_l + D_n(nu_r), eq. (14)
    d00 = Dl[0, 0] - d[D_XUU] * au - d[D_XUUU] * ur * ur
    d11 = Dl[1, 1] - d[D_YVV] * av - d[D_YRV] * ar - d[D_YVVV] * vr * vr
    d12 = Dl[1, 2] - d[D_YVR] * av - d[D_YRR] * ar
    d21 = Dl[2, 1] - d[D_NVV] * av - d[D_NRV] * ar
    d22 = Dl[2, 2] - d[D_NVR] * av - d[D_NRR] * ar
    f0 -= d00 * ur
    f1 -= d11 * vr + d12 * r
    f2 -= d21 * vr + d22 * r
    n0 = r * v_c + Mi[0, 0] * f0 + Mi[0, 1] * f1 + Mi[0, 2] * f2  # (13b)
    n1 = -r * u_c + Mi[1, 0] * f0 + Mi[1, 1] * f1 + Mi[1, 2] * f2
    n2 = Mi[2, 0] * f0 + Mi[2, 1] * f1 + Mi[2, 2] * f2
    return Rates(e0, e1, r, n0, n1, n2)


@njit(cache=True)
def nu_dot(
    psi: float,
    nu: np.ndarray,
    tau: np.ndarray,
    V_c: np.ndarray,
    M: np.ndarray,
    M_inv: np.ndarray,
    D_l: np.ndarray,
    d: np.ndarray,
) -> np.ndarray:
    """nu_dot = R_dot^T(psi, r) V_c + M^-1 (tau - C(nu_r) nu_r - D(nu_r) nu_r), eq. (13b),
    as a new (3,) array (:func:`rates`)."""
    plant = Plant(M, M_inv, D_l, d, d)  # rates reads no thruster data
    g = rates(psi, (nu[0], nu[1], nu[2]), (tau[0], tau[1], tau[2]), (V_c[0], V_c[1]), plant)
    out = np.empty(3)
    out[0], out[1], out[2] = g.u_dot, g.v_dot, g.r_dot
    return out


@njit(cache=True)
def plant_derivative(
    x: np.ndarray,
    tau: np.ndarray,
    V_c: np.ndarray,
    M: np.ndarray,
    M_inv: np.ndarray,
    D_l: np.ndarray,
    d: np.ndarray,
) -> np.ndarray:
    """x_dot for x = (eta, nu), eq. (13), with tau held constant (:func:`rates`)."""
    plant = Plant(M, M_inv, D_l, d, d)  # rates reads no thruster data
    g = rates(x[2], (x[3], x[4], x[5]), (tau[0], tau[1], tau[2]), (V_c[0], V_c[1]), plant)
    out = np.empty(6)
    out[0], out[1], out[2], out[3], out[4], out[5] = g
    return out
