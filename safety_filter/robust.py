"""The robust term of (61d): a lower bound on dh/dnu vartheta over the unknown current.

Theorem 2 / Proposition 1 need a scalar m(x) <= c vartheta(x, nu_c) with c = dh/dnu = k J,
and the barrier row (61d) adds -m to its right-hand side. A strategy is any object with

- ``name``: its registry name;
- ``margin(psi, nu, c) -> (value, binding_index)``: the bound m for the row c (3,) and the
  index of the binding estimate (-1 when there is none);
- ``kernel_estimates``: a (P, 2) array of NED current estimates whose margin is
  min_i c phi_i with phi_i of (27) (the compiled fast path evaluates it inline), or ``None``
  when the fast path must call ``margin`` instead;
- optionally ``kernel_full_params``: the packed arrays of the "full" bound
  (:class:`safety_filter.mismatch.FullMismatchBound`), which the compiled kernels evaluate
  with the same ``margin_kernel`` instead of calling ``margin`` from Python;
- optionally ``kernel_term``: a record (NamedTuple) for which the term's module has
  compiled :func:`term_margin`; the compiled barrier rows subtract that margin, no Python
  call per row;
- optionally ``margin_needs_radius = True``: the bound depends on the row's obstacle, and
  ``margin`` takes its radius (m) as the keyword ``radius`` (the "full" bound's sampled-data
  term, (S6) of ``docs/robust_barrier.md``); :func:`safety_filter.qp.apply_python_margins`
  passes it.

Built in: ``"paper"`` (:class:`PaperEstimates`, the P estimates (32)-(33) and maps (27)) and
``"none"`` (:class:`NoRobust`, phi_i = 0). Further strategies register a factory with
:func:`register_robust`; a module ``safety_filter.mismatch`` is imported on first demand of
an unknown name, so a strategy defined there registers itself.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numba import njit, types
from numba.extending import overload

from asv_gym.params import ThrusterParams, VesselParams
from safety_filter.errors import ParameterError
from safety_filter.params import RobustParams

__all__ = [
    "DesignMatrices",
    "NoRobust",
    "PaperEstimates",
    "RobustTerm",
    "current_estimates",
    "estimate_maps",
    "estimates_margin",
    "estimates_margin_row",
    "kernel_term",
    "make_robust",
    "register_robust",
    "robust_names",
    "term_margin",
]


@runtime_checkable
class RobustTerm(Protocol):
    """A strategy for the robust term of (61d) (see the module docstring)."""

    name: str
    kernel_estimates: np.ndarray | None

    def margin(self, psi: float, nu: np.ndarray, c: np.ndarray) -> tuple[float, int]:
        """(m, i): m <= c vartheta for the row c = dh/dnu, and the binding index i."""
        ...


RobustFactory = Callable[[VesselParams, RobustParams, ThrusterParams | None, float], RobustTerm]
_REGISTRY: dict[str, RobustFactory] = {}
_PLUGINS = ("safety_filter.mismatch",)


def register_robust(name: str, factory: RobustFactory) -> None:
    """Register ``factory(vessel, params, thrusters, T) -> RobustTerm`` under ``name``.

    ``thrusters`` (may be None) and the sample time ``T`` (s) are context a strategy may
    use; a later registration under the same name replaces the earlier one.
    """
    if not isinstance(name, str) or not name:
        raise ParameterError(f"robust name must be a non-empty string, got {name!r}")
    _REGISTRY[name] = factory


def _load_plugins() -> None:
    """Import the modules that register the built-in strategies beyond this module's."""
    for mod in _PLUGINS:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


def robust_names() -> list[str]:
    """The registered strategy names (the built-in plugins included)."""
    _load_plugins()
    return sorted(_REGISTRY)


def make_robust(
    params: RobustParams | str,
    vessel: VesselParams,
    thrusters: ThrusterParams | None = None,
    T: float = 0.01,
) -> RobustTerm:
    """The strategy ``params.name`` built for ``vessel`` (a bare name uses default params)."""
    if isinstance(params, str):
        params = RobustParams(name=params)
    if params.name not in _REGISTRY:
        _load_plugins()
    try:
        factory = _REGISTRY[params.name]
    except KeyError:
        raise ParameterError(
            f"unknown robust term {params.name!r}; expected one of {robust_names()}"
        ) from None
    return factory(vessel, params, thrusters, T)


