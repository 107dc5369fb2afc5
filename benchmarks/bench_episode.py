"""Wall time of one benchmark episode per physics step (prints figures).

Runs one controller of the benchmark's line-up on the paper scenario for ``--duration``
seconds with :func:`benchmarks.runner.run_episode` (the closed loop, its recording and the
metrics, as the benchmark runs every job), ``--rounds`` times after a warm-up episode, and
prints the best and median microseconds per 0.01 s physics step of the closed loop (the
episode's ``wall_time``, as in the benchmark's episodes.csv), of the whole job (build, loop
and metrics) and the job's CPU time (steadier than wall time on a shared machine).

    python -m benchmarks.bench_episode [--controller 'shield(full+lag)+ppo'] [--duration 120]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from benchmarks.agent import DEFAULT_AGENT, agent_unavailable
from benchmarks.controllers import CONTROLLERS, build_rig
from benchmarks.runner import run_episode
from benchmarks.suite import paper_case


def time_episode(name: str, duration: float, agent: str | None) -> tuple[float, float, float, int]:
    """(wall time (s) of the closed loop, wall and CPU time (s) of the whole job, physics
    steps) of one episode."""
    t0, c0 = time.perf_counter(), time.process_time()
    rig = build_rig(CONTROLLERS[name], paper_case(duration).scenario, 0, agent)
    m, _, _ = run_episode(rig, name, 0)
    return m.wall_time, time.perf_counter() - t0, time.process_time() - c0, m.physics_steps


def main() -> None:
    ap = argparse.ArgumentParser(description="one benchmark episode's wall time per step")
    ap.add_argument("--controller", default="shield(full+lag)+ppo", choices=list(CONTROLLERS))
    ap.add_argument("--duration", type=float, default=120.0, help="episode length (s)")
    ap.add_argument("--rounds", type=int, default=3, help="timed episodes")
    ap.add_argument("--agent", default=str(DEFAULT_AGENT), help="PPO agent (ppo rows)")
    args = ap.parse_args()
    if args.rounds < 1 or not args.duration > 0.0:
        ap.error(f"--rounds must be >= 1 and --duration > 0, got {args.rounds}, {args.duration}")
    agent = None
    if CONTROLLERS[args.controller].needs_agent:
        why = agent_unavailable(args.agent)
        if why is not None:
            print(f"bench_episode: {why}", file=sys.stderr)
            sys.exit(2)
        agent = args.agent
    time_episode(args.controller, min(args.duration, 2.0), agent)  # compile, load
    loops, jobs, cpus = [], [], []
    n = 0
    for _ in range(args.rounds):
        w, j, c, n = time_episode(args.controller, args.duration, agent)
        loops.append(w / n * 1e6)
        jobs.append(j / n * 1e6)
        cpus.append(c / n * 1e6)
    print(f"{args.controller}, paper scenario {args.duration:g} s ({n} physics steps), "
          f"{args.rounds} rounds")  # fmt: skip
    for what, us in (("closed loop", loops), ("whole job  ", jobs), ("job's CPU  ", cpus)):
        print(f"{what}: best {min(us):7.2f} us per physics step, "
              f"median {statistics.median(us):7.2f} us")  # fmt: skip


if __name__ == "__main__":
    main()
