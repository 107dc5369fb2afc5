"""Running benchmark episodes: the per-physics-step record, one episode, and the jobs.

Every episode records each 0.01 s physics step (:class:`safety_filter.step_log.StepLog`: time,
plant state, reference, obstacle distances, cost, reward and the step's QP solve time), even
for an agent that decides every k steps. A closed loop with a fused decision loop (the PPO
rows, :attr:`benchmarks.controllers.Rig.chain`) runs ``ActionRepeat(k)(rig.env)`` and the
loop writes the record (:mod:`safety_filter.repeat`); a CLF-(CBF-)QP controller's compiled
closed loop (:attr:`benchmarks.controllers.Rig.loop`, :mod:`baselines.closed_loop`) runs
the episode and writes the record; any other runs the stack
``[ActionRepeat(k)](Recorder(rig.env))``, the :class:`Recorder` below the decision-rate
wrapper. The record, and so every metric, is the same either way. Episodes are independent
jobs (controller x case) run on a :class:`benchmarks.backend.Backend` (local processes or
Ray); each worker builds its own env and controller per job (numba's on-disk cache compiles
each kernel once).
"""

from __future__ import annotations

import logging
import math
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, SupportsFloat

import gymnasium as gym
import numpy as np

from asv_gym.plotting import History
from asv_gym.wrappers import ActionRepeat
from benchmarks.backend import Backend, run_all
from benchmarks.controllers import CONTROLLERS, INVARIANT, Rig, build_rig
from benchmarks.journal import Journal
from benchmarks.metrics import ControlLog, EpisodeMetrics, episode_metrics
from benchmarks.suite import Case
from safety_filter.step_log import StepLog, log_reset, new_step_log

__all__ = [
    "EpisodeRecord",
    "EpisodeResult",
    "Job",
    "RecordError",
    "Recorder",
    "job_cost",
    "log_history",
    "record_episode",
    "run_episode",
    "run_job",
    "run_jobs",
]

logger = logging.getLogger(__name__)

#: Sample period (s) of the histories kept for the plots.
PLOT_PERIOD = 0.1


class RecordError(RuntimeError):
    """An episode's per-step record does not have one row per physics step."""


def _new_log(base: Any) -> StepLog:
    """An empty record for an episode of the env ``base`` (just reset): a row per physics
    step of its scenario's duration, the reset's and one spare."""
    n = math.ceil(base.scenario.duration / base.dt - 1e-9) + 2
    return new_step_log(n, base.obstacles.shape[0])


def log_history(log: StepLog, obstacles: np.ndarray, label: str, every: int = 1) -> History:
    """The record ``log`` so far as a History (every ``every``-th sample)."""
    sl = slice(0, int(log.n[0]), every)
    t = log.t[sl].copy()
    return History(
        t=t,
        state=log.state[sl].copy(),
        eta_d=log.eta_d[sl].copy(),
        distances=log.dist[sl].copy(),
        cost=log.cost[sl].copy(),
        reward=log.reward[sl].copy(),
        action=np.full((len(t), 4), math.nan),
        obstacles=np.asarray(obstacles, dtype=float).reshape(-1, 3),
        label=label,
    )


