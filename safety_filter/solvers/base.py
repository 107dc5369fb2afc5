"""The QP solver seam: every backend solves DAQP's dense form of the filter/controller QP.

    minimise 1/2 x^T Hq x + f^T x
    s.t.     bl[:nb] <= x[:nb] <= bu[:nb]          (simple bounds, nb = len(bu) - rows(A))
             bl[nb:] <= A x <= bu[nb:]             (general rows)

Entries with |value| >= INF (1e30) are infinite. ``solve`` returns a :class:`BackendResult`;
``x`` is only meaningful when ``found`` is true (a failed solve must never be applied).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = ["INF", "STATUS_INFEASIBLE", "STATUS_OPTIMAL", "BackendResult", "QPBackend"]

INF = 1e30
STATUS_OPTIMAL = "optimal"
STATUS_INFEASIBLE = "infeasible"


class BackendResult(NamedTuple):
    """x (n,) or None, found, status ("optimal", "infeasible" or the solver's word), s."""

    x: np.ndarray | None
    found: bool
    status: str
    solve_time: float  # s, wall time of the solver call


@runtime_checkable
class QPBackend(Protocol):
    """A QP solver backend (see the module docstring for the problem form)."""

    name: str

    def solve(
        self, Hq: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray
    ) -> BackendResult: ...
