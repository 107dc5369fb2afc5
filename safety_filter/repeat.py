"""Fused action repeat: all physics substeps of one agent decision in one compiled call.

Under :class:`asv_gym.wrappers.ActionRepeat`, the training stack
``ActionRepeat(SafetyInfo([Shield](OrderEnforcing(ASVFerryEnv))), k)`` spends most of an agent
step's shield overhead in Python: k calls through every wrapper, each building
info dicts that ActionRepeat discards. :class:`FusedChain` runs those substeps in one numba
loop (:func:`shield_decision`, :func:`plain_decision`) that calls the same compiled kernels the
step-by-step path calls, :func:`safety_filter.solve.shield_step` (the shield) and
:func:`asv_gym.env.advance` (the env's physics step), and does in the loop the per-substep
bookkeeping of the Python layers:

- the env's step counter and episode end (``step_count >= n_steps``, its truncation), the
  reward (0 after a non-finite state);
- ActionRepeat's sums over the decision (reward, cost, min d, collision, substeps);
- :class:`train.wrappers.SafetyInfo`'s episode statistics (steps, collisions, min d, min h).

The filter's counters are booked by ``shield_step`` itself (:func:`safety_filter.solve.book`,
the one place of that rule), and the env's step count by :meth:`ASVFerryEnv.count_steps`.

Every substep is still filtered. The loop handles the substeps on which the shield's QP was
inactive (the projected nominal command met every barrier row), and those on which the
kernel intervened: it solved the QP, or applied the max-effort fallback
(:mod:`safety_filter.fallback`), and mapped the applied command back to an action. On any
other outcome of
``shield_step`` (a fallback linear program too large for the kernel, a bad action, a QP
solved while the nominal was safe) it stops *before* that substep's env step and hands the
kernel's result back, and the caller finishes that substep in Python exactly as
:meth:`safety_filter.shield.Shield.substep` would (:meth:`Shield.finish_substep`), then
resumes the loop.

Optionally the loop records every substep it runs (:attr:`FusedChain.log`, a
:class:`safety_filter.step_log.StepLog`: time, plant state, reference, distances, cost,
reward and the shield's solve time per physics step, for an evaluation that needs them, as
the benchmark's PPO rows do); a substep handed back to Python is written by the same
function (:func:`safety_filter.step_log.log_step`) in :meth:`FusedChain.finish_shield`.
Without a log (training, the vector env) the kernels are compiled without those writes.

The loop stops at the substep that terminates or truncates, as the step-by-step path does;
the returned info of the decision is rebuilt from the env's buffers after the loop
(:meth:`FusedChain.last_info`), with the shield's full report of the last substep.

The stack is declared, not discovered: whoever builds it hands its parts (the base env, the
OrderEnforcing around it, the Shield) to :class:`FusedChain`, which checks at construction
that the loop can run exactly them (else a :class:`~safety_filter.errors.ParameterError`
naming the part), and the chain to :class:`train.wrappers.SafetyInfo`;
:func:`train.decision.make_decision_env` is the public way to get the fused stack, and
:func:`train.envs.make_env` builds the training stack with it. No TimeLimit is part of it:
``ASVFerry-v0`` registers none and ends its episodes itself at the scenario's duration, which
the loop counts (``episode_steps``). A decision the loop cannot run at that moment
(:meth:`FusedChain.ready`: before the first reset, after the episode's end, a filter without
the compiled DAQP core or with Python margins) runs substep by substep, with the same result.
Cached like every kernel (:mod:`asv_gym._numba_cache` keys the cache on the sources
of all kernel modules, so a change to an inlined kernel of another file recompiles these).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import OrderEnforcing
from numba import njit

from asv_gym.core import COLLIDED, D_MIN, REWARD, EnvCore
from asv_gym.env import ASVFerryEnv, advance
from safety_filter.core import INTERVENED, SOLVE_TIME, FilterCore
from safety_filter.errors import ParameterError
from safety_filter.qp_arrays import buffer_views
from safety_filter.shield import Shield
from safety_filter.solve import (
    CODE_FAILED_APPLIED,
    CODE_FALLBACK_APPLIED,
    CODE_INACTIVE,
    CODE_INTERVENED,
    shield_step,
)
from safety_filter.step_log import StepLog, check_step_log, log_step

__all__ = [
    "TALLY_SIZE",
    "FusedChain",
    "RunResult",
    "new_tally",
    "plain_decision",
    "plain_substep",
    "shield_decision",
    "shield_decision_logged",
    "shield_substep",
]

# tally: the running sums the kernels update in place (float64)
#: ActionRepeat's sums over the decision: reward, cost, min d (m), collision (0/1), substeps
T_REWARD, T_COST, T_DMIN, T_COLLISION, T_SUBSTEPS = 0, 1, 2, 3, 4
#: SafetyInfo's episode statistics: steps, collisions, min d (m), min h (m), interventions,
#: penalty
T_STEPS, T_COLLISIONS, T_MIN_D, T_MIN_H, T_INTERVENTIONS, T_PENALTY = 5, 6, 7, 8, 9, 10
TALLY_SIZE = 11

# clock: the env's step count and episode length, and a second limit of the caller's (steps
# run and their maximum; 1 << 62: none, as FusedChain and the vector env run)
C_STEP, C_N_STEPS, C_ELAPSED, C_MAX_STEPS = 0, 1, 2, 3

# stop reasons of the kernels
STOP_DONE = 0  # the n substeps ran, or the last one terminated or truncated
STOP_SHIELD = 1  # shield_step's code needs Python (see shield_decision; before the env step)
STOP_ACTION = 2  # the env refused the action (not finite; nothing changed)


def new_tally() -> np.ndarray:
    """A zero tally with the decision's min d at +inf (the start of ActionRepeat's sums)."""
    t = np.zeros(TALLY_SIZE)
    t[T_DMIN] = math.inf
    return t


@njit(cache=True)
def _gap(applied: np.ndarray, proposed: np.ndarray) -> float:
    """:func:`train.wrappers.action_gap` (the same operations in the same order)."""
    d0 = applied[0] - proposed[0]
    d1 = applied[1] - proposed[1]
    d2 = applied[2] - proposed[2]
    d3 = applied[3] - proposed[3]
    d2 = d2 - 2.0 * math.ceil((d2 - 1.0) / 2.0)
    d3 = d3 - 2.0 * math.ceil((d3 - 1.0) / 2.0)
    return (d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) / 16.0


@njit(cache=True, inline="always")
def _reward(aux: np.ndarray, code: int) -> float:
    """The env's reward of a step with termination ``code`` (ASVFerryEnv.step_result): 0
    after a non-finite state (code 4), else the evaluated one."""
    return 0.0 if code == 4 else aux[REWARD]


@njit(cache=True)
def _account(
    aux: np.ndarray, code: int, h: np.ndarray, with_h: bool, intervened: bool, penalty: float,
    tally: np.ndarray,
) -> None:  # fmt: skip
    """One substep's sums (as ActionRepeat and SafetyInfo add them, in the same order)."""
    r = _reward(aux, code)
    d_min = aux[D_MIN]
    collision = aux[COLLIDED] > 0.0
    cost = 1.0 if collision else 0.0
    # SafetyInfo.substep
    tally[T_STEPS] += 1.0
    if intervened:
        tally[T_INTERVENTIONS] += 1.0
    tally[T_COLLISIONS] += cost
    if d_min < tally[T_MIN_D]:
        tally[T_MIN_D] = d_min
    if with_h and h.shape[0] > 0:
        # min(st, min(h)), skipped when some h is NaN (Python's min keeps st then)
        m = h[0]
        nan = False
        for j in range(h.shape[0]):
            x = h[j]
            if x != x:
                nan = True
            elif x < m:
                m = x
        if not nan and m < tally[T_MIN_H]:
            tally[T_MIN_H] = m
    tally[T_PENALTY] += penalty
    # ActionRepeat.step (of SafetyInfo's reward r - penalty)
    tally[T_REWARD] += r - penalty
    tally[T_COST] += cost
    if d_min < tally[T_DMIN]:
        tally[T_DMIN] = d_min
    if collision:
        tally[T_COLLISION] = 1.0
    tally[T_SUBSTEPS] += 1.0