class Recorder(gym.Wrapper):
    """Records every step of the wrapped physics-step env into a
    :class:`~safety_filter.step_log.StepLog` (:attr:`log`, also read through the attributes
    ``t``, ``state``, ``eta_d``, ``dist``, ``cost``, ``reward``, ``qp_time`` and ``n``) from
    the step's info: time, plant state, reference, obstacle distances, and the QP solver
    time of the step (the nominal controller's, set in :attr:`pending_qp_time` before the
    step, plus the shield's from ``info["shield"]``).

    With ``full_reports`` False, a shield inside (one with the substep protocol of
    :class:`asv_gym.wrappers.ActionRepeat`) is stepped as for a substep that another
    follows: a step whose QP was inactive, and that neither terminates nor truncates, then
    returns the shield's short report (no QP was solved: its solve time is 0), so the infos
    this wrapper returns carry the full report only at the episode's end. The record is the
    same either way; :func:`run_episode` reads no other info."""

    def __init__(self, env: gym.Env, full_reports: bool = True) -> None:
        super().__init__(env)
        self.full_reports = bool(full_reports)
        self._substep = getattr(type(env), "substep", None)  # the env's side of the protocol
        self.pending_qp_time = 0.0
        self.last_shield: dict[str, Any] | None = None
        self._bind(new_step_log(1, 0))

    t = property(lambda self: self.log.t)
    state = property(lambda self: self.log.state)
    eta_d = property(lambda self: self.log.eta_d)
    dist = property(lambda self: self.log.dist)
    cost = property(lambda self: self.log.cost)
    reward = property(lambda self: self.log.reward)
    qp_time = property(lambda self: self.log.qp_time)
    n = property(lambda self: int(self.log.n[0]), doc="rows recorded")

    def _bind(self, log: StepLog) -> None:
        """Record into ``log`` from its row count on (the hot path keeps its columns and row
        index as plain attributes: NamedTuple and 1-element array reads cost more)."""
        self.log = log
        self._rows = log.t.shape[0]
        self._i = int(log.n[0])
        self._n = log.n
        self._cols = (log.t, log.state, log.eta_d, log.dist, log.cost, log.reward, log.qp_time)

    def _put(self, info: dict[str, Any], reward: float, qp_time: float) -> None:
        i = self._i
        if i >= self._rows:
            raise RecordError(f"more steps than the {self._rows} rows of the record")
        t, state, eta_d, dist, cost, rew, qpt = self._cols
        t[i] = info["t"]
        state[i] = info["state"]
        eta_d[i] = info["eta_d"]
        dist[i] = info["distances"]
        cost[i] = info["cost"]
        rew[i] = reward
        qpt[i] = qp_time
        self._i = i + 1
        self._n[0] = i + 1

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._bind(_new_log(self.env.unwrapped))
        self.last_shield = None
        self.pending_qp_time = 0.0
        self._put(info, math.nan, 0.0)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        return self.substep(action, True)

    def substep(
        self, action: Any, last: bool
    ) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """``step`` under the substep protocol of :class:`asv_gym.wrappers.ActionRepeat`,
        passed on to the env inside when it has that side of it (``last`` False throughout
        without ``full_reports``). A shield's short report (a step whose QP was inactive)
        has no solve time: none was solved, 0 is recorded; the counters are read from the
        full report of the episode's last step."""
        sub = self._substep
        if sub is None:
            obs, reward, terminated, truncated, info = self.env.step(action)
        else:
            obs, reward, terminated, truncated, info = sub(
                self.env, action, last and self.full_reports
            )
        qp = self.pending_qp_time
        self.pending_qp_time = 0.0
        rep = info.get("shield")
        if rep is not None and "counters" in rep:  # a full report (see substep)
            qp += float(rep["solve_time"])
            self.last_shield = rep
        self._put(info, float(reward), qp)
        return obs, reward, terminated, truncated, info

    def history(self, obstacles: np.ndarray, label: str, every: int = 1) -> History:
        """The record so far as a History (every ``every``-th sample)."""
        return log_history(self.log, obstacles, label, every)


def _run_loop(env: gym.Env, rig: Rig, obs: Any, before_step: Any) -> tuple[dict[str, Any], float]:
    """The closed loop from the reset's ``obs`` to the episode's end: (last info, wall s)."""
    predict = rig.policy.predict
    start: np.ndarray | None = np.ones(1, dtype=bool)
    t0 = time.perf_counter()
    while True:
        action, _ = predict(obs, None, start, True)
        start = None  # no episode start (SB3's default), without a per-step np.any
        if before_step is not None:
            before_step()
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return info, time.perf_counter() - t0


class EpisodeRecord(NamedTuple):
    """What :func:`record_episode` keeps of one episode."""

    log: StepLog  # one row per physics step (row 0: the reset)
    counters: dict[str, int] | None  # the shield's counters at the end (None: no shield)
    termination: str  # info["termination"] of the last step
    wall: float  # wall time of the closed loop (s)
    env: gym.Env  # the stack that ran it (its unwrapped env holds the episode's scenario)


