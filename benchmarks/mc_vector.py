"""A Monte Carlo of random-scenario episodes under the shield, in the compiled vector env.

Each episode is the benchmark scenario (:func:`asv_gym.scenario.benchmark_scenario`: the
straight leg, one 13 m obstacle) for ``--seconds`` s with the benchmark suite's current draw
(:func:`benchmarks.suite.suite_randomization`: beta_c uniform in [0, 360) deg, U_c uniform
in [0, 1.1] m/s) and the obstacle drawn along the path in ``--obstacle-s`` (m; by default
within the first minute's reach, so that every episode meets it) with the suite's lateral
offset in [-8, 8] m (|offset| < 13 m: the obstacle always blocks the path), no area limit.
The nominal policy is ``--policy ahead`` (both thrusters at
:data:`AHEAD` of full thrust, azimuths 0: straight ahead from the start heading, along the
path, into the obstacle), ``tracking`` (the residual action 0 of
:class:`asv_gym.vector_actions.VectorResidualActions`: the PD tracking law of
:mod:`asv_gym.residual` steers along the path, into the obstacle; mapped in Python, env by
env, every decision) or ``random`` (thruster actions uniform in [-1, 1]^4 every decision);
the shield must keep every policy clear. The shield
``--barrier`` (default "full+lag") filters every 0.01 s physics step; one decision per
``--action-repeat`` steps.

The episodes are split over ``--workers`` processes (:mod:`benchmarks.backend`), each
stepping ``--n-envs`` envs in one :class:`asv_gym.vector.ASVFerryVectorEnv` (env i of worker
w seeded ``seed + w * n_envs + i``, the next episodes drawn from the same generators) until
it has its share of finished episodes. Printed: the episodes, those with a collision (some
physics step with d_j < 0, the env's cost), the worst min d (57) (m, over every physics
step), the wall time and the physics steps per second (all workers, and per worker CPU
second).

    python -m benchmarks.mc_vector --episodes 1000 --seconds 60 --workers 2
    python -m benchmarks.mc_vector --episodes 10000 --seconds 60 --workers 2
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

import asv_gym  # noqa: F401  (registers ASVFerry-v0)
from asv_gym.scenario import benchmark_scenario
from asv_gym.vector import ASVFerryVectorEnv
from asv_gym.vector_actions import VectorResidualActions
from benchmarks.backend import Backend
from benchmarks.cli_args import OneLineParser, at_least, cores, positive
from benchmarks.suite import OBSTACLE_OFFSET, suite_randomization
from safety_filter.errors import ParameterError
from safety_filter.named import DEFAULT_BARRIER, barrier_config

__all__ = ["Job", "Tally", "main", "run_job"]

#: Policies of ``--policy``.
POLICIES = ("ahead", "tracking", "random")
#: the normalised thrust of both thrusters of the "ahead" policy
AHEAD = 0.5
#: m, no cross-track limit (the episodes run their full length)
_FAR = 1.0e6


@dataclass(frozen=True)
class Job:
    """One worker's share: ``episodes`` finished episodes of ``n_envs`` envs."""

    episodes: int
    n_envs: int
    seed: int
    seconds: float  # s, episode length
    barrier: str | None
    policy: str
    action_repeat: int
    obstacle_s: tuple[float, float]  # m, along the path


@dataclass(frozen=True)
class Tally:
    """A worker's result: per finished episode its min d (m) and cost (physics steps with
    some d_j < 0); the physics steps it ran (unfinished episodes' too) and its CPU time (s)."""

    min_d: np.ndarray
    cost: np.ndarray
    physics_steps: int
    cpu_s: float


def _env(job: Job) -> tuple[ASVFerryVectorEnv, Any]:
    rand = suite_randomization()
    rand = type(rand)(
        beta_c=rand.beta_c, U_c=rand.U_c, obstacle_s=job.obstacle_s,
        obstacle_offset=OBSTACLE_OFFSET,
    )  # fmt: skip
    scenario = benchmark_scenario(duration=job.seconds, max_cross_track=_FAR)
    vec = ASVFerryVectorEnv(
        job.n_envs, barrier=job.barrier, action_repeat=job.action_repeat, scenario=scenario,
        randomization=rand, autoreset_mode=AutoresetMode.SAME_STEP,
    )  # fmt: skip
    return vec, VectorResidualActions(vec) if job.policy == "tracking" else vec


