"""Compiled kernels of the full-mismatch robust term (see ``docs/robust_barrier.md``).

The design model (17b) is M nu_dot + C(nu) nu + D_l nu = tau; the plant (13b) is
nu_dot = R_dot^T V_c + M^-1 (tau - C(nu_r) nu_r - D(nu_r) nu_r) with D = D_l + D_n(nu_r)
(14) plus the optional cubic terms. Their difference (tau cancels) is

    vartheta_full(nu, nu_c) = R_dot^T V_c
        + M^-1 (C(nu) nu - C(nu_r) nu_r + D_l nu_c - D_n(nu_r) nu_r),       (V1)

which depends on psi and V_c only through nu_c = R^T(psi) V_c = (a, b, 0). For a row
c (1x3) and w = c M^-1, g(a, b) = c . vartheta_full is (docs, eq. (V2))

    g = K0 + A a + B b + kappa a b + q_u |u_r| u_r + k_u u_r^3
           + rho_v v_r + q_v |v_r| v_r + s_v |v_r| + k_v v_r^3,

with u_r = u - a, v_r = v - b. The parameter vector ``p`` packs
(m11, m22, m23, X_u, Y_v, N_v, X_uu, Y_vv, Y_rv, Y_vr, Y_rr, N_vv, N_rv, N_vr, N_rr,
X_uuu, Y_vvv, Y_r, N_r) in SI units (see :func:`pack_vessel`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.params import ALPHA_RATE, DEADBAND, L_X, L_Y, MU_MAX, MU_MIN, MU_RATE

__all__ = [
    "FullTerm",
    "SampleBounds",
    "c_vartheta_coefficients",
    "cover_bound",
    "crude_bound",
    "crude_lower_bound",
    "current_lower_bound",
    "deadband_bound",
    "extras_sum",
    "g_value",
    "linearisation_bound",
    "linearisation_deadband",
    "margin_extras",
    "margin_kernel",
    "margin_terms",
    "pack_full_params",
    "pack_vessel",
    "sample_bounds",
    "sample_data_bound",
    "sample_data_bound_from",
    "sample_rho",
    "subtract_extras",
    "unpack_full",
    "vartheta_full",
]

# indices into the packed vessel vector p
_M11, _M22, _M23, _XU, _YV, _NV = 0, 1, 2, 3, 4, 5
_XUU, _YVV, _YRV, _YVR, _YRR, _NVV, _NRV, _NVR, _NRR, _XUUU, _YVVV, _YR, _NR = range(6, 19)

#: max over theta of cos(theta) sin(theta)^2 = 2 / (3 sqrt 3), used in the d''' bound (S4)
_CS2 = 2.0 / (3.0 * math.sqrt(3.0))


def pack_vessel(vessel: object) -> np.ndarray:
    """The packed parameter vector ``p`` of a :class:`asv_gym.params.VesselParams`."""
    v = vessel
    return np.array(
        [
            v.m11, v.m22, v.m23, v.X_u, v.Y_v, v.N_v, v.X_uu, v.Y_vv, v.Y_rv, v.Y_vr, v.Y_rr,
            v.N_vv, v.N_rv, v.N_vr, v.N_rr, v.X_uuu, v.Y_vvv, v.Y_r, v.N_r,
        ],
        dtype=np.float64,
    )  # fmt: skip


class FullTerm(NamedTuple):
    """The "full" robust term's parameters, as the kernels read them (SI units)."""

    p: np.ndarray  # (19,) packed vessel parameters (:func:`pack_vessel`)
    M_inv: np.ndarray  # (3, 3) 1/kg, ...: the vessel's inverse inertia
    cos_b: np.ndarray  # (n_directions,) cosines of the grid directions beta_j
    sin_b: np.ndarray  # (n_directions,) sines of beta_j
    ring: np.ndarray  # (K + 1, 4) m/s: (s_k, rho_lo, rho_hi, delta_k) of the polar cover
    half: np.ndarray  # (2,) (cos(Delta_beta / 2), sin(min(Delta_beta / 2, pi / 2)))
    thr: np.ndarray  # (9,) ThrusterParams.array()
    tb: np.ndarray  # (3,) N, N, N m: bounds of |tau_j|
    sample: bool  # subtract the zero-order-hold term (S1)-(S6)
    linearisation: bool  # subtract the remainder of (18), (E2)
    deadband: bool  # subtract the force deadband term (E3)
    dt: float  # s, sample time of the zero-order hold
    phi: float  # 1/s, slope of sigma(h) = phi h
    rho_floor: float  # m, floor of rho_min in (S6) (inf: none), :func:`sample_rho`
    U: float  # m/s, radius U_c_hat of the current disc