@njit(cache=True, inline="always")
def _tick(clock: np.ndarray) -> bool:
    """Count one env step on the clock; whether the episode is truncated now."""
    clock[C_STEP] += 1
    clock[C_ELAPSED] += 1
    return clock[C_STEP] >= clock[C_N_STEPS] or clock[C_ELAPSED] >= clock[C_MAX_STEPS]


@njit(cache=True, inline="always")
def plain_substep(
    a_in: np.ndarray, env: EnvCore, clock: np.ndarray, tally: np.ndarray, log: StepLog | None,
    qp: float,
) -> tuple[int, int, bool]:  # fmt: skip
    """One env step with the action a_in, its sums and its row of ``log`` (recorded with the
    solve time ``qp``, s): the body of :func:`plain_decision`, and of any compiled loop that
    steps the env without a shield. Returns (stop, termination code, end): STOP_ACTION
    (nothing changed) or STOP_DONE, and whether the step terminated or truncated."""
    tc = advance(env, a_in)
    if tc < 0:
        return STOP_ACTION, tc, False
    trunc = _tick(clock)
    aux = env.buf.aux
    _account(aux, tc, aux, False, False, 0.0, tally)
    if log is not None:
        log_step(log, env, clock[C_STEP] * env.cfg.dt, _reward(aux, tc), qp)
    return STOP_DONE, tc, tc > 0 or trunc


