"""The CLF-QP nominal controller: the unified QP without barrier rows (no collision avoidance).

(61a)-(61c), (61e)-(61f) only; it is the nominal controller of the two-stage
"nominal + safety filter" configuration.
"""

from __future__ import annotations

from baselines.clf_cbf_qp import CLFCBFQP

__all__ = ["CLFQP"]


class CLFQP(CLFCBFQP):
    """Integral ES-CLF tracking through the QP, without (61d)."""

    use_barrier = False
