"""The collision barrier of a static circular obstacle, (57)-(60), compiled with numba.

d = |p_obs - p| - r_obs (57), d_dot = J nu with J = (dd/deta) R(psi), a 1x3 row;
h = d + k d_dot (58). With n = (p - p_obs)/|p - p_obs| and p_dot = R2(psi) (u, v):
J = (n^T R2, 0) and J_dot = (n_dot^T R2 + r n^T S2 R2, 0), n_dot = (I - n n^T) p_dot / rho,
S2 = [[0, -1], [1, 0]]. In the design model nu_dot = a + G Delta_u, so (59)-(60):
h_dot = J nu + k J_dot nu + k J (a + G Delta_u) = L_fh + L_gh Delta_u (without the current),
and dh/dnu = k J is the row c that the robust term of (61d) multiplies.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["barrier_scalars", "barrier_terms"]


@njit(cache=True, inline="always")
def barrier_scalars(
    eta: np.ndarray, nu: np.ndarray, obs: np.ndarray, k: float, a: np.ndarray, G: np.ndarray,
    Lgh: np.ndarray,
) -> tuple[float, float, float, float, float, float, float]:  # fmt: skip
    """:func:`barrier_terms` without temporaries: (h, d, J_0, J_1, J_dot_0, J_dot_1, L_fh)
    (J_2 = J_dot_2 = 0), with L_gh written into ``Lgh`` (G.shape[1],)."""
    psi, u, v, r = eta[2], nu[0], nu[1], nu[2]
    c, s = math.cos(psi), math.sin(psi)
    dx, dy = eta[0] - obs[0], eta[1] - obs[1]
    rho = math.sqrt(dx * dx + dy * dy)
    rho = max(rho, 1e-9)
    nx, ny = dx / rho, dy / rho
    d = rho - obs[2]  # (57)
    # J = n^T R2(psi), R2 = [[c, -s], [s, c]]
    J0 = nx * c + ny * s
    J1 = -nx * s + ny * c
    # p_dot and n_dot
    pdx, pdy = c * u - s * v, s * u + c * v
    npd = nx * pdx + ny * pdy
    ndx, ndy = (pdx - nx * npd) / rho, (pdy - ny * npd) / rho
    # J_dot = n_dot^T R2 + r n^T S2 R2, with n^T S2 = (ny, -nx)
    Jd0 = ndx * c + ndy * s + r * (ny * c - nx * s)
    Jd1 = -ndx * s + ndy * c + r * (-ny * s - nx * c)
    d_dot = J0 * u + J1 * v
    h = d + k * d_dot  # (58)
    Jn_dot = J0 * a[0] + J1 * a[1]
    Lfh = d_dot + k * (Jd0 * u + Jd1 * v) + k * Jn_dot  # (60) without the current
    for j in range(G.shape[1]):
        Lgh[j] = k * (J0 * G[0, j] + J1 * G[1, j])
    return h, d, J0, J1, Jd0, Jd1, Lfh


@njit(cache=True)
def barrier_terms(
    eta: np.ndarray, nu: np.ndarray, obs: np.ndarray, k: float, a: np.ndarray, G: np.ndarray
) -> tuple[float, float, np.ndarray, np.ndarray, float, np.ndarray]:
    """(h, d, J, J_dot, L_fh, L_gh) for one obstacle row obs = (x, y, r_obs) (m).

    J and J_dot are (3,) rows; L_gh = k J G is (4,). (a, G) from
    :func:`safety_filter.design_model.design_nu_dot`.
    """
    Lgh = np.zeros(G.shape[1])
    h, d, J0, J1, Jd0, Jd1, Lfh = barrier_scalars(eta, nu, obs, k, a, G, Lgh)
    J = np.zeros(3)
    J[0], J[1] = J0, J1
    J_dot = np.zeros(3)
    J_dot[0], J_dot[1] = Jd0, Jd1
    return h, d, J, J_dot, Lfh, Lgh