@njit(cache=True)
def plain_decision(
    n: int, a_in: np.ndarray, env: EnvCore, clock: np.ndarray, tally: np.ndarray,
    log: StepLog | None = None,
) -> tuple[int, int, int]:  # fmt: skip
    """Up to ``n`` env steps with the action a_in (no shield); see the module docstring.

    Each step is written to ``log`` (:mod:`safety_filter.step_log`; None, the default:
    compiled without it). Returns (substeps, stop, termination code); the clock is advanced
    in place."""
    tc = 0
    i = 0
    while i < n:
        stop, tc, end = plain_substep(a_in, env, clock, tally, log, 0.0)
        if stop != STOP_DONE:
            return i, stop, tc
        i += 1
        if end:
            break
    return i, STOP_DONE, tc


@njit(cache=True)
def shield_decision(
    n: int, a_in: np.ndarray, filt: FilterCore, env: EnvCore, io: tuple, clock: np.ndarray,
    tally: np.ndarray, lam: float,
) -> tuple[int, int, int, int, float]:  # fmt: skip
    """Up to ``n`` shielded env steps with the action a_in; see the module docstring.

    ``io`` = (a, cmd, act): the clipped action, the nominal command and the mapped-back
    applied action of the last substep (written). A substep whose QP was inactive applies
    ``a``; one where the kernel intervened (CODE_INTERVENED: solved; CODE_FALLBACK_APPLIED,
    CODE_FAILED_APPLIED: the max-effort fallback applied) applies ``act`` and adds the
    penalty ``lam * gap(act, a)``. shield_step has booked the filter's counters. Any other
    code stops the loop before that substep's env step (STOP_SHIELD).

    Returns (substeps, stop, termination code, shield_step's code, penalty) of the substep
    that stopped the loop (STOP_SHIELD) or else of the last substep run."""
    return shield_decision_logged(n, a_in, filt, env, io, (clock, tally, lam), None)


