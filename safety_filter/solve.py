"""Solving a built QP: backend call, the infeasibility fallback, and the result record.

The order per sample: if some barrier row cannot be met anywhere inside the actuator box
(``feas < 0``, computed by the kernel in closed form) the solver is skipped and the
max-effort fallback (:mod:`safety_filter.fallback`) is applied. Otherwise the backend
solves; a found solution is applied (clipped to the box against round-off); a failed solve
(several barrier rows jointly infeasible, or a solver failure) is never applied: the
fallback is used when there are barrier rows, otherwise Delta_u = 0 (hold the command).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from asv_gym.actions import action_to_command_into, command_to_action_into
from asv_gym.geometry import closest_point
from asv_gym.model import wrap_angle
from asv_gym.state import ALPHA, MU, PLANT
from safety_filter.core import (
    FAILED,
    FALLBACKS,
    FELL_BACK,
    FLAG,
    INFEASIBLE,
    INTERVENED,
    INTERVENTIONS,
    SAFE,
    SOLVE_TIME,
    STEPS,
    VIOLATION,
    FilterCore,
    filter_constants,
    unified_constants,
)
from safety_filter.fallback import max_effort, max_effort_into
from safety_filter.qp_arrays import (
    Barriers,
    QPArrays,
    buffer_views,
    filter_views,
    shield_qp_arrays,
    unified_qp_arrays,
)
from safety_filter.solution import STATUS_FALLBACK, QPSolution
from safety_filter.solvers.base import QPBackend
from safety_filter.solvers.daqp_compiled import daqp_quadprog_bound

__all__ = [
    "CODE_BAD_ACTION",
    "CODE_BAD_COMMAND",
    "CODE_FAILED",
    "CODE_FAILED_APPLIED",
    "CODE_FALLBACK",
    "CODE_FALLBACK_APPLIED",
    "CODE_INACTIVE",
    "CODE_INTERVENED",
    "CODE_NON_FINITE_STATE",
    "CODE_SOLVED",
    "book",
    "fail_closed",
    "fallback_change",
    "filter_build",
    "filter_constants",
    "filter_finish",
    "filter_step",
    "shield_step",
    "solve_arrays",
    "solve_qp",
    "unified_applied",
    "unified_book",
    "unified_build",
    "unified_constants",
    "unified_finish",
    "unified_step",
]

# Return codes of the compiled steps
CODE_INACTIVE = 0  # the projected nominal met every row; no QP solved
CODE_SOLVED = 1  # DAQP found x; the applied change is in ``du`` (filter: nominal was safe)
CODE_INTERVENED = 2  # filter only: solved and the command ``out`` differs from the nominal
CODE_FALLBACK = 3  # a barrier row cannot be met in the box: the fallback is Python's
CODE_FAILED = 4  # DAQP found no solution: fallback or hold, in Python
CODE_FALLBACK_APPLIED = 5  # as CODE_FALLBACK, the fallback applied in the kernel
CODE_FAILED_APPLIED = 6  # as CODE_FAILED, the fallback or hold applied in the kernel
CODE_NON_FINITE_STATE = 7  # the plant state is not finite: the fail-closed command applied
CODE_BAD_COMMAND = -1  # the nominal command is not finite
CODE_BAD_ACTION = -2  # shield_step: the normalised action is not finite


def solve_arrays(
    Hq: np.ndarray,
    f: np.ndarray,
    A: np.ndarray,
    bu: np.ndarray,
    bl: np.ndarray,
    feas: np.ndarray,
    n_clf: int,
    backend: QPBackend,
) -> tuple[np.ndarray, np.ndarray, str, bool, bool, float, float]:
    """(Delta_u, x_rest, status, found, fallback, solve_time, violation) for the dense QP.

    ``x_rest`` are the solver's further variables (the CLF slacks), zeros when not found.
    """
    lo, hi = bl[:4], bu[:4]
    n_obs = feas.shape[0]
    rows = A[n_clf:, :4]
    lower = bl[4 + n_clf :]
    n_rest = Hq.shape[0] - 4
    if n_obs and feas.min() < 0.0:
        du = max_effort(rows, lower, lo, hi)
        status, found, fb, dt = STATUS_FALLBACK, False, True, 0.0
        rest = np.zeros(n_rest)
    else:
        res = backend.solve(Hq, f, A, bu, bl)
        dt, status, found = res.solve_time, res.status, res.found
        if found:
            du = np.minimum(np.maximum(res.x[:4], lo), hi)
            rest = res.x[4:].copy()
            fb = False
        else:
            rest = np.zeros(n_rest)
            fb = n_obs > 0
            du = max_effort(rows, lower, lo, hi) if fb else np.clip(0.0, lo, hi)
    violation = float(max(0.0, (lower - rows @ du).max())) if n_obs else 0.0
    return du, rest, status, found, fb, dt, violation


def solve_qp(arrays: tuple, n_clf: int, backend: QPBackend) -> QPSolution:
    """Solve the QP of :func:`safety_filter.qp.unified_arrays` (``n_clf = 2``) or of
    :func:`safety_filter.qp.filter_arrays` (``n_clf = 0``) and return the record."""
    Hq, f, A, bu, bl, h, binding, _, feas = arrays
    du, rest, status, found, fb, dt, viol = solve_arrays(Hq, f, A, bu, bl, feas, n_clf, backend)
    return QPSolution(
        Delta_u=du, slack=rest if n_clf else np.zeros(0), h=h.copy(),
        binding_estimate=binding.copy(), status=status, found=found, fallback=fb,
        solve_time=dt, violation=viol,
    )  # fmt: skip


def fallback_change(
    A: np.ndarray, bu: np.ndarray, bl: np.ndarray, n_clf: int, n_obs: int, fallback: bool
) -> tuple[np.ndarray, float]:
    """(Delta_u, violation) when no solution is applied: the max-effort fallback if
    ``fallback``, else Delta_u = 0 clipped to the box (hold the command)."""
    lo, hi = bl[:4], bu[:4]
    rows = A[n_clf:, :4]
    lower = bl[4 + n_clf :]
    du = max_effort(rows, lower, lo, hi) if fallback else np.clip(0.0, lo, hi)
    violation = float(max(0.0, (lower - rows @ du).max())) if n_obs else 0.0
    return du, violation


# ------------------------------------------------------------------ compiled steps


@njit(cache=True)
def _no_solution(w: np.ndarray, n: int, n_clf: int, n_obs: int, fallback: bool) -> float:
    """:func:`fallback_change` in the kernel: writes du (and zero further variables) and
    returns the violation, or -1.0 (nothing applied) when the max-effort linear program has
    more than ``MAX_LP_ROWS`` rows after pruning (Python solves it,
    :func:`safety_filter.fallback.max_effort`)."""
    m = n_clf + n_obs
    b = buffer_views(w, n, m, n_obs)
    A, bu, bl, du, rest = b.A, b.bu, b.bl, b.du, b.rest
    lo, hi = bl[:4], bu[:4]
    if fallback and n_obs > 0:
        if max_effort_into(A[n_clf:], bl[4 + n_clf :], lo, hi, du) < 0:
            return -1.0
    else:
        for i in range(4):
            du[i] = min(max(0.0, lo[i]), hi[i])
    for i in range(n - 4):
        rest[i] = 0.0
    viol = 0.0
    for j in range(n_obs):
        r = n_clf + j
        gap = bl[4 + r] - (A[r, 0] * du[0] + A[r, 1] * du[1] + A[r, 2] * du[2] + A[r, 3] * du[3])
        viol = max(viol, gap)
    return viol


@njit(cache=True)
def _solve_built(w: np.ndarray, n: int, n_clf: int, n_obs: int, mem: np.ndarray):
    """(code, exitflag, solve time s, violation) for the QP in the block w (see
    :func:`solve_arrays`). Without a solution the fallback (or hold) is applied here
    (CODE_*_APPLIED), unless its linear program is too large for the kernel: then the code
    asks Python for it (CODE_FALLBACK, CODE_FAILED)."""
    m = n_clf + n_obs
    b = buffer_views(w, n, m, n_obs)
    A, bu, bl, feas, du, rest, x = b.A, b.bu, b.bl, b.feas, b.du, b.rest, b.x
    for j in range(n_obs):
        if feas[j] < 0.0:
            viol = _no_solution(w, n, n_clf, n_obs, True)
            if viol < 0.0:
                return CODE_FALLBACK, 0, 0.0, 0.0
            return CODE_FALLBACK_APPLIED, 0, 0.0, viol
    flag, dt = daqp_quadprog_bound(mem)
    if flag != 1 and flag != 2:
        viol = _no_solution(w, n, n_clf, n_obs, n_obs > 0)
        if viol < 0.0:
            return CODE_FAILED, flag, dt, 0.0
        return CODE_FAILED_APPLIED, flag, dt, viol
    for i in range(4):
        du[i] = min(max(x[i], bl[i]), bu[i])
    for i in range(n - 4):
        rest[i] = x[4 + i]
    viol = 0.0
    for j in range(n_obs):
        r = n_clf + j
        gap = bl[4 + r] - (A[r, 0] * du[0] + A[r, 1] * du[1] + A[r, 2] * du[2] + A[r, 3] * du[3])
        viol = max(viol, gap)
    return CODE_SOLVED, flag, dt, viol


@njit(cache=True)
def book(counts: np.ndarray, dec: np.ndarray, code: int, n_obs: int) -> None:
    """Book one filtered sample's decision: the counters and the outcome in ``dec``.

    The one place of the rules: every filtered sample counts a step; a sample without a
    solution (CODE_FALLBACK*, CODE_FAILED*) applies the max-effort fallback when there are
    barrier rows (else it holds the command) and counts as infeasible when a barrier row
    cannot be met in the box or DAQP reports infeasibility (exitflag -1), else as a solver
    failure; a sample intervenes when the applied command differs from the nominal (the
    projected nominal was not safe and a change was applied). A non-finite plant state
    (CODE_NON_FINITE_STATE) counts as a fallback and a solver failure, and intervenes.
    """
    counts[STEPS] += 1
    safe = dec[SAFE] > 0.0
    intervened = False
    fell_back = False
    if code == CODE_INTERVENED:
        intervened = True
    elif code == CODE_NON_FINITE_STATE:  # never the nominal: the fail-closed command
        fell_back = intervened = True
        counts[FALLBACKS] += 1
        counts[FAILED] += 1
    elif code != CODE_INACTIVE and code != CODE_SOLVED:
        fallback_code = code == CODE_FALLBACK or code == CODE_FALLBACK_APPLIED
        fell_back = fallback_code or n_obs > 0
        if fell_back:
            counts[FALLBACKS] += 1
        if fallback_code or dec[FLAG] == -1.0:
            counts[INFEASIBLE] += 1
        else:
            counts[FAILED] += 1
        intervened = not safe
    if intervened:
        counts[INTERVENTIONS] += 1
    dec[INTERVENED] = 1.0 if intervened else 0.0
    dec[FELL_BACK] = 1.0 if fell_back else 0.0


@njit(cache=True)
def fail_closed(s: np.ndarray, w: np.ndarray, n_obs: int, dec: np.ndarray) -> None:
    """The filter's answer to a non-finite plant state s (fail closed, never the nominal):
    the command ``out`` = zero force on both thrusters (mu = 0 N) with each azimuth held
    where its state is finite (else 0 rad); Delta_u (``du``, ``du_nom``), h and feas are NaN
    (unknown), the violation 0. Writes into the filter's block w and ``dec``."""
    b = buffer_views(w, 4, n_obs, n_obs)
    h, feas, du_nom, du, out = b.h, b.feas, b.du_nom, b.du, b.out
    out[0] = 0.0
    out[1] = 0.0
    for i in range(2):
        al = s[ALPHA.start + i]
        out[2 + i] = wrap_angle(al) if math.isfinite(al) else 0.0
    for i in range(4):
        du[i] = math.nan
        du_nom[i] = math.nan
    for j in range(n_obs):
        h[j] = math.nan
        feas[j] = math.nan
    dec[SAFE] = 0.0
    dec[FLAG] = 0.0
    dec[SOLVE_TIME] = 0.0
    dec[VIOLATION] = 0.0


