"""The closed loop of a model-based controller, many physics steps in one compiled call.

A model-based controller decides every physics step; stepped from Python, each step crosses
:meth:`~baselines.plant_policy.PlantPolicy.predict`, the controller's sample, the action
map, [the :class:`~safety_filter.shield.Shield`] and the env's ``step``, each around one
compiled kernel. :class:`ClosedLoop` runs those steps in one numba loop
(:func:`loop_steps`) that calls, per step, the same compiled functions the Python path calls:

- the controller's sample (:func:`controller_sample`, by the type of its record): for the
  CLF-(CBF-)QP (:class:`ClfSample`, :func:`clf_sample`) the unified QP (61)
  (:func:`safety_filter.solve.unified_step`), its booking
  (:func:`safety_filter.solve.unified_book`), the command and the integral states (43)
  (:func:`baselines.clf_cbf_qp.advance_command`); for the DP PID and allocation
  (:class:`DpSample`) :func:`baselines.dp_allocation.dp_command`; then the action map
  (:func:`asv_gym.actions.command_to_action_into`);
- the shield's step, if any, and the env's physics step with its row of the record
  (:func:`safety_filter.repeat.shield_substep`, :func:`safety_filter.repeat.plain_substep`:
  the bodies of the fused decision loop, :func:`safety_filter.step_log.log_step`), the
  recorded solve time being the controller's plus the shield's when it intervened, as
  :class:`benchmarks.runner.Recorder` sums them.

Any outcome the loop cannot finish, it hands back to Python at that step, which is then
finished exactly as the step-by-step path would, and the loop resumes:

- the controller's QP without a solution whose fallback linear program is too large for the
  kernel (CODE_FALLBACK, CODE_FAILED): the sample was built and solved in the loop and is
  finished by :meth:`~safety_filter.unified_qp.UnifiedQP.finish_step`; a non-finite plant
  state: the whole step runs in Python (``predict`` raises the controller's StateError);
- a shield outcome the fused loop hands back (:func:`safety_filter.repeat.shield_substep`'s
  STOP_SHIELD): finished by :meth:`~safety_filter.shield.Shield.finish_substep`.

A loop that cannot run at all (:meth:`ClosedLoop.ready`: a controller or shield without the
compiled DAQP core, or with robust margins added in Python) runs every step in Python; the
record is the same either way.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from asv_gym.actions import command_to_action, command_to_action_into
from asv_gym.env import ASVFerryEnv
from asv_gym.residual import TrackingRecord
from baselines.clf_cbf_qp import CLFCBFQP, IntegralLaw, advance_command
from baselines.dp_allocation import DPAllocation, dp_command
from baselines.plant_policy import PlantPolicy
from safety_filter.checks import state_vector_ok
from safety_filter.core import FilterCore
from safety_filter.errors import ParameterError
from safety_filter.qp_arrays import AUX_Y, buffer_views
from safety_filter.repeat import (
    STOP_DONE,
    STOP_SHIELD,
    FusedChain,
    RunResult,
    new_tally,
    plain_substep,
    shield_substep,
)
from safety_filter.shield import Shield
from safety_filter.solve import (
    CODE_INACTIVE,
    CODE_NON_FINITE_STATE,
    unified_applied,
    unified_book,
    unified_step,
)
from safety_filter.step_log import StepLog, check_step_log, log_step

__all__ = [
    "STOP_CONTROLLER",
    "ClfSample",
    "ClosedLoop",
    "DpSample",
    "clf_sample",
    "controller_sample",
    "loop_steps",
]

#: stop reason of :func:`loop_steps` beside those of :mod:`safety_filter.repeat`: the
#: controller's sample needs Python (before that step's shield and env step)
STOP_CONTROLLER = 3

# ClfSample.res: the last sample's unified_step result
R_CODE, R_FLAG, R_TIME, R_VIOLATION = 0, 1, 2, 3


class ClfSample(NamedTuple):
    """What the controller's compiled sample reads and writes."""

    core: FilterCore  # the unified QP's records (UnifiedQP.core)
    law: IntegralLaw  # the integral states' update (43)
    z: np.ndarray  # (3,) integral states (m s, m s, rad s), the controller's own (written)
    thr: np.ndarray  # (9,) ThrusterParams.array(), for the action map
    cmd: np.ndarray  # (4,) the sample's command (mu1 N, mu2 N, alpha1 rad, alpha2 rad)
    a: np.ndarray  # (4,) its normalised action (written)
    res: np.ndarray  # (4,) unified_step's code, exitflag, solve time (s), violation (written)