def _record_fused(rig: Rig, seed: int | None) -> EpisodeRecord:
    """One episode in the fused decision loop, which writes the record."""
    chain = rig.chain
    if rig.qp is not None:
        raise ValueError("a fused rig records no nominal QP's solve time: give qp=None")
    env = ActionRepeat(rig.env, rig.repeat)
    obs, _ = env.reset(seed=seed)
    base = env.unwrapped
    log = _new_log(base)
    log_reset(log, base.core, base.t)
    chain.log = log
    try:
        info, wall = _run_loop(env, rig, obs, None)
    finally:
        chain.log = None
    rows = int(log.n[0])
    if rows != base.step_count + 1:
        raise RecordError(
            f"the fused record has {rows} rows for {base.step_count} physics steps and the "
            f"reset (of {log.t.shape[0]} rows): a decision ran outside the fused loop"
        )
    return EpisodeRecord(log, chain.counters(), str(info.get("termination")), wall, env)


def _record_closed(rig: Rig, seed: int | None) -> EpisodeRecord:
    """One episode in the controller's compiled closed loop, which writes the record."""
    loop = rig.loop
    if rig.qp is not None or rig.repeat != 1:
        raise ValueError("a closed-loop rig decides every step and records its QP: give "
                         "qp=None, repeat=1")  # fmt: skip
    _, _ = rig.env.reset(seed=seed)
    base = rig.env.unwrapped
    log = _new_log(base)
    log_reset(log, base.core, base.t)
    t0 = time.perf_counter()
    info = loop.run_episode(log)
    wall = time.perf_counter() - t0
    rows = int(log.n[0])
    if rows != base.step_count + 1:
        raise RecordError(
            f"the closed loop's record has {rows} rows for {base.step_count} physics steps "
            f"and the reset (of {log.t.shape[0]} rows)"
        )
    return EpisodeRecord(log, loop.chain.counters(), str(info.get("termination")), wall,
                         rig.env)  # fmt: skip


def _record_stepwise(rig: Rig, seed: int | None) -> EpisodeRecord:
    """One episode with the :class:`Recorder` below the decision-rate wrapper."""
    rec = Recorder(rig.env, full_reports=False)
    env = ActionRepeat(rec, rig.repeat) if rig.repeat > 1 else rec
    obs, _ = env.reset(seed=seed)
    qp = rig.qp

    def pending() -> None:
        rec.pending_qp_time = qp.solve_time

    info, wall = _run_loop(env, rig, obs, None if qp is None else pending)
    counters = None if rec.last_shield is None else rec.last_shield["counters"]
    return EpisodeRecord(rec.log, counters, str(info.get("termination")), wall, env)


def record_episode(rig: Rig, seed: int | None = None) -> EpisodeRecord:
    """One episode of ``rig`` and its per-physics-step record: written by the fused loop
    when the rig declares one (:attr:`~benchmarks.controllers.Rig.chain`), by the compiled
    closed loop (:attr:`~benchmarks.controllers.Rig.loop`), else by a :class:`Recorder`
    (see the module docstring)."""
    if rig.chain is not None:
        return _record_fused(rig, seed)
    if rig.loop is not None:
        return _record_closed(rig, seed)
    return _record_stepwise(rig, seed)


def run_episode(
    rig: Rig, label: str = "", seed: int | None = None, keep_history: bool = False
) -> tuple[EpisodeMetrics, np.ndarray, History | None]:
    """One episode of ``rig``: (metrics, per-step QP solve times (s), plot history or None)."""
    ep = record_episode(rig, seed)
    log, counters, base = ep.log, ep.counters, ep.env.unwrapped
    n = int(log.n[0])
    n_steps = n - 1
    fallbacks = infeasible = interventions = shield_steps = 0
    if counters is not None:
        shield_steps, interventions = counters["steps"], counters["interventions"]
        fallbacks, infeasible = counters["fallbacks"], counters["infeasible"]
    if rig.counters is not None:
        c = rig.counters()
        fallbacks += c["fallback"]
        infeasible += c["infeasible"]
    st = log.qp_time[1:n]
    st = st[st > 0.0]
    control = ControlLog(st, shield_steps, interventions, fallbacks, infeasible, n_steps, ep.wall)
    full = log_history(log, base.obstacles, label)
    goal = base.scenario.waypoints[-1]
    m = episode_metrics(full, control, goal, termination=ep.termination)
    hist = None
    if keep_history:
        every = max(1, round(PLOT_PERIOD / base.dt))
        hist = log_history(log, base.obstacles, label, every)
    ep.env.close()
    return m, st.astype(np.float32), hist


