"""Any solver of :mod:`qpsolvers` by name, through a :class:`qpsolvers.Problem`.

Slower than the native backends (the conversion alone costs ~0.5-1 ms per solve) but it
reaches every installed solver; use it for cross-checks, not on the hot path.
"""

from __future__ import annotations

import time

import numpy as np
import qpsolvers
import scipy.sparse as sp

from safety_filter.errors import SolverError
from safety_filter.solvers.base import INF, STATUS_OPTIMAL, BackendResult

__all__ = ["QpsolversBackend", "to_problem"]


def to_problem(
    Hq: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray,
    sparse: bool = False,
) -> qpsolvers.Problem:  # fmt: skip
    """The QP as a :class:`qpsolvers.Problem` (G x <= h rows, lb <= x <= ub, inf if free)."""
    n = Hq.shape[0]
    nb = bu.shape[0] - A.shape[0]
    lb = np.full(n, -np.inf)
    ub = np.full(n, np.inf)
    lb[:nb] = np.where(bl[:nb] > -INF, bl[:nb], -np.inf)
    ub[:nb] = np.where(bu[:nb] < INF, bu[:nb], np.inf)
    rows, rhs = [], []
    for r in range(A.shape[0]):
        if bu[nb + r] < INF:
            rows.append(A[r])
            rhs.append(bu[nb + r])
        if bl[nb + r] > -INF:
            rows.append(-A[r])
            rhs.append(-bl[nb + r])
    G = np.array(rows, dtype=float).reshape(-1, n) if rows else None
    h = np.array(rhs, dtype=float) if rows else None
    P = np.array(Hq, dtype=float)
    if sparse:
        P = sp.csc_matrix(P)
        G = sp.csc_matrix(G) if G is not None else None
    return qpsolvers.Problem(P, np.array(f, dtype=float), G, h, None, None, lb, ub)


class QpsolversBackend:
    """``qpsolvers.solve_problem(problem, solver=name, **settings)``."""

    def __init__(self, solver: str, **settings: float) -> None:
        if solver not in qpsolvers.available_solvers:
            raise SolverError(
                f"qpsolvers backend {solver!r} is not installed; available: "
                f"{sorted(qpsolvers.available_solvers)}"
            )
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.settings = settings
        self._sparse = solver in qpsolvers.sparse_solvers

    def solve(
        self, Hq: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray
    ) -> BackendResult:
        t0 = time.perf_counter()
        problem = to_problem(Hq, f, A, bu, bl, sparse=self._sparse)
        sol = qpsolvers.solve_problem(problem, solver=self.solver, **self.settings)
        dt = time.perf_counter() - t0
        if sol.found and sol.x is not None and np.all(np.isfinite(sol.x)):
            return BackendResult(np.asarray(sol.x, dtype=float), True, STATUS_OPTIMAL, dt)
        return BackendResult(None, False, "not_found", dt)
