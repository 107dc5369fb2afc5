"""Model-based controllers with SB3's ``predict`` seam, bound to an env's plant state.

:class:`CLFCBFQP` (the paper's robust CLF-CBF-QP), :class:`NonRobustCLFCBFQP` (phi_i = 0),
:class:`CLFQP` (no barrier, the nominal controller) and :class:`DPAllocation` (PID to tau,
then pseudo-inverse allocation); :func:`rollout` runs any of them on the plant core.
"""

from __future__ import annotations

from baselines.clf_cbf_qp import CLFCBFQP, NonRobustCLFCBFQP
from baselines.clf_qp import CLFQP
from baselines.dp_allocation import DPAllocation
from baselines.plant_policy import PlantPolicy
from baselines.rollout import Trajectory, rollout
from baselines.two_stage import TwoStage

__all__ = [
    "CLFCBFQP",
    "CLFQP",
    "DPAllocation",
    "NonRobustCLFCBFQP",
    "PlantPolicy",
    "Trajectory",
    "TwoStage",
    "rollout",
]
