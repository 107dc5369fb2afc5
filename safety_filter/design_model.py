"""The control design model (17)-(22) and the error dynamics (41)-(42), compiled with numba.

The design model has linear damping only and no current: M nu_dot + C(nu) nu + D_l nu =
B(alpha) mu, linearised about the previous command u0 = (mu0, alpha0) as in (18):
B(alpha) mu ~ B(alpha0) mu0 + B_bar(alpha0, mu0) Delta_u with Delta_u = u - u0 and
u = (mu1, mu2, alpha1, alpha2). Controllers and the filter never see the true current.

``thr`` is :meth:`asv_gym.params.ThrusterParams.array` (l_x1, l_x2, l_y1, l_y2, ...).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.model import wrap_angle
from asv_gym.params import L_X, L_Y

__all__ = [
    "B_bar", "DesignArrays", "design_f", "design_nu_dot", "design_nu_dot_into", "error_dynamics",
]  # fmt: skip


class DesignArrays(NamedTuple):
    """The design model's matrices and the thruster array, as the kernels read them."""

    M: np.ndarray  # (3, 3) inertia incl. added mass (kg, kg m)
    M_inv: np.ndarray  # (3, 3)
    D_l: np.ndarray  # (3, 3) linear damping (kg/s, ...)
    thr: np.ndarray  # (9,) ThrusterParams.array()


@njit(cache=True)
def B_bar(thr: np.ndarray, mu0: np.ndarray, alpha0: np.ndarray) -> np.ndarray:
    """B_bar(alpha0, mu0) = [B(alpha0), d(B(alpha) mu)/d alpha at (alpha0, mu0)], 3x4 (18)."""
    out = np.zeros((3, 4))
    for i in range(2):
        ca, sa = math.cos(alpha0[i]), math.sin(alpha0[i])
        lx, ly = thr[L_X + i], thr[L_Y + i]
        out[0, i] = ca  # (16)
        out[1, i] = sa
        out[2, i] = -ly * ca + lx * sa
        out[0, 2 + i] = -mu0[i] * sa  # d/d alpha_i of B_i(alpha_i) mu_i
        out[1, 2 + i] = mu0[i] * ca
        out[2, 2 + i] = mu0[i] * (ly * sa + lx * ca)
    return out


@njit(cache=True, inline="always")
def design_nu_dot_into(
    nu: np.ndarray, mu0: np.ndarray, alpha0: np.ndarray, model, a: np.ndarray, G: np.ndarray
) -> None:
    """:func:`design_nu_dot` written into a (3,) and G (3x4): loop code, no temporaries.
    ``model`` is a record with the fields M, M_inv, D_l and thr (a
    :class:`DesignArrays` or the filter's constants, :mod:`safety_filter.core`)."""
    M, M_inv, D_l, thr = model.M, model.M_inv, model.D_l, model.thr
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    for i in range(2):  # B(alpha0) mu0 and the columns of B_bar (18)
        ca, sa = math.cos(alpha0[i]), math.sin(alpha0[i])
        lx, ly = thr[L_X + i], thr[L_Y + i]
        b2 = -ly * ca + lx * sa
        d0 = -mu0[i] * sa  # d/d alpha_i of B_i(alpha_i) mu_i
        d1 = mu0[i] * ca
        d2 = mu0[i] * (ly * sa + lx * ca)
        f0 += ca * mu0[i]
        f1 += sa * mu0[i]
        f2 += b2 * mu0[i]
        for r in range(3):  # G = M^-1 B_bar
            mr0, mr1, mr2 = M_inv[r, 0], M_inv[r, 1], M_inv[r, 2]
            G[r, i] = mr0 * ca + mr1 * sa + mr2 * b2
            G[r, 2 + i] = mr0 * d0 + mr1 * d1 + mr2 * d2
    c13 = -M[1, 1] * nu[1] - M[1, 2] * nu[2]  # C(nu), see asv_gym.model.C_matrix
    c23 = M[0, 0] * nu[0]
    f0 -= c13 * nu[2]
    f1 -= c23 * nu[2]
    f2 += c13 * nu[0]
    f2 += c23 * nu[1]
    f0 -= D_l[0, 0] * nu[0] + D_l[0, 1] * nu[1] + D_l[0, 2] * nu[2]
    f1 -= D_l[1, 0] * nu[0] + D_l[1, 1] * nu[1] + D_l[1, 2] * nu[2]
    f2 -= D_l[2, 0] * nu[0] + D_l[2, 1] * nu[1] + D_l[2, 2] * nu[2]
    for r in range(3):  # a = M^-1 f
        a[r] = M_inv[r, 0] * f0 + M_inv[r, 1] * f1 + M_inv[r, 2] * f2


