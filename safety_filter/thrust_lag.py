"""The thrust-lag term of the collision barrier: a barrier that includes the thruster state.

The paper's barrier h = d + k d_dot (58) has relative degree one in the *applied* thrust,
but the thrust itself is a state: it moves at most T mu_rate and T alpha_rate per sample
(61f). A ferry at full thrust towards an obstacle needs 3-5 s to reverse it, and h does not
see that time, so its row can become infeasible inside the actuator box (design note,
``docs/robust_barrier.md``, Sections 5 and 9). The thrust-lag barrier

    h_tau = h + k_tau (J a_tau - a_b)

adds the along-J acceleration that the applied thrust gives, a_tau = M^-1 B(alpha0) mu0,
measured from the largest braking acceleration the thrusters can give along J,

    a_b(J) = mu_max sum_i |w_i|,  w_i = (g_0 - l_yi g_2, g_1 + l_xi g_2),  g = M^-T J^T,

which bounds J a_tau from above (any thruster reaches mu_max in any direction), so
h_tau <= h: the set {h_tau >= 0} lies inside {h >= 0}, by k_tau (a_b - J a_tau) metres,
the more the thrust points at the obstacle. Its derivative has the thrust *rate* in it:

    h_tau_dot = h_dot + k_tau (J_dot a_tau - a_b_dot) + (k_tau / T) J G Delta_u,

with J a_tau after one sample = J a_tau + J G Delta_u (18), so the row of (61d) keeps its form
L_fh + L_gh Delta_u >= -phi h - m with

    h -> h_tau,  L_fh -> L_fh + k_tau (J_dot a_tau - a_b_dot),  L_gh -> (1 + k_tau/(k T)) L_gh.

The current enters h_tau only through nu, exactly as in h (dh_tau/dnu = dh/dnu = k J): the
robust terms of (61d) are unchanged. k_tau = 0 is the paper's barrier.

Over one sample, with L = J a_tau - a_b and the thrust u0 -> u0 + Delta_u held on the sample,

    L(t+T) - L(t) = T (J_dot a_tau - a_b_dot) + J G Delta_u + e,
    |e| <= sum_i |w_i| (mu_bar da^2/2 + dmu da) + T |J_dot| |Delta a_tau|
           + T^2/2 (|J_ddot| |a_tau| + |a_b_ddot|),

(da = T alpha_rate, dmu = T mu_rate, the linearisation (18) of B(alpha) mu, the change of J
during the sample and the curvature of J and a_b); :func:`lag_sample_margin` is k_tau |e| / T,
subtracted from the row with the "full" robust term (docs, Section 9).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.params import ALPHA_RATE, L_X, L_Y, MU_MAX, MU_MIN, MU_RATE
from safety_filter.mismatch_kernels import SampleBounds

__all__ = [
    "K_TAU",
    "LagConstants",
    "lag_constants",
    "lag_norms",
    "lag_sample_margin",
    "lag_sample_margin_from",
    "thrust_force",
    "thrust_lag_terms",
    "thrust_lag_terms_from",
]

#: s^2, the thrust-lag gain the shield sweep validates for milliAmpere (docs, Section 9):
#: ``CBFParams(k_tau=K_TAU)``.
K_TAU = 10.0


@njit(cache=True)
def thrust_lag_terms(
    J0: float, J1: float, Jd0: float, Jd1: float, mu0: np.ndarray, alpha0: np.ndarray,
    M_inv: np.ndarray, thr: np.ndarray,
) -> tuple[float, float, float, float]:  # fmt: skip
    """(J a_tau, J_dot a_tau, a_b, a_b_dot) (m/s^2, m/s^3) for the barrier row
    J = (J0, J1, 0) and its time derivative J_dot = (Jd0, Jd1, 0), at the applied thrust
    (mu0 (N), alpha0 (rad)); ``thr`` is :meth:`asv_gym.params.ThrusterParams.array`."""
    return thrust_lag_terms_from(J0, J1, Jd0, Jd1, thrust_force(mu0, alpha0, thr), M_inv, thr)


@njit(cache=True, inline="always")
def thrust_force(
    mu0: np.ndarray, alpha0: np.ndarray, thr: np.ndarray
) -> tuple[float, float, float]:
    """tau = B(alpha0) mu0 (16) (N, N, N m): the same for every barrier row of a sample."""
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    for i in range(2):
        ca, sa = math.cos(alpha0[i]), math.sin(alpha0[i])
        f0 += ca * mu0[i]
        f1 += sa * mu0[i]
        f2 += (-thr[L_Y + i] * ca + thr[L_X + i] * sa) * mu0[i]
    return f0, f1, f2


@njit(cache=True, inline="always")
def thrust_lag_terms_from(
    J0: float, J1: float, Jd0: float, Jd1: float, f: tuple[float, float, float],
    M_inv: np.ndarray, thr: np.ndarray,
) -> tuple[float, float, float, float]:  # fmt: skip
    """:func:`thrust_lag_terms` from the applied force f = (f0, f1, f2) of
    :func:`thrust_force`."""
    f0, f1, f2 = f
    Ja = 0.0
    Jda = 0.0
    for c in range(3):  # J a_tau = g . tau with g = M^-T J^T
        g = J0 * M_inv[0, c] + J1 * M_inv[1, c]
        gd = Jd0 * M_inv[0, c] + Jd1 * M_inv[1, c]
        tc = f0 if c == 0 else (f1 if c == 1 else f2)
        Ja += g * tc
        Jda += gd * tc
    g0 = J0 * M_inv[0, 0] + J1 * M_inv[1, 0]
    g1 = J0 * M_inv[0, 1] + J1 * M_inv[1, 1]
    g2 = J0 * M_inv[0, 2] + J1 * M_inv[1, 2]
    gd0 = Jd0 * M_inv[0, 0] + Jd1 * M_inv[1, 0]
    gd1 = Jd0 * M_inv[0, 1] + Jd1 * M_inv[1, 1]
    gd2 = Jd0 * M_inv[0, 2] + Jd1 * M_inv[1, 2]
    mu_max = thr[MU_MAX]
    a_b = 0.0
    a_b_dot = 0.0
    for i in range(2):  # per thruster: force (Fx, Fy) at (l_x, l_y) -> g0 Fx + g1 Fy + g2 N
        lx, ly = thr[L_X + i], thr[L_Y + i]
        wx, wy = g0 - ly * g2, g1 + lx * g2
        wdx, wdy = gd0 - ly * gd2, gd1 + lx * gd2
        n = math.sqrt(wx * wx + wy * wy)
        a_b += mu_max * n
        if n > 1e-12:
            a_b_dot += mu_max * (wx * wdx + wy * wdy) / n
    return Ja, Jda, a_b, a_b_dot


@njit(cache=True)
def _norms_2x2(a: float, b: float, c: float, d: float) -> tuple[float, float]:
    """(largest, smallest) singular value of [[a, b], [c, d]]."""
    s1 = a * a + b * b + c * c + d * d
    det = abs(a * d - b * c)
    root = math.sqrt(max(s1 * s1 - 4.0 * det * det, 0.0))
    big = math.sqrt(0.5 * (s1 + root))
    return big, (det / big if big > 0.0 else 0.0)


class LagConstants(NamedTuple):
    """What :func:`lag_sample_margin_from` reads besides the row: vessel constants."""

    M_inv: np.ndarray  # (3, 3) inverse inertia of the design model
    thr: np.ndarray  # (9,) ThrusterParams.array()
    big0: float  # largest singular value of W_1 (:func:`lag_norms`)
    small0: float  # smallest singular value of W_1
    big1: float  # largest singular value of W_2
    small1: float  # smallest singular value of W_2


@njit(cache=True, inline="always")
def lag_constants(M_inv: np.ndarray, thr: np.ndarray) -> LagConstants:
    """The record of :func:`lag_sample_margin_from` (the same for every row)."""
    big0, small0, big1, small1 = lag_norms(M_inv, thr)
    return LagConstants(M_inv, thr, big0, small0, big1, small1)


@njit(cache=True)
def lag_sample_margin(
    k_tau: float, T: float, J0: float, J1: float, rho: float, sb: SampleBounds,
    M_inv: np.ndarray, thr: np.ndarray,
) -> float:  # fmt: skip
    """k_tau |e| / T (m/s): the sampled-data and linearisation error of the thrust-lag term
    over one sample (module docstring). ``sb`` bounds |p_dot|, |r|, |p_ddot|, |r_dot| over
    the sample (:func:`safety_filter.mismatch_kernels.sample_bounds`); rho is the distance
    to the obstacle centre (m) at the sample."""
    return lag_sample_margin_from(k_tau, T, J0, J1, rho, sb, lag_constants(M_inv, thr))


@njit(cache=True, inline="always")
def lag_norms(M_inv: np.ndarray, thr: np.ndarray) -> tuple[float, float, float, float]:
    """(largest, smallest singular value of W_1, the same of W_2) of the per-thruster maps
    W_i of :func:`lag_sample_margin` (vessel constants: the same for every row)."""
    big0, small0 = _thruster_norms(M_inv, thr, 0)
    big1, small1 = _thruster_norms(M_inv, thr, 1)
    return big0, small0, big1, small1


@njit(cache=True, inline="always")
def _thruster_norms(M_inv: np.ndarray, thr: np.ndarray, i: int) -> tuple[float, float]:
    """(largest, smallest) singular value of thruster i's map W_i."""
    lx, ly = thr[L_X + i], thr[L_Y + i]
    W00, W01 = M_inv[0, 0] - ly * M_inv[0, 2], M_inv[1, 0] - ly * M_inv[1, 2]
    W10, W11 = M_inv[0, 1] + lx * M_inv[0, 2], M_inv[1, 1] + lx * M_inv[1, 2]
    return _norms_2x2(W00, W01, W10, W11)


