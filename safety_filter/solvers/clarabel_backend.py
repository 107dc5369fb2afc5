"""Native Clarabel (interior point) with solver reuse: the reference backend.

The constraint matrix keeps a fixed dense sparsity pattern, so after the first sample the
solver's data are updated in place (``DefaultSolver.update``) instead of rebuilt; measured
45-90 us per solve on this QP. The pattern is rebuilt when the set of finite bounds changes.
The solver object cannot be pickled; it is dropped by ``__getstate__`` and rebuilt lazily.
"""

from __future__ import annotations

import time

import clarabel
import numpy as np
import scipy.sparse as sp

from safety_filter.solvers.base import INF, STATUS_INFEASIBLE, STATUS_OPTIMAL, BackendResult

__all__ = ["ClarabelBackend", "inequality_form"]

_FOUND = {"Solved": STATUS_OPTIMAL, "AlmostSolved": "almost_solved"}
_INFEASIBLE = {"PrimalInfeasible", "AlmostPrimalInfeasible"}


def inequality_form(
    A: np.ndarray, bu: np.ndarray, bl: np.ndarray
) -> tuple[np.ndarray, np.ndarray, tuple[tuple[int, float], ...]]:
    """(G, h, pattern): every finite side of the bounds and rows as G x <= h.

    ``pattern`` lists (index, sign) per row of G: index into bu/bl, sign +1 for an upper
    side, -1 for a lower side.
    """
    n = A.shape[1]
    nb = bu.shape[0] - A.shape[0]
    rows, rhs, pattern = [], [], []
    for i in range(bu.shape[0]):
        a = np.zeros(n)
        if i < nb:
            a[i] = 1.0
        else:
            a[:] = A[i - nb]
        if bu[i] < INF:
            rows.append(a)
            rhs.append(bu[i])
            pattern.append((i, 1.0))
        if bl[i] > -INF:
            rows.append(-a)
            rhs.append(-bl[i])
            pattern.append((i, -1.0))
    G = np.array(rows).reshape(-1, n)
    return G, np.array(rhs), tuple(pattern)


def _dense_csc(M: np.ndarray) -> sp.csc_matrix:
    """CSC matrix holding every entry of M (explicit zeros kept: a fixed pattern)."""
    r, c = M.shape
    indptr = np.arange(0, r * c + 1, r)
    indices = np.tile(np.arange(r), c)
    return sp.csc_matrix((np.asarray(M.T).ravel().copy(), indices, indptr), shape=M.shape)


def _triu_pattern(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, indptr) of the full upper triangle of an n x n matrix, column-major."""
    cols = np.concatenate([np.full(j + 1, j) for j in range(n)])
    rows = np.concatenate([np.arange(j + 1) for j in range(n)])
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
    return rows, cols, indptr


class ClarabelBackend:
    """Clarabel's native Python API with data updates between samples."""

    name = "clarabel"

    def __init__(self, tol: float = 1e-8, max_iter: int = 100) -> None:
        self.tol = float(tol)  # gap and feasibility tolerances
        self.max_iter = int(max_iter)
        self._solver: clarabel.DefaultSolver | None = None
        self._key: tuple | None = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_solver"] = None
        state["_key"] = None
        return state

    def _settings(self) -> clarabel.DefaultSettings:
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.presolve_enable = False  # required for data updates
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = self.tol
        st.max_iter = self.max_iter
        return st

    def solve(
        self, Hq: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray
    ) -> BackendResult:
        G, h, pattern = inequality_form(A, bu, bl)
        key = (Hq.shape[0], pattern)
        t0 = time.perf_counter()
        n = Hq.shape[0]
        rows, cols, indptr = _triu_pattern(n)
        p_data = np.ascontiguousarray(Hq[rows, cols])
        if self._solver is None or key != self._key:
            P = sp.csc_matrix((p_data, rows, indptr), shape=(n, n))
            self._solver = clarabel.DefaultSolver(
                P, np.asarray(f, dtype=float), _dense_csc(G), h,
                [clarabel.NonnegativeConeT(G.shape[0])], self._settings(),
            )  # fmt: skip
            self._key = key
        else:
            self._solver.update(P=p_data, q=np.asarray(f, dtype=float),
                                A=G.T.ravel().copy(), b=h)  # fmt: skip
        sol = self._solver.solve()
        dt = time.perf_counter() - t0
        word = str(sol.status)
        if word in _FOUND:
            return BackendResult(np.array(sol.x), True, _FOUND[word], dt)
        status = STATUS_INFEASIBLE if word in _INFEASIBLE else word
        return BackendResult(None, False, status, dt)
