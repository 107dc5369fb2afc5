"""QP solver backends, chosen by name.

- ``"daqp"`` (default): native DAQP, the hot path (see :mod:`.daqp_backend`);
- ``"clarabel"``: native Clarabel with solver reuse, the reference (:mod:`.clarabel_backend`);
- ``"qpsolvers:<name>"`` or any other installed qpsolvers name: through qpsolvers.
"""

from __future__ import annotations

import qpsolvers

from safety_filter.errors import SolverError
from safety_filter.solvers.base import INF, BackendResult, QPBackend
from safety_filter.solvers.clarabel_backend import ClarabelBackend
from safety_filter.solvers.daqp_backend import DaqpBackend
from safety_filter.solvers.qpsolvers_backend import QpsolversBackend, to_problem

__all__ = [
    "DEFAULT_SOLVER",
    "INF",
    "BackendResult",
    "ClarabelBackend",
    "DaqpBackend",
    "QPBackend",
    "QpsolversBackend",
    "make_backend",
    "to_problem",
]

DEFAULT_SOLVER = "daqp"


def make_backend(name: str | QPBackend) -> QPBackend:
    """The backend called ``name`` (a backend object is returned as is)."""
    if not isinstance(name, str):
        if isinstance(name, QPBackend):
            return name
        raise SolverError(f"solver must be a name or a QPBackend, got {name!r}")
    if name == "daqp":
        return DaqpBackend()
    if name == "clarabel":
        return ClarabelBackend()
    if name.startswith("qpsolvers:"):
        return QpsolversBackend(name.split(":", 1)[1])
    if name in qpsolvers.available_solvers:
        return QpsolversBackend(name)
    raise SolverError(
        f"unknown solver {name!r}; expected 'daqp', 'clarabel', 'qpsolvers:<name>' or one of "
        f"{sorted(qpsolvers.available_solvers)}"
    )
