"""``InvariantShield(env)``: the invariant shield as a Gymnasium wrapper of ``ASVFerry-v0``.

Reads the plant state ``env.unwrapped.s`` (the shield assumes full state knowledge), the
vessel, thrusters, obstacles and ``dt`` of the env, and replaces each action by the shield's
command (:class:`InvariantFilter`). ``info[info_key]`` (default ``"shield"``) reports per
step whether the backup ran (``"backup"``), whether the command differs from the nominal of
the decision it comes from (``"intervened"``: the backup, or a candidate other than the raw
nominal, e.g. the ``refine`` barrier's QP output), whether an accepted nominal command of an
earlier sample was held instead of this sample's (``"held"``), the decision counts, the
shield's wall time (``"solve_time"``, s) and ``"counters"`` (steps, interventions, fallbacks
= backup samples, infeasible = 0; reset at every reset), as
:class:`~safety_filter.shield.Shield` reports.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import gymnasium as gym
import numpy as np

from asv_gym.actions import action_to_command, check_action, command_to_action
from safety_filter.errors import ParameterError
from safety_filter.filter import RobustCBFFilter
from safety_filter.invariant.adapter import refine_qp
from safety_filter.invariant.filter import InvariantFilter
from safety_filter.invariant.params import InvariantParams

__all__ = ["InvariantShield"]

logger = logging.getLogger(__name__)


class InvariantShield(gym.Wrapper):
    """Keep the env's state in the backup-invariant safe set S (docs/invariance.md)."""

    def __init__(
        self, env: gym.Env, params: InvariantParams | None = None, info_key: str = "shield"
    ) -> None:
        if params is not None and not isinstance(params, InvariantParams):
            raise ParameterError(
                f"InvariantShield takes InvariantParams, got {type(params).__name__}"
            )
        if not isinstance(info_key, str):
            raise ParameterError(f"info_key must be a string, got {info_key!r}")
        super().__init__(env)
        self.params = params if params is not None else InvariantParams()
        self.info_key = info_key
        self.filter: InvariantFilter | None = None
        self._qp: RobustCBFFilter | None = None

    def _model(self) -> Any:
        """What the shield models: the env's vessel, thrusters, obstacles and ``dt`` (a
        subclass may model another vessel than the plant's)."""
        return self.env.unwrapped

    def _build(self) -> InvariantFilter:
        """The filter and the ``refine`` barrier's QP, both on :meth:`_model`."""
        u = self._model()
        self._qp = refine_qp(u, self.params)
        return InvariantFilter(u.vessel, u.thruster_params, u.obstacles, self.params, u.dt)

    def _refine(self, nominal: np.ndarray) -> np.ndarray:
        """The nominal filtered by the refine barrier's CBF-QP at the present state."""
        return self._qp.filter(self.env.unwrapped.s, nominal)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.filter = self._build()
        self._counts = {"steps": 0, "interventions": 0, "fallbacks": 0, "infeasible": 0}
        z = self.env.unwrapped.s
        m = self.filter.margin(z)
        info[self.info_key] = {"start_margin": m}
        if m < 0.0:
            logger.warning("start state is outside the safe set S (margin %.3f m)", m)
        return obs, info

    def margin(self, z: np.ndarray | None = None) -> float:
        """Robust margin of S (m) at z, default the env's present state (after reset())."""
        if self.filter is None:
            raise gym.error.ResetNeeded("call reset() before margin()")
        return self.filter.margin(self.env.unwrapped.s if z is None else z)

    def contains(self, z: np.ndarray | None = None) -> bool:
        """True if z (default: the present state) is in the declared safe set S."""
        return self.margin(z) >= 0.0

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.filter is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        u = self.env.unwrapped
        a = check_action(action)
        mu, al = action_to_command(a, self.filter.thr)
        nominal = np.array([mu[0], mu[1], al[0], al[1]])
        t0 = time.perf_counter()
        cmd = self.filter.command(u.s, nominal, self._refine if self._qp is not None else None)
        solve_time = time.perf_counter() - t0
        applied = command_to_action(cmd[:2].copy(), cmd[2:].copy(), self.filter.thr)
        obs, rew, term, trunc, info = self.env.step(applied)
        f = self.filter
        backup = f.in_backup
        intervened = backup or f.modified
        c = self._counts
        c["steps"] += 1
        c["interventions"] += intervened
        c["fallbacks"] += backup
        info[self.info_key] = {
            "backup": backup,
            "intervened": intervened,
            "held": (not intervened) and bool(np.abs(applied - a).max() > 1e-9),
            "refined": (not backup) and f.refined,
            "decisions": f.decisions,
            "rejections": f.rejections,
            "solve_time": solve_time,
            "counters": dict(c),
        }
        return obs, rew, term, trunc, info
