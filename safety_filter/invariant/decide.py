"""The shield's decision (I1)/(I2) as one compiled call: the candidate chain x cover x rollout.

At a decision state z with the (refined) nominal u, the candidates are tried in this order
(docs/invariance.md, Section 4):

0. u itself;
1. u with each thruster's force component towards the nearest obstacle removed and the rest
   scaled back to max(|mu_i|, slide_force) (:func:`tangential`, keep=True);
2. the same without rescaling (keep=False);
3. + i. blends of candidate 2 with the backup's command pi_b(z), nominal weight
   ``blends[i]`` (:func:`blend`).

The first candidate c whose check passes is held for ``n_hold`` samples; if none passes, the
backup runs (code :data:`BACKUP`). The check is (I2), the far certificate for the hold
(independent of c, so evaluated once), else (I1): for every current of the cover, "c for
n_hold samples, then pi_b" has value >= delta_gap (:func:`~safety_filter.invariant.check.
ordered_margin`: the cover in a remembered order, the last failing current first, every
rollout stopped at its first sample below delta_gap). Accept / reject does not depend on the
order; :meth:`InvariantFilter.decide_reference` is the readable Python twin over the full
cover in its natural order, and ``tests/test_invariant.py`` checks that both choose the same
candidate and command on sampled states.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from asv_gym.state import PLANT, PSI
from safety_filter.invariant.backup import backup_command, escape_direction
from safety_filter.invariant.check import far_certificate, ordered_margin
from safety_filter.invariant.records import (
    PLAN_HOLD,
    PLAN_NEXT,
    Decision,
    InvariantCore,
    Rollout,
    Scratch,
)

__all__ = [
    "BACKUP", "FAR", "S_BACKUP", "S_BAD", "S_DECIDE", "S_FAR", "S_HELD", "blend", "decide",
    "decide_sample", "follow_plan", "sample", "tangential",
]  # fmt: skip

#: code of :func:`decide` when no candidate passed: the backup pi_b runs
BACKUP = -1
#: code of :func:`decide` when (I2) accepted the first candidate without rollouts
FAR = -2

# codes of :func:`sample` (one sample of the shield between decisions)
S_FAR = 0  # the one-sample far certificate (I2) holds: this sample's nominal, unheld
S_HELD = 1  # the accepted command of the last decision, held
S_BACKUP = 2  # the backup pi_b(z), evaluated afresh
S_DECIDE = 3  # a decision is due: the caller runs :func:`decide`
S_BAD = 4  # the state or the nominal is not finite: nothing is applied


@njit(cache=True)
def tangential(
    z: np.ndarray, u: np.ndarray, keep: bool, slide_force: float, obstacles: np.ndarray,
    out: np.ndarray,
) -> None:  # fmt: skip
    """Write into out (4,) u with each thruster's force component towards the nearest
    obstacle removed (keep: and the rest scaled to max(|mu_i|, slide_force) N)."""
    ex, ey = escape_direction(z, obstacles)
    c, s = math.cos(z[PSI]), math.sin(z[PSI])
    eb0, eb1 = c * ex + s * ey, -s * ex + c * ey  # e in the body frame
    for k in range(4):
        out[k] = u[k]
    for i in range(2):
        fx, fy = u[i] * math.cos(u[2 + i]), u[i] * math.sin(u[2 + i])
        along = fx * eb0 + fy * eb1
        if along < 0.0:
            fx, fy = fx - along * eb0, fy - along * eb1
            m = math.hypot(fx, fy)
            out[i] = max(abs(u[i]), slide_force) if keep else m
            out[2 + i] = math.atan2(fy, fx) if m > 1e-9 else u[2 + i]


@njit(cache=True)
def blend(u: np.ndarray, b: np.ndarray, lam: float, out: np.ndarray) -> None:
    """Write into out (4,), per thruster, the force vector lam f(u) + (1 - lam) f(b) as
    (mu, alpha) commands (alpha of b where the blend vanishes)."""
    for i in range(2):
        fx = lam * u[i] * math.cos(u[2 + i]) + (1.0 - lam) * b[i] * math.cos(b[2 + i])
        fy = lam * u[i] * math.sin(u[2 + i]) + (1.0 - lam) * b[i] * math.sin(b[2 + i])
        m = math.hypot(fx, fy)
        out[i] = m
        out[2 + i] = math.atan2(fy, fx) if m > 1e-9 else b[2 + i]


@njit(cache=True)
def decide(z: np.ndarray, u: np.ndarray, core: InvariantCore, out: np.ndarray) -> int:
    """One decision at z (10,) for the nominal u (4,): the code of the accepted candidate
    (0, 1, 2, 3 + i, see the module docstring; :data:`FAR` if (I2) accepted u), its command
    written into out (4,), or :data:`BACKUP` (out = pi_b(z)). Updates ``core.order`` (K,)."""
    roll, dec, order = core.roll, core.dec, core.order
    for k in range(4):
        out[k] = u[k]
    if far_certificate(z, dec.n_hold, roll) >= roll.far_exit + dec.delta_gap:
        return FAR
    work = Scratch(np.empty(10), np.empty(4))
    if _passes(z, out, roll, dec, order, work):
        return 0
    t = np.empty(4)
    for code in range(1, 3):
        tangential(z, u, code == 1, dec.slide_force, roll.obstacles, t)
        if _passes(z, t, roll, dec, order, work):
            for k in range(4):
                out[k] = t[k]
            return code
    b = np.empty(4)
    backup_command(z, roll.obstacles, roll.plant.thr, roll.k_r, roll.yaw_share, b)
    blends = dec.blends
    for i in range(blends.shape[0]):
        blend(t, b, blends[i], out)
        if _passes(z, out, roll, dec, order, work):
            return 3 + i
    for k in range(4):
        out[k] = b[k]
    return BACKUP


@njit(cache=True)
def decide_sample(
    z: np.ndarray, u: np.ndarray, core: InvariantCore, cand: np.ndarray, out: np.ndarray
) -> tuple[int, int]:
    """The sample of a decision: :func:`decide` (its command into cand (4,)), the plan it
    commits (accepted: cand for ``n_hold`` samples; rejected: the plan committed before
    continues, its held command, then pi_b; the next decision in ``decide_every`` samples)
    and the plan's command at z into out (4,). Returns (decision code, S_HELD or S_BACKUP)."""
    code = decide(z, u, core, cand)
    st = core.plan
    st[PLAN_NEXT] = core.dec.decide_every - 1
    if code != BACKUP:
        held = core.held
        for k in range(4):
            held[k] = cand[k]
        st[PLAN_HOLD] = core.dec.n_hold
    return code, follow_plan(z, core, out)


