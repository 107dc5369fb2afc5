"""Native DAQP (dual active-set, dense): the default backend of the hot path.

Measured on this QP (4-6 variables, 1-4 rows): 4-8 us per solve through the Python API,
no failures on thousands of closed-loop instances, exact active-set solutions.
"""

from __future__ import annotations

import time

import daqp
import numpy as np

from safety_filter.solvers.base import STATUS_INFEASIBLE, STATUS_OPTIMAL, BackendResult

__all__ = ["DaqpBackend", "exitflag_status"]

_EXITFLAGS = {
    1: STATUS_OPTIMAL,
    2: "soft_optimal",
    -1: STATUS_INFEASIBLE,
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration_limit",
    -5: "nonconvex",
    -6: "overdetermined_initial_active_set",
}


def exitflag_status(exitflag: int) -> str:
    """The status word of a DAQP exitflag ("optimal", "infeasible", ... or the number)."""
    word = _EXITFLAGS.get(exitflag)
    return word if word is not None else str(exitflag)


class DaqpBackend:
    """``daqp.solve`` called directly on the dense arrays (no copies, no conversions)."""

    name = "daqp"

    def __init__(self, primal_tol: float = 1e-6) -> None:
        self.primal_tol = float(primal_tol)  # feasibility tolerance in the rows' own units
        self._sense: np.ndarray = np.zeros(0, dtype=np.int32)

    def solve(
        self, Hq: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray
    ) -> BackendResult:
        if self._sense.shape[0] != bu.shape[0]:
            self._sense = np.zeros(bu.shape[0], dtype=np.int32)
        t0 = time.perf_counter()
        x, _, exitflag, _ = daqp.solve(Hq, f, A, bu, bl, self._sense, primal_tol=self.primal_tol)
        dt = time.perf_counter() - t0
        found = exitflag == 1 or exitflag == 2
        return BackendResult(x if found else None, found, exitflag_status(exitflag), dt)