class DpSample(NamedTuple):
    """What the DP PID and allocation's compiled sample reads and writes."""

    law: TrackingRecord  # the PID law's constants (TrackingLaw.record)
    z: np.ndarray  # (3,) its integral state (m s, m s, rad s), the law's own (written)
    B_e_pinv: np.ndarray  # (4, 3) the extended-thrust pseudo-inverse
    thr: np.ndarray  # (9,) ThrusterParams.array()
    tau: np.ndarray  # (3,) the sample's demanded force (N, N, N m) (written)
    cmd: np.ndarray  # (4,) the sample's command (mu1 N, mu2 N, alpha1 rad, alpha2 rad)
    a: np.ndarray  # (4,) its normalised action (written)


@njit(cache=True)
def clf_sample(ctl: ClfSample, s: np.ndarray, eta_d: np.ndarray) -> bool:
    """One sample of the controller at plant state s (13,), reference eta_d (3, 3): the
    unified QP (61) solved and booked, the command and integral states advanced, the action
    mapped (:meth:`CLFCBFQP.predict`'s arithmetic). False when Python must finish it: s is
    not finite (nothing done), or the QP left its fallback to Python (built and solved, the
    result in ``res``, not booked)."""
    if not state_vector_ok(s):
        ctl.res[R_CODE] = CODE_NON_FINITE_STATE
        return False
    core = ctl.core
    code, flag, dt, viol = unified_step(core, s, eta_d, ctl.z, False)
    res = ctl.res
    res[R_CODE], res[R_FLAG], res[R_TIME], res[R_VIOLATION] = code, flag, dt, viol
    if not unified_applied(code):
        return False
    unified_book(core, code, flag)
    n_obs = core.obs.shape[0]
    b = buffer_views(core.w, 6, 2 + n_obs, n_obs)
    advance_command(ctl.law, s, b.du, b.aux[AUX_Y], ctl.z, ctl.cmd)
    command_to_action_into(ctl.cmd, ctl.thr, ctl.a)
    return True


def controller_sample(ctl: tuple, s: np.ndarray, eta_d: np.ndarray) -> tuple[bool, float]:
    """One sample of the controller record ``ctl`` at plant state s, reference eta_d: its
    action into ``ctl.a``; (done, the QP solve time to record, s), done False when Python
    must finish the sample. Compiled code only: an implementation per record type
    (``numba.extending.overload``)."""
    raise NotImplementedError("controller_sample is called from compiled code only")


def _is(ty: types.Type, cls: type) -> bool:
    return isinstance(ty, types.BaseNamedTuple) and ty.instance_class is cls


@overload(controller_sample, jit_options={"cache": True})
def _clf_controller_sample(ctl, s, eta_d):
    """controller_sample of a :class:`ClfSample`: :func:`clf_sample`, DAQP's solve time."""
    if _is(ctl, ClfSample):

        def impl(ctl, s, eta_d):
            return clf_sample(ctl, s, eta_d), ctl.res[R_TIME]

        return impl
    return None


@overload(controller_sample, jit_options={"cache": True})
def _dp_controller_sample(ctl, s, eta_d):
    """controller_sample of a :class:`DpSample`: :meth:`DPAllocation.predict`'s arithmetic
    (no QP: solve time 0); not done at a non-finite s (the controller's StateError)."""
    if _is(ctl, DpSample):

        def impl(ctl, s, eta_d):
            if not state_vector_ok(s):
                return False, 0.0
            dp_command(ctl.law, ctl.z, ctl.B_e_pinv, ctl.thr, s, eta_d, ctl.tau, ctl.cmd)
            command_to_action_into(ctl.cmd, ctl.thr, ctl.a)
            return True, 0.0

        return impl
    return None


