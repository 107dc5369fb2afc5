"""The plant: milliAmpere's 3-DOF equations of motion in a constant irrotational current.

Pure functions of arrays, compiled with numba (``cache=True``): the hot path of the
environment and of the controllers calls them once per 0.01 s step. Every function is also a
plain Python-callable reference implementation for tests.

Conventions (``docs/model.md``): NED, eta = (x_N, y_E, psi), nu = (u, v, r) in the body frame,
V_c = U_c (cos beta_c, sin beta_c) in NED, nu_c = R(psi)^T V_c, nu_r = nu - nu_c.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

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
    "current_body",
    "eta_dot",
    "nu_dot",
    "plant_derivative",
    "tau_thrusters",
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


@njit(cache=True)
def tau_thrusters(thr: np.ndarray, mu: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """tau = B(alpha) f(mu), eq. (15), where f zeroes forces inside the deadband."""
    tau = np.zeros(3)
    db = thr[DEADBAND]
    for i in range(2):
        f = mu[i] if abs(mu[i]) >= db else 0.0
        ca, sa = math.cos(alpha[i]), math.sin(alpha[i])
        tau[0] += ca * f
        tau[1] += sa * f
        tau[2] += (-thr[L_Y + i] * ca + thr[L_X + i] * sa) * f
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
    """nu_dot = R_dot^T(psi, r) V_c + M^-1 (tau - C(nu_r) nu_r - D(nu_r) nu_r), eq. (13b)."""
    c, s = math.cos(psi), math.sin(psi)
    u_c = c * V_c[0] + s * V_c[1]
    v_c = -s * V_c[0] + c * V_c[1]
    ur, vr, r = nu[0] - u_c, nu[1] - v_c, nu[2]
    au, av, ar = abs(ur), abs(vr), abs(r)
    # C(nu_r) nu_r
    c13 = -M[1, 1] * vr - M[1, 2] * r
    c23 = M[0, 0] * ur
    f0 = tau[0] - c13 * r
    f1 = tau[1] - c23 * r
    f2 = tau[2] + c13 * ur + c23 * vr
    # D(nu_r) nu_r with D = D_l + D_n(nu_r), eq. (14)
    d00 = D_l[0, 0] - d[D_XUU] * au - d[D_XUUU] * ur * ur
    d11 = D_l[1, 1] - d[D_YVV] * av - d[D_YRV] * ar - d[D_YVVV] * vr * vr
    d12 = D_l[1, 2] - d[D_YVR] * av - d[D_YRR] * ar
    d21 = D_l[2, 1] - d[D_NVV] * av - d[D_NRV] * ar
    d22 = D_l[2, 2] - d[D_NVR] * av - d[D_NRR] * ar
    f0 -= d00 * ur
    f1 -= d11 * vr + d12 * r
    f2 -= d21 * vr + d22 * r
    out = np.empty(3)
    out[0] = r * v_c + M_inv[0, 0] * f0 + M_inv[0, 1] * f1 + M_inv[0, 2] * f2
    out[1] = -r * u_c + M_inv[1, 0] * f0 + M_inv[1, 1] * f1 + M_inv[1, 2] * f2
    out[2] = M_inv[2, 0] * f0 + M_inv[2, 1] * f1 + M_inv[2, 2] * f2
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
    """x_dot for x = (eta, nu), eq. (13), with tau held constant."""
    out = np.empty(6)
    out[:3] = eta_dot(x[2], x[3:])
    out[3:] = nu_dot(x[2], x[3:], tau, V_c, M, M_inv, D_l, d)
    return out
