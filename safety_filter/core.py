"""The named records the filter's compiled step reads, and the one object that carries them.

- :class:`FilterConstants`: the sample time, the barrier's k (58), phi and k_tau, the
  always-solve and certify switches, the objective weights and the design model's M, M^-1,
  D_l with the thruster array (:meth:`asv_gym.params.ThrusterParams.array`);
- :class:`UnifiedConstants`: the same for the unified CLF-CBF-QP (61), with its CLFs and
  weights;
- :class:`FilterCore` (a numba structref, one pointer across the Python-numba boundary):
  those constants, the obstacle rows, the robust term's compiled parameters (the paper's
  estimates ``est``, the packed "full" term ``rp``, either may be empty, and the record
  ``term`` of a further term, () for none), the QP block ``w``
  (layout of :func:`safety_filter.qp_arrays.buffer_views`), the binding estimates, DAQP's
  struct block ``mem``, the counters and the decision record ``dec``.

A compiled step returns only its code (see the ``CODE_*`` constants of
:mod:`safety_filter.solve`); the rest of the decision is in ``dec`` at :data:`SAFE`,
:data:`FLAG`, :data:`SOLVE_TIME`, :data:`VIOLATION`, :data:`FELL_BACK`, :data:`INTERVENED`
(returning a tuple or a NamedTuple to
Python costs more than the whole decision on the common path). The counters (indices
:data:`STEPS` ... :data:`FAILED`) are booked by :func:`safety_filter.solve.book` alone.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.experimental import structref

__all__ = [
    "COUNTERS",
    "DEC_SIZE",
    "FAILED",
    "FALLBACKS",
    "FELL_BACK",
    "FLAG",
    "INFEASIBLE",
    "INTERVENED",
    "INTERVENTIONS",
    "SAFE",
    "SOLVE_TIME",
    "STEPS",
    "VIOLATION",
    "FilterConstants",
    "FilterCore",
    "UnifiedConstants",
    "filter_constants",
    "new_filter_core",
    "unified_constants",
]

#: indices of FilterCore.counts (int64): filtered samples, interventions, fallbacks applied,
#: samples whose barrier rows were infeasible in the box, other solver failures
STEPS, INTERVENTIONS, FALLBACKS, INFEASIBLE, FAILED = 0, 1, 2, 3, 4
#: the counters' names, in index order (RobustCBFFilter.counters)
COUNTERS = ("steps", "interventions", "fallbacks", "infeasible", "solver_failures")
#: indices of FilterCore.dec (float64): projected nominal safe (0/1), DAQP exitflag, solve
#: time (s), max barrier-row violation at the applied command (m/s)
SAFE, FLAG, SOLVE_TIME, VIOLATION = 0, 1, 2, 3
#: and, written by the booking: the fallback (or hold) was applied (0/1), the applied
#: command differs from the nominal (0/1)
FELL_BACK, INTERVENED = 4, 5
DEC_SIZE = 6


class FilterConstants(NamedTuple):
    """What every sample of the filter reads (SI units)."""

    T: float  # s, sample time
    k: float  # s, look-ahead gain of (58)
    phi: float  # 1/s, slope of sigma(h) = phi h
    k_tau: float  # s^2, thrust-lag gain (0: the paper's barrier)
    always: bool  # solve the QP even when the projected nominal is safe
    certify: bool  # let the "full" term certify rows by its cheap bound
    wdiag: np.ndarray  # (4,) objective weights on Delta_u
    M: np.ndarray  # (3, 3) design model inertia
    M_inv: np.ndarray  # (3, 3)
    D_l: np.ndarray  # (3, 3) linear damping
    thr: np.ndarray  # (9,) ThrusterParams.array()


class UnifiedConstants(NamedTuple):
    """What every sample of the unified CLF-CBF-QP (61) reads (SI units)."""

    T: float  # s, sample time
    k: float  # s, look-ahead gain of (58)
    phi: float  # 1/s, slope of sigma(h) = phi h
    k_tau: float  # s^2, thrust-lag gain (0: the paper's barrier)
    gamma1: float  # 1/s, decay rate of the surge-sway CLF (61b)
    gamma2: float  # 1/s, decay rate of the yaw CLF (61c)
    H1: float  # weight H of the thrust magnitudes in (61a)
    Omega_mu: float  # weight Omega of the magnitude changes
    Omega_alpha: float  # weight Omega of the azimuth changes
    W: float  # weight W of the CLF slacks delta
    M: np.ndarray  # (3, 3) design model inertia
    M_inv: np.ndarray  # (3, 3)
    D_l: np.ndarray  # (3, 3) linear damping
    thr: np.ndarray  # (9,) ThrusterParams.array()
    P1: np.ndarray  # (6, 6) Lyapunov matrix of the surge-sway CLF
    FP1: np.ndarray  # (6, 6) its F^T P + P F
    P2: np.ndarray  # (3, 3) Lyapunov matrix of the yaw CLF
    FP2: np.ndarray  # (3, 3)


_THR = 9  # length of ThrusterParams.array()


def _arr(x: object) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


def filter_constants(model: object, thr: np.ndarray, T: float, k: float, phi: float,
                     k_tau: float, wdiag: np.ndarray, always: bool,
                     certify: bool = True) -> FilterConstants:  # fmt: skip
    """The filter's constants as the record the compiled step reads (``model`` has M, M_inv,
    D_l; ``thr`` is :meth:`asv_gym.params.ThrusterParams.array`)."""
    if thr.shape != (_THR,):
        raise ValueError(f"thruster array must have {_THR} entries, got {thr.shape}")
    return FilterConstants(
        float(T), float(k), float(phi), float(k_tau), bool(always), bool(certify), _arr(wdiag),
        _arr(model.M), _arr(model.M_inv), _arr(model.D_l), _arr(thr),
    )  # fmt: skip


def unified_constants(model: object, thr: np.ndarray, T: float, k: float, phi: float,
                      k_tau: float, gamma1: float, gamma2: float, wts: np.ndarray, P1: np.ndarray,
                      FP1: np.ndarray, P2: np.ndarray,
                      FP2: np.ndarray) -> UnifiedConstants:  # fmt: skip
    """The unified QP's constants as their record; wts = (H1, Omega_mu, Omega_alpha, W)."""
    if thr.shape != (_THR,) or P1.shape != (6, 6) or P2.shape != (3, 3):
        raise ValueError("unexpected thruster array or CLF matrix shapes")
    H1, Om_mu, Om_al, W = (float(x) for x in wts)
    return UnifiedConstants(
        float(T), float(k), float(phi), float(k_tau), float(gamma1), float(gamma2), H1, Om_mu,
        Om_al, W, _arr(model.M), _arr(model.M_inv), _arr(model.D_l), _arr(thr), _arr(P1),
        _arr(FP1), _arr(P2), _arr(FP2),
    )  # fmt: skip