@njit(cache=True, inline="always")
def _state_finite(s: np.ndarray) -> bool:
    """Whether the plant part of the state (eta, nu, mu, alpha: asv_gym.state.PLANT) is
    finite."""
    for i in range(PLANT.start, PLANT.stop):
        if not math.isfinite(s[i]):
            return False
    return True


@njit(cache=True, inline="always")
def _filter_finish(core: FilterCore, s: np.ndarray, safe: bool) -> int:
    """Solve the built QP unless the projected nominal is safe, write the applied command
    into ``out`` when it differs from the nominal, fill ``dec`` and book the sample."""
    n_obs = core.obs.shape[0]
    w, dec = core.w, core.dec
    if safe and not core.cst.always:
        code, flag, dt, viol = CODE_INACTIVE, 0, 0.0, 0.0
    else:
        code, flag, dt, viol = _solve_built(w, 4, 0, n_obs, core.mem)
        applied = code == CODE_FALLBACK_APPLIED or code == CODE_FAILED_APPLIED
        if (code == CODE_SOLVED or applied) and not safe:
            b = buffer_views(w, 4, n_obs, n_obs)
            du, out = b.du, b.out
            mu0, alpha0 = s[MU], s[ALPHA]
            out[0] = mu0[0] + du[0]
            out[1] = mu0[1] + du[1]
            out[2] = wrap_angle(alpha0[0] + du[2])
            out[3] = wrap_angle(alpha0[1] + du[3])
            if not applied:
                code = CODE_INTERVENED
    dec[SAFE] = 1.0 if safe else 0.0
    dec[FLAG] = flag
    dec[SOLVE_TIME] = dt
    dec[VIOLATION] = viol
    book(core.counts, dec, code, n_obs)
    return code


