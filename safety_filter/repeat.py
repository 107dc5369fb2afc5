"""Fused action repeat: all physics substeps of one agent decision in one compiled call.

Under :class:`asv_gym.wrappers.ActionRepeat`, the training stack
``ActionRepeat(SafetyInfo([Shield](TimeLimit(OrderEnforcing(ASVFerryEnv)))), k)`` spends most
of an agent step's shield overhead in Python: k calls through every wrapper, each building
info dicts that ActionRepeat discards. :class:`FusedChain` runs those substeps in one numba
loop (:func:`shield_decision`, :func:`plain_decision`) that calls the same compiled kernels the
step-by-step path calls, :func:`safety_filter.solve.shield_step` (the shield) and
:func:`asv_gym.env.advance` (the env's physics step), and does in the loop the per-substep
bookkeeping of the Python layers:

- the env's step counter and episode end (``step_count >= n_steps``), the TimeLimit's
  elapsed steps and its truncation, the reward (0 after a non-finite state);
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

The loop stops at the substep that terminates or truncates, as the step-by-step path does;
the returned info of the decision is rebuilt from the env's buffers after the loop
(:meth:`FusedChain.last_info`), with the shield's full report of the last substep.

The chain is fused only when it is exactly the stack above (no other wrapper, no render
mode, a compiled DAQP filter without Python margins, the env reset; a PassiveEnvChecker is
allowed once it has checked the first two steps); otherwise
:meth:`FusedChain.find` or :meth:`FusedChain.ready` say no and the caller steps substep by
substep. Cached like every kernel (:mod:`asv_gym._numba_cache` keys the cache on the sources
of all kernel modules, so a change to an inlined kernel of another file recompiles these).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit
from numba import njit

from asv_gym.core import COLLIDED, D_MIN, REWARD, EnvCore
from asv_gym.env import ASVFerryEnv, advance
from safety_filter.core import INTERVENED, FilterCore
from safety_filter.qp_arrays import buffer_views
from safety_filter.shield import Shield
from safety_filter.solve import (
    CODE_FAILED_APPLIED,
    CODE_FALLBACK_APPLIED,
    CODE_INACTIVE,
    CODE_INTERVENED,
    shield_step,
)

__all__ = [
    "TALLY_SIZE",
    "FusedChain",
    "RunResult",
    "new_tally",
    "plain_decision",
    "shield_decision",
]

# tally: the running sums the kernels update in place (float64)
#: ActionRepeat's sums over the decision: reward, cost, min d (m), collision (0/1), substeps
T_REWARD, T_COST, T_DMIN, T_COLLISION, T_SUBSTEPS = 0, 1, 2, 3, 4
#: SafetyInfo's episode statistics: steps, collisions, min d (m), min h (m), interventions,
#: penalty
T_STEPS, T_COLLISIONS, T_MIN_D, T_MIN_H, T_INTERVENTIONS, T_PENALTY = 5, 6, 7, 8, 9, 10
TALLY_SIZE = 11

# clock: the env's step count and episode length, the TimeLimit's elapsed and maximum steps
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


@njit(cache=True)
def _account(
    aux: np.ndarray, code: int, h: np.ndarray, with_h: bool, intervened: bool, penalty: float,
    tally: np.ndarray,
) -> None:  # fmt: skip
    """One substep's sums (as ActionRepeat and SafetyInfo add them, in the same order)."""
    r = 0.0 if code == 4 else aux[REWARD]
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


@njit(cache=True)
def plain_decision(n: int, a_in: np.ndarray, env: EnvCore, clock: np.ndarray,
                  tally: np.ndarray) -> tuple[int, int, int]:  # fmt: skip
    """Up to ``n`` env steps with the action a_in (no shield); see the module docstring.

    Returns (substeps, stop, termination code); the clock is advanced in place."""
    tc = 0
    i = 0
    while i < n:
        tc = advance(env, a_in)
        if tc < 0:
            return i, STOP_ACTION, tc
        trunc = _tick(clock)
        aux = env.buf.aux
        _account(aux, tc, aux, False, False, 0.0, tally)
        i += 1
        if tc > 0 or trunc:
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
    a, cmd, act = io
    tc = 0
    i = 0
    code = CODE_INACTIVE
    pen = 0.0
    s = env.buf.s
    h = filt.w[0:0]
    while i < n:
        code = shield_step(filt, a_in, s, a, cmd, act)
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
            return i, STOP_SHIELD, tc, code, pen
        tc = advance(env, src)
        if tc < 0:  # cannot happen: a and act are finite
            return i, STOP_ACTION, tc, code, pen
        trunc = _tick(clock)
        n_obs = filt.obs.shape[0]
        h = buffer_views(filt.w, 4, n_obs, n_obs)[5]
        _account(env.buf.aux, tc, h, True, intervened, pen, tally)
        i += 1
        if tc > 0 or trunc:
            break
    return i, STOP_DONE, tc, code, pen


class RunResult(NamedTuple):
    """One run of the fused loop (:meth:`FusedChain.run`)."""

    substeps: int  # substeps run (each with its env step)
    stop: int  # STOP_DONE, STOP_SHIELD or STOP_ACTION
    termination: int  # the env's termination code of the last substep run
    env_truncated: bool  # the env's own time limit after the last substep
    truncated: bool  # the env's or the TimeLimit's
    code: int  # shield_step's code of the stopping (or last) substep; 0 unshielded
    penalty: float  # the intervention penalty of that substep


