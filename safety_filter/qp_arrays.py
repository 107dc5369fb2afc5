"""The dense QP arrays of the unified CLF-CBF-QP (61) and of the safety filter, in numba.

One compiled call per sample evaluates the design model, the error dynamics, the CLFs, every
barrier and the robust term, and writes the QP into preallocated buffers in DAQP's form

    minimise 1/2 x^T Hq x + f^T x   s.t.  bl[:4] <= x[:4] <= bu[:4],  bl[4:] <= A x <= bu[4:]

with x = (Delta_u, delta) for the unified QP (6 variables) and x = Delta_u for the filter
(4 variables). Infinite bounds are +-INF = 1e30 (DAQP's infinity).

Row layout of the unified QP: row 0 is (61b), row 1 is (61c), rows 2.. are (61d), one per
obstacle; the first four bounds are (61e)-(61f) combined. The filter has rows (61d) only.
``feas[j]`` is max over the actuator box of the barrier row's left side minus its bound:
negative means the row cannot be met inside the box (the fallback case).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.geometry import closest_point
from asv_gym.model import wrap_angle
from asv_gym.params import ALPHA_RATE, MU_MAX, MU_MIN, MU_RATE
from asv_gym.state import ALPHA, ETA, MU, NU, PSI
from safety_filter.cbf import barrier_row
from safety_filter.clf import clf_terms_into
from safety_filter.core import FilterConstants, UnifiedConstants
from safety_filter.design_model import design_nu_dot_into, error_dynamics
from safety_filter.mismatch_kernels import (
    FullTerm,
    SampleBounds,
    c_vartheta_coefficients,
    cover_bound,
    crude_bound,
    extras_sum,
    margin_kernel,
    margin_terms,
    sample_bounds,
    subtract_extras,
    unpack_full,
)
from safety_filter.robust import DesignMatrices, estimates_margin_row, term_margin
from safety_filter.thrust_lag import (
    lag_constants,
    lag_sample_margin_from,
    thrust_force,
    thrust_lag_terms_from,
)

__all__ = [
    "AUX_LFV1",
    "AUX_LFV2",
    "AUX_V1",
    "AUX_V2",
    "AUX_Y",
    "INF",
    "Barriers",
    "FilterViews",
    "QPArrays",
    "QPBuffer",
    "actuator_box",
    "barriers",
    "buffer_size",
    "buffer_views",
    "filter_views",
    "mat_view",
    "packed_full_margin",
    "shield_qp_arrays",
    "unified_qp_arrays",
]

INF = 1e30
#: entries of QPBuffer.aux that the unified build writes: the configuration error y (41)
#: (m, m, rad), the CLF values V_1, V_2 and their drift terms L_f V_1, L_f V_2 of (61b), (61c)
AUX_Y, AUX_V1, AUX_V2, AUX_LFV1, AUX_LFV2 = slice(0, 3), 3, 4, 5, 6
_NO_NOMINAL = np.empty(0)  # the unified QP has no nominal change to certify


class QPArrays(NamedTuple):
    """The dense QP (Hq, f, A, bu, bl) and per-barrier data (h, binding, c, feas) a build
    writes (views into the block of :func:`buffer_views`)."""

    Hq: np.ndarray  # (n, n) DAQP's Hessian
    f: np.ndarray  # (n,) linear cost
    A: np.ndarray  # (m, n) general rows
    bu: np.ndarray  # (4 + m,) upper bounds (the box first)
    bl: np.ndarray  # (4 + m,) lower bounds
    h: np.ndarray  # (n_obs,) m, the barrier values h
    binding: np.ndarray  # (n_obs,) int64, binding estimate or grid point of each row
    c: np.ndarray  # (n_obs, 3) c = dh/dnu = k J of each row
    feas: np.ndarray  # (n_obs,) m/s, max of a row's left side over the box minus its bound


class Barriers(NamedTuple):
    """What the barrier rows read besides the constants: the obstacles and robust terms."""

    obs: np.ndarray  # (n_obs, w) obstacle rows, read by ``geometry``
    est: np.ndarray  # (P, 2) m/s, the paper's current estimates (empty: none)
    rp: np.ndarray  # the packed "full" term (pack_full_params; empty: none)
    geometry: object  # compiled obstacle kind: point(row, x, y) (asv_gym.geometry)
    term: tuple  # a further robust term's record (safety_filter.robust.term_margin; (): none)


def barriers(obs: np.ndarray, est: np.ndarray, rp: np.ndarray, term: tuple = ()) -> Barriers:
    """The record of obstacle rows obs (static circles), estimates est, packed "full" term
    rp and a further robust term's record."""
    return Barriers(obs, est, rp, closest_point, term)


