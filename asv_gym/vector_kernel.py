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
"""

from __future__ import annotations

from numba import njit

from safety_filter.qp_arrays import buffer_views
from safety_filter.repeat import plain_decision, shield_decision

__all__ = [
    "RES_CODE",
    "RES_SIZE",
    "RES_STOP",
    "RES_SUBSTEPS",
    "RES_TERMINATION",
    "plain_batch",
    "shield_batch",
]

#: columns of the per-env result rows (int64): substeps run, the loop's stop reason
#: (safety_filter.repeat.STOP_*), the env's termination code of the last substep run, and
#: shield_step's code of the stopping (or last) substep (0 unshielded)
RES_SUBSTEPS, RES_STOP, RES_TERMINATION, RES_CODE = 0, 1, 2, 3
RES_SIZE = 4


@njit(cache=True)
def _gather_env(env, i, obs, s, eta_d, dist):
    """Copy env i's observation, state, reference and distances into the batch rows."""
    buf = env.buf
    obs[i, :] = buf.obs
    s[i, :] = buf.s
    eta_d[i, :, :] = buf.eta_d
    d = buf.dist
    if dist.shape[1] == d.shape[0]:  # the batch's obstacle count (else Python gathers)
        dist[i, :] = d


@njit(cache=True)
def plain_batch(actions, envs, run, clocks, tallies, res, gather, obs, s, eta_d, dist):
    """Env i runs up to ``run[i]`` substeps (0: none) with the action row i; rows with
    ``gather[i]`` are copied into the batch arrays afterwards."""
    for i in range(len(envs)):
        env = envs[i]
        if run[i] > 0:
            k, stop, tc = plain_decision(run[i], actions[i], env, clocks[i], tallies[i])
            res[i, RES_SUBSTEPS] = k
            res[i, RES_STOP] = stop
            res[i, RES_TERMINATION] = tc
            res[i, RES_CODE] = 0
        if gather[i]:
            _gather_env(env, i, obs, s, eta_d, dist)


@njit(cache=True)
def shield_batch(
    actions, envs, filts, run, clocks, tallies, res, gather, obs, s, eta_d, dist, a, cmd, act,
    h, binding, counts, lam, pens,
):  # fmt: skip
    """:func:`plain_batch` with the shield of filter i on every substep of env i; ``a``,
    ``cmd``, ``act`` (N, 4) are the decision loop's clipped action, nominal command and
    mapped-back applied action of each env's last substep; ``lam`` is the intervention
    penalty's weight (the decision loop's, 0: none) and ``pens[i]`` the penalty of env i's
    last substep. Gathered rows also copy the filter's h (58), binding estimates and
    counters."""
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
            _gather_env(env, i, obs, s, eta_d, dist)
            n_obs = filt.obs.shape[0]
            if h.shape[1] == n_obs:
                h[i, :] = buffer_views(filt.w, 4, n_obs, n_obs)[5]
                binding[i, :] = filt.binding
            counts[i, :] = filt.counts