@dataclass(frozen=True)
class Job:
    """One episode: ``controller`` (a name of :data:`CONTROLLERS`) on ``case``; ``seed`` is
    the benchmark seed; ``agent`` the PPO agent path; ``keep_history`` keeps the trajectory
    (at :data:`PLOT_PERIOD`) for the plots."""

    controller: str
    case: Case
    seed: int
    agent: str | None = None
    keep_history: bool = False

    def case_seed(self) -> int:
        """A seed for this case (same for every controller: paired random actions)."""
        ss = np.random.SeedSequence([self.seed, self.case.index + 1])
        return int(ss.generate_state(1)[0])


@dataclass(frozen=True)
class EpisodeResult:
    """The outcome of a :class:`Job`; ``error`` holds the traceback when it failed."""

    controller: str
    case: str
    index: int
    metrics: EpisodeMetrics | None
    solve_times: np.ndarray
    history: History | None = None
    error: str | None = None


def run_job(job: Job) -> EpisodeResult:
    """Build and run one job; failures are returned (with the traceback), not raised."""
    try:
        seed = job.case_seed()
        rig = build_rig(CONTROLLERS[job.controller], job.case.scenario, seed, job.agent)
        m, st, hist = run_episode(rig, job.controller, seed, job.keep_history)
        return EpisodeResult(job.controller, job.case.name, job.case.index, m, st, hist)
    except Exception:
        return EpisodeResult(
            job.controller, job.case.name, job.case.index, None, np.zeros(0, np.float32),
            error=traceback.format_exc(),
        )  # fmt: skip


def run_jobs(
    jobs: Sequence[Job],
    backend: Backend | int = 1,
    progress: bool = True,
    journal: Journal | None = None,
) -> list[EpisodeResult]:
    """Run ``jobs`` on ``backend`` (an int: that many local processes, 1: this process);
    results in job order. With ``journal``, its finished jobs are not run again and each new
    result is added to it as it arrives."""
    if not isinstance(backend, Backend):
        backend = Backend("process", backend)
    # longest first: the pool's last jobs are then short, so no worker idles long at the end
    order = sorted(range(len(jobs)), key=lambda i: -job_cost(jobs[i]))
    done = run_all(backend, run_job, [jobs[i] for i in order], journal, progress)
    out: list[EpisodeResult] = [None] * len(jobs)  # type: ignore[list-item]
    for i, r in zip(order, done, strict=True):
        out[i] = r
    return out


#: Relative wall time of one physics step of a closed loop (clf-qp alone: 1), by nominal
#: policy and by shield, measured on the default benchmark; only the order of the jobs
#: depends on it (:func:`job_cost`), never a result.
NOMINAL_STEP_COST = {"clf-cbf-qp": 1.4, "clf-qp": 1.0, "dp-allocation": 4.4, "ppo": 3.7,
                     "random": 2.8}  # fmt: skip
SHIELD_STEP_COST = {None: 0.0, INVARIANT: 140.0}
#: The step cost added by a CBF-QP shield (every barrier).
CBF_SHIELD_STEP_COST = 0.7


def job_cost(job: Job) -> float:
    """A rough relative wall time of ``job``: its episode's physics steps times the step cost
    of its controller (:data:`NOMINAL_STEP_COST`, :data:`SHIELD_STEP_COST`); it orders the
    jobs, longest first."""
    spec = CONTROLLERS[job.controller]
    step = NOMINAL_STEP_COST.get(spec.nominal, 1.0)
    step += SHIELD_STEP_COST.get(spec.shield, CBF_SHIELD_STEP_COST)
    return job.case.scenario.duration * step
