"""Median time of one ``env.step`` of ASVFerry-v0 next to Gymnasium's Pendulum-v1.

Both envs come from ``gymnasium.make`` (with its default wrappers: PassiveEnvChecker,
OrderEnforcing, TimeLimit). Steps are timed in blocks; the figure per env is the median over
blocks of the mean step time, and the runs alternate between the two envs to share any
background load fairly. Resets happen outside the timed blocks. Run on one core with
``--cpu N`` (Linux). The goal is a ratio ASV / Pendulum <= 1.

    python -m benchmarks.bench_env --steps 20000 --rounds 5
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import numpy as np

import asv_gym  # registers ASVFerry-v0
from asv_gym.core import Reference, new_plant_core
from asv_gym.state import step_plant_core


def time_steps(env: gym.Env, actions: np.ndarray, n_steps: int, block: int) -> list[float]:
    """Mean time per step (us) of each block of ``block`` steps. A block in which the
    episode ends is dropped and the env is reset outside the timer."""
    out = []
    env.reset(seed=0)
    i = 0
    for _ in range(n_steps // block):
        ended = False
        t0 = time.perf_counter_ns()
        for _ in range(block):
            _, _, term, trunc, _ = env.step(actions[i % len(actions)])
            i += 1
            if term or trunc:
                ended = True
                break
        elapsed = time.perf_counter_ns() - t0
        if ended:
            env.reset()
        else:
            out.append(elapsed / block / 1e3)
    return out


def time_physics(n_steps: int) -> float:
    """Mean time (us) of a bare :func:`asv_gym.state.step_plant_core` call (the physics step
    on the env's plant and reference records)."""
    env = gym.make("ASVFerry-v0").unwrapped
    env.reset(seed=0)
    cmd = np.array([100.0, 100.0, 0.0, 0.0])
    core = new_plant_core(env._plant, Reference(env._breaks, env._coef, env._spd))
    args = (core, env._V_c, env.dt, env.s, cmd, env.eta_d, env.tau)
    step_plant_core(*args)
    t0 = time.perf_counter_ns()
    for _ in range(n_steps):
        step_plant_core(*args)
    return (time.perf_counter_ns() - t0) / n_steps / 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description="ASVFerry-v0 vs Pendulum-v1 step time")
    ap.add_argument("--steps", type=int, default=20_000, help="timed steps per env per round")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds per env")
    ap.add_argument("--block", type=int, default=100, help="steps per timed block")
    ap.add_argument("--cpu", type=int, default=None, help="pin the process to this core")
    args = ap.parse_args()
    if args.cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.cpu})

    rng = np.random.default_rng(0)
    asv = gym.make("ASVFerry-v0")
    pend = gym.make("Pendulum-v1")
    a_asv = rng.uniform(-1, 1, (1000, 4)).astype(np.float32)
    a_pend = rng.uniform(-2, 2, (1000, 1)).astype(np.float32)
    raw = gym.make("ASVFerry-v0").unwrapped
    # warm-up: numba dispatch, checker wrappers, caches
    time_steps(asv, a_asv, 2_000, args.block)
    time_steps(pend, a_pend, 2_000, args.block)
    time_steps(raw, a_asv, 2_000, args.block)

    res: dict[str, list[float]] = {"asv": [], "pendulum": [], "asv_unwrapped": []}
    for _ in range(args.rounds):
        res["asv"] += time_steps(asv, a_asv, args.steps, args.block)
        res["pendulum"] += time_steps(pend, a_pend, args.steps, args.block)
        res["asv_unwrapped"] += time_steps(raw, a_asv, args.steps, args.block)
    med = {k: statistics.median(v) for k, v in res.items()}
    per_round = {
        k: [statistics.median(v[i :: args.rounds]) for i in range(args.rounds)]
        for k, v in res.items()
    }
    phys = time_physics(args.steps)
    print(
        f"{args.rounds} rounds x {args.steps} steps per env, blocks of {args.block}, "
        f"cpu={args.cpu}, gymnasium {gym.__version__}, {asv_gym.__name__} env ASVFerry-v0"
    )
    print(f"physics step alone          : {phys:6.2f} us")
    print(f"ASVFerry-v0 unwrapped step  : {med['asv_unwrapped']:6.2f} us (median)")
    print(f"ASVFerry-v0 gym.make step   : {med['asv']:6.2f} us (median)")
    print(f"Pendulum-v1 gym.make step   : {med['pendulum']:6.2f} us (median)")
    print(f"ratio ASV / Pendulum        : {med['asv'] / med['pendulum']:6.3f}")
    spread = {k: (min(v), max(v)) for k, v in per_round.items()}
    print("per-round medians (min..max): "
          + ", ".join(f"{k} {lo:.2f}..{hi:.2f} us" for k, (lo, hi) in spread.items()))  # fmt: skip


if __name__ == "__main__":
    main()
