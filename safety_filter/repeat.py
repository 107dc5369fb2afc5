"""Fused action repeat: all physics substeps of one agent decision in one compiled call.

Under :class:`asv_gym.wrappers.ActionRepeat`, the training stack
``ActionRepeat(SafetyInfo([Shield](TimeLimit(OrderEnforcing(ASVFerryEnv)))), k)`` spends most
of an agent step's shield overhead in Python: k calls through every wrapper, each building
info dicts that ActionRepeat discards. :class:`FusedChain` runs those substeps in one numba
loop (:func:`_shield_kernel`, :func:`_plain_kernel`) that calls the same compiled kernels the
step-by-step path calls, :func:`safety_filter.solve.shield_step` (the shield) and
:func:`asv_gym.env._advance` (the env's physics step), and does in the loop the per-substep
bookkeeping of the Python layers:

- the env's step counter and episode end (``step_count >= n_steps``), the TimeLimit's
  elapsed steps and its truncation, the reward (0 after a non-finite state);
- ActionRepeat's sums over the decision (reward, cost, min d, collision, substeps);
- :class:`train.wrappers.SafetyInfo`'s episode statistics (steps, collisions, min d, min h);
- the filter's step counter.

Every substep is still filtered. The loop handles the substeps on which the shield's QP was
inactive (the projected nominal command met every barrier row), and those on which the
kernel intervened: it solved the QP, or applied the max-effort fallback
(:mod:`safety_filter.fallback`), and mapped the applied command back to an action. It counts
them as :meth:`safety_filter.filter.RobustCBFFilter._book` does. On any other outcome of
``shield_step`` (a fallback linear program too large for the kernel, a bad action, a QP
solved while the nominal was safe) it stops *before* that substep's env step and hands the
kernel's result back, and the caller finishes that substep in Python exactly as
:meth:`safety_filter.shield.Shield.substep` would (:meth:`FusedChain.finish_shield`), then
resumes the loop.

The loop stops at the substep that terminates or truncates, as the step-by-step path does;
the returned info of the decision is rebuilt from the env's buffers after the loop
(:meth:`FusedChain.last_info`), with the shield's full report of the last substep.

The chain is fused only when it is exactly the stack above (no other wrapper, no render
mode, a compiled DAQP filter without Python margins, the env reset; a PassiveEnvChecker is
allowed once it has checked the first two steps); otherwise
:meth:`FusedChain.find` or :meth:`FusedChain.ready` say no and the caller steps substep by
substep. Not cached (``cache=True`` caches only invalidate on the defining file, and these
kernels inline the filter and env kernels of other files).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit
from numba import njit

from asv_gym.env import ASVFerryEnv, _advance
from asv_gym.env import logger as env_logger
from safety_filter.shield import Shield
from safety_filter.solution import STATUS_INACTIVE
from safety_filter.solve import (
    CODE_FAILED_APPLIED,
    CODE_FALLBACK_APPLIED,
    CODE_INACTIVE,
    CODE_INTERVENED,
    shield_step,
)

__all__ = ["TALLY_SIZE", "FusedChain", "new_tally"]

# tally: the running sums the kernels update in place (float64)
#: ActionRepeat's sums over the decision: reward, cost, min d (m), collision (0/1), substeps
T_REWARD, T_COST, T_DMIN, T_COLLISION, T_SUBSTEPS = 0, 1, 2, 3, 4
#: SafetyInfo's episode statistics: steps, collisions, min d (m), min h (m), interventions,
#: penalty
T_STEPS, T_COLLISIONS, T_MIN_D, T_MIN_H, T_INTERVENTIONS, T_PENALTY = 5, 6, 7, 8, 9, 10
TALLY_SIZE = 11

# stop reasons of the kernels
STOP_DONE = 0  # the n substeps ran, or the last one terminated or truncated
STOP_SHIELD = 1  # shield_step's code needs Python (see _shield_kernel; before the env step)
STOP_ACTION = 2  # the env refused the action (not finite; nothing changed)

_ENV_LOGGER = env_logger  # the env's logger (the non-finite state message)
_REWARD, _D_MIN = 1, 2  # asv_gym.env's aux buffer


def new_tally() -> np.ndarray:
    """A zero tally with the decision's min d at +inf (the start of ActionRepeat's sums)."""
    t = np.zeros(TALLY_SIZE)
    t[T_DMIN] = math.inf
    return t


@njit(cache=False)
def _gap(applied: np.ndarray, proposed: np.ndarray) -> float:
    """:func:`train.wrappers.action_gap` (the same operations in the same order)."""
    d0 = applied[0] - proposed[0]
    d1 = applied[1] - proposed[1]
    d2 = applied[2] - proposed[2]
    d3 = applied[3] - proposed[3]
    d2 = d2 - 2.0 * math.ceil((d2 - 1.0) / 2.0)
    d3 = d3 - 2.0 * math.ceil((d3 - 1.0) / 2.0)
    return (d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) / 16.0


@njit(cache=False)
def _account(
    aux: np.ndarray, code: int, h: np.ndarray, with_h: bool, intervened: bool, penalty: float,
    tally: np.ndarray,
) -> None:  # fmt: skip
    """One substep's sums (as ActionRepeat and SafetyInfo add them, in the same order)."""
    r = 0.0 if code == 4 else aux[_REWARD]
    d_min = aux[_D_MIN]
    collision = d_min < 0.0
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