@njit(cache=True, inline="always")
def _barriers(core: FilterCore) -> Barriers:
    """The obstacles and robust terms of the core as the barrier rows read them."""
    return Barriers(core.obs, core.est, core.rp, closest_point, core.term)


@njit(cache=True, inline="always")
def _filter_build(core: FilterCore, s: np.ndarray, cmd: np.ndarray) -> float:
    """Build the filter QP at s for the nominal cmd; the smallest barrier residual."""
    v = filter_views(core.w, core.obs.shape[0])
    qp = QPArrays(v.Hq, v.f, v.A, v.bu, v.bl, v.h, core.binding, v.c, v.feas)
    return shield_qp_arrays(s, cmd, core.cst, _barriers(core), qp, v.du_nom)


@njit(cache=True)
def filter_build(core: FilterCore, s: np.ndarray, cmd: np.ndarray) -> float:
    """Build the filter QP of the core at the plant state s for the nominal command cmd (4,)
    (no check, no solve, nothing booked): the smallest barrier residual at the projected
    nominal change (for a backend solved from Python)."""
    return _filter_build(core, s, cmd)


@njit(cache=True, inline="always")
def _filter_sample(core: FilterCore, s: np.ndarray, cmd: np.ndarray, build_only: bool) -> int:
    for i in range(4):
        if not math.isfinite(cmd[i]):
            return CODE_BAD_COMMAND
    if not _state_finite(s):
        n_obs = core.obs.shape[0]
        fail_closed(s, core.w, n_obs, core.dec)
        book(core.counts, core.dec, CODE_NON_FINITE_STATE, n_obs)
        return CODE_NON_FINITE_STATE
    worst = _filter_build(core, s, cmd)
    safe = worst >= 0.0 or core.obs.shape[0] == 0
    if build_only:
        return CODE_INACTIVE
    return _filter_finish(core, s, safe)


