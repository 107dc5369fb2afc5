"""A nominal-layer remedy for the shield's deadlock: detour the reference around an obstacle.

:class:`DetourPolicy` wraps any :class:`baselines.plant_policy.PlantPolicy` (e.g.
:class:`baselines.dp_allocation.DPAllocation`) and changes only the reference eta_d it
passes on, never the command (the shield stays the only safety layer). The geometry (when
an obstacle blocks the path, which side, the carrot reference) is
:func:`asv_gym.detour.detour_reference`, documented there; the residual action layer's
detour base law (:class:`asv_gym.residual.ResidualActions` with ``detour=True``) uses the
same function.

The wrapper reads obstacles as the inner policy does (re-read from the bound env on a reset);
``active_steps`` counts the calls with a detour.
"""

from __future__ import annotations

import numpy as np

from asv_gym.detour import Detour, DetourParams, detour_reference
from baselines.plant_policy import PlantPolicy
from safety_filter.errors import ParameterError

__all__ = ["DetourParams", "DetourPolicy", "detour_reference"]


class DetourPolicy(PlantPolicy):
    """``inner`` (a bound :class:`PlantPolicy`) tracking the detoured reference of
    :func:`asv_gym.detour.detour_reference`; SB3's ``predict`` seam as every plant policy."""

    def __init__(self, inner: PlantPolicy, params: DetourParams | None = None) -> None:
        if not isinstance(inner, PlantPolicy):
            raise ParameterError(f"inner must be a PlantPolicy, got {inner!r}")
        if params is not None and not isinstance(params, DetourParams):
            raise ParameterError(f"params must be DetourParams or None, got {params!r}")
        super().__init__(
            inner.env, vessel=inner.vessel, thrusters=inner.thrusters,
            obstacles=inner.obstacles, T=inner.T,
        )  # fmt: skip
        self.inner = inner
        self._detour = Detour(params)
        self.params = self._detour.params
        self._reset()

    @property
    def active(self) -> int:
        return self._detour.active

    @property
    def side(self) -> float:
        return self._detour.side

    @property
    def active_steps(self) -> int:
        return self._detour.active_steps

    def _reset(self) -> None:
        self._detour.reset()
        self.inner.reset()

    def _command(self, s: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
        return self.inner.command(s, self._detour(s, eta_d, self.obstacles), self._t_last)
