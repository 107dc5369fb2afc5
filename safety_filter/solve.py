"""Solving a built QP: backend call, the infeasibility fallback, and the result record.

The order per sample: if some barrier row cannot be met anywhere inside the actuator box
(``feas < 0``, computed by the kernel in closed form) the solver is skipped and the
max-effort fallback (:mod:`safety_filter.fallback`) is applied. Otherwise the backend
solves; a found solution is applied (clipped to the box against round-off); a failed solve
(several barrier rows jointly infeasible, or a solver failure) is never applied: the
fallback is used when there are barrier rows, otherwise Delta_u = 0 (hold the command).
"""

from __future__ import annotations

import numpy as np

from safety_filter.fallback import max_effort
from safety_filter.solution import STATUS_FALLBACK, QPSolution
from safety_filter.solvers.base import QPBackend

__all__ = ["solve_arrays", "solve_qp"]


def solve_arrays(
    Hq: np.ndarray,
    f: np.ndarray,
    A: np.ndarray,
    bu: np.ndarray,
    bl: np.ndarray,
    feas: np.ndarray,
    n_clf: int,
    backend: QPBackend,
) -> tuple[np.ndarray, np.ndarray, str, bool, bool, float, float]:
    """(Delta_u, x_rest, status, found, fallback, solve_time, violation) for the dense QP.

    ``x_rest`` are the solver's further variables (the CLF slacks), zeros when not found.
    """
    lo, hi = bl[:4], bu[:4]
    n_obs = feas.shape[0]
    rows = A[n_clf:, :4]
    lower = bl[4 + n_clf :]
    n_rest = Hq.shape[0] - 4
    if n_obs and feas.min() < 0.0:
        du = max_effort(rows, lower, lo, hi)
        status, found, fb, dt = STATUS_FALLBACK, False, True, 0.0
        rest = np.zeros(n_rest)
    else:
        res = backend.solve(Hq, f, A, bu, bl)
        dt, status, found = res.solve_time, res.status, res.found
        if found:
            du = np.minimum(np.maximum(res.x[:4], lo), hi)
            rest = res.x[4:].copy()
            fb = False
        else:
            rest = np.zeros(n_rest)
            fb = n_obs > 0
            du = max_effort(rows, lower, lo, hi) if fb else np.clip(0.0, lo, hi)
    violation = float(max(0.0, (lower - rows @ du).max())) if n_obs else 0.0
    return du, rest, status, found, fb, dt, violation


def solve_qp(arrays: tuple, n_clf: int, backend: QPBackend) -> QPSolution:
    """Solve the QP of :func:`safety_filter.qp.unified_arrays` (``n_clf = 2``) or of
    :func:`safety_filter.qp.filter_arrays` (``n_clf = 0``) and return the record."""
    Hq, f, A, bu, bl, h, binding, _, feas = arrays
    du, rest, status, found, fb, dt, viol = solve_arrays(Hq, f, A, bu, bl, feas, n_clf, backend)
    return QPSolution(
        Delta_u=du, slack=rest if n_clf else np.zeros(0), h=h.copy(),
        binding_estimate=binding.copy(), status=status, found=found, fallback=fb,
        solve_time=dt, violation=viol,
    )  # fmt: skip