@njit(cache=True)
def filter_step(core: FilterCore, s: np.ndarray, cmd: np.ndarray, build_only: bool) -> int:
    """One sample of the filter in one call: build the QP at the plant state s for the
    nominal command cmd, skip it when the projected nominal is safe (unless ``always``),
    solve it with DAQP's C routine, clip, write the applied command into ``out`` and book the
    sample (:func:`book`). Returns the code (CODE_*); the rest of the decision is in
    ``core.dec``. A non-finite plant state gives CODE_NON_FINITE_STATE and the command of
    :func:`fail_closed`, never the nominal. ``build_only`` stops after the build (for a
    robust term whose margins are added in Python, then :func:`filter_finish`; nothing is
    booked, the code is CODE_INACTIVE)."""
    return _filter_sample(core, s, cmd, build_only)


@njit(cache=True, inline="always")
def _shield_sample(core, a_in, s, a, cmd, act):
    for i in range(4):
        if not math.isfinite(a_in[i]):
            return CODE_BAD_ACTION
    for i in range(4):
        a[i] = min(max(a_in[i], -1.0), 1.0)
    thr = core.cst.thr
    action_to_command_into(a, thr, cmd)
    code = _filter_sample(core, s, cmd, False)
    if core.dec[INTERVENED] > 0.0 and (
        code == CODE_INTERVENED or code == CODE_FALLBACK_APPLIED or code == CODE_FAILED_APPLIED
        or code == CODE_NON_FINITE_STATE
    ):  # fmt: skip
        n_obs = core.obs.shape[0]
        out = buffer_views(core.w, 4, n_obs, n_obs).out
        command_to_action_into(out, thr, act)
    return code


