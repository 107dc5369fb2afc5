"""The collision barrier of an obstacle, (57)-(60), compiled with numba.

The obstacle enters through its closest point q, the velocity q_dot of that point and its
clearance radius r (:mod:`asv_gym.geometry`); for a static circle q is the centre p_obs.
d = |p_obs - p| - r_obs (57), d_dot = J nu with J = (dd/deta) R(psi), a 1x3 row;
h = d + k d_dot (58). With n = (p - p_obs)/|p - p_obs| and p_dot = R2(psi) (u, v):
J = (n^T R2, 0) and J_dot = (n_dot^T R2 + r n^T S2 R2, 0), n_dot = (I - n n^T) p_dot / rho,
S2 = [[0, -1], [1, 0]]. In the design model nu_dot = a + G Delta_u, so (59)-(60):
h_dot = J nu + k J_dot nu + k J (a + G Delta_u) = L_fh + L_gh Delta_u (without the current),
and dh/dnu = k J is the row c that the robust term of (61d) multiplies.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.geometry import ObstaclePoint, closest_point

__all__ = ["BarrierRow", "barrier_row", "barrier_scalars", "barrier_terms"]


class BarrierRow(NamedTuple):
    """The scalars of one barrier row (J_2 = J_dot_2 = 0); L_gh is written separately."""

    h: float  # m, h = d + k d_dot (58)
    d: float  # m, d = |p - q| - r (57)
    rho: float  # m, |p - q|, the distance to the obstacle's closest point
    r: float  # m, the obstacle's clearance radius
    J0: float  # J = n^T R2(psi) (its u, v entries)
    J1: float
    Jd0: float  # 1/s, J_dot (u, v entries)
    Jd1: float
    Lfh: float  # m/s, L_fh of (60) without the current


@njit(cache=True, inline="always")
def barrier_row(
    eta: np.ndarray, nu: np.ndarray, q: ObstaclePoint, k: float, a: np.ndarray, G: np.ndarray,
    Lgh: np.ndarray,
) -> BarrierRow:  # fmt: skip
    """The barrier row of an obstacle seen as the point q (:mod:`asv_gym.geometry`), with
    L_gh written into ``Lgh`` (G.shape[1],). n_dot uses the relative velocity
    p_dot - q_dot, and d_dot = J nu - n . q_dot; with q_dot = 0 (a static obstacle) this is
    the arithmetic of the circle barrier, operation for operation."""
    psi, u, v, r = eta[2], nu[0], nu[1], nu[2]
    c, s = math.cos(psi), math.sin(psi)
    dx, dy = eta[0] - q.qx, eta[1] - q.qy
    rho = math.sqrt(dx * dx + dy * dy)
    rho = max(rho, 1e-9)
    nx, ny = dx / rho, dy / rho
    d = rho - q.r  # (57)
    # J = n^T R2(psi), R2 = [[c, -s], [s, c]]
    J0 = nx * c + ny * s
    J1 = -nx * s + ny * c
    # p_dot - q_dot and n_dot
    pdx, pdy = (c * u - s * v) - q.qdx, (s * u + c * v) - q.qdy
    npd = nx * pdx + ny * pdy
    ndx, ndy = (pdx - nx * npd) / rho, (pdy - ny * npd) / rho
    # J_dot = n_dot^T R2 + r n^T S2 R2, with n^T S2 = (ny, -nx)
    Jd0 = ndx * c + ndy * s + r * (ny * c - nx * s)
    Jd1 = -ndx * s + ndy * c + r * (-ny * s - nx * c)
    d_dot = (J0 * u + J1 * v) - (nx * q.qdx + ny * q.qdy)
    h = d + k * d_dot  # (58)
    Jn_dot = J0 * a[0] + J1 * a[1]
    # (60) without the current; d_ddot = J_dot nu - n_dot . q_dot + J nu_dot (q_ddot = 0)
    Lfh = d_dot + k * ((Jd0 * u + Jd1 * v) - (ndx * q.qdx + ndy * q.qdy)) + k * Jn_dot
    for j in range(G.shape[1]):
        Lgh[j] = k * (J0 * G[0, j] + J1 * G[1, j])
    return BarrierRow(h, d, rho, q.r, J0, J1, Jd0, Jd1, Lfh)


@njit(cache=True, inline="always")
def barrier_scalars(
    eta: np.ndarray, nu: np.ndarray, obs: np.ndarray, k: float, a: np.ndarray, G: np.ndarray,
    Lgh: np.ndarray,
) -> tuple[float, float, float, float, float, float, float]:  # fmt: skip
    """:func:`barrier_terms` without temporaries: (h, d, J_0, J_1, J_dot_0, J_dot_1, L_fh)
    (J_2 = J_dot_2 = 0), with L_gh written into ``Lgh`` (G.shape[1],), for the row obs of
    :func:`asv_gym.geometry.closest_point`."""
    b = barrier_row(eta, nu, closest_point(obs, eta[0], eta[1]), k, a, G, Lgh)
    return b.h, b.d, b.J0, b.J1, b.Jd0, b.Jd1, b.Lfh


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
