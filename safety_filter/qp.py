"""Building the QPs: pure functions from a state to the QP data (no solver involved).

:func:`build_qp` returns the unified CLF-CBF-QP (61a)-(61f) and :func:`build_filter_qp` the
safety filter's QP, each as a :class:`qpsolvers.Problem`; :func:`unified_arrays` and
:func:`filter_arrays` return the same data in DAQP's dense form (see
:mod:`safety_filter.qp_arrays`). Both run the compiled kernels on fresh buffers; the
controllers and the filter run them on reused :class:`QPBuffers`.
"""

from __future__ import annotations

import numpy as np
import qpsolvers

from asv_gym.state import NU, PSI
from safety_filter.clf import IntegralCLF
from safety_filter.core import filter_constants, unified_constants
from safety_filter.design_model import DesignModel
from safety_filter.params import CBFParams, QPWeights
from safety_filter.qp_arrays import (
    QPArrays,
    barriers,
    buffer_size,
    buffer_views,
    shield_qp_arrays,
    unified_qp_arrays,
)
from safety_filter.robust import RobustTerm, kernel_term
from safety_filter.solvers.qpsolvers_backend import to_problem

__all__ = [
    "N_CLF_ROWS",
    "QPArrays",
    "QPBuffers",
    "apply_python_margins",
    "build_filter_qp",
    "build_qp",
    "filter_arrays",
    "kernel_full_params",
    "python_margin",
    "unified_arrays",
]

N_CLF_ROWS = 2  # (61b), (61c)
_NO_ESTIMATES = np.zeros((0, 2))
_NO_FULL = np.zeros(0)


class QPBuffers:
    """Preallocated arrays for a QP with ``n_var`` variables, ``n_clf`` CLF rows, ``n_obs``
    barrier rows and four simple bounds on Delta_u.

    Every float array is a view into one contiguous block ``work`` (layout of
    :func:`safety_filter.qp_arrays.buffer_views`), so a compiled step takes the whole set as
    one argument and DAQP's C structs can point into it. Pickling rebuilds the views.
    """

    def __init__(self, n_var: int, n_clf: int, n_obs: int) -> None:
        self._build(n_var, n_clf, n_obs)

    def _build(self, n_var: int, n_clf: int, n_obs: int) -> None:
        m = n_clf + n_obs
        self.n_var, self.n_clf, self.n_obs = n_var, n_clf, n_obs
        self.work = np.zeros(buffer_size(n_var, m, n_obs))
        #: the views of the block, as attributes named by QPBuffer's fields (Hq, f, A, ...)
        self.__dict__.update(buffer_views(self.work, n_var, m, n_obs)._asdict())
        self.binding = np.full(n_obs, -1, dtype=np.int64)

    def __getstate__(self) -> dict:
        return {"dims": (self.n_var, self.n_clf, self.n_obs), "work": self.work,
                "binding": self.binding}  # fmt: skip

    def __setstate__(self, state: dict) -> None:
        self._build(*state["dims"])
        self.work[:] = state["work"]
        self.binding[:] = state["binding"]

    def arrays(self) -> QPArrays:
        """The arrays as the record the compiled builds write (views, no copies)."""
        return QPArrays(self.Hq, self.f, self.A, self.bu, self.bl, self.h, self.binding,
                        self.c, self.feas)  # fmt: skip


def kernel_estimates(robust: RobustTerm) -> np.ndarray:
    """The estimates the compiled kernel evaluates, or none for a Python-margin strategy."""
    est = getattr(robust, "kernel_estimates", None)
    return _NO_ESTIMATES if est is None else est


def kernel_full_params(robust: RobustTerm) -> np.ndarray:
    """The packed "full" term the compiled kernel evaluates (``kernel_full_params`` of
    :class:`safety_filter.mismatch.FullMismatchBound`), or an empty array."""
    if getattr(robust, "kernel_estimates", None) is not None:
        return _NO_FULL
    rp = getattr(robust, "kernel_full_params", None)
    if rp is None:
        return _NO_FULL
    rp = np.asarray(rp)
    if rp.dtype != np.float64 or rp.ndim != 1 or not rp.flags.c_contiguous or rp.size < 2:
        raise ValueError("kernel_full_params must be a packed contiguous float64 vector")
    return rp


def python_margin(robust: RobustTerm) -> bool:
    """Whether the margins must be added in Python (:func:`apply_python_margins`): a strategy
    with neither ``kernel_estimates``, ``kernel_full_params`` nor ``kernel_term``."""
    return (
        getattr(robust, "kernel_estimates", None) is None
        and kernel_full_params(robust).size == 0
        and getattr(robust, "kernel_term", None) is None
    )