class SampleBounds(NamedTuple):
    """Bounds over one zero-order-hold sample of :func:`sample_bounds`, eqs. (S1)-(S5)."""

    V: float  # m/s, sup |p_dot|
    rb: float  # rad/s, sup |r|
    a_n: float  # m/s^2, sup |p_ddot|
    j_n: float  # m/s^3, sup |p_dddot|
    rdot_b: float  # rad/s^2, sup |r_dot|


#: offsets of the scalars after the arrays in :func:`pack_full_params`' vector
_N_HEAD = 2  # (n_directions, ring rows)
_SCALARS = 7  # sample, linearisation, deadband (0/1), dt, phi, rho_floor, U


def pack_full_params(term: FullTerm) -> np.ndarray:
    """The record as one contiguous float64 vector (:func:`unpack_full` reads it back):
    (n_directions, ring rows, p (19), M_inv (9), cos_b, sin_b, ring (rows x 4), half (2),
    thr (9), tb (3), the three switches as 0/1, dt, phi, rho_floor, U). Plumbing only:
    values are copied."""
    t = term
    nd, nr = t.cos_b.shape[0], t.ring.shape[0]
    if t.p.shape != (19,) or t.M_inv.shape != (3, 3) or t.sin_b.shape != (nd,):
        raise ValueError("unexpected shapes of the full mismatch bound's arrays")
    if t.ring.shape[1] != 4 or t.half.shape != (2,) or t.thr.shape != (9,) or t.tb.shape != (3,):
        raise ValueError("unexpected shapes of the full mismatch bound's arrays")
    scalars = np.array([float(t.sample), float(t.linearisation), float(t.deadband), t.dt, t.phi,
                        t.rho_floor, t.U])  # fmt: skip
    parts = (np.array([nd, nr], dtype=float), t.p, t.M_inv, t.cos_b, t.sin_b, t.ring, t.half,
             t.thr, t.tb, scalars)  # fmt: skip
    return np.ascontiguousarray(np.concatenate([np.ravel(x) for x in parts]), dtype=np.float64)


