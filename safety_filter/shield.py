"""``Shield``: the robust CBF safety filter as a Gymnasium wrapper of an ASVFerry env.

Every ``step`` maps the agent's normalised action to a thruster command, filters it with
:class:`~safety_filter.filter.RobustCBFFilter` at the env's current plant state and steps the
env with the resulting normalised action. Wrap it inside the decision-rate wrapper,
``ActionRepeat(Shield(env), k)``, so a slow agent is still filtered every physics sample.

``info[info_key]`` (default ``"shield"``) reports per step:

- ``nominal_action`` / ``applied_action``: normalised actions (4,) (the nominal is clipped
  to [-1, 1], as the env would);
- ``nominal_command`` / ``applied_command``: (mu1 N, mu2 N, alpha1 rad, alpha2 rad);
- ``intervened`` (bool), ``qp_status`` ("inactive" when no QP was needed, the solver's word,
  "fallback", or "non_finite_state" when the plant state was not finite: the filter then
  fails closed with zero force and the azimuths held, never the nominal command),
  ``solve_time`` (s), ``slack`` (max barrier-row violation at the applied command, m/s;
  > 0 only under the fallback), ``h`` (m, per obstacle),
  ``binding_estimate`` (per obstacle, -1: none), ``fallback`` (bool) and ``counters``
  (steps, interventions, fallbacks, infeasible, solver_failures; reset at every reset).

A non-finite plant state (a lost position fix written into the env, say) never lets the
nominal through. On the compiled DAQP path (the default) the step applies the fail-closed
command above and reports it; on the Python path (another solver, or robust terms without a
compiled margin) :meth:`RobustCBFFilter.filter` raises
:class:`~safety_filter.errors.StateError` before the env is stepped.

The caller's action array is never modified. The wrapper pickles (the native Clarabel
backend drops its solver object and rebuilds it).
"""

from __future__ import annotations

import copy
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from asv_gym.actions import action_to_command, command_to_action
from asv_gym.validate import real_array
from safety_filter.checks import ferry_base, warn_current_above_bound
from safety_filter.errors import CommandError, ParameterError
from safety_filter.filter import RobustCBFFilter
from safety_filter.named import is_invariant, resolve_barrier
from safety_filter.params import CBFParams, RobustParams, ShieldParams
from safety_filter.robust import RobustTerm
from safety_filter.solution import STATUS_INACTIVE
from safety_filter.solve import (
    CODE_BAD_ACTION,
    CODE_FAILED_APPLIED,
    CODE_FALLBACK_APPLIED,
    CODE_INACTIVE,
    CODE_INTERVENED,
    CODE_NON_FINITE_STATE,
    shield_step,
)
from safety_filter.solvers import DEFAULT_SOLVER, QPBackend

__all__ = ["Shield", "ShieldReport", "check_action"]

#: codes of solve.shield_step after which it wrote the applied action itself
_KERNEL_OUT = (CODE_INTERVENED, CODE_FALLBACK_APPLIED, CODE_FAILED_APPLIED, CODE_NON_FINITE_STATE)


class ShieldReport(dict):
    """``info[info_key]``: a plain dict (see the module docstring) with a fast deepcopy.

    stable-baselines3's DummyVecEnv deep-copies every agent step's infos; the generic
    ``copy.deepcopy`` of this dict of small arrays and a counters dict costs about as much
    as the shield's Python per physics step. ``__deepcopy__`` copies numeric arrays and flat
    dicts directly (the same independent copy) and defers anything else to ``deepcopy``.
    """

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any]) -> ShieldReport:
        out = ShieldReport()
        memo[id(self)] = out
        for k, v in self.items():
            t = type(v)
            if t is np.ndarray and v.dtype.kind in "biuf":
                v = v.copy()
            elif t is dict and all(type(x) in _ATOMIC for x in v.values()):
                v = dict(v)
            elif t not in _ATOMIC:
                v = copy.deepcopy(v, memo)
            out[k] = v
        return out


_ATOMIC = (bool, int, float, str, type(None))


def check_action(action: object) -> np.ndarray:
    """The action as a new float64 (4,) array clipped to [-1, 1], else CommandError.

    Only real numbers are actions: strings, bools and complex numbers raise.
    """
    r = real_array(action)
    if r is None:
        raise CommandError(f"action must be 4 real numbers, got {action!r}")
    a = np.array(r, dtype=np.float64)
    if a.shape != (4,):
        raise CommandError(f"action must have shape (4,), got shape {a.shape}: {action!r}")
    if not np.isfinite(a).all():
        raise CommandError(f"action must be finite, got {a.tolist()}")
    np.clip(a, -1.0, 1.0, out=a)
    return a