@njit(cache=True, inline="always")
def shield_substep(
    a_in: np.ndarray, filt: FilterCore, env: EnvCore, io: tuple, sums: tuple,
    log: StepLog | None, qp: float,
) -> tuple[int, int, int, float, bool]:  # fmt: skip
    """One shielded env step with the action a_in (``io``, ``sums`` as for
    :func:`shield_decision_logged`), its sums and its row of ``log``, recorded with the solve
    time ``qp`` (s) plus the kernel's when it intervened: the body of
    :func:`shield_decision_logged`, and of any compiled loop that steps the env under the
    shield. Returns (stop, termination code, shield_step's code, penalty, end): STOP_SHIELD
    (before the env step: Python finishes it), STOP_ACTION or STOP_DONE, and whether the
    step terminated or truncated."""
    clock, tally, lam = sums
    a, cmd, act = io
    code = shield_step(filt, a_in, env.buf.s, a, cmd, act)
    pen = 0.0
    if code == CODE_INACTIVE:
        src = a
        intervened = False
    elif filt.dec[INTERVENED] > 0.0 and (
        code == CODE_INTERVENED or code == CODE_FALLBACK_APPLIED or code == CODE_FAILED_APPLIED
    ):
        src = act
        intervened = True
        if lam > 0.0:
            pen = lam * _gap(act, a)
    else:
        return STOP_SHIELD, 0, code, pen, False
    tc = advance(env, src)
    if tc < 0:  # cannot happen: a and act are finite
        return STOP_ACTION, tc, code, pen, False
    trunc = _tick(clock)
    n_obs = filt.obs.shape[0]
    h = buffer_views(filt.w, 4, n_obs, n_obs).h
    aux = env.buf.aux
    _account(aux, tc, h, True, intervened, pen, tally)
    if log is not None:
        if intervened:
            qp = qp + filt.dec[SOLVE_TIME]
        log_step(log, env, clock[C_STEP] * env.cfg.dt, _reward(aux, tc), qp)
    return STOP_DONE, tc, code, pen, tc > 0 or trunc


@njit(cache=True)
def shield_decision_logged(
    n: int, a_in: np.ndarray, filt: FilterCore, env: EnvCore, io: tuple, sums: tuple,
    log: StepLog | None,
) -> tuple[int, int, int, int, float]:  # fmt: skip
    """:func:`shield_decision` with ``sums`` = (clock, tally, lam), writing each substep run
    to ``log`` (:mod:`safety_filter.step_log`) with the kernel's solve time when it
    intervened, else 0 (as :class:`~safety_filter.shield.Shield` reports it). With ``log``
    None the writes are compiled out (numba prunes the branch on a None argument)."""
    tc = 0
    i = 0
    code = CODE_INACTIVE
    pen = 0.0
    while i < n:
        stop, tc_i, code, pen, end = shield_substep(a_in, filt, env, io, sums, log, 0.0)
        if stop == STOP_SHIELD:
            return i, stop, tc, code, pen
        tc = tc_i
        if stop != STOP_DONE:
            return i, stop, tc, code, pen
        i += 1
        if end:
            break
    return i, STOP_DONE, tc, code, pen


class RunResult(NamedTuple):
    """One run of the fused loop (:meth:`FusedChain.run`)."""

    substeps: int  # substeps run (each with its env step)
    stop: int  # STOP_DONE, STOP_SHIELD or STOP_ACTION
    termination: int  # the env's termination code of the last substep run
    truncated: bool  # the env's own time limit after the last substep
    code: int  # shield_step's code of the stopping (or last) substep; 0 unshielded
    penalty: float  # the intervention penalty of that substep


def _stack(env: object) -> str:
    return f"{type(env).__name__} {env}"