def apply_python_margins(
    robust: RobustTerm, s: np.ndarray, buf: QPBuffers, obstacles: np.ndarray
) -> None:
    """Subtract m = robust.margin(psi, nu, c) from each barrier row's bound (61d); a strategy
    with ``margin_needs_radius`` also gets the row's obstacle radius (m), ``obstacles`` (n, 3).

    Only for strategies the kernel evaluates no margin for (see :func:`python_margin`).
    """
    row0 = 4 + buf.n_clf
    radius = bool(getattr(robust, "margin_needs_radius", False))
    for j in range(buf.n_obs):
        if radius:
            m, idx = robust.margin(float(s[PSI]), s[NU], buf.c[j], radius=float(obstacles[j, 2]))
        else:
            m, idx = robust.margin(float(s[PSI]), s[NU], buf.c[j])
        buf.bl[row0 + j] -= m
        buf.feas[j] += m
        buf.binding[j] = idx


def _obstacles(obstacles: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(obstacles, dtype=float).reshape(-1, 3))


def unified_arrays(
    s: np.ndarray,
    eta_d: np.ndarray,
    z: np.ndarray,
    model: DesignModel,
    clf1: IntegralCLF,
    clf2: IntegralCLF,
    cbf: CBFParams,
    robust: RobustTerm,
    weights: QPWeights,
    T: float,
    obstacles: np.ndarray,
) -> QPArrays:
    """The unified QP (61) at plant state s (13,), reference eta_d (3, 3), integral z (3,)."""
    obs = _obstacles(obstacles)
    buf = QPBuffers(6, N_CLF_ROWS, obs.shape[0])
    wts = np.array([weights.H1, weights.Omega_mu, weights.Omega_alpha, weights.W])
    cst = unified_constants(model, model.thr, T, cbf.k, cbf.phi, cbf.k_tau, clf1.gamma,
                            clf2.gamma, wts, clf1.P, clf1.FP, clf2.P, clf2.FP)  # fmt: skip
    bar = barriers(obs, kernel_estimates(robust), kernel_full_params(robust), kernel_term(robust))
    s = np.asarray(s, dtype=float)
    eta_d, z = np.asarray(eta_d, dtype=float), np.asarray(z, dtype=float)
    unified_qp_arrays(s, eta_d, z, cst, bar, buf.arrays(), buf.aux)
    if python_margin(robust):
        apply_python_margins(robust, s, buf, obs)
    return buf.arrays()


def build_qp(
    s: np.ndarray,
    eta_d: np.ndarray,
    z: np.ndarray,
    model: DesignModel,
    clf1: IntegralCLF,
    clf2: IntegralCLF,
    cbf: CBFParams,
    robust: RobustTerm,
    weights: QPWeights,
    T: float,
    obstacles: np.ndarray,
) -> qpsolvers.Problem:
    """The unified CLF-CBF-QP (61a)-(61f) as a :class:`qpsolvers.Problem` in
    x = (Delta_u, delta): 1/2 x^T P x + q^T x with P = 2 diag(H + Omega, W),
    q = (2 H u0, 0); G x <= h holds (61b)-(61d); lb/ub hold (61e)-(61f)."""
    arr = unified_arrays(s, eta_d, z, model, clf1, clf2, cbf, robust, weights, T, obstacles)
    return to_problem(arr.Hq, arr.f, arr.A, arr.bu, arr.bl)


def filter_arrays(
    s: np.ndarray,
    cmd_nom: np.ndarray,
    model: DesignModel,
    cbf: CBFParams,
    robust: RobustTerm,
    wdiag: np.ndarray,
    T: float,
    obstacles: np.ndarray,
    certify: bool = True,
) -> tuple[QPArrays, np.ndarray]:
    """The filter QP at s for the nominal command (mu1, mu2, alpha1, alpha2) and the
    box-projected nominal change Delta_u_nom (4,); ``certify`` as
    :attr:`safety_filter.params.ShieldParams.certify`."""
    obs = _obstacles(obstacles)
    buf = QPBuffers(4, 0, obs.shape[0])
    s = np.asarray(s, dtype=float)
    cst = filter_constants(model, model.thr, T, cbf.k, cbf.phi, cbf.k_tau,
                           np.asarray(wdiag, dtype=float), False, bool(certify))  # fmt: skip
    bar = barriers(obs, kernel_estimates(robust), kernel_full_params(robust), kernel_term(robust))
    shield_qp_arrays(s, np.asarray(cmd_nom, dtype=float), cst, bar, buf.arrays(), buf.du_nom)
    if python_margin(robust):
        apply_python_margins(robust, s, buf, obs)
    return buf.arrays(), buf.du_nom


def build_filter_qp(
    s: np.ndarray,
    cmd_nom: np.ndarray,
    model: DesignModel,
    cbf: CBFParams,
    robust: RobustTerm,
    wdiag: np.ndarray,
    T: float,
    obstacles: np.ndarray,
) -> qpsolvers.Problem:
    """The filter QP: min (Delta_u - Delta_u_nom)^T diag(w) (Delta_u - Delta_u_nom) s.t.
    (61d) per obstacle and (61e)-(61f), as a :class:`qpsolvers.Problem`."""
    arr, _ = filter_arrays(s, cmd_nom, model, cbf, robust, wdiag, T, obstacles)
    return to_problem(arr.Hq, arr.f, arr.A, arr.bu, arr.bl)