def current_estimates(P: int, U_c_hat: float, beta_c_hat: float) -> np.ndarray:
    """(P, 2) NED estimates V_c_hat_i = U_c_hat (cos, sin)(beta_c_hat + (i-1) 2 pi / P) (32)."""
    beta = beta_c_hat + np.arange(P) * (2.0 * math.pi / P)
    return np.ascontiguousarray(U_c_hat * np.column_stack([np.cos(beta), np.sin(beta)]))


@njit(cache=True)
def estimate_maps(
    psi: float, nu: np.ndarray, V_hat: np.ndarray, M: np.ndarray, M_inv: np.ndarray,
    D_l: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """(P, 3) rows phi_i of (27) for the NED estimates V_hat (P, 2).

    phi_i = R_dot^T V_c_hat_i + M^-1 (C(nu) nu_c_hat - C_bar(nu_c_hat) nu_r_hat + D_l nu_c_hat)
    with nu_c_hat = R^T V_c_hat_i (33), nu_r_hat = nu - nu_c_hat, C_bar(w) = -C(w),
    R_dot^T V_c = (r v_c, -r u_c, 0).
    """
    n = V_hat.shape[0]
    out = np.empty((n, 3))
    c, s = math.cos(psi), math.sin(psi)
    m11, m22, m23 = M[0, 0], M[1, 1], M[1, 2]
    u, v, r = nu[0], nu[1], nu[2]
    c13n, c23n = -m22 * v - m23 * r, m11 * u  # C(nu)
    for i in range(n):
        uc = c * V_hat[i, 0] + s * V_hat[i, 1]
        vc = -s * V_hat[i, 0] + c * V_hat[i, 1]
        ur, vr, rr = u - uc, v - vc, r
        c13c, c23c = -m22 * vc, m11 * uc  # C(nu_c_hat), r_c = 0
        # C(nu) nu_c_hat + C(nu_c_hat) nu_r_hat + D_l nu_c_hat; C(nu) nu_c_hat = (0, 0, .)
        f0 = c13c * rr + D_l[0, 0] * uc + D_l[0, 1] * vc
        f1 = c23c * rr + D_l[1, 0] * uc + D_l[1, 1] * vc
        f2 = -c13n * uc - c23n * vc - c13c * ur - c23c * vr + D_l[2, 0] * uc + D_l[2, 1] * vc
        for j in range(3):
            out[i, j] = M_inv[j, 0] * f0 + M_inv[j, 1] * f1 + M_inv[j, 2] * f2
        out[i, 0] += r * vc
        out[i, 1] -= r * uc
    return out


class DesignMatrices(NamedTuple):
    """The design model's M, M^-1 and D_l (3, 3) as :func:`estimates_margin_row` reads them
    (the filter's constants, :mod:`safety_filter.core`, have the same fields)."""

    M: np.ndarray
    M_inv: np.ndarray
    D_l: np.ndarray


@njit(cache=True)
def estimates_margin_row(
    psi: float, nu: np.ndarray, c: tuple[float, float, float], V_hat: np.ndarray, model
) -> tuple[float, int]:
    """:func:`estimates_margin` for the row c = (c0, c1, c2) without temporaries: the maps
    of :func:`estimate_maps` evaluated one estimate at a time, same operations. ``model``
    has the fields M, M_inv, D_l (:class:`DesignMatrices`)."""
    c0, c1, c2 = c
    M, M_inv, D_l = model.M, model.M_inv, model.D_l
    n = V_hat.shape[0]
    if n == 0:
        return 0.0, -1
    c, s = math.cos(psi), math.sin(psi)
    m11, m22, m23 = M[0, 0], M[1, 1], M[1, 2]
    u, v, r = nu[0], nu[1], nu[2]
    c13n, c23n = -m22 * v - m23 * r, m11 * u  # C(nu)
    best, arg = np.inf, -1
    for i in range(n):
        uc = c * V_hat[i, 0] + s * V_hat[i, 1]
        vc = -s * V_hat[i, 0] + c * V_hat[i, 1]
        ur, vr, rr = u - uc, v - vc, r
        c13c, c23c = -m22 * vc, m11 * uc  # C(nu_c_hat), r_c = 0
        f0 = c13c * rr + D_l[0, 0] * uc + D_l[0, 1] * vc
        f1 = c23c * rr + D_l[1, 0] * uc + D_l[1, 1] * vc
        f2 = -c13n * uc - c23n * vc - c13c * ur - c23c * vr + D_l[2, 0] * uc + D_l[2, 1] * vc
        p0 = M_inv[0, 0] * f0 + M_inv[0, 1] * f1 + M_inv[0, 2] * f2
        p1 = M_inv[1, 0] * f0 + M_inv[1, 1] * f1 + M_inv[1, 2] * f2
        p2 = M_inv[2, 0] * f0 + M_inv[2, 1] * f1 + M_inv[2, 2] * f2
        p0 += r * vc
        p1 -= r * uc
        val = c0 * p0 + c1 * p1 + c2 * p2
        if val < best:
            best, arg = val, i
    return best, arg


def term_margin(term: tuple, psi: float, nu: np.ndarray, c: np.ndarray, radius: float) -> float:
    """The compiled margin (m/s) of a robust term's record ``term`` for the barrier row
    c = dh/dnu of an obstacle of this radius (m) at heading psi (rad) and velocity nu: a
    lower bound of c . vartheta that the row subtracts. Compiled code only: each term adds
    an implementation for its record type with ``numba.extending.overload(term_margin)``
    (``docs/extending.md``); the empty record () is no term (margin 0)."""
    raise NotImplementedError("term_margin is called from compiled code only")


@overload(term_margin, jit_options={"cache": True})
def _no_term_margin(term, psi, nu, c, radius):
    """term_margin of the empty record (): no further robust term."""
    if isinstance(term, types.BaseTuple) and not isinstance(term, types.BaseNamedTuple):
        if len(term) == 0:

            def impl(term, psi, nu, c, radius):
                return 0.0

            return impl
    return None


def kernel_term(robust: object) -> tuple:
    """The record of a robust term with a compiled margin (:func:`term_margin`), or ()."""
    term = getattr(robust, "kernel_term", None)
    return () if term is None else term


@njit(cache=True)
def estimates_margin(
    psi: float, nu: np.ndarray, c: np.ndarray, V_hat: np.ndarray, M: np.ndarray,
    M_inv: np.ndarray, D_l: np.ndarray,
) -> tuple[float, int]:  # fmt: skip
    """(min_i c phi_i, argmin) over the estimates, (61d); (0.0, -1) without estimates."""
    return estimates_margin_row(psi, nu, (c[0], c[1], c[2]), V_hat, DesignMatrices(M, M_inv, D_l))


class PaperEstimates:
    """The paper's robust term: P evenly spaced estimates (32)-(33) and the maps (27)."""

    name = "paper"

    def __init__(self, vessel: VesselParams, params: RobustParams | None = None) -> None:
        params = params if params is not None else RobustParams()
        self.params = params
        self.kernel_estimates = current_estimates(params.P, params.U_c_hat, params.beta_c_hat)
        self._M = np.ascontiguousarray(vessel.M)
        self._M_inv = np.ascontiguousarray(vessel.M_inv)
        self._D_l = np.ascontiguousarray(vessel.D_l)

    def maps(self, psi: float, nu: np.ndarray) -> np.ndarray:
        """(P, 3) phi_i of (27) at (psi, nu)."""
        return estimate_maps(float(psi), np.asarray(nu, dtype=float), self.kernel_estimates,
                             self._M, self._M_inv, self._D_l)  # fmt: skip

    def margin(self, psi: float, nu: np.ndarray, c: np.ndarray) -> tuple[float, int]:
        """(min_i c phi_i, argmin) over the estimates at heading psi (rad) and nu."""
        val, idx = estimates_margin(
            float(psi), np.asarray(nu, dtype=float), np.asarray(c, dtype=float),
            self.kernel_estimates, self._M, self._M_inv, self._D_l,
        )  # fmt: skip
        return float(val), int(idx)


class NoRobust:
    """No robust term, phi_i = 0: the barrier row ignores the current."""

    name = "none"

    def __init__(self, vessel: VesselParams | None = None, params: RobustParams | None = None):
        self.kernel_estimates = np.zeros((0, 2))

    def margin(self, psi: float, nu: np.ndarray, c: np.ndarray) -> tuple[float, int]:
        """(0.0, -1): no margin."""
        return 0.0, -1


register_robust("paper", lambda vessel, params, thrusters, T: PaperEstimates(vessel, params))
register_robust("none", lambda vessel, params, thrusters, T: NoRobust(vessel, params))
