"""``ShieldedPolicy``: the robust CBF safety filter around any policy with SB3's ``predict``.

``predict(obs, state, episode_start, deterministic)`` asks the wrapped policy for its
normalised action, filters the corresponding thruster command with
:class:`~safety_filter.filter.RobustCBFFilter` at the bound env's current plant state and
returns the safe normalised action (same shape as the policy's: (4,) or (1, 4)). The report
of the last call is :attr:`ShieldedPolicy.last_info` (keys as in
:class:`safety_filter.shield.Shield`). The filter acts once per ``predict``: with a slow
decision rate (``ActionRepeat``) prefer :class:`~safety_filter.shield.Shield`, which filters
every physics sample. Obstacles are re-read and counters reset on ``episode_start`` or when
the env's time goes back (then a current faster than the robust term's bound U_c_hat warns
:class:`~safety_filter.errors.CurrentBoundWarning`).

The barrier is named as for :class:`~safety_filter.shield.Shield`: ``barrier="full+lag"``
(the default, :data:`safety_filter.named.DEFAULT_BARRIER`) or ``robust=`` / ``cbf=``. The
name ``barrier="invariant"`` builds the invariant shield
(:class:`safety_filter.invariant.adapter.InvariantCommandFilter`, docs/invariance.md;
``params`` an :class:`~safety_filter.invariant.params.InvariantParams` or None): it filters
every physics sample, so the env must step one sample per ``predict`` (an ``ActionRepeat``
with repeat > 1 is a ParameterError). The policy's ``predict`` must return ``(action,
state)`` (a bare array raises :class:`~safety_filter.errors.PolicyError`); ``env`` must wrap
an :class:`~asv_gym.env.ASVFerryEnv` (else :class:`~safety_filter.errors.ParameterError`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from asv_gym.actions import action_to_command, command_to_action
from safety_filter.checks import check_prediction, ferry_base, warn_current_above_bound
from safety_filter.errors import CommandError, ParameterError
from safety_filter.filter import RobustCBFFilter
from safety_filter.named import is_invariant, resolve_barrier
from safety_filter.params import CBFParams, RobustParams, ShieldParams
from safety_filter.robust import RobustTerm
from safety_filter.shield import check_action
from safety_filter.solvers import DEFAULT_SOLVER, QPBackend

__all__ = ["ShieldedPolicy"]


class ShieldedPolicy:
    """Wrap ``policy`` (anything with ``predict``) bound to ``env`` (any ASVFerry wrapper)."""

    def __init__(
        self,
        policy: Any,
        env: Any,
        *,
        barrier: str | None = None,
        cbf: CBFParams | None = None,
        robust: RobustParams | RobustTerm | str | None = None,
        params: ShieldParams | None = None,
        solver: str | QPBackend = DEFAULT_SOLVER,
    ) -> None:
        if not callable(getattr(policy, "predict", None)):
            raise ParameterError(f"policy must have a predict method, got {policy!r}")
        base = ferry_base(env, "ShieldedPolicy")
        self.policy = policy
        self.env = env
        if is_invariant(barrier):
            self.filter = _invariant_filter(base, env, barrier, cbf, robust, params, solver)
        else:
            robust, cbf = resolve_barrier(barrier, robust, cbf)
            self.filter = RobustCBFFilter(
                base.vessel, base.thruster_params, base.obstacles, T=base.dt, cbf=cbf,
                robust=robust, params=params, solver=solver,
            )  # fmt: skip
        self._thr = np.ascontiguousarray(base.thruster_params.array())
        self._t_last = -np.inf
        self.last_info: dict[str, Any] = {}

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        base = self.env.unwrapped
        t = float(base.t)
        new_episode = (episode_start is not None and bool(np.any(episode_start))) or (
            t < self._t_last
        )
        if new_episode:
            self.filter.set_obstacles(base.obstacles)
            self.filter.reset_counters()
        if new_episode or self._t_last == -np.inf:
            warn_current_above_bound(base.scenario.U_c, self.filter.robust)
        self._t_last = t
        out = self.policy.predict(observation, state, episode_start, deterministic)
        action, state = check_prediction(out, self.policy)
        raw = np.asarray(action)
        batched = raw.ndim == 2
        if batched and raw.shape[0] != 1:
            raise CommandError(f"ShieldedPolicy filters one env, got actions of shape {raw.shape}")
        a = check_action(raw[0] if batched else raw)
        mu, alpha = action_to_command(a, self._thr)
        nominal = np.empty(4)
        nominal[0:2], nominal[2:4] = mu, alpha
        applied = self.filter.filter(base.s, nominal)
        act = (
            command_to_action(applied[0:2], applied[2:4], self._thr)
            if self.filter.intervened
            else a
        )
        rep = self.filter.info(nominal, applied)
        rep["nominal_action"] = a
        rep["applied_action"] = np.array(act)
        self.last_info = rep
        out = act.astype(raw.dtype if raw.dtype.kind == "f" else np.float64)
        return (out[None, :] if batched else out), state


def _invariant_filter(
    base: Any, env: Any, barrier: str, cbf: Any, robust: Any, params: Any, solver: Any
) -> Any:
    """The invariant shield's per-sample filter for ``barrier="invariant"``."""
    from safety_filter.invariant.adapter import (
        InvariantCommandFilter,
        check_no_qp_arguments,
        check_one_sample_per_call,
    )

    check_no_qp_arguments(barrier, cbf, robust, solver)
    check_one_sample_per_call(env, "ShieldedPolicy")
    return InvariantCommandFilter(base, params)