def run_job(job: Job) -> Tally:
    """Step one vector env until ``job.episodes`` episodes have finished (a pure function
    of the job: the same job gives the same episodes)."""
    c0 = time.process_time()
    vec, env = _env(job)
    n = job.n_envs
    rng = np.random.default_rng(job.seed)
    _, info = env.reset(seed=job.seed)
    ep_min = np.asarray(info["d_min"], dtype=float).copy()
    ep_cost = np.zeros(n)
    mins: list[float] = []
    costs: list[float] = []
    steps = 0
    fixed = np.zeros((n, 3)) if job.policy == "tracking" else np.tile([AHEAD, AHEAD, 0, 0], (n, 1))
    while len(mins) < job.episodes:
        a = rng.uniform(-1.0, 1.0, (n, 4)) if job.policy == "random" else fixed
        _, _, terminated, truncated, info = env.step(a)
        done = terminated | truncated
        d, cost = info["d_min"], info["cost"]
        sub = info.get("substeps", np.zeros(n, dtype=np.int64))  # absent when all ended
        if done.any():  # the ended envs' step results are their final infos
            fin = info["final_info"]
            d, cost = np.where(done, fin["d_min"], d), np.where(done, fin["cost"], cost)
            sub = np.where(done, fin["substeps"], sub)
        steps += int(sub.sum())
        np.minimum(ep_min, d, out=ep_min)
        ep_cost += cost
        for i in np.flatnonzero(done).tolist():
            mins.append(float(ep_min[i]))
            costs.append(float(ep_cost[i]))
            ep_min[i], ep_cost[i] = float(info["d_min"][i]), 0.0  # the new episode's start
    vec.close()
    k = job.episodes
    return Tally(np.array(mins[:k]), np.array(costs[:k]), steps, time.process_time() - c0)


def jobs(episodes: int, workers: int, n_envs: int, seed: int, **kw: object) -> list[Job]:
    """The episodes split over the workers (shares differ by at most one)."""
    share = [episodes // workers + (w < episodes % workers) for w in range(workers)]
    return [
        Job(episodes=s, n_envs=min(n_envs, s), seed=seed + w * n_envs, **kw)  # type: ignore[arg-type]
        for w, s in enumerate(share)
        if s > 0
    ]


def _pair(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH in m, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
        raise argparse.ArgumentTypeError(f"expected 0 <= LOW <= HIGH (m), got {text!r}")
    return lo, hi


def main(argv: Sequence[str] | None = None) -> None:
    p = OneLineParser(prog="python -m benchmarks.mc_vector", description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=at_least(1), default=1000)
    p.add_argument("--seconds", type=positive("--seconds"), default=60.0, help="s per episode")
    p.add_argument("--workers", type=at_least(1), default=cores(), help="processes")
    p.add_argument("--n-envs", type=at_least(1), default=64, help="envs per vector env")
    p.add_argument("--seed", type=at_least(0), default=0)
    p.add_argument("--barrier", default=DEFAULT_BARRIER,
                   help="the shield's barrier, e.g. full+lag, paper; none: no shield")  # fmt: skip
    p.add_argument("--policy", choices=POLICIES, default="ahead")
    p.add_argument("--action-repeat", type=at_least(1), default=10)
    p.add_argument("--obstacle-s", type=_pair, default=(25.0, 50.0), metavar="LOW,HIGH",
                   help="m along the path (default 25,50: met in the first minute)")  # fmt: skip
    args = p.parse_args(argv)
    barrier = None if args.barrier == "none" else args.barrier
    if barrier is not None:
        try:
            barrier_config(barrier)
        except ParameterError as exc:
            p.error(f"--barrier: {exc}")
    todo = jobs(args.episodes, args.workers, args.n_envs, args.seed, seconds=args.seconds,
                barrier=barrier, policy=args.policy, action_repeat=args.action_repeat,
                obstacle_s=args.obstacle_s)  # fmt: skip
    t0 = time.perf_counter()
    with Backend("process", len(todo)).open() as ex:
        results = list(ex.map(run_job, todo))
    wall = time.perf_counter() - t0
    min_d = np.concatenate([r.min_d for r in results])
    cost = np.concatenate([r.cost for r in results])
    steps = sum(r.physics_steps for r in results)
    cpu = sum(r.cpu_s for r in results)
    print(f"barrier={args.barrier} policy={args.policy} seconds={args.seconds:g} "
          f"action_repeat={args.action_repeat} obstacle_s={args.obstacle_s} "
          f"workers={len(todo)} n_envs={todo[0].n_envs} seed={args.seed}")  # fmt: skip
    print(f"episodes {min_d.size}, collisions {int((cost > 0).sum())} "
          f"(physics steps in collision {int(cost.sum())}), worst min d {min_d.min():.3f} m, "
          f"median min d {np.median(min_d):.3f} m")  # fmt: skip
    print(
        f"wall time {wall:.1f} s (process start and compilation included); physics steps "
        f"{steps:,}: {steps / wall:,.0f} /s wall, {steps / cpu:,.0f} /s per worker CPU second"
    )
    per_episode = wall / min_d.size
    print(f"extrapolated: 10,000 episodes in {per_episode * 1e4:.0f} s at this wall time per "
          f"episode ({len(todo)} workers)")  # fmt: skip


if __name__ == "__main__":
    main()