class QPBuffer(NamedTuple):
    """The views of one QP block (:func:`buffer_views`; n variables, m general rows, n_obs
    barrier rows): the QP in DAQP's form, the per-barrier data, the projected nominal
    change, the applied change, the solver's further variables, the applied command and
    DAQP's primal and dual solutions."""

    Hq: np.ndarray  # (n, n) DAQP's Hessian
    f: np.ndarray  # (n,) linear cost
    A: np.ndarray  # (m, n) general rows
    bu: np.ndarray  # (4 + m,) upper bounds (the box first)
    bl: np.ndarray  # (4 + m,) lower bounds
    h: np.ndarray  # (n_obs,) m, the barrier values h
    c: np.ndarray  # (n_obs, 3) c = dh/dnu of each row
    feas: np.ndarray  # (n_obs,) m/s, a row's best left side over the box minus its bound
    aux: np.ndarray  # (8,) the unified build's y, V and L_f V (the AUX_* entries)
    du_nom: np.ndarray  # (4,) the projected nominal change Delta_u (N, N, rad, rad)
    du: np.ndarray  # (4,) the applied change Delta_u
    rest: np.ndarray  # (n - 4,) the solver's further variables (CLF slacks)
    out: np.ndarray  # (4,) the applied command (mu1, mu2 in N; alpha1, alpha2 in rad)
    x: np.ndarray  # (n,) DAQP's primal solution
    lam: np.ndarray  # (4 + m,) DAQP's dual solution


class FilterViews(NamedTuple):
    """The views of :class:`QPBuffer` that building the filter QP writes (n = 4, m =
    n_obs): the same memory, fewer views (:func:`filter_views`)."""

    Hq: np.ndarray
    f: np.ndarray
    A: np.ndarray
    bu: np.ndarray
    bl: np.ndarray
    h: np.ndarray
    c: np.ndarray
    feas: np.ndarray
    du_nom: np.ndarray