@njit(cache=True)
def loop_steps(
    n: int, ctl: ClfSample | DpSample, filt: FilterCore | None, env: Any, io: tuple, sums: tuple,
    log: StepLog | None,
) -> tuple[int, int, int, int]:  # fmt: skip
    """Up to ``n`` closed-loop physics steps of the controller ``ctl`` [under the shield
    ``filt``] on the env ``env`` (an :class:`~asv_gym.core.EnvCore`); see the module
    docstring. ``io`` = the shield's (a, cmd, act) and ``sums`` = (clock, tally, 0.0) as
    for :func:`safety_filter.repeat.shield_decision_logged`; each step is written to
    ``log`` (None: compiled without it). With ``filt`` None (no shield) that branch is
    compiled out.

    Returns (steps, stop, termination code, shield_step's code) of the step that stopped
    the loop (STOP_CONTROLLER, STOP_SHIELD; before its env step) or else of the last step
    run (STOP_DONE: the n steps ran, or the last one terminated or truncated)."""
    clock, tally, _ = sums
    s, eta_d = env.buf.s, env.buf.eta_d
    tc = 0
    code = CODE_INACTIVE
    i = 0
    while i < n:
        done, qp = controller_sample(ctl, s, eta_d)
        if not done:
            return i, STOP_CONTROLLER, tc, code
        if filt is None:
            stop, tc_i, end = plain_substep(ctl.a, env, clock, tally, log, qp)
        else:
            stop, tc_i, code, _, end = shield_substep(ctl.a, filt, env, io, sums, log, qp)
        if stop == STOP_SHIELD:
            return i, stop, tc, code
        tc = tc_i
        if stop != STOP_DONE:
            return i, stop, tc, code
        i += 1
        if end:
            break
    return i, STOP_DONE, tc, code


#: the samples the loop replaces, per controller class: (class, its methods that must not be
#: overridden)
_SAMPLES = (
    (CLFCBFQP, ("_command", "finish_command")),
    (DPAllocation, ("_command",)),
)