@njit(cache=True)
def design_nu_dot(
    nu: np.ndarray,
    mu0: np.ndarray,
    alpha0: np.ndarray,
    M: np.ndarray,
    M_inv: np.ndarray,
    D_l: np.ndarray,
    thr: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(a, G) with nu_dot = a + G Delta_u in the design model (19b).

    a = M^-1 (B(alpha0) mu0 - C(nu) nu - D_l nu) (3,), G = M^-1 B_bar(alpha0, mu0) (3x4).
    """
    a = np.empty(3)
    G = np.empty((3, 4))
    design_nu_dot_into(nu, mu0, alpha0, DesignArrays(M, M_inv, D_l, thr), a, G)
    return a, G


@njit(cache=True)
def design_f(
    x: np.ndarray,
    mu0: np.ndarray,
    alpha0: np.ndarray,
    M: np.ndarray,
    M_inv: np.ndarray,
    D_l: np.ndarray,
    thr: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(f(x), g) of the state-space form (20)-(22): x_dot = f(x) + g Delta_u, x = (eta, nu)."""
    a, G = design_nu_dot(x[3:6], mu0, alpha0, M, M_inv, D_l, thr)
    psi = x[2]
    c, s = math.cos(psi), math.sin(psi)
    f = np.empty(6)
    f[0] = c * x[3] - s * x[4]  # (21), R(psi) nu
    f[1] = s * x[3] + c * x[4]
    f[2] = x[5]
    f[3:6] = a
    g = np.zeros((6, 4))
    g[3:6, :] = G  # (22)
    return f, g


@njit(cache=True)
def error_dynamics(
    eta: np.ndarray, nu: np.ndarray, eta_d: np.ndarray, a: np.ndarray, G: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(y, y_dot, A, b) of (41)-(42) with the errata: y_ddot = A Delta_u + b.

    y = eta - eta_d (heading wrapped to (-pi, pi]), y_dot = R nu - eta_d_dot,
    A = R(psi) M^-1 B_bar, b = R a + R_dot nu - eta_d_ddot with R_dot = r S R.
    ``eta_d`` holds rows eta_d, eta_d_dot, eta_d_ddot; (a, G) from :func:`design_nu_dot`.
    """
    psi, r = eta[2], nu[2]
    c, s = math.cos(psi), math.sin(psi)
    y = np.empty(3)
    y[0] = eta[0] - eta_d[0, 0]
    y[1] = eta[1] - eta_d[0, 1]
    y[2] = wrap_angle(eta[2] - eta_d[0, 2])
    y_dot = np.empty(3)
    y_dot[0] = c * nu[0] - s * nu[1] - eta_d[1, 0]
    y_dot[1] = s * nu[0] + c * nu[1] - eta_d[1, 1]
    y_dot[2] = nu[2] - eta_d[1, 2]
    A = np.empty((3, 4))
    for j in range(4):
        A[0, j] = c * G[0, j] - s * G[1, j]
        A[1, j] = s * G[0, j] + c * G[1, j]
        A[2, j] = G[2, j]
    b = np.empty(3)
    # R a + R_dot nu, R_dot nu = r S R nu = r (-(s u + c v), c u - s v, 0)
    b[0] = c * a[0] - s * a[1] - r * (s * nu[0] + c * nu[1]) - eta_d[2, 0]
    b[1] = s * a[0] + c * a[1] + r * (c * nu[0] - s * nu[1]) - eta_d[2, 1]
    b[2] = a[2] - eta_d[2, 2]
    return y, y_dot, A, b


class DesignModel:
    """The packed arrays of the design model for one vessel and thruster set (read-only).

    Holds M, M^-1, D_l (3x3) of :class:`asv_gym.params.VesselParams` and the packed
    thruster array of :class:`asv_gym.params.ThrusterParams`. The nonlinear damping and the
    current are deliberately not part of it.
    """

    __slots__ = ("D_l", "M", "M_inv", "thr", "thrusters", "vessel")

    def __init__(self, vessel: object, thrusters: object) -> None:
        from asv_gym.params import ThrusterParams, VesselParams
        from safety_filter.errors import ParameterError

        if not isinstance(vessel, VesselParams):
            raise ParameterError(f"vessel must be a VesselParams, got {vessel!r}")
        if not isinstance(thrusters, ThrusterParams):
            raise ParameterError(f"thrusters must be a ThrusterParams, got {thrusters!r}")
        self.vessel = vessel
        self.thrusters = thrusters
        self.M = np.ascontiguousarray(vessel.M, dtype=float)
        self.M_inv = np.ascontiguousarray(vessel.M_inv, dtype=float)
        self.D_l = np.ascontiguousarray(vessel.D_l, dtype=float)
        self.thr = np.ascontiguousarray(thrusters.array(), dtype=float)

    def __getstate__(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}

    def __setstate__(self, state: dict) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, v)