@njit(cache=True, inline="always")
def mat_view(v: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """The contiguous 1-D float64 array v (at least rows * cols long) as a C-ordered (rows,
    cols) view. ``v[:rows * cols].reshape(...)`` is the same view, but in numba a reshape is
    a runtime call (about 30 ns); the kernels make a dozen such views per sample."""
    return np.lib.stride_tricks.as_strided(v, shape=(rows, cols), strides=(cols * 8, 8))


@njit(cache=True)
def buffer_size(n: int, m: int, n_obs: int) -> int:
    """Length of the float64 block of :func:`buffer_views` (n variables, m general rows)."""
    return n * n + n + m * n + 2 * (4 + m) + 5 * n_obs + 8 + 12 + (n - 4) + n + (4 + m)


@njit(cache=True, inline="always")
def buffer_views(w: np.ndarray, n: int, m: int, n_obs: int) -> QPBuffer:
    """The QP arrays as views into one block w (one layout for Python and the kernels):
    the :class:`QPBuffer` of n variables, m general rows and n_obs barrier rows."""
    o = 0
    Hq = mat_view(w[o : o + n * n], n, n)
    o += n * n
    f = w[o : o + n]
    o += n
    A = mat_view(w[o : o + m * n], m, n)
    o += m * n
    bu = w[o : o + 4 + m]
    o += 4 + m
    bl = w[o : o + 4 + m]
    o += 4 + m
    h = w[o : o + n_obs]
    o += n_obs
    c = mat_view(w[o : o + 3 * n_obs], n_obs, 3)
    o += 3 * n_obs
    feas = w[o : o + n_obs]
    o += n_obs
    aux = w[o : o + 8]
    o += 8
    du_nom = w[o : o + 4]
    du = w[o + 4 : o + 8]
    out = w[o + 8 : o + 12]
    o += 12
    rest = w[o : o + n - 4]
    o += n - 4
    x = w[o : o + n]
    o += n
    lam = w[o : o + 4 + m]
    return QPBuffer(Hq, f, A, bu, bl, h, c, feas, aux, du_nom, du, rest, out, x, lam)


@njit(cache=True, inline="always")
def filter_views(w: np.ndarray, n_obs: int) -> FilterViews:
    """The :class:`FilterViews` of the filter's block w (n = 4, m = n_obs)."""
    o = 0
    Hq = mat_view(w[0:16], 4, 4)
    f = w[16:20]
    o = 20
    A = mat_view(w[o : o + 4 * n_obs], n_obs, 4)
    o += 4 * n_obs
    bu = w[o : o + 4 + n_obs]
    o += 4 + n_obs
    bl = w[o : o + 4 + n_obs]
    o += 4 + n_obs
    h = w[o : o + n_obs]
    o += n_obs
    c = mat_view(w[o : o + 3 * n_obs], n_obs, 3)
    o += 3 * n_obs
    feas = w[o : o + n_obs]
    o += n_obs + 8  # aux
    du_nom = w[o : o + 4]
    return FilterViews(Hq, f, A, bu, bl, h, c, feas, du_nom)


@njit(cache=True, inline="always")
def actuator_box(mu0: np.ndarray, thr: np.ndarray, T: float, lo: np.ndarray, hi: np.ndarray):
    """Bounds on Delta_u from (61e) magnitudes and (61f) rates, written into lo, hi (4,)."""
    mu_min, mu_max, dmu, dal = thr[MU_MIN], thr[MU_MAX], T * thr[MU_RATE], T * thr[ALPHA_RATE]
    for i in range(2):
        lo[i] = max(mu_min - mu0[i], -dmu)  # (61e), (61f)
        hi[i] = min(mu_max - mu0[i], dmu)
        if hi[i] < lo[i]:
            hi[i] = lo[i]
        lo[2 + i] = -dal  # (61f)
        hi[2 + i] = dal


@njit(cache=True, inline="always")
def packed_full_margin(psi: float, nu: np.ndarray, c: np.ndarray, rp: np.ndarray,
                       radius: float) -> tuple[float, int]:  # fmt: skip
    """``margin_kernel`` of the "full" robust term on its parameters packed by
    :func:`safety_filter.mismatch_kernels.pack_full_params` (views, no copies), for an
    obstacle of this radius (m): (m, index)."""
    return margin_kernel(psi, nu, c, unpack_full(rp), radius)


@njit(cache=True, inline="always")
def _full_row_margin(full: FullTerm, sb: SampleBounds, s: np.ndarray, c: np.ndarray,
                     Arow: np.ndarray, lower: float, du_nom: np.ndarray,
                     radius: float) -> tuple[float, int]:  # fmt: skip
    """(m, index) of the "full" term for one row L_gh Delta_u >= lower - m of an obstacle of
    this radius (m) at the plant state s, given the sample bounds ``sb`` of
    :func:`~safety_filter.mismatch_kernels.sample_bounds` at nu. With a nominal change
    du_nom (4,) (the shield; empty: none) the cheap bound
    :func:`~safety_filter.mismatch_kernels.crude_lower_bound` is tried first: when the
    nominal already meets the row with it, it is the margin (a valid, smaller one: the row
    is certified without the cell cover) and the index is -1. Each term is computed once
    and combined exactly as :func:`~safety_filter.mismatch_kernels.margin_extras` and
    :func:`~safety_filter.mismatch_kernels.margin_kernel` combine them."""
    nu = s[NU]
    co = c_vartheta_coefficients(nu, c, full.p, full.M_inv)
    sdb, lin, dead = margin_terms(c, full, sb.V, sb.a_n, sb.j_n, radius)
    if du_nom.shape[0] == 4:
        crude = crude_bound(co, nu, full.U) - extras_sum(full, sdb, lin, dead)
        res = -(lower - crude)
        for col in range(4):
            res += Arow[col] * du_nom[col]
        if res >= 0.0:
            return crude, -1
    # the cover's margin exactly as margin_kernel sums it (its terms in this order: the
    # paper scenario's closed loop is sensitive to the last bit of the margin)
    lb, idx = cover_bound(co, s[PSI], nu, full)
    return subtract_extras(lb, full, sdb, lin, dead), idx


@njit(cache=True, inline="always")
def _barrier_rows(s: np.ndarray, cst, bar: Barriers, a: np.ndarray, G: np.ndarray, qp: QPArrays,
                  row0: int, du_nom: np.ndarray) -> None:  # fmt: skip
    """Fill one (61d) row per obstacle (rows row0.. of qp.A): L_gh Delta_u >= -L_fh - phi h
    - m, with m = min_i k J phi_i over the estimates ``bar.est``, then (if ``bar.rp`` is not
    empty) the "full" margin of :func:`packed_full_margin` subtracted in the order of
    :func:`safety_filter.qp.apply_python_margins`, then the margin of the record ``bar.term``
    (:func:`safety_filter.robust.term_margin`; (): none). The obstacle of each
    row is the point of ``bar.geometry`` (:mod:`asv_gym.geometry`). With k_tau > 0 the row
    is the thrust-lag barrier's (:mod:`safety_filter.thrust_lag`): h, L_fh and L_gh of h_tau.

    ``cst`` holds T, k, phi, k_tau and the design model (M, M_inv, D_l, thr); (a, G) is the
    design model's nu_dot = a + G Delta_u at s; the box is qp.bl[:4], qp.bu[:4]. ``du_nom``
    (4,) is the shield's projected nominal change, for the certification of
    :func:`_full_row_margin` (empty: none)."""
    eta, nu, mu0, alpha0 = s[ETA], s[NU], s[MU], s[ALPHA]
    obs, A, bl, bu = bar.obs, qp.A, qp.bl, qp.bu
    lo, hi = bl[0:4], bu[0:4]
    k, phi, k_tau, T = cst.k, cst.phi, cst.k_tau, cst.T
    full_on = bar.rp.shape[0] > 0
    ncol = A.shape[1]
    # the "full" term's sample bounds depend on nu only: once for every row
    sb = SampleBounds(0.0, 0.0, 0.0, 0.0, 0.0)
    sample_margin = False
    if full_on:
        full = unpack_full(bar.rp)
        sample_margin = full.sample
        if sample_margin and obs.shape[0] > 0:
            sb = sample_bounds(nu, full.U, full.dt, full.p, full.M_inv, full.tb)
            if k_tau > 0.0:
                lag = lag_constants(full.M_inv, full.thr)
    # the thrust-lag barrier's applied force: the same for every row
    f = (0.0, 0.0, 0.0)
    if k_tau > 0.0:
        f = thrust_force(mu0, alpha0, cst.thr)
    design = DesignMatrices(cst.M, cst.M_inv, cst.D_l)
    for j in range(obs.shape[0]):
        row = row0 + j
        Arow = A[row]
        q = bar.geometry(obs[j], eta[0], eta[1])
        b = barrier_row(eta, nu, q, k, a, G, Arow[:4])
        h, Lfh = b.h, b.Lfh
        if k_tau > 0.0:
            Ja, Jda, a_b, a_b_dot = thrust_lag_terms_from(b.J0, b.J1, b.Jd0, b.Jd1, f, cst.M_inv,
                                                          cst.thr)  # fmt: skip
            h += k_tau * (Ja - a_b)
            Lfh += k_tau * (Jda - a_b_dot)
            scale = 1.0 + k_tau / (k * T)
            for col in range(4):
                Arow[col] *= scale
        c = qp.c[j]
        c[0], c[1], c[2] = k * b.J0, k * b.J1, k * 0.0  # c = dh/dnu = k J
        m, arg = estimates_margin_row(eta[2], nu, (c[0], c[1], c[2]), bar.est, design)
        for col in range(4, ncol):
            Arow[col] = 0.0
        best = 0.0
        for col in range(4):
            best += max(Arow[col] * lo[col], Arow[col] * hi[col])
        lower = -Lfh - phi * h - m  # (61d)
        bl[4 + row] = lower
        bu[4 + row] = INF
        qp.h[j] = h
        qp.binding[j] = arg
        qp.feas[j] = best - lower
        if full_on:  # as apply_python_margins: bl -= m; feas += m; binding = index
            ml = 0.0
            if k_tau > 0.0 and sample_margin:  # packed_lag_margin, the bounds shared
                ml = lag_sample_margin_from(k_tau, full.dt, b.J0, b.J1, b.d + b.r, sb, lag)
            mf, argf = _full_row_margin(full, sb, s, c, Arow, lower + ml, du_nom, b.r)
            bl[4 + row] += ml - mf
            qp.feas[j] += mf - ml
            qp.binding[j] = argf
        mx = term_margin(bar.term, eta[2], nu, c, b.r)  # a further robust term (0: none)
        if mx != 0.0:
            bl[4 + row] -= mx
            qp.feas[j] += mx


@njit(cache=True, inline="always")
def unified_qp_arrays(s: np.ndarray, eta_d: np.ndarray, z: np.ndarray, cst: UnifiedConstants,
                      bar: Barriers, qp: QPArrays, aux: np.ndarray) -> None:  # fmt: skip
    """Write the unified QP (61a)-(61f) at the plant state s (13,) into the buffers ``qp``.

    eta_d (3, 3) is the reference, z = (z_1, z_2) (3,) the integral states; ``cst`` the
    QP's constants; ``bar`` the obstacles and the robust term (either margin may be empty,
    see :func:`_barrier_rows`); aux receives (y (3), V_1, V_2, L_fV_1, L_fV_2).
    """
    Hq, f, A, bu, bl = qp.Hq, qp.f, qp.A, qp.bu, qp.bl
    eta, nu, mu0, alpha0 = s[ETA], s[NU], s[MU], s[ALPHA]
    thr = cst.thr
    a = np.empty(3)
    G = np.empty((3, 4))
    design_nu_dot_into(nu, mu0, alpha0, cst, a, G)
    y, y_dot, Ae, be = error_dynamics(eta, nu, eta_d, a, G)
    # (61a): Delta_u^T (H + Omega) Delta_u + 2 u0^T H Delta_u + delta^T W delta
    for i in range(6):
        for j in range(6):
            Hq[i, j] = 0.0
    H1, Om_mu, Om_al, W = cst.H1, cst.Omega_mu, cst.Omega_alpha, cst.W
    for i in range(2):
        Hq[i, i] = 2.0 * (H1 + Om_mu)
        Hq[2 + i, 2 + i] = 2.0 * Om_al
        Hq[4 + i, 4 + i] = 2.0 * W
        f[i] = 2.0 * H1 * mu0[i]
        f[2 + i] = 0.0
        f[4 + i] = 0.0
    # CLF blocks: xi_1 = (z_1, y_1, y_1_dot), xi_2 = (z_2, y_2, y_2_dot)
    xi1 = np.empty(6)
    xi1[0:2] = z[0:2]
    xi1[2:4] = y[0:2]
    xi1[4:6] = y_dot[0:2]
    xi2 = np.empty(3)
    xi2[0], xi2[1], xi2[2] = z[2], y[2], y_dot[2]
    V1, LfV1 = clf_terms_into(xi1, cst.P1, cst.FP1, Ae[0:2, :], be[0:2], A[0, 0:4])  # L_gV1
    V2, LfV2 = clf_terms_into(xi2, cst.P2, cst.FP2, Ae[2:3, :], be[2:3], A[1, 0:4])  # L_gV2
    lo = bl[0:4]
    hi = bu[0:4]
    actuator_box(mu0, thr, cst.T, lo, hi)
    nb = 4
    for col in range(4, 6):
        A[0, col] = 0.0
        A[1, col] = 0.0
    A[0, 4] = -1.0  # (61b): L_fV1 + L_gV1 Delta_u <= -gamma_1 V_1 + delta_1
    A[1, 5] = -1.0  # (61c)
    bu[nb + 0] = -cst.gamma1 * V1 - LfV1
    bl[nb + 0] = -INF
    bu[nb + 1] = -cst.gamma2 * V2 - LfV2
    bl[nb + 1] = -INF
    _barrier_rows(s, cst, bar, a, G, qp, 2, _NO_NOMINAL)
    aux[AUX_Y] = y
    aux[AUX_V1], aux[AUX_V2], aux[AUX_LFV1], aux[AUX_LFV2] = V1, V2, LfV1, LfV2


@njit(cache=True, inline="always")
def shield_qp_arrays(s: np.ndarray, cmd_nom: np.ndarray, cst: FilterConstants, bar: Barriers,
                     qp: QPArrays, du_nom: np.ndarray) -> float:  # fmt: skip
    """Write the filter QP at the plant state s for the nominal command cmd_nom (4,).

    minimise (Delta_u - Delta_u_nom)^T diag(wdiag) (Delta_u - Delta_u_nom) subject to the
    box (61e)-(61f) and (61d) per obstacle, where Delta_u_nom is the nominal change projected
    on the box (what the thrusters would do with it; azimuth the short way round).
    du_nom receives that projected change; ``cst.certify`` lets the "full" term certify rows
    by its cheap bound (:func:`_full_row_margin`). Returns the smallest barrier residual at
    du_nom.
    """
    Hq, f, A, bu, bl = qp.Hq, qp.f, qp.A, qp.bu, qp.bl
    nu, mu0, alpha0 = s[NU], s[MU], s[ALPHA]
    thr, wdiag = cst.thr, cst.wdiag
    a = np.empty(3)
    G = np.empty((3, 4))
    design_nu_dot_into(nu, mu0, alpha0, cst, a, G)
    lo = bl[0:4]
    hi = bu[0:4]
    actuator_box(mu0, thr, cst.T, lo, hi)
    for i in range(2):
        target = min(max(cmd_nom[i], thr[MU_MIN]), thr[MU_MAX])
        du_nom[i] = min(max(target - mu0[i], lo[i]), hi[i])
        e = wrap_angle(cmd_nom[2 + i] - alpha0[i])  # the short way round
        du_nom[2 + i] = min(max(e, lo[2 + i]), hi[2 + i])
    for i in range(4):
        for j in range(4):
            Hq[i, j] = 0.0
        Hq[i, i] = 2.0 * wdiag[i]
        f[i] = -2.0 * wdiag[i] * du_nom[i]
    _barrier_rows(s, cst, bar, a, G, qp, 0, du_nom if cst.certify else _NO_NOMINAL)
    worst = INF
    for j in range(bar.obs.shape[0]):
        res = -bl[4 + j]
        for col in range(4):
            res += A[j, col] * du_nom[col]
        worst = min(worst, res)
    return worst
