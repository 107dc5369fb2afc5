"""A per-physics-step record of an episode, written by one compiled function.

:class:`StepLog` holds, one row per physics step (row 0: the reset), what an evaluation
records of a closed loop: the time, the plant state, the reference rows, the obstacle
distances (57), the step's cost and reward, and the shield's QP solve time of the step
(0 when its QP was inactive or there is no shield). :func:`log_step` writes one row from the
env's buffers (:class:`asv_gym.core.EnvBuffers`) right after the step: the fused decision
loop (:mod:`safety_filter.repeat`, given the log by :attr:`FusedChain.log
<safety_filter.repeat.FusedChain.log>`) calls it for every substep it runs, and the Python
path calls the same function for a substep the loop hands back, so the record is written by
one rule either way. Optional: without a log the loop compiles without the calls.

The values are those of the env's ``info`` of the step: ``t`` = ``info["t"]`` (the step
count times dt, s), ``state`` = ``info["state"]``, ``eta_d`` = ``info["eta_d"]``, ``dist``
= ``info["distances"]`` (m), ``cost`` = ``info["cost"]`` (1.0 in a step with a collision),
``reward`` the step's reward (the env's, given by the caller; NaN in the reset row) and
``qp_time`` the shield's ``info["shield"]["solve_time"]`` (s, given by the caller).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.core import COLLIDED, EnvCore

__all__ = ["StepLog", "check_step_log", "log_reset", "log_step", "new_step_log"]


class StepLog(NamedTuple):
    """Rows of an episode's physics steps (row 0: the reset); ``n[0]`` rows written."""

    t: np.ndarray  # (rows,) time after the step (s)
    state: np.ndarray  # (rows, 13) plant state s (asv_gym.state's layout)
    eta_d: np.ndarray  # (rows, 3, 3) reference rows eta_d, eta_d_dot, eta_d_ddot
    dist: np.ndarray  # (rows, n_obs) obstacle distances d_j of (57) (m)
    cost: np.ndarray  # (rows,) 1.0 in a step with a collision, else 0.0
    reward: np.ndarray  # (rows,) the env's reward of the step (NaN in the reset row)
    qp_time: np.ndarray  # (rows,) the shield's QP solve time of the step (s; 0: none)
    n: np.ndarray  # (1,) int64: the rows log_step was asked to write (> rows: overflowed)


def new_step_log(rows: int, n_obs: int) -> StepLog:
    """An empty log of ``rows`` rows for ``n_obs`` obstacles (rows >= 1, n_obs >= 0)."""
    if isinstance(rows, bool) or not isinstance(rows, (int, np.integer)) or rows < 1:
        raise ValueError(f"rows must be an int >= 1, got {rows!r}")
    if isinstance(n_obs, bool) or not isinstance(n_obs, (int, np.integer)) or n_obs < 0:
        raise ValueError(f"n_obs must be an int >= 0, got {n_obs!r}")
    return StepLog(np.empty(rows), np.empty((rows, 13)), np.empty((rows, 3, 3)),
                   np.empty((rows, n_obs)), np.empty(rows), np.empty(rows), np.zeros(rows),
                   np.zeros(1, dtype=np.int64))  # fmt: skip


@njit(cache=True)
def log_step(log: StepLog, env: EnvCore, t: float, reward: float, qp_time: float) -> None:
    """Write the next row of ``log`` from the buffers of ``env`` after its step (see the
    module docstring): the time ``t`` (s), the reward and the shield's solve time (s) of the
    step. A row past the log's end is not written, only counted in ``n``."""
    i = log.n[0]
    log.n[0] = i + 1
    if i >= log.t.shape[0]:
        return
    buf = env.buf
    s, eta_d, dist = buf.s, buf.eta_d, buf.dist
    log.t[i] = t
    for j in range(s.shape[0]):
        log.state[i, j] = s[j]
    for r in range(3):
        for c in range(3):
            log.eta_d[i, r, c] = eta_d[r, c]
    for j in range(min(dist.shape[0], log.dist.shape[1])):  # equal (check_step_log)
        log.dist[i, j] = dist[j]
    log.cost[i] = 1.0 if buf.aux[COLLIDED] > 0.0 else 0.0
    log.reward[i] = reward
    log.qp_time[i] = qp_time


def check_step_log(log: object, n_obs: int) -> StepLog:
    """``log`` if it is a :class:`StepLog` of the arrays :func:`new_step_log` makes for
    ``n_obs`` obstacles, else a ValueError naming what differs."""
    if not isinstance(log, StepLog):
        raise ValueError(f"a step log must be a StepLog (new_step_log), got {type(log).__name__}")
    rows = log.t.shape[0]
    want = ((rows,), (rows, 13), (rows, 3, 3), (rows, n_obs), (rows,), (rows,), (rows,), (1,))
    for name, arr, shape in zip(StepLog._fields, log, want, strict=True):
        kind = np.int64 if name == "n" else np.float64
        if not (isinstance(arr, np.ndarray) and arr.shape == shape and arr.dtype == kind
                and arr.flags.c_contiguous):  # fmt: skip
            raise ValueError(
                f"step log field {name!r}: expected a C-contiguous {np.dtype(kind)} array of "
                f"shape {shape} ({n_obs} obstacles), got {getattr(arr, 'shape', arr)!r}"
            )
    return log


def log_reset(log: StepLog, env: EnvCore, t: float) -> None:
    """The reset row: ``log_step`` with a NaN reward and no solve time."""
    log_step(log, env, t, math.nan, 0.0)