@njit(cache=True, inline="always")
def _passes(
    z: np.ndarray, c: np.ndarray, roll: Rollout, dec: Decision, order: np.ndarray, work: Scratch
) -> bool:
    """(I1): every cover current's rollout of "c held, then pi_b" has value >= delta_gap."""
    gap = dec.delta_gap
    return ordered_margin(z, c, dec.n_hold, dec.covers, order, roll, gap, work) >= gap


@njit(cache=True)
def sample(z: np.ndarray, u: np.ndarray, core: InvariantCore, out: np.ndarray) -> int:
    """One sample of the shield up to a decision: the code (S_*) and the command in out (4,).

    The committed plan is "``core.held`` for core.plan[PLAN_HOLD] more samples, then pi_b" (plan
    int64 (2,); plan[PLAN_NEXT]: samples until the next decision). If the one-sample far certificate
    (I2) holds, u is applied, the plan becomes pi_b and the next sample decides (Lemma 3);
    else, before a decision is due, the plan's next command (``held`` or pi_b(z)); else
    S_DECIDE (out untouched, the plan unchanged).
    """
    for k in range(PLANT.start, PLANT.stop):
        if not math.isfinite(z[k]):
            return S_BAD
    for k in range(4):
        if not math.isfinite(u[k]):
            return S_BAD
    roll, st, held = core.roll, core.plan, core.held
    if far_certificate(z, 1, roll) >= roll.far_exit + core.dec.delta_gap:
        st[PLAN_HOLD] = 0
        st[PLAN_NEXT] = 0
        for k in range(4):
            held[k] = u[k]
            out[k] = u[k]
        return S_FAR
    if st[PLAN_NEXT] == 0:
        return S_DECIDE
    st[PLAN_NEXT] -= 1
    return follow_plan(z, core, out)


@njit(cache=True)
def follow_plan(z: np.ndarray, core: InvariantCore, out: np.ndarray) -> int:
    """The committed plan's command at z into out: ``core.held`` while core.plan[PLAN_HOLD] > 0
    (counted down), then pi_b(z); S_HELD or S_BACKUP."""
    st = core.plan
    if st[PLAN_HOLD] > 0:
        st[PLAN_HOLD] -= 1
        held = core.held
        for k in range(4):
            out[k] = held[k]
        return S_HELD
    roll = core.roll
    backup_command(z, roll.obstacles, roll.plant.thr, roll.k_r, roll.yaw_share, out)
    return S_BACKUP