class FusedChain:
    """The env chain below SafetyInfo that the fused loop can run (see the module docstring).

    ``shield`` is the :class:`~safety_filter.shield.Shield` (or None), ``time_limit`` the
    TimeLimit (or None), ``order`` the OrderEnforcing (or None), ``base`` the ASVFerryEnv and
    ``checker`` gymnasium's PassiveEnvChecker (or None; a pass-through once it has checked).
    """

    def __init__(
        self, shield: Shield | None, time_limit: TimeLimit | None, order: OrderEnforcing | None,
        base: ASVFerryEnv, checker: PassiveEnvChecker | None = None,
    ) -> None:  # fmt: skip
        self.shield, self.time_limit, self.order, self.base = shield, time_limit, order, base
        self.checker = checker
        # the nominal action and command buffers of the last shielded run, and the applied
        # command of its last substep when it intervened (see run)
        self._a, self._cmd, self._applied = np.empty(4), np.empty(4), np.empty(4)
        self._act = np.empty(4)  # the kernel's mapped-back applied action (scratch)
        self._clock = np.zeros(4, dtype=np.int64)  # see C_STEP

    @classmethod
    def find(cls, env: gym.Env, info_key: str = "shield") -> FusedChain | None:
        """The chain below a SafetyInfo whose inner env is ``env``, or None if not fusable.

        Fusable: an optional Shield (with ``info_key``), then at most one TimeLimit, one
        OrderEnforcing and one PassiveEnvChecker (any order), then an ASVFerryEnv whose
        ``step`` and ``_info`` are the class's own; nothing else in between.
        """
        shield = time_limit = order = checker = None
        e: Any = env
        if type(e) is Shield:
            if e.info_key != info_key:
                return None
            shield, e = e, e.env
        while True:
            t = type(e)
            if t is TimeLimit and time_limit is None:
                time_limit, e = e, e.env
            elif t is OrderEnforcing and order is None:
                order, e = e, e.env
            elif t is PassiveEnvChecker and checker is None:
                checker, e = e, e.env
            else:
                break
        if not isinstance(e, ASVFerryEnv):
            return None
        t = type(e)
        if t.step is not ASVFerryEnv.step or t.step_result is not ASVFerryEnv.step_result:
            return None
        return cls(shield, time_limit, order, e, checker)

    def ready(self) -> bool:
        """Whether the loop may run now (reset done, no rendering, a compiled filter)."""
        if self.order is not None and not self.order.has_reset:
            return False
        if self.base.render_mode is not None or self.base.episode_over:
            return False  # rendering, or a step after the end (the env's own step raises)
        c = self.checker
        if c is not None and not (c.checked_step and c.checked_data_reuse):
            return False  # its checks of the first two steps run in the Python path
        sh = self.shield
        if sh is not None:
            if sh.filter.core is None or sh.unwrapped is not self.base:
                return False
        return True

    def run(self, src: np.ndarray, n: int, tally: np.ndarray, lam: float = 0.0) -> RunResult:
        """Up to ``n`` substeps with the float action ``src`` (4,); syncs the Python state.

        ``lam`` is SafetyInfo's intervention penalty weight. The filter's counters and state
        after the substeps run are those of the step-by-step path; after STOP_SHIELD the
        stopped substep is finished by :meth:`finish_shield`, after STOP_DONE
        :meth:`last_info` gives the last substep's result.
        """
        base, tl = self.base, self.time_limit
        clock = self._clock
        clock[C_STEP], clock[C_N_STEPS] = base.step_count, base.episode_steps
        if tl is not None:
            clock[C_ELAPSED], clock[C_MAX_STEPS] = tl._elapsed_steps, tl._max_episode_steps
        else:
            clock[C_ELAPSED], clock[C_MAX_STEPS] = 0, 1 << 62
        sh = self.shield
        if sh is None:
            k, stop, tc = plain_decision(n, src, base.core, clock, tally)
            code, pen = CODE_INACTIVE, 0.0
        else:
            f = sh.filter
            a, cmd = np.empty(4), np.empty(4)  # fresh: reported with the last substep
            self._a, self._cmd = a, cmd
            k, stop, tc, code, pen = shield_decision(
                n, src, f.core, base.core, (a, cmd, self._act), clock, tally, lam
            )
            if k:
                # the state of the last substep run (its counters are booked)
                if stop == STOP_DONE and code != CODE_INACTIVE:
                    self._applied = f.note(base.s, cmd, code)
                else:
                    f._note_inactive()
        if k:
            base.count_steps(k)
            if tl is not None:
                tl._elapsed_steps = int(clock[C_ELAPSED])
        env_trunc = bool(clock[C_STEP] >= clock[C_N_STEPS])
        trunc = env_trunc or bool(clock[C_ELAPSED] >= clock[C_MAX_STEPS])
        return RunResult(k, stop, tc, env_trunc, trunc, code, pen)

    def finish_shield(self, action: Any, out: RunResult) -> tuple:
        """Finish the substep the shielded loop stopped at (STOP_SHIELD) as Shield.substep.

        Returns that substep's (obs, reward, terminated, truncated, info), with the shield's
        full report, from the env's Python step.
        """
        return self.shield.finish_substep(action, out.code, self._a, self._cmd, self._act)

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