def _invariant_shield(
    env: gym.Env,
    *,
    barrier: str,
    cbf: CBFParams | None = None,
    robust: RobustParams | RobustTerm | str | None = None,
    params: Any = None,
    solver: str | QPBackend = DEFAULT_SOLVER,
    info_key: str = "shield",
) -> gym.Wrapper:
    """``Shield(env, barrier="invariant", ...)``: the invariant shield over env."""
    from safety_filter.invariant.adapter import check_no_qp_arguments
    from safety_filter.invariant.wrapper import InvariantShield

    ferry_base(env, "Shield")
    check_no_qp_arguments(barrier, cbf, robust, solver)
    return InvariantShield(env, params, info_key=info_key)


class Shield(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Filter every action of an ASVFerry env through the robust CBF-QP (see module doc).

    The barrier is named by ``barrier`` (``"<robust>[+lag]"``,
    :func:`safety_filter.named.barrier_config`), by default ``"full+lag"``
    (:data:`safety_filter.named.DEFAULT_BARRIER`, the strongest of the project), or set by
    ``robust`` and ``cbf`` (custom parameters; not together with ``barrier``), see
    :func:`safety_filter.named.resolve_barrier`. The other arguments are those of
    :class:`~safety_filter.filter.RobustCBFFilter`; the vessel, thrusters, obstacles and
    T = dt come from ``env.unwrapped``, which must be an
    :class:`~asv_gym.env.ASVFerryEnv` (obstacles re-read on reset). The constructor's
    arguments are recorded (Gymnasium's ``RecordConstructorArgs``), so ``env.spec`` names the
    Shield and ``gymnasium.make(env.spec)`` rebuilds the shielded stack.

    At each reset, a current faster than the robust term's bound U_c_hat warns
    :class:`~safety_filter.errors.CurrentBoundWarning`.

    ``Shield(env, barrier="invariant")`` (:data:`safety_filter.named.INVARIANT`) builds the
    invariant shield instead, :class:`safety_filter.invariant.wrapper.InvariantShield`
    (docs/invariance.md); ``params`` may then be an
    :class:`~safety_filter.invariant.params.InvariantParams`, and ``robust``, ``cbf`` and
    ``solver`` do not apply (giving them is a ParameterError).
    """

    def __new__(cls, *args: Any, **kwargs: Any) -> Any:
        if cls is Shield and is_invariant(kwargs.get("barrier")):
            return _invariant_shield(*args, **kwargs)
        return super().__new__(cls)

    def __init__(
        self,
        env: gym.Env,
        *,
        barrier: str | None = None,
        cbf: CBFParams | None = None,
        robust: RobustParams | RobustTerm | str | None = None,
        params: ShieldParams | None = None,
        solver: str | QPBackend = DEFAULT_SOLVER,
        info_key: str = "shield",
    ) -> None:
        base = ferry_base(env, "Shield")
        if not isinstance(info_key, str):
            raise ParameterError(f"info_key must be a string, got {info_key!r}")
        gym.utils.RecordConstructorArgs.__init__(
            self, barrier=barrier, cbf=cbf, robust=robust, params=params, solver=solver,
            info_key=info_key,
        )  # fmt: skip
        robust, cbf = resolve_barrier(barrier, robust, cbf)
        super().__init__(env)
        self._kwargs = {"cbf": cbf, "robust": robust, "params": params, "solver": solver}
        self.info_key = info_key
        self._base = base  # env.unwrapped, cached: the per-step lookup walks every wrapper
        self._build(base)

    def _build(self, base: Any) -> None:
        self._vessel, self._thrusters, self._dt = base.vessel, base.thruster_params, base.dt
        self.filter = RobustCBFFilter(
            base.vessel, base.thruster_params, base.obstacles, T=base.dt, **self._kwargs
        )
        self._thr = np.ascontiguousarray(base.thruster_params.array())
        self._act = np.empty(4)  # shield_step's applied-action output (scratch, see step)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        base = self._base = self.env.unwrapped
        if (base.vessel, base.thruster_params, base.dt) != (
            self._vessel, self._thrusters, self._dt,
        ):  # fmt: skip
            self._build(base)
        self.filter.set_obstacles(base.obstacles)
        self.filter.reset_counters()
        warn_current_above_bound(base.scenario.U_c, self.filter.robust)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        return self.substep(action, True)

    def substep(
        self, action: Any, last: bool
    ) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """``step`` under the substep protocol of :class:`asv_gym.wrappers.ActionRepeat`.

        With ``last`` False, on a step that neither terminates nor truncates and where the
        QP was inactive (no intervention), the report is only ``{"intervened": False, "h":
        h}`` with ``h`` a view of the filter's buffer, valid until the next step: for a
        wrapper that consumes it at once (:class:`train.wrappers.SafetyInfo`); any other
        step gets the full report of the module docstring.
        """
        f = self.filter
        core = f._core  # f.core without the property's call (the per-step path)
        if core is None or f._python_margin:
            return self._step_python(action)
        # compiled: check, clip, map, filter, book and map back in one call (shield_step)
        if type(action) is np.ndarray and action.shape == (4,) and action.dtype.char in "fd":
            src = action  # only read (float32 is widened exactly, as by check_action)
        else:
            src = check_action(action)  # the errors of check_action; a fresh copy
        # a and nominal are reported (fresh arrays of this step); the kernel writes the
        # mapped-back applied action into the scratch self._act, copied when it is reported
        a, nominal = np.empty(4), np.empty(4)
        act = self._act
        code = shield_step(core, src, self._base.s, a, nominal, act)
        if code == CODE_INACTIVE:
            f.note_inactive()
            obs, reward, terminated, truncated, info = self.env.step(a)
            if not (last or terminated or truncated):
                info[self.info_key] = {"intervened": False, "h": f.buf.h}
                return obs, reward, terminated, truncated, info
            info[self.info_key] = self._inactive_report(a, nominal)
            return obs, reward, terminated, truncated, info
        return self.finish_substep(action, code, a, nominal, act)

    def _inactive_report(self, a: np.ndarray, nominal: np.ndarray) -> ShieldReport:
        """The full report of a step whose QP was inactive (a, nominal: this step's arrays).

        Reads the filter's buffers and counters after the step's bookkeeping.
        """
        f = self.filter
        b = f.buf
        return ShieldReport({
            "nominal_command": nominal,
            "applied_command": nominal.copy(),
            "intervened": False,
            "qp_status": STATUS_INACTIVE,
            "solve_time": 0.0,
            "slack": 0.0,
            "h": b.h.copy(),
            "binding_estimate": b.binding.copy(),
            "fallback": False,
            "counters": f.counters,
            "nominal_action": a,
            "applied_action": a.copy(),
        })  # fmt: skip

    def substep_report(
        self, code: int, a: np.ndarray, nominal: np.ndarray, applied: np.ndarray, act: np.ndarray
    ) -> ShieldReport:
        """The full report of a substep that a compiled loop ran to its end without Python:
        its QP inactive (CODE_INACTIVE), or the kernel applied a command (``applied``, with
        the mapped-back action ``act``, copied). a, nominal as for :meth:`finish_substep`."""
        if code == CODE_INACTIVE:
            return self._inactive_report(a, nominal)
        return self._report(act.copy(), a, nominal, applied, True)

    def finish_substep(
        self, action: Any, code: int, a: np.ndarray, nominal: np.ndarray, act: np.ndarray
    ) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """The rest of a substep whose :func:`~safety_filter.solve.shield_step` on
        ``filter.core`` returned another code than CODE_INACTIVE: the filter's state, the env
        step and the full report (a, nominal: the substep's clipped action and nominal
        command, written by shield_step; ``act``: its mapped-back applied action, valid when
        the kernel wrote one; a scratch, copied when reported)."""
        f = self.filter
        if code == CODE_BAD_ACTION:
            check_action(action)  # raises
        applied = f.note(self._base.s, nominal, code)
        intervened = f.intervened
        if not intervened:
            act = a
        elif code in _KERNEL_OUT:
            act = act.copy()  # the scratch: reported and passed on, so a fresh copy
        else:  # the fallback LP ran in Python
            act = command_to_action(applied[0:2], applied[2:4], self._thr)
        return self._finish(act, a, nominal, applied, intervened)

    def _step_python(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        f = self.filter
        a = check_action(action)
        mu, alpha = action_to_command(a, self._thr)
        nominal = np.empty(4)
        nominal[0:2], nominal[2:4] = mu, alpha
        applied = f.filter(self._base.s, nominal)
        intervened = f.intervened
        act = command_to_action(applied[0:2], applied[2:4], self._thr) if intervened else a
        return self._finish(act, a, nominal, applied, intervened)

    def _finish(
        self, act: np.ndarray, a: np.ndarray, nominal: np.ndarray, applied: np.ndarray,
        intervened: bool,
    ) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:  # fmt: skip
        obs, reward, terminated, truncated, info = self.env.step(act)
        info[self.info_key] = self._report(act, a, nominal, applied, intervened)
        return obs, reward, terminated, truncated, info

    def _report(
        self, act: np.ndarray, a: np.ndarray, nominal: np.ndarray, applied: np.ndarray,
        intervened: bool,
    ) -> ShieldReport:  # fmt: skip
        """The report of RobustCBFFilter.info, built without its defensive copies: nominal,
        a and a corrected applied/act are fresh arrays of this step."""
        f = self.filter
        return ShieldReport(
            {
                "nominal_command": nominal,
                "applied_command": applied if intervened else nominal.copy(),
                "intervened": intervened,
                "qp_status": f.status,
                "solve_time": f.solve_time,
                "slack": f.violation,
                "h": f.buf.h.copy(),
                "binding_estimate": f.buf.binding.copy(),
                "fallback": f.fallback,
                "counters": f.counters,
                "nominal_action": a,
                "applied_action": act if intervened else a.copy(),
            }
        )