class ClosedLoop:
    """A model-based controller's closed loop on its env, run by :func:`loop_steps`.

    ``policy`` is a :class:`~baselines.clf_cbf_qp.CLFCBFQP` (or :class:`~baselines.clf_qp.
    CLFQP`, ...) or a :class:`~baselines.dp_allocation.DPAllocation` that does not override
    the sample, bound to ``shield`` if given (a :class:`~safety_filter.shield.Shield`
    directly around ``base``), else to ``base`` (the :class:`~asv_gym.env.ASVFerryEnv`);
    :attr:`top` is the env it steps. The parts are checked as
    :class:`~safety_filter.repeat.FusedChain` checks its own (a
    :class:`~safety_filter.errors.ParameterError` naming the part).
    """

    def __init__(
        self, policy: CLFCBFQP | DPAllocation, base: ASVFerryEnv, shield: Shield | None = None
    ) -> None:
        kind = next((k for k in _SAMPLES if isinstance(policy, k[0])), None)
        if kind is None:
            raise ParameterError(
                "ClosedLoop: policy must be a CLFCBFQP or a DPAllocation, got "
                f"{type(policy).__name__}"
            )
        t, (cls, methods) = type(policy), kind
        if (any(getattr(t, m) is not getattr(cls, m) for m in methods)
                or t.predict is not PlantPolicy.predict
                or t.command is not PlantPolicy.command):  # fmt: skip
            raise ParameterError(
                f"ClosedLoop: {t.__name__} overrides the sample or predict, which the "
                "compiled loop replaces"
            )
        self.chain = FusedChain(base, shield)  # checks base and shield
        self.top = self.chain.top
        if policy.env is not self.top:
            raise ParameterError(
                f"ClosedLoop: the policy must be bound to {self.top}, got {policy.env}"
            )
        if policy.T != base.dt:
            raise ParameterError(
                f"ClosedLoop: the controller's period T = {policy.T!r} s must be the env's "
                f"dt = {base.dt!r} s (one sample per physics step)"
            )
        self.policy, self.base, self.shield = policy, base, shield
        self._clf = isinstance(policy, CLFCBFQP)
        self._tally = new_tally()  # scratch: the loop's sums are not read

    def ready(self) -> bool:
        """Whether the compiled loop may run the next steps (else they run in Python)."""
        if not self.chain.ready():
            return False
        qp = self.policy.qp if self._clf else None
        return qp is None or (qp.core is not None and not qp.python_margins)

    def _record(self) -> ClfSample | DpSample:
        """The controller's record for a run (over its own state arrays)."""
        pol = self.policy
        cmd, a = np.empty(4), np.empty(4)
        if self._clf:
            return ClfSample(pol.qp.core, pol.law, pol.z, pol.thr, cmd, a, np.zeros(4))
        return DpSample(pol.law.record, pol.law.z, pol.B_e_pinv, pol.thr, np.empty(3), cmd, a)

    def _solve_time(self) -> float:
        """The controller's QP solve time of its last sample (s; 0 without a QP), as the
        step-by-step runner records it."""
        return self.policy.qp.solve_time if self._clf else 0.0

    def run_episode(self, log: StepLog | None = None) -> dict[str, Any]:
        """Run the episode from the env's reset (just done) to its end, as the step-by-step
        loop ``predict`` / ``top.step`` with an episode start at the first step; each step
        written to ``log`` (a :class:`~safety_filter.step_log.StepLog` with its reset row,
        or None). Returns the last step's info (without the shield's report)."""
        base, pol = self.base, self.policy
        if log is not None:
            check_step_log(log, base.obstacles.shape[0])
        pol.reset()  # predict's episode start
        while True:
            if not self.ready():
                done, info = self._python_step(log, None)
            else:
                done, info = self._run(log)
            if done:
                return info

    def _run(self, log: StepLog | None) -> tuple[bool, dict[str, Any]]:
        """One run of the compiled loop and the Python step it stopped at, if any."""
        base, pol, chain = self.base, self.policy, self.chain
        ctl = self._record()
        clock = chain.start_clock()
        sh = self.shield
        sums = (clock, self._tally, 0.0)
        n = base.episode_steps - base.step_count
        if sh is None:
            io = (ctl.a, ctl.a, ctl.a)  # unused
            k, stop, tc, code = loop_steps(n, ctl, None, base.core, io, sums, log)
        else:
            io = chain.shield_io()
            k, stop, tc, code = loop_steps(n, ctl, sh.filter.core, base.core, io, sums, log)
        out = chain.sync(RunResult(k, stop, tc, False, code, 0.0))
        if k:
            pol._t_last = (base.step_count - 1) * base.dt  # the last sample run's t
        if not self._clf:
            if k or stop == STOP_SHIELD:
                pol.tau = ctl.tau  # the last sample's force (DPAllocation._command)
            if stop == STOP_CONTROLLER:  # a non-finite state: predict raises
                return self._python_step(log, None)
            qp_time = 0.0
        else:
            qp = pol.qp
            res = ctl.res
            sample = (int(res[R_CODE]), int(res[R_FLAG]), float(res[R_TIME]),
                      float(res[R_VIOLATION]))  # fmt: skip
            if stop == STOP_CONTROLLER:
                if sample[0] == CODE_NON_FINITE_STATE:
                    return self._python_step(log, None)
                pol._t_last = base.t  # this sample's (PlantPolicy.command)
                cmd = pol.finish_command(base.s, qp.finish_step(*sample))
                return self._python_step(log, command_to_action(cmd[0:2], cmd[2:4], pol.thr))
            # the controller's record of its last sample (booked in the loop)
            qp.finish_step(*sample, booked=True)
            qp_time = sample[2]
        if stop == STOP_SHIELD:
            pol._t_last = base.t
            return self._logged(log, sh.finish_substep(ctl.a, code, *io), qp_time)
        if stop != STOP_DONE:  # STOP_ACTION: cannot happen (the action map is finite)
            raise ParameterError(f"ClosedLoop: the env refused the action {ctl.a.tolist()}")
        _, _, terminated, _, info = base.step_result(tc)
        return terminated or out.truncated, info

    def _python_step(self, log: StepLog | None, action: np.ndarray | None) -> tuple[bool, dict]:
        """One step through Python: the controller's ``predict`` (unless its ``action`` is
        given, its sample done) and ``top.step``, written to ``log``."""
        pol = self.policy
        if action is None:
            action, _ = pol.predict(None, None, None, True)
        return self._logged(log, self.top.step(action), self._solve_time())

    def _logged(self, log: StepLog | None, res: tuple, qp: float) -> tuple[bool, dict]:
        """A step's (obs, reward, terminated, truncated, info) written to ``log`` with the
        controller's solve time ``qp`` (s) plus the shield's of its full report, as
        :class:`benchmarks.runner.Recorder` sums them; (episode over, info)."""
        _, reward, terminated, truncated, info = res
        if log is not None:
            sh = self.shield
            rep = None if sh is None else info.get(sh.info_key)
            if rep is not None and "counters" in rep:
                qp += float(rep["solve_time"])
            base = self.base
            log_step(log, base.core, base.t, float(reward), qp)
        return bool(terminated or truncated), info