class FusedChain:
    """The env stack below SafetyInfo that the fused loop runs, declared by its builder.

    The parts are given, not looked for: ``base`` the :class:`~asv_gym.env.ASVFerryEnv`,
    ``order`` gymnasium's :class:`~gymnasium.wrappers.OrderEnforcing` directly around it (or
    None: the base itself), ``shield`` the :class:`~safety_filter.shield.Shield` directly
    around that (or None: unshielded). :attr:`top` is the outermost part, the env a
    :class:`train.wrappers.SafetyInfo` given this chain must wrap. This is the stack
    ``gymnasium.make("ASVFerry-v0", disable_env_checker=True)`` (with a Shield) builds;
    :func:`train.decision.make_decision_env` declares it.

    The construction checks, on public attributes only, that the parts are linked as declared
    and that the loop can run them, and raises
    :class:`~safety_filter.errors.ParameterError` naming the part otherwise: a subclass that
    overrides a part's step, any other wrapper in between (a TimeLimit, whose count the loop
    could not keep: the env ends its episodes at its own duration; the PassiveEnvChecker), a
    render mode (``step`` draws the substeps' frames), another shield (the invariant one).
    What the loop cannot run at a given decision, :meth:`ready` says: before the first reset
    (OrderEnforcing raises then), after the episode's end (the env raises), a filter
    without the compiled core (another solver, a robust term with Python margins, no native
    DAQP); that decision then runs substep by substep, with the same result.
    """

    def __init__(
        self,
        base: ASVFerryEnv,
        shield: Shield | None = None,
        order: OrderEnforcing | None = None,
    ) -> None:
        if not isinstance(base, ASVFerryEnv):
            raise ParameterError(f"FusedChain: base must be an ASVFerryEnv, got {_stack(base)}")
        t = type(base)
        if t.step is not ASVFerryEnv.step or t.step_result is not ASVFerryEnv.step_result:
            raise ParameterError(
                f"FusedChain: {t.__name__} overrides ASVFerryEnv.step or step_result, which "
                "the fused loop replaces; build it with fused=False"
            )
        if base.render_mode is not None:
            raise ParameterError(
                f"FusedChain: render_mode {base.render_mode!r}: the fused loop draws no "
                "substep's frame; build the rendering env with fused=False"
            )
        inner: gym.Env = base
        if order is not None:
            if type(order) is not OrderEnforcing or order.env is not base:
                raise ParameterError(
                    "FusedChain: order must be gymnasium's OrderEnforcing directly around "
                    f"base (gymnasium.make(..., disable_env_checker=True)), got {_stack(order)}"
                )
            inner = order
        if shield is not None and (type(shield) is not Shield or shield.env is not inner):
            raise ParameterError(
                "FusedChain: shield must be a safety_filter.shield.Shield directly around "
                f"{inner} (the fused loop runs its CBF-QP), got {_stack(shield)}"
            )
        self.shield, self.order, self.base = shield, order, base
        self.top: gym.Env = inner if shield is None else shield
        # the nominal action and command buffers of the last shielded run, and the applied
        # command of its last substep when it intervened (see run)
        self._a, self._cmd, self._applied = np.empty(4), np.empty(4), np.empty(4)
        self._act = np.empty(4)  # the kernel's mapped-back applied action (scratch)
        self._clock = np.zeros(4, dtype=np.int64)  # see C_STEP
        self._clock[C_MAX_STEPS] = 1 << 62  # no second step limit: the env's own only
        self._log: StepLog | None = None

    @property
    def log(self) -> StepLog | None:
        """The per-physics-step record the decisions write (:mod:`safety_filter.step_log`),
        or None (the default: nothing is recorded, and the loop runs without it).

        Every substep run through this chain is written to it, in the loop or, for a
        substep handed back to Python, by :meth:`finish_shield`; a decision that runs
        substep by substep (not :meth:`ready`, or a caller's stepwise loop) is not: compare
        its row count ``n[0]`` with the env's step count. Set it after the reset that
        starts the episode (the obstacles of the episode give its width), with its reset
        row written (:func:`~safety_filter.step_log.log_reset`); a ValueError for a log of
        other shapes."""
        return self._log

    @log.setter
    def log(self, log: StepLog | None) -> None:
        if log is not None:
            check_step_log(log, self.base.obstacles.shape[0])
        self._log = log

    def ready(self) -> bool:
        """Whether the loop may run the next decision (reset done, the episode not over, a
        compiled filter); else that decision runs substep by substep."""
        if self.order is not None and not self.order.has_reset:
            return False
        if self.base.episode_over:
            return False  # a step after the end (the env's own step raises)
        sh = self.shield
        return sh is None or sh.filter.core is not None

    def run(self, src: np.ndarray, n: int, tally: np.ndarray, lam: float = 0.0) -> RunResult:
        """Up to ``n`` substeps with the float action ``src`` (4,); syncs the Python state.

        ``lam`` is SafetyInfo's intervention penalty weight. The filter's counters and state
        after the substeps run are those of the step-by-step path; after STOP_SHIELD the
        stopped substep is finished by :meth:`finish_shield`, after STOP_DONE
        :meth:`last_info` gives the last substep's result.
        """
        base = self.base
        clock = self.start_clock()
        sh = self.shield
        log = self._log
        if sh is None:
            if log is None:
                k, stop, tc = plain_decision(n, src, base.core, clock, tally)
            else:
                k, stop, tc = plain_decision(n, src, base.core, clock, tally, log)
            code, pen = CODE_INACTIVE, 0.0
        else:
            f = sh.filter
            io = self.shield_io()
            if log is None:
                k, stop, tc, code, pen = shield_decision(
                    n, src, f.core, base.core, io, clock, tally, lam
                )
            else:
                k, stop, tc, code, pen = shield_decision_logged(
                    n, src, f.core, base.core, io, (clock, tally, lam), log
                )
        return self.sync(RunResult(k, stop, tc, False, code, pen))

    def start_clock(self) -> np.ndarray:
        """The clock a compiled run reads (see C_STEP), set to the env's step count and
        episode length, with no second limit (the env's own only)."""
        clock, base = self._clock, self.base
        clock[C_STEP], clock[C_N_STEPS] = base.step_count, base.episode_steps
        clock[C_ELAPSED] = 0
        return clock

    def shield_io(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``io`` = (a, cmd, act) for a shielded compiled run: fresh nominal action and
        command arrays (reported with its last substep) and the mapped-back action scratch."""
        self._a, self._cmd = np.empty(4), np.empty(4)
        return self._a, self._cmd, self._act

    def sync(self, out: RunResult) -> RunResult:
        """Sync the Python state after a compiled run of ``out.substeps`` substeps over
        :meth:`start_clock` and :meth:`shield_io` (the filter's last decision, the env's
        step count); ``out`` with its ``truncated`` field set from the clock."""
        k, base, sh = out.substeps, self.base, self.shield
        if k and sh is not None:
            # the state of the last substep run (its counters are booked)
            f = sh.filter
            if out.stop == STOP_DONE and out.code != CODE_INACTIVE:
                self._applied = f.note(base.s, self._cmd, out.code)
            else:
                f.note(base.s, self._cmd, CODE_INACTIVE)
        if k:
            base.count_steps(k)
        clock = self._clock
        return out._replace(truncated=bool(clock[C_STEP] >= clock[C_N_STEPS]))

    def finish_shield(self, action: Any, out: RunResult) -> tuple:
        """Finish the substep the shielded loop stopped at (STOP_SHIELD) as Shield.substep.

        Returns that substep's (obs, reward, terminated, truncated, info), with the shield's
        full report, from the env's Python step, written to :attr:`log` (if any) as the
        loop writes its substeps: the env's reward and the shield's solve time.
        """
        sh = self.shield
        res = sh.finish_substep(action, out.code, self._a, self._cmd, self._act)
        if self._log is not None:
            base = self.base
            log_step(self._log, base.core, base.t, float(res[1]), sh.filter.solve_time)
        return res

    def counters(self) -> dict[str, int] | None:
        """The shield's cumulative counters (RobustCBFFilter.counters), None if unshielded."""
        return None if self.shield is None else self.shield.filter.counters

    def last_info(
        self, out: tuple, report: bool = True
    ) -> tuple[np.ndarray, bool, bool, dict[str, Any]]:
        """(obs, terminated, truncated, info) of the last substep of a STOP_DONE run.

        ``info`` is what the env's step returned for it, with (shielded, and ``report``) the
        shield's full report of that step, as Shield.substep builds it.
        """
        obs, _, terminated, _, info = self.base.step_result(out.termination)
        sh = self.shield
        if sh is not None and report:
            info[sh.info_key] = sh.substep_report(out.code, self._a, self._cmd, self._applied,
                                                  self._act)  # fmt: skip
        return obs, terminated, out.truncated, info
