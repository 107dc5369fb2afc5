"""The compiled batch step of :class:`asv_gym.vector.ASVFerryVectorEnv`: N envs in one call.

The batch kernels loop over N env records (a typed List of :class:`asv_gym.core.EnvCore`
and, shielded, one of :class:`safety_filter.core.FilterCore`) and run each env's decision
with the single env's fused decision loop of :mod:`safety_filter.repeat` (its plain and
shielded kernels, :class:`~safety_filter.repeat.FusedChain`'s): the same compiled physics step
(:func:`asv_gym.env.advance`), shield step (:func:`safety_filter.solve.shield_step`, which
books the filter's counters) and per-substep bookkeeping (the clock, ActionRepeat's sums in
the tally) as one env under ``ActionRepeat(Shield(env), k)``. Nothing of the physics, the
filter or the bookkeeping is written here; the kernels only route the batch's rows and copy
each env's buffers into the batch arrays (``gather``) for the batched observation and info.

The kernels take one record, :class:`BatchCore` (a numba structref, one pointer to unbox like
:class:`asv_gym.core.EnvCore`), built once by the vector env and rebuilt only when its batch
arrays are reallocated: the env records and the batch arrays, grouped as :class:`BatchRows`
(the decision loop's per-env rows), :class:`Gathered` (the rows copied from each env's
buffers) and, shielded, :class:`ShieldRows` (the shield's rows of each env's last substep).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.experimental import structref
from numba.typed import List

from asv_gym.core import HULL_MIN
from safety_filter.qp_arrays import buffer_views
from safety_filter.repeat import plain_decision, shield_decision

__all__ = [
    "RES_CODE",
    "RES_SIZE",
    "RES_STOP",
    "RES_SUBSTEPS",
    "RES_TERMINATION",
    "BatchCore",
    "BatchRows",
    "Gathered",
    "ShieldRows",
    "new_batch",
    "plain_batch",
    "shield_batch",
]

#: columns of the per-env result rows (int64): substeps run, the loop's stop reason
#: (safety_filter.repeat.STOP_*), the env's termination code of the last substep run, and
#: shield_step's code of the stopping (or last) substep (0 unshielded)
RES_SUBSTEPS, RES_STOP, RES_TERMINATION, RES_CODE = 0, 1, 2, 3
RES_SIZE = 4


class BatchRows(NamedTuple):
    """The per-env rows the decision loop reads and writes (row i: env i)."""

    actions: np.ndarray  # (N, 4) the decision's action of each env
    clocks: np.ndarray  # (N, 4) int64, safety_filter.repeat's clock (C_STEP ...)
    tallies: np.ndarray  # (N, TALLY_SIZE) safety_filter.repeat's tally (T_REWARD ...)
    res: np.ndarray  # (N, RES_SIZE) int64, the results RES_SUBSTEPS ... of the decision


class Gathered(NamedTuple):
    """The rows copied from each env's buffers (asv_gym.core.EnvBuffers) after a decision."""

    obs: np.ndarray  # (N, obs size) float32 observations
    s: np.ndarray  # (N, 13) states, layout in asv_gym.state
    eta_d: np.ndarray  # (N, 3, 3) reference rows eta_d, eta_d_dot, eta_d_ddot
    dist: np.ndarray  # (N, n) d_j of eq. (57) (m); (N, 0) when the envs' n differ
    hull: np.ndarray  # (N,) the last substep's least hull clearance (m, asv_gym.hull)


class ShieldRows(NamedTuple):
    """The shield's rows of each env's last substep (the decision loop's outputs) and the
    rows copied from each filter's buffers."""

    a: np.ndarray  # (N, 4) the clipped action
    cmd: np.ndarray  # (N, 4) the nominal command (N, N, rad, rad)
    act: np.ndarray  # (N, 4) the applied command mapped back to an action
    pens: np.ndarray  # (N,) the intervention penalty
    h: np.ndarray  # (N, n) h of eq. (58) (m); (N, 0) when the envs' n differ
    binding: np.ndarray  # (N, n) int64, the binding estimates
    counts: np.ndarray  # (N, len(safety_filter.core.COUNTERS)) int64, the filter's counters