@njit(cache=False)
def _plain_kernel(
    n, a_in, s, eta_d, tau, V_c, dt, M, M_inv, D_l, d, thr, breaks, coef, spd, obstacles, w,
    cfg, aux, dist, obs, step_count, n_steps, elapsed, max_steps, tally,
):  # fmt: skip
    """Up to ``n`` env steps with the action a_in (no shield); see the module docstring.

    Returns (substeps, stop, termination code, env truncated, truncated, step_count,
    elapsed)."""
    tc = 0
    env_trunc = False
    trunc = False
    i = 0
    while i < n:
        tc = _advance(
            a_in, s, eta_d, tau, V_c, dt, M, M_inv, D_l, d, thr, breaks, coef, spd, obstacles,
            w, cfg, aux, dist, obs,
        )  # fmt: skip
        if tc < 0:
            return i, STOP_ACTION, tc, False, False, step_count, elapsed
        step_count += 1
        elapsed += 1
        env_trunc = step_count >= n_steps
        trunc = env_trunc or elapsed >= max_steps
        _account(aux, tc, aux, False, False, 0.0, tally)
        i += 1
        if tc > 0 or trunc:
            break
    return i, STOP_DONE, tc, env_trunc, trunc, step_count, elapsed


@njit(cache=False)
def _shield_kernel(
    n, a_in, thr_sh, cst, obs_sh, est, rp, work, binding, mem, h, a, cmd, act, lam, cnt,
    s, eta_d, tau, V_c, dt, M, M_inv, D_l, d, thr, breaks, coef, spd, obstacles, w, cfg, aux,
    dist, obs, step_count, n_steps, elapsed, max_steps, tally,
):  # fmt: skip
    """Up to ``n`` shielded env steps with the action a_in; see the module docstring.

    A substep whose QP was inactive applies the clipped action ``a``; one where the kernel
    intervened (CODE_INTERVENED: solved; CODE_FALLBACK_APPLIED, CODE_FAILED_APPLIED: the
    max-effort fallback applied) applies the kernel's mapped-back ``act``, counts the
    intervention and the penalty ``lam * gap(act, a)``, and a fallback also in ``cnt``
    (fallbacks, infeasible, solver failures; int64 (3,), added to). Any other code stops the
    loop before that substep's env step (STOP_SHIELD).

    Returns (substeps, stop, termination code, env truncated, truncated, step_count,
    elapsed, interventions, and shield_step's code, safe, exitflag, solve time, violation,
    and the penalty, of the substep that stopped the loop (STOP_SHIELD) or else of the last
    substep run)."""
    tc = 0
    env_trunc = False
    trunc = False
    i = 0
    n_int = 0
    code, safe, flag, sdt, viol = CODE_INACTIVE, True, 0, 0.0, 0.0
    pen = 0.0
    while i < n:
        code, safe, flag, sdt, viol = shield_step(
            a_in, thr_sh, s, cst, obs_sh, est, rp, work, binding, mem, a, cmd, act
        )
        pen = 0.0
        if code == CODE_INACTIVE:
            src = a
            intervened = False
        elif not safe and (
            code == CODE_INTERVENED or code == CODE_FALLBACK_APPLIED or code == CODE_FAILED_APPLIED
        ):
            src = act
            intervened = True
            n_int += 1
            if code != CODE_INTERVENED:  # RobustCBFFilter._count_unsolved
                cnt[0] += 1  # a fallback (there are barrier rows: the max-effort change)
                if code == CODE_FALLBACK_APPLIED or flag == -1:
                    cnt[1] += 1  # infeasible
                else:
                    cnt[2] += 1  # another solver failure
            if lam > 0.0:
                pen = lam * _gap(act, a)
        else:
            return (i, STOP_SHIELD, tc, env_trunc, trunc, step_count, elapsed, n_int, code,
                    safe, flag, sdt, viol, pen)  # fmt: skip
        tc = _advance(
            src, s, eta_d, tau, V_c, dt, M, M_inv, D_l, d, thr, breaks, coef, spd, obstacles,
            w, cfg, aux, dist, obs,
        )  # fmt: skip
        if tc < 0:  # cannot happen: a and act are finite
            return (i, STOP_ACTION, tc, False, False, step_count, elapsed, n_int, code, safe,
                    flag, sdt, viol, pen)  # fmt: skip
        step_count += 1
        elapsed += 1
        env_trunc = step_count >= n_steps
        trunc = env_trunc or elapsed >= max_steps
        _account(aux, tc, h, True, intervened, pen, tally)
        i += 1
        if tc > 0 or trunc:
            break
    return (i, STOP_DONE, tc, env_trunc, trunc, step_count, elapsed, n_int, code, safe, flag,
            sdt, viol, pen)  # fmt: skip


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
        self._cnt = np.zeros(3, dtype=np.int64)  # the shielded kernel's fallback counts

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
        if t.step is not ASVFerryEnv.step or t._info is not ASVFerryEnv._info:
            return None
        return cls(shield, time_limit, order, e, checker)

    def ready(self) -> bool:
        """Whether the loop may run now (reset done, no rendering, a compiled filter)."""
        if self.order is not None and not self.order._has_reset:
            return False
        if self.base.render_mode is not None:
            return False
        c = self.checker
        if c is not None and not (c.checked_step and c.checked_data_reuse):
            return False  # its checks of the first two steps run in the Python path
        sh = self.shield
        if sh is not None:
            f = sh.filter
            if f._mem is None or f._python_margin or sh._base is not self.base:
                return False
        return True

    def run(self, src: np.ndarray, n: int, tally: np.ndarray, lam: float = 0.0) -> tuple:
        """Up to ``n`` substeps with the float action ``src`` (4,); syncs the Python state.

        ``lam`` is SafetyInfo's intervention penalty weight. Returns the kernel's tuple (see
        :func:`_shield_kernel`, :func:`_plain_kernel`). The filter's counters and state after
        the substeps run are those of the step-by-step path; after STOP_SHIELD the stopped
        substep is finished by :meth:`finish_shield`, after STOP_DONE :meth:`last_info`
        gives the last substep's result.
        """
        base, tl = self.base, self.time_limit
        if tl is not None:
            elapsed, max_steps = tl._elapsed_steps, tl._max_episode_steps
        else:
            elapsed, max_steps = 0, 1 << 62
        sh = self.shield
        if sh is None:
            out = _plain_kernel(
                n, src, base.s, base.eta_d, base.tau, base._V_c, base.dt, base._M, base._M_inv,
                base._D_l, base._d, base._thr, base._breaks, base._coef, base._spd,
                base.obstacles, base._w, base._cfg, base._aux, base._dist, base._obs,
                base.step_count, base._n_steps, elapsed, max_steps, tally,
            )  # fmt: skip
        else:
            f = sh.filter
            b = f.buf
            a, cmd = np.empty(4), np.empty(4)  # fresh: reported with the last substep
            self._a, self._cmd = a, cmd
            cnt = self._cnt
            cnt[:] = 0
            out = _shield_kernel(
                n, src, sh._thr, f._cst, f.obstacles, f._estimates, f._full, b.work,
                b.binding, f._mem, b.h, a, cmd, sh._act, lam, cnt,
                base.s, base.eta_d, base.tau, base._V_c, base.dt, base._M, base._M_inv,
                base._D_l, base._d, base._thr, base._breaks, base._coef, base._spd,
                base.obstacles, base._w, base._cfg, base._aux, base._dist, base._obs,
                base.step_count, base._n_steps, elapsed, max_steps, tally,
            )  # fmt: skip
            k, n_int = out[0], out[7]
            if k:
                # the filter's bookkeeping of the k substeps run: the counters, and the state
                # of the last one (RobustCBFFilter._book; Shield.substep's inactive case)
                totals = (f.n_steps + k, f.n_interventions + n_int, f.n_fallback + int(cnt[0]),
                          f.n_infeasible + int(cnt[1]), f.n_failed + int(cnt[2]))  # fmt: skip
                if out[1] == STOP_DONE and out[8] != CODE_INACTIVE:
                    self._applied = f._book(base.s, cmd, *out[8:13])  # counts it once more
                else:
                    f.intervened = f.found = f.fallback = False
                    f.status = STATUS_INACTIVE
                    f.solve_time = f.violation = 0.0
                    f.Delta_u = b.du_nom
                (f.n_steps, f.n_interventions, f.n_fallback, f.n_infeasible,
                 f.n_failed) = totals  # fmt: skip
        k = out[0]
        if k:
            base.step_count = out[5]
            base.t = base.step_count * base.dt
            if tl is not None:
                tl._elapsed_steps = out[6]
        return out

    def finish_shield(self, action: Any, out: tuple) -> tuple:
        """Finish the substep the shielded loop stopped at (STOP_SHIELD) as Shield.substep.

        Returns that substep's (obs, reward, terminated, truncated, info), with the shield's
        full report, from the env's Python step.
        """
        code, safe, flag, dt, viol = out[8:13]
        return self.shield._after_kernel(action, code, safe, flag, dt, viol, self._a, self._cmd)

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
        base = self.base
        tc, env_trunc, trunc = out[2], out[3], out[4]
        if tc == 4:
            _ENV_LOGGER.debug("non-finite plant state at t = %s s: %s", base.t, base.s)
        info = base._info(tc, env_trunc)
        sh = self.shield
        if sh is not None and report:
            a, cmd = self._a, self._cmd
            if out[8] != CODE_INACTIVE:  # the kernel intervened (see _shield_kernel)
                rep = sh._report(sh._act.copy(), a, cmd, self._applied, True)
            else:
                rep = sh._inactive_report(a, cmd)
            info[sh.info_key] = rep
        return base._obs.copy(), tc > 0, trunc, info