@njit(cache=True)
def shield_step(
    core: FilterCore, a_in: np.ndarray, s: np.ndarray, a: np.ndarray, cmd: np.ndarray,
    act: np.ndarray,
) -> int:  # fmt: skip
    """One ``Shield.step`` in one call: the action a_in (4,) checked finite and clipped to
    [-1, 1] into ``a``, mapped to the nominal command ``cmd`` (asv_gym.actions), filtered by
    :func:`filter_step`, and, when the kernel wrote an applied command that differs from the
    nominal, mapped back into ``act``. Returns filter_step's code (CODE_BAD_ACTION when a_in
    is not finite; a_in is never written)."""
    return _shield_sample(core, a_in, s, a, cmd, act)


@njit(cache=True)
def filter_finish(core: FilterCore, s: np.ndarray, safe: bool) -> int:
    """The solve half of :func:`filter_step` after Python added the robust margins."""
    return _filter_finish(core, s, safe)


@njit(cache=True, inline="always")
def _unified_build(core: FilterCore, s: np.ndarray, eta_d: np.ndarray, z: np.ndarray) -> None:
    n_obs = core.obs.shape[0]
    b = buffer_views(core.w, 6, 2 + n_obs, n_obs)
    qp = QPArrays(b.Hq, b.f, b.A, b.bu, b.bl, b.h, core.binding, b.c, b.feas)
    unified_qp_arrays(s, eta_d, z, core.cst, _barriers(core), qp, b.aux)


@njit(cache=True)
def unified_build(core: FilterCore, s: np.ndarray, eta_d: np.ndarray, z: np.ndarray) -> None:
    """Build the unified QP of the core (its ``cst`` a
    :class:`~safety_filter.core.UnifiedConstants`) at s, reference eta_d, integral z."""
    _unified_build(core, s, eta_d, z)


@njit(cache=True)
def unified_step(core: FilterCore, s: np.ndarray, eta_d: np.ndarray, z: np.ndarray,
                 build_only: bool):  # fmt: skip
    """One sample of the unified QP (61) in one call: build at s, reference eta_d, integral
    z, solve with DAQP's C routine and clip. Returns (code, exitflag, solve time s,
    violation); ``build_only`` stops after the build (code 0). The core's ``cst`` is a
    :class:`~safety_filter.core.UnifiedConstants`."""
    _unified_build(core, s, eta_d, z)
    if build_only:
        return 0, 0, 0.0, 0.0
    return _solve_built(core.w, 6, 2, core.obs.shape[0], core.mem)


@njit(cache=True)
def unified_finish(core: FilterCore):
    """The solve half of :func:`unified_step` after Python added the robust margins."""
    return _solve_built(core.w, 6, 2, core.obs.shape[0], core.mem)


@njit(cache=True, inline="always")
def unified_applied(code: int) -> bool:
    """Whether :func:`unified_step`'s code leaves nothing to Python: the change it applied
    (solved and clipped, or the kernel's fallback or hold) is in ``du``."""
    return code == CODE_SOLVED or code == CODE_FALLBACK_APPLIED or code == CODE_FAILED_APPLIED


@njit(cache=True)
def unified_book(core: FilterCore, code: int, flag: int) -> None:
    """Book one sample of the unified QP (code CODE_SOLVED ... CODE_FAILED_APPLIED, DAQP's
    exitflag) in the core's counters by :func:`book`'s rules: a step; without a solution a
    fallback when there are barrier rows, and infeasible (a row unmet in the box, or
    exitflag -1) or a solver failure. The controller has no nominal command to keep, so no
    sample intervenes."""
    dec = core.dec
    dec[SAFE] = 1.0
    dec[FLAG] = flag
    book(core.counts, dec, code, core.obs.shape[0])