@structref.register
class BatchCoreType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class BatchCore(structref.StructRefProxy):
    """envs, filts, rows, out, shield: a typed List of the N envs' EnvCore, one of their
    FilterCore (None unshielded), the BatchRows, the Gathered rows and the ShieldRows (None
    unshielded). The Lists are shared: binding env i anew is ``envs[i] = core``."""


structref.define_proxy(BatchCore, BatchCoreType, ["envs", "filts", "rows", "out", "shield"])


@njit(cache=True)
def _new_batch(envs, filts, rows, out, shield):
    return BatchCore(envs, filts, rows, out, shield)


def new_batch(
    envs: List, filts: List | None, rows: BatchRows, out: Gathered, shield: ShieldRows | None
) -> BatchCore:
    """The BatchCore of these records (the Lists and arrays are shared, not copied)."""
    return _new_batch(envs, filts, rows, out, shield)


@njit(cache=True)
def _gather_env(env, i, out):
    """Copy env i's observation, state, reference, distances and hull clearance into the
    batch rows."""
    buf = env.buf
    out.hull[i] = buf.aux[HULL_MIN]
    out.obs[i, :] = buf.obs
    out.s[i, :] = buf.s
    out.eta_d[i, :, :] = buf.eta_d
    d = buf.dist
    if out.dist.shape[1] == d.shape[0]:  # the batch's obstacle count (else Python gathers)
        out.dist[i, :] = d


@njit(cache=True)
def plain_batch(batch, run, gather):
    """Env i runs up to ``run[i]`` substeps (0: none) with the action row i; rows with
    ``gather[i]`` are copied into the batch arrays afterwards."""
    envs, rows, out = batch.envs, batch.rows, batch.out
    actions, clocks, tallies, res = rows.actions, rows.clocks, rows.tallies, rows.res
    for i in range(len(envs)):
        env = envs[i]
        if run[i] > 0:
            k, stop, tc = plain_decision(run[i], actions[i], env, clocks[i], tallies[i])
            res[i, RES_SUBSTEPS] = k
            res[i, RES_STOP] = stop
            res[i, RES_TERMINATION] = tc
            res[i, RES_CODE] = 0
        if gather[i]:
            _gather_env(env, i, out)


@njit(cache=True)
def shield_batch(batch, run, gather, lam):
    """:func:`plain_batch` with the shield of filter i on every substep of env i; the
    ShieldRows' a, cmd, act take the decision loop's clipped action, nominal command and
    mapped-back applied action of each env's last substep and ``pens[i]`` its intervention
    penalty of weight ``lam`` (the decision loop's, 0: none). Gathered rows also copy the
    filter's h (58), binding estimates and counters."""
    envs, filts, rows, out, sh = batch.envs, batch.filts, batch.rows, batch.out, batch.shield
    actions, clocks, tallies, res = rows.actions, rows.clocks, rows.tallies, rows.res
    a, cmd, act, pens = sh.a, sh.cmd, sh.act, sh.pens
    for i in range(len(envs)):
        env = envs[i]
        filt = filts[i]
        if run[i] > 0:
            k, stop, tc, code, pen = shield_decision(
                run[i], actions[i], filt, env, (a[i], cmd[i], act[i]), clocks[i], tallies[i], lam
            )
            pens[i] = pen
            res[i, RES_SUBSTEPS] = k
            res[i, RES_STOP] = stop
            res[i, RES_TERMINATION] = tc
            res[i, RES_CODE] = code
        if gather[i]:
            _gather_env(env, i, out)
            n_obs = filt.obs.shape[0]
            if sh.h.shape[1] == n_obs:
                h = buffer_views(filt.w, 4, n_obs, n_obs).h
                sh.h[i, :] = h
                sh.binding[i, :] = filt.binding
            sh.counts[i, :] = filt.counts