@structref.register
class FilterCoreType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class FilterCore(structref.StructRefProxy):
    """cst, obs, est, rp, term, w, binding, mem, counts, dec (see the module docstring)."""


structref.define_proxy(
    FilterCore,
    FilterCoreType,
    ["cst", "obs", "est", "rp", "term", "w", "binding", "mem", "counts", "dec"],
)


def _construct(cst, obs, est, rp, term, w, binding, mem, counts, dec):
    return FilterCore(cst, obs, est, rp, term, w, binding, mem, counts, dec)


_new = njit(cache=True)(_construct)
#: the constructor of a core with a further robust term: compiled in the process, never
#: cached, because a cached signature names the module of the term's record type and every
#: later process would have to import it to read the cache index
_new_with_term = njit(_construct)


def new_filter_core(
    cst: FilterConstants,
    obs: np.ndarray,
    est: np.ndarray,
    rp: np.ndarray,
    w: np.ndarray,
    binding: np.ndarray,
    mem: np.ndarray,
    counts: np.ndarray,
    dec: np.ndarray,
    term: tuple = (),
) -> FilterCore:
    """The FilterCore over these arrays (shared, not copied); ``term`` is a further robust
    term's record (:func:`safety_filter.robust.term_margin`; (): none)."""
    ctor = _new if len(term) == 0 else _new_with_term
    return ctor(cst, obs, est, rp, term, w, binding, mem, counts, dec)