@njit(cache=True, inline="always")
def _mat(v: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """v (contiguous, rows * cols long) as a C-ordered (rows, cols) view without a reshape."""
    return np.lib.stride_tricks.as_strided(v, shape=(rows, cols), strides=(cols * 8, 8))


@njit(cache=True, inline="always")
def unpack_full(rp: np.ndarray) -> FullTerm:
    """The record of a vector of :func:`pack_full_params` (views, no copies)."""
    nd, nr = int(rp[0]), int(rp[1])
    o = _N_HEAD
    p = rp[o : o + 19]
    o += 19
    M_inv = _mat(rp[o : o + 9], 3, 3)
    o += 9
    cos_b = rp[o : o + nd]
    o += nd
    sin_b = rp[o : o + nd]
    o += nd
    ring = _mat(rp[o : o + 4 * nr], nr, 4)
    o += 4 * nr
    half = rp[o : o + 2]
    thr = rp[o + 2 : o + 11]
    tb = rp[o + 11 : o + 14]
    o += 14
    return FullTerm(p, M_inv, cos_b, sin_b, ring, half, thr, tb, rp[o] > 0.0, rp[o + 1] > 0.0,
                    rp[o + 2] > 0.0, rp[o + 3], rp[o + 4], rp[o + 5], rp[o + 6])  # fmt: skip


@njit(cache=True)
def vartheta_full(
    psi: float, nu: np.ndarray, V_c: np.ndarray, p: np.ndarray, M_inv: np.ndarray
) -> np.ndarray:
    """vartheta_full = nu_dot_plant - nu_dot_design, eq. (V1) (m/s^2, m/s^2, rad/s^2)."""
    c, s = math.cos(psi), math.sin(psi)
    a = c * V_c[0] + s * V_c[1]  # nu_c = R^T(psi) V_c
    b = -s * V_c[0] + c * V_c[1]
    u, v, r = nu[0], nu[1], nu[2]
    ur, vr = u - a, v - b
    aur, avr, ar = abs(ur), abs(vr), abs(r)
    m11, m22, m23 = p[_M11], p[_M22], p[_M23]
    # C(nu) nu - C(nu_r) nu_r (C linear in its argument)
    f0 = -m22 * r * b
    f1 = m11 * r * a
    f2 = (m22 - m11) * (u * b + a * v - a * b) + m23 * r * a
    # + D_l nu_c, D_l = -[[X_u, 0, 0], [0, Y_v, Y_r], [0, N_v, N_r]], nu_c = (a, b, 0)
    f0 -= p[_XU] * a
    f1 -= p[_YV] * b
    f2 -= p[_NV] * b
    # - D_n(nu_r) nu_r, eq. (14) with the optional cubic diagonal terms
    f0 += (p[_XUU] * aur + p[_XUUU] * ur * ur) * ur
    f1 += (p[_YVV] * avr + p[_YRV] * ar + p[_YVVV] * vr * vr) * vr
    f1 += (p[_YVR] * avr + p[_YRR] * ar) * r
    f2 += (p[_NVV] * avr + p[_NRV] * ar) * vr + (p[_NVR] * avr + p[_NRR] * ar) * r
    out = np.empty(3)
    out[0] = r * b + M_inv[0, 0] * f0 + M_inv[0, 1] * f1 + M_inv[0, 2] * f2  # R_dot^T V_c
    out[1] = -r * a + M_inv[1, 0] * f0 + M_inv[1, 1] * f1 + M_inv[1, 2] * f2
    out[2] = M_inv[2, 0] * f0 + M_inv[2, 1] * f1 + M_inv[2, 2] * f2
    return out


@njit(cache=True)
def c_vartheta_coefficients(
    nu: np.ndarray, c: np.ndarray, p: np.ndarray, M_inv: np.ndarray
) -> np.ndarray:
    """Coefficients (K0, A, B, kappa, q_u, k_u, rho_v, q_v, s_v, k_v) of g(a, b), eq. (V2)."""
    u, v, r = nu[0], nu[1], nu[2]
    ar = abs(r)
    w0 = c[0] * M_inv[0, 0] + c[1] * M_inv[1, 0] + c[2] * M_inv[2, 0]  # w = c M^-1
    w1 = c[0] * M_inv[0, 1] + c[1] * M_inv[1, 1] + c[2] * M_inv[2, 1]
    w2 = c[0] * M_inv[0, 2] + c[1] * M_inv[1, 2] + c[2] * M_inv[2, 2]
    m11, m22, m23 = p[_M11], p[_M22], p[_M23]
    dm = m22 - m11
    out = np.empty(10)
    out[0] = (w1 * p[_YRR] + w2 * p[_NRR]) * ar * r  # K0
    out[1] = r * (-c[1] + w1 * m11 + w2 * m23) - w0 * p[_XU] + w2 * dm * v  # A
    out[2] = r * (c[0] - w0 * m22) - w1 * p[_YV] - w2 * p[_NV] + w2 * dm * u  # B
    out[3] = -w2 * dm  # kappa
    out[4] = w0 * p[_XUU]  # q_u
    out[5] = w0 * p[_XUUU]  # k_u
    out[6] = (w1 * p[_YRV] + w2 * p[_NRV]) * ar  # rho_v
    out[7] = w1 * p[_YVV] + w2 * p[_NVV]  # q_v
    out[8] = (w1 * p[_YVR] + w2 * p[_NVR]) * r  # s_v
    out[9] = w1 * p[_YVVV]  # k_v
    return out


@njit(cache=True)
def g_value(co: np.ndarray, u: float, v: float, a: float, b: float) -> float:
    """g(a, b) = c . vartheta_full at nu_c = (a, b, 0) from the coefficients, eq. (V2)."""
    ur, vr = u - a, v - b
    aur, avr = abs(ur), abs(vr)
    return (
        co[0] + co[1] * a + co[2] * b + co[3] * a * b
        + (co[4] * aur + co[5] * ur * ur) * ur
        + co[6] * vr + (co[7] * avr + co[9] * vr * vr) * vr + co[8] * avr
    )  # fmt: skip


@njit(cache=True)
def current_lower_bound(
    psi: float, nu: np.ndarray, c: np.ndarray, full: FullTerm
) -> tuple[float, int]:
    """A lower bound of min over the disc |nu_c| <= U_c_hat of g, eqs. (L1)-(L6) of the docs.

    Cells: the small disc around the origin (index 0) and, for rings k = 1..K and grid
    directions j, the annular sectors around q = s_k R^T(psi) (cos b_j, sin b_j)
    (index 1 + j K + k - 1). ``full.ring`` rows k = (s_k, rho_lo, rho_hi, delta_k) in m/s;
    ``full.half`` = (cos(Delta_beta / 2), sin(min(Delta_beta / 2, pi / 2))). On each cell,
    g >= g(q) + min grad g(q) . Delta - L_grad delta_k^2 / 2 (L5), with the kink of
    s_v |v_r| bounded separately. Returns (lower bound, index of the binding cell).
    """
    co = c_vartheta_coefficients(nu, c, full.p, full.M_inv)
    return cover_bound(co, psi, nu, full)


@njit(cache=True)
def cover_bound(co: np.ndarray, psi: float, nu: np.ndarray, full: FullTerm) -> tuple[float, int]:
    """:func:`current_lower_bound` from the coefficients ``co`` of
    :func:`c_vartheta_coefficients` at (nu, c).

    The origin cell first, then each ring's cells over all directions in one branch-free
    loop (:func:`_ring_cells`, which the compiler vectorises), then the least bound in the
    order (direction, ring): the same operations per cell and the same binding cell as one
    loop over the cells (tests/test_mismatch.py checks it against that loop).
    """
    cos_b, sin_b, ring, half = full.cos_b, full.sin_b, full.ring, full.half
    u, v = nu[0], nu[1]
    K0, A, B, kap = co[0], co[1], co[2], co[3]
    q_u, k_u, rho_v, q_v, s_v, k_v = co[4], co[5], co[6], co[7], co[8], co[9]
    akap, aqu, aku, aqv, akv = abs(kap), abs(q_u), abs(k_u), abs(q_v), abs(k_v)
    cp, sp = math.cos(psi), math.sin(psi)
    K = ring.shape[0] - 1
    nd = cos_b.shape[0]
    best = math.inf
    best_i = 0
    # the origin cell: the disc of radius delta_0 around q = 0
    s, dl = ring[0, 0], ring[0, 3]
    a, b = s * 1.0, s * 0.0
    ur, vr = u - a, v - b
    aur, avr = abs(ur), abs(vr)
    # smooth part of g at q and its gradient (L5); s_v |v_r| is smooth on the ball if v_r
    # keeps its sign there, else bounded by an interval (L6)
    gq = K0 + A * a + B * b + kap * a * b + (q_u * aur + k_u * ur * ur) * ur
    gq += rho_v * vr + (q_v * avr + k_v * vr * vr) * vr
    ga = A + kap * b - 2.0 * q_u * aur - 3.0 * k_u * ur * ur
    gb = B + kap * a - rho_v - 2.0 * q_v * avr - 3.0 * k_v * vr * vr
    if avr > dl:
        gq += s_v * avr
        gb -= s_v * (1.0 if vr > 0.0 else -1.0)
    elif s_v < 0.0:
        gq += s_v * (avr + dl)
    lin = -math.sqrt(ga * ga + gb * gb) * dl  # min of grad g(q) . Delta over the disc (L4)
    ub = aur + dl
    vb = avr + dl
    lg = max(2.0 * aqu + 6.0 * aku * ub, 2.0 * aqv + 6.0 * akv * vb) + akap  # (L5)
    lb = gq + lin - 0.5 * lg * dl * dl
    if lb < best:
        best = lb
    # the annular sectors: e_j = R^T(psi) (cos b_j, sin b_j), then every ring's cells
    work = np.empty((2 + K) * nd)
    ea = work[0:nd]
    eb = work[nd : 2 * nd]
    for j in range(nd):
        ea[j] = cp * cos_b[j] + sp * sin_b[j]
        eb[j] = -sp * cos_b[j] + cp * sin_b[j]
    for k in range(1, K + 1):
        _ring_cells(co, u, v, ring[k], half, ea, eb, work[(1 + k) * nd : (2 + k) * nd])
    for j in range(nd):
        for k in range(1, K + 1):
            lb = work[(1 + k) * nd + j]
            if lb < best:
                best = lb
                best_i = 1 + j * K + (k - 1)
    return best, best_i


@njit(cache=True)
def _ring_cells(co, u, v, ring_k, half, ea, eb, out):
    """The bound (L4)-(L6) of :func:`current_lower_bound` on the cells of one ring
    (ring_k = (s_k, rho_lo, rho_hi, delta_k)) in every direction (ea, eb), into out.
    Branch-free (selects with Python's min / max semantics) so that it vectorises. The cell
    terms repeat the origin cell's in :func:`cover_bound` on purpose: one inlined helper for
    both kept the compiler from vectorising this loop (1.2 -> 1.9 us a cover)."""
    K0, A, B, kap = co[0], co[1], co[2], co[3]
    q_u, k_u, rho_v, q_v, s_v, k_v = co[4], co[5], co[6], co[7], co[8], co[9]
    akap, aqu, aku, aqv, akv = abs(kap), abs(q_u), abs(k_u), abs(q_v), abs(k_v)
    s, rlo, rhi, dl = ring_k[0], ring_k[1], ring_k[2], ring_k[3]
    cos_h, sin_h = half[0], half[1]
    dr_lo = min(rlo * cos_h, rhi * cos_h) - s
    dr_hi = rhi - s
    neg = s_v < 0.0
    for j in range(ea.shape[0]):
        e0 = ea[j]
        e1 = eb[j]
        a, b = s * e0, s * e1
        ur, vr = u - a, v - b
        aur, avr = abs(ur), abs(vr)
        gq = K0 + A * a + B * b + kap * a * b + (q_u * aur + k_u * ur * ur) * ur
        gq += rho_v * vr + (q_v * avr + k_v * vr * vr) * vr
        ga = A + kap * b - 2.0 * q_u * aur - 3.0 * k_u * ur * ur
        gb = B + kap * a - rho_v - 2.0 * q_v * avr - 3.0 * k_v * vr * vr
        smooth = avr > dl
        gq_smooth = gq + s_v * avr
        gb_smooth = gb - s_v * (1.0 if vr > 0.0 else -1.0)
        gq_kink = gq + s_v * (avr + dl)
        gq = gq_smooth if smooth else (gq_kink if neg else gq)
        gb = gb_smooth if smooth else gb
        gr = ga * e0 + gb * e1
        gt = -ga * e1 + gb * e0
        x_lo = gr * dr_lo
        x_hi = gr * dr_hi
        lin = (x_hi if x_hi < x_lo else x_lo) - abs(gt) * rhi * sin_h  # min(x_lo, x_hi)
        ub = aur + dl
        vb = avr + dl
        y_u = 2.0 * aqu + 6.0 * aku * ub
        y_v = 2.0 * aqv + 6.0 * akv * vb
        lg = (y_v if y_v > y_u else y_u) + akap  # max(y_u, y_v)
        out[j] = gq + lin - 0.5 * lg * dl * dl


@njit(cache=True)
def linearisation_bound(c: np.ndarray, M_inv: np.ndarray, thr: np.ndarray, dt: float) -> float:
    """Bound of |c M^-1 (B(alpha) mu - first-order expansion (18))| per sample, eq. (E2) (m/s).

    With |Delta alpha| <= dt alpha_rate and |Delta mu| <= dt mu_rate, per thruster:
    W_i (mu_bar Delta_alpha^2 / 2 + Delta_mu Delta_alpha), W_i = |c M^-1 B_i| amplitude.
    """
    w0 = c[0] * M_inv[0, 0] + c[1] * M_inv[1, 0] + c[2] * M_inv[2, 0]
    w1 = c[0] * M_inv[0, 1] + c[1] * M_inv[1, 1] + c[2] * M_inv[2, 1]
    w2 = c[0] * M_inv[0, 2] + c[1] * M_inv[1, 2] + c[2] * M_inv[2, 2]
    mu_bar = max(-thr[MU_MIN], thr[MU_MAX])
    dmu, dal = dt * thr[MU_RATE], dt * thr[ALPHA_RATE]
    out = 0.0
    for i in range(2):
        lx, ly = thr[L_X + i], thr[L_Y + i]
        W = math.hypot(w0 - w2 * ly, w1 + w2 * lx)
        out += W * (0.5 * mu_bar * dal * dal + dmu * dal)
    return out


@njit(cache=True, inline="always")
def linearisation_deadband(c: np.ndarray, M_inv: np.ndarray, thr: np.ndarray,
                           dt: float) -> tuple[float, float]:  # fmt: skip
    """(:func:`linearisation_bound`, :func:`deadband_bound`) with the amplitudes W_i
    computed once (the same operations: the same values)."""
    w0 = c[0] * M_inv[0, 0] + c[1] * M_inv[1, 0] + c[2] * M_inv[2, 0]
    w1 = c[0] * M_inv[0, 1] + c[1] * M_inv[1, 1] + c[2] * M_inv[2, 1]
    w2 = c[0] * M_inv[0, 2] + c[1] * M_inv[1, 2] + c[2] * M_inv[2, 2]
    mu_bar = max(-thr[MU_MIN], thr[MU_MAX])
    dmu, dal = dt * thr[MU_RATE], dt * thr[ALPHA_RATE]
    lin = 0.0
    dead = 0.0
    for i in range(2):
        lx, ly = thr[L_X + i], thr[L_Y + i]
        W = math.hypot(w0 - w2 * ly, w1 + w2 * lx)
        lin += W * (0.5 * mu_bar * dal * dal + dmu * dal)
        dead += W * thr[DEADBAND]
    return lin, dead


@njit(cache=True)
def deadband_bound(c: np.ndarray, M_inv: np.ndarray, thr: np.ndarray) -> float:
    """Bound of |c M^-1 B(alpha) (f(mu) - mu)| for the force deadband f, eq. (E3) (m/s)."""
    w0 = c[0] * M_inv[0, 0] + c[1] * M_inv[1, 0] + c[2] * M_inv[2, 0]
    w1 = c[0] * M_inv[0, 1] + c[1] * M_inv[1, 1] + c[2] * M_inv[2, 1]
    w2 = c[0] * M_inv[0, 2] + c[1] * M_inv[1, 2] + c[2] * M_inv[2, 2]
    out = 0.0
    for i in range(2):
        lx, ly = thr[L_X + i], thr[L_Y + i]
        out += math.hypot(w0 - w2 * ly, w1 + w2 * lx) * thr[DEADBAND]
    return out


@njit(cache=True)
def _force_bounds(
    urb: float, vrb: float, rb: float, p: np.ndarray, Mia: np.ndarray, tb: np.ndarray
) -> tuple[float, float, float]:
    """Componentwise bounds of |nu_r_dot| = |M^-1 (tau - n(nu_r))| over |u_r| <= urb,
    |v_r| <= vrb, |r| <= rb, |tau_j| <= tb[j], with n = C(nu_r) nu_r + D(nu_r) nu_r (S2).
    Mia = |M^-1| elementwise."""
    m11, m22, m23 = p[_M11], p[_M22], p[_M23]
    n0 = (m22 * vrb + abs(m23) * rb) * rb + (
        abs(p[_XU]) + abs(p[_XUU]) * urb + abs(p[_XUUU]) * urb * urb
    ) * urb
    n1 = m11 * urb * rb
    n1 += (abs(p[_YV]) + abs(p[_YVV]) * vrb + abs(p[_YRV]) * rb + abs(p[_YVVV]) * vrb * vrb) * vrb
    n1 += (abs(p[_YR]) + abs(p[_YVR]) * vrb + abs(p[_YRR]) * rb) * rb
    n2 = abs(m22 - m11) * urb * vrb + abs(m23) * rb * urb
    n2 += (abs(p[_NV]) + abs(p[_NVV]) * vrb + abs(p[_NRV]) * rb) * vrb
    n2 += (abs(p[_NR]) + abs(p[_NVR]) * vrb + abs(p[_NRR]) * rb) * rb
    f0, f1, f2 = tb[0] + n0, tb[1] + n1, tb[2] + n2
    F0 = Mia[0, 0] * f0 + Mia[0, 1] * f1 + Mia[0, 2] * f2
    F1 = Mia[1, 0] * f0 + Mia[1, 1] * f1 + Mia[1, 2] * f2
    F2 = Mia[2, 0] * f0 + Mia[2, 1] * f1 + Mia[2, 2] * f2
    return F0, F1, F2


@njit(cache=True)
def sample_bounds(
    nu: np.ndarray, U: float, dt: float, p: np.ndarray, M_inv: np.ndarray, tb: np.ndarray
) -> SampleBounds:
    """Bounds over one zero-order-hold sample, eqs. (S1)-(S5): (V, r_b, a_n, j_n, r_dot_b) =
    sup |p_dot| (m/s), sup |r| (rad/s), sup |p_ddot| (m/s^2), sup |p_dddot| (m/s^3) and
    sup |r_dot| (rad/s^2), with |tau_j| <= tb[j] constant over the sample and every current
    |V_c| <= U. All inf when the box (S1) does not close within one sample.
    """
    Mia = np.abs(M_inv)
    m11, m22, m23 = p[_M11], p[_M22], p[_M23]
    L11, L12 = M_inv[1, 1], M_inv[1, 2]  # M^-1 = [[1/m11, 0, 0], [0, L11, L12], [0, ., .]]
    dm = m22 - m11
    u0, v0, r0 = abs(nu[0]), abs(nu[1]), abs(nu[2])
    # (S1): a box around nu that the state cannot leave within one sample
    eu, ev, er = 0.0, 0.0, 0.0
    F0, F1, F2 = 0.0, 0.0, 0.0
    ok = False
    for _ in range(30):
        F0, F1, F2 = _force_bounds(u0 + eu + U, v0 + ev + U, r0 + er, p, Mia, tb)
        rb = r0 + er
        A0, A1, A2 = F0 + rb * U, F1 + rb * U, F2  # |nu_dot| <= |nu_r_dot| + |nu_c_dot|
        if dt * A0 <= eu and dt * A1 <= ev and dt * A2 <= er:
            ok = True
            break
        eu, ev, er = 1.25 * dt * A0 + 1e-12, 1.25 * dt * A1 + 1e-12, 1.25 * dt * A2 + 1e-12
    if not ok:
        return SampleBounds(math.inf, math.inf, math.inf, math.inf, math.inf)
    ub, vb, rb = u0 + eu, v0 + ev, r0 + er
    urb, vrb = ub + U, vb + U
    V = math.hypot(ub, vb)  # |p_dot|
    # (S3): a_b = R2^T p_ddot = (M^-1 (tau - n))_(u,v) + r (-v_r, u_r), termwise
    d0 = (abs(p[_XU]) + abs(p[_XUU]) * urb + abs(p[_XUUU]) * urb * urb) * urb
    d1 = (abs(p[_YV]) + abs(p[_YVV]) * vrb + abs(p[_YRV]) * rb + abs(p[_YVVV]) * vrb * vrb) * vrb
    d1 += (abs(p[_YR]) + abs(p[_YVR]) * vrb + abs(p[_YRR]) * rb) * rb
    d2 = (abs(p[_NV]) + abs(p[_NVV]) * vrb + abs(p[_NRV]) * rb) * vrb
    d2 += (abs(p[_NR]) + abs(p[_NVR]) * vrb + abs(p[_NRR]) * rb) * rb
    e11 = abs(1.0 - L11 * m11)
    a0 = (tb[0] + d0) / m11 + abs(dm) / m11 * rb * vrb + abs(m23) / m11 * rb * rb
    a1 = abs(L11) * (tb[1] + d1) + abs(L12) * (tb[2] + d2) + e11 * rb * urb
    a1 += abs(L12) * (abs(dm) * urb * vrb + abs(m23) * rb * urb)
    a_n = math.hypot(a0, a1)
    # (S4): Jacobian of a_b with respect to nu_r = (u_r, v_r, r), termwise
    G00 = (abs(p[_XU]) + 2.0 * abs(p[_XUU]) * urb + 3.0 * abs(p[_XUUU]) * urb * urb) / m11
    G01 = abs(dm) / m11 * rb
    G02 = abs(dm) / m11 * vrb + 2.0 * abs(m23) / m11 * rb
    G10 = e11 * rb + abs(L12) * (abs(dm) * vrb + abs(m23) * rb)
    G11 = (
        abs(L11 * p[_YV] + L12 * p[_NV]) + 2.0 * abs(L11 * p[_YVV] + L12 * p[_NVV]) * vrb
        + abs(L11 * p[_YRV] + L12 * p[_NRV]) * rb + 3.0 * abs(L11 * p[_YVVV]) * vrb * vrb
        + abs(L11 * p[_YVR] + L12 * p[_NVR]) * rb + abs(L12 * dm) * urb
    )  # fmt: skip
    G12 = (
        abs(L11 * p[_YRV] + L12 * p[_NRV]) * vrb + abs(L11 * p[_YR] + L12 * p[_NR])
        + abs(L11 * p[_YVR] + L12 * p[_NVR]) * vrb + 2.0 * abs(L11 * p[_YRR] + L12 * p[_NRR]) * rb
        + abs(1.0 - L11 * m11 - L12 * m23) * urb
    )  # fmt: skip
    ad0 = G00 * F0 + G01 * F1 + G02 * F2  # |d a_b / dt| along nu_r_dot = M^-1 (tau - n)
    ad1 = G10 * F0 + G11 * F1 + G12 * F2
    j_n = math.hypot(ad0, ad1) + rb * a_n  # (S5): p_dddot = R2 (a_b_dot + r S a_b)
    return SampleBounds(V, rb, a_n, j_n, F2)


@njit(cache=True)
def sample_data_bound(
    nu: np.ndarray,
    k: float,
    rho_min: float,
    U: float,
    dt: float,
    p: np.ndarray,
    M_inv: np.ndarray,
    tb: np.ndarray,
) -> float:
    """(dt / 2) sup |h_ddot| over one zero-order-hold sample, eqs. (S1)-(S6) (m/s).

    h = d + k d_dot (58); the distance to the obstacle centre stays >= rho_min; tau is
    constant over the sample with |tau_j| <= tb[j]; every current |V_c| <= U. The NED
    acceleration is bounded in the form (S3), in which the kinematic and Coriolis terms
    cancel up to the added-mass difference m22 - m11 (:func:`sample_bounds`).
    """
    V, _rb, a_n, j_n, _rd = sample_bounds(nu, U, dt, p, M_inv, tb)
    return sample_data_bound_from(V, a_n, j_n, k, rho_min, dt)


@njit(cache=True, inline="always")
def sample_rho(rho_floor: float, radius: float) -> float:
    """The lower bound rho_min of the distance to the centre of an obstacle of this radius
    (m) in (S6): the distance to the centre is >= radius while the ferry is outside the
    obstacle, the only case the barrier row of that obstacle protects. ``rho_floor`` (m) is
    an optional smaller floor (inf: none): rho_min = min(radius, rho_floor)."""
    return min(radius, rho_floor)


@njit(cache=True, inline="always")
def sample_data_bound_from(V: float, a_n: float, j_n: float, k: float, rho_min: float,
                           dt: float) -> float:  # fmt: skip
    """:func:`sample_data_bound` from the bounds (V, a_n, j_n) of :func:`sample_bounds`
    (which depend on nu, not on the barrier row: one call serves every obstacle)."""
    if not math.isfinite(V):
        return math.inf
    dd2 = a_n + V * V / rho_min  # |d_ddot|
    dd3 = j_n + 3.0 * V * a_n / rho_min + 3.0 * _CS2 * V * V * V / (rho_min * rho_min)
    # (S6): h_ddot = d_ddot + k d_dddot; half a sample of it suffices (docs, Lemma 3)
    return 0.5 * dt * (dd2 + k * dd3)


@njit(cache=True)
def _endpoint_min(coef: float, lo: float, hi: float, power: int) -> float:
    """min over [lo, hi] of coef * x^power (power 3) or coef * |x| x (power 2): both are
    monotone, so an endpoint."""
    if power == 2:
        return min(coef * abs(lo) * lo, coef * abs(hi) * hi)
    return min(coef * lo * lo * lo, coef * hi * hi * hi)


@njit(cache=True)
def crude_lower_bound(nu: np.ndarray, c: np.ndarray, p: np.ndarray, M_inv: np.ndarray,
                      U: float) -> float:  # fmt: skip
    """A cheap lower bound of min over the disc |nu_c| <= U of g (V2), at most
    :func:`current_lower_bound`'s: the sum of the terms' separate minima (docs, Section 4,
    "certification"). A a + B b >= -U |(A, B)|, kappa a b >= -|kappa| U^2 / 2, and each term
    in u_r = u - a or v_r = v - b is bounded over u_r in [u - U, u + U] (v_r likewise):
    |x| x and x^3 are monotone, s_v |v_r| is least at the interval's smallest or largest |v_r|.
    """
    return crude_bound(c_vartheta_coefficients(nu, c, p, M_inv), nu, U)


@njit(cache=True, inline="always")
def crude_bound(co: np.ndarray, nu: np.ndarray, U: float) -> float:
    """:func:`crude_lower_bound` from the coefficients ``co`` of
    :func:`c_vartheta_coefficients` at (nu, c)."""
    u, v = nu[0], nu[1]
    lb = co[0] - U * math.hypot(co[1], co[2]) - 0.5 * abs(co[3]) * U * U
    ulo, uhi, vlo, vhi = u - U, u + U, v - U, v + U
    lb += _endpoint_min(co[4], ulo, uhi, 2) + _endpoint_min(co[5], ulo, uhi, 3)
    lb += min(co[6] * vlo, co[6] * vhi)
    lb += _endpoint_min(co[7], vlo, vhi, 2) + _endpoint_min(co[9], vlo, vhi, 3)
    if co[8] >= 0.0:
        smallest = 0.0 if vlo <= 0.0 <= vhi else min(abs(vlo), abs(vhi))
        lb += co[8] * smallest
    else:
        lb += co[8] * max(abs(vlo), abs(vhi))
    return lb


@njit(cache=True)
def margin_extras(nu: np.ndarray, c: np.ndarray, full: FullTerm, radius: float) -> float:
    """The sampled-data, linearisation and deadband terms that :func:`margin_kernel`
    subtracts from the current bound for an obstacle of this radius (m) (m/s, >= 0)."""
    V, a_n, j_n = _sample_triple(nu, full)
    sdb, lin, dead = margin_terms(c, full, V, a_n, j_n, radius)
    return extras_sum(full, sdb, lin, dead)


@njit(cache=True, inline="always")
def _sample_triple(nu: np.ndarray, full: FullTerm) -> tuple[float, float, float]:
    """(V, a_n, j_n) of :func:`sample_bounds` when the sample-data margin is on, else 0s."""
    if full.sample:
        V, _rb, a_n, j_n, _rd = sample_bounds(nu, full.U, full.dt, full.p, full.M_inv, full.tb)
        return V, a_n, j_n
    return 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def margin_terms(c: np.ndarray, full: FullTerm, V: float, a_n: float, j_n: float,
                 radius: float) -> tuple[float, float, float]:  # fmt: skip
    """(sampled-data, linearisation, deadband) terms of :func:`margin_extras` for the row c
    of an obstacle of this radius (m) from the bounds (V, a_n, j_n) of
    :func:`sample_bounds`; a term that is off is 0. rho_min is :func:`sample_rho`."""
    dt = full.dt
    sdb = 0.0
    if full.sample:
        k = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        sdb = sample_data_bound_from(V, a_n, j_n, k, sample_rho(full.rho_floor, radius), dt)
    lin, dead = 0.0, 0.0
    if full.linearisation or full.deadband:
        lin, dead = linearisation_deadband(c, full.M_inv, full.thr, dt)
    return sdb, lin, dead


@njit(cache=True, inline="always")
def extras_sum(full: FullTerm, sdb: float, lin: float, dead: float) -> float:
    """The terms of :func:`margin_terms` summed as :func:`margin_extras` sums them."""
    out = 0.0
    if full.sample:
        out += sdb
    if full.linearisation:
        out += lin
    if full.deadband:
        out += dead
    return out


@njit(cache=True, inline="always")
def subtract_extras(lb: float, full: FullTerm, sdb: float, lin: float, dead: float) -> float:
    """lb minus the terms of :func:`margin_terms` in :func:`margin_kernel`'s order."""
    if full.sample:
        lb -= sdb
    if full.linearisation:
        lb -= lin
    if full.deadband:
        lb -= dead
    return lb


@njit(cache=True)
def margin_kernel(
    psi: float, nu: np.ndarray, c: np.ndarray, full: FullTerm, radius: float
) -> tuple[float, int]:
    """The robust term of (61d) for the "full" strategy: (M1) of the docs, for the row c of
    an obstacle of this radius (m), with the term's parameters ``full``."""
    lb, idx = current_lower_bound(psi, nu, c, full)
    V, a_n, j_n = _sample_triple(nu, full)
    sdb, lin, dead = margin_terms(c, full, V, a_n, j_n, radius)
    return subtract_extras(lb, full, sdb, lin, dead), idx
