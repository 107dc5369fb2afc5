"""Two-stage control: a nominal controller followed by the robust CBF safety filter.

The raw-array counterpart of ``ShieldedPolicy`` for :func:`baselines.rollout.rollout`:
``command(s, eta_d, t)`` filters the nominal controller's command at the same state.
"""

from __future__ import annotations

import numpy as np

from safety_filter.filter import RobustCBFFilter

__all__ = ["TwoStage"]


class TwoStage:
    """``nominal`` (anything with ``command``) filtered by ``filter``."""

    def __init__(self, nominal: object, filter: RobustCBFFilter) -> None:
        self.nominal = nominal
        self.filter = filter

    @property
    def qp(self) -> RobustCBFFilter:
        """The filter (its ``fallback`` flag is recorded by the rollout)."""
        return self.filter

    def command(self, s: np.ndarray, eta_d: np.ndarray, t: float) -> np.ndarray:
        return self.filter.filter(s, self.nominal.command(s, eta_d, t))