@njit(cache=True, inline="always")
def lag_sample_margin_from(
    k_tau: float, T: float, J0: float, J1: float, rho: float, sb: SampleBounds,
    lag: LagConstants,
) -> float:  # fmt: skip
    """:func:`lag_sample_margin` with the constants of :func:`lag_constants` computed once."""
    V, rb, a_n, rdot_b = sb.V, sb.rb, sb.a_n, sb.rdot_b
    M_inv, thr = lag.M_inv, lag.thr
    if not (math.isfinite(V) and math.isfinite(a_n)):
        return math.inf
    mu_bar = max(abs(thr[MU_MIN]), abs(thr[MU_MAX]))
    dmu, da = T * thr[MU_RATE], T * thr[ALPHA_RATE]
    rho_s = max(rho - T * V, 1e-3)  # the centre distance over the sample
    n_dot = V / rho_s
    Jd = n_dot + rb  # |J_dot|
    Jdd = a_n / rho_s + 3.0 * n_dot * n_dot + 2.0 * rb * n_dot + rdot_b + rb * rb  # |J_ddot|
    lin, da_tau, a_tau, abdd = 0.0, 0.0, 0.0, 0.0
    for i in range(2):  # w_i = W_i (J0, J1); the 2-D thrust acceleration is W_i^T F_i
        lx, ly = thr[L_X + i], thr[L_Y + i]
        W00, W01 = M_inv[0, 0] - ly * M_inv[0, 2], M_inv[1, 0] - ly * M_inv[1, 2]
        W10, W11 = M_inv[0, 1] + lx * M_inv[0, 2], M_inv[1, 1] + lx * M_inv[1, 2]
        big, small = (lag.big0, lag.small0) if i == 0 else (lag.big1, lag.small1)
        w = math.hypot(W00 * J0 + W01 * J1, W10 * J0 + W11 * J1)
        lin += w * (0.5 * mu_bar * da * da + dmu * da)  # (18), as in (E2)
        da_tau += big * (dmu + mu_bar * da)
        a_tau += big * mu_bar
        if small > 0.0:
            abdd += thr[MU_MAX] * (big * Jdd + big * big * Jd * Jd / small)
        else:
            return math.inf
    e = lin + T * Jd * da_tau + 0.5 * T * T * (Jdd * a_tau + abdd)
    return k_tau * e / T
