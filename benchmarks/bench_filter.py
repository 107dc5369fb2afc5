"""Speed of the safety filter and of the paper's controller (one core; prints figures).

    python benchmarks/bench_filter.py [--steps 30000]

1. The filter on states recorded during the avoidance of the benchmark scenario (two-stage
   run, 175-215 s), with ``always_solve``: per-step cost of ``RobustCBFFilter.filter``
   (kernel + solve + bookkeeping) next to a bare native ``daqp.solve`` of the same QP,
   and the same for the native Clarabel backend.
2. Wall time of the benchmark closed loop with the paper's controller: through
   ``ASVFerry-v0`` (``env.step`` + ``predict``) and on the plant core (``rollout``).
"""

from __future__ import annotations

import argparse
import time

import daqp
import numpy as np

from asv_gym.env import ASVFerryEnv
from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.scenario import benchmark_scenario
from baselines.clf_cbf_qp import CLFCBFQP
from baselines.clf_qp import CLFQP
from baselines.rollout import rollout
from baselines.two_stage import TwoStage
from safety_filter.filter import RobustCBFFilter
from safety_filter.params import ShieldParams


def _per_call(fn, items, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for it in items:
            fn(it)
        best = min(best, (time.perf_counter() - t0) / len(items))
    return best


class _Recorder(TwoStage):
    """Two-stage controller that records (state, nominal command) per sample."""

    def __init__(self, *args: object) -> None:
        super().__init__(*args)
        self.items: list[tuple[float, np.ndarray, np.ndarray]] = []

    def command(self, s: np.ndarray, eta_d: np.ndarray, t: float) -> np.ndarray:
        nom = self.nominal.command(s, eta_d, t)
        self.items.append((t, s.copy(), nom.copy()))
        return self.filter.filter(s, nom)


def bench_filter(v: VesselParams, th: ThrusterParams, obs: np.ndarray) -> None:
    sc = benchmark_scenario()
    rec = _Recorder(CLFQP(vessel=v, thrusters=th), RobustCBFFilter(v, th, obs))
    rollout(rec, sc, v, th)
    items = [(s, c) for t, s, c in rec.items if 175.0 <= t <= 215.0]
    per_step = {}
    for solver in ("daqp", "clarabel"):
        f = RobustCBFFilter(v, th, obs, params=ShieldParams(always_solve=True), solver=solver)
        per_step[solver] = _per_call(lambda it, f=f: f.filter(it[0], it[1]), items)
        solve = np.array([(f.filter(s, c), f.solve_time)[1] for s, c in items])
        print(
            f"filter[{solver}]: {per_step[solver] * 1e6:.1f} us per step; its solver call "
            f"median {np.median(solve) * 1e6:.1f} us, p99 {np.percentile(solve, 99) * 1e6:.1f}"
            f" us"
        )
    f = RobustCBFFilter(v, th, obs, params=ShieldParams(always_solve=True))
    problems = []
    for s, c in items:
        f.filter(s, c)
        problems.append(tuple(np.array(x) for x in f.buf.arrays()[:5]))
    sense = np.zeros(problems[0][3].shape[0], dtype=np.int32)
    native = _per_call(lambda p: daqp.solve(p[0], p[1], p[2], p[3], p[4], sense), problems)
    print(
        f"native daqp.solve of the same QPs: {native * 1e6:.1f} us; "
        f"ratio filter[daqp] / native = {per_step['daqp'] / native:.2f}"
    )


def bench_closed_loop(v: VesselParams, th: ThrusterParams, steps: int) -> None:
    env = ASVFerryEnv(vessel=v, thrusters=th)
    obs, _ = env.reset(seed=0)
    pol = CLFCBFQP(env)
    pol.predict(obs)  # compile
    obs, _ = env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        a, _ = pol.predict(obs)
        obs, *_ = env.step(a)
    wall = time.perf_counter() - t0
    print(f"closed loop via env, paper controller: {steps} steps in {wall:.2f} s "
          f"({wall / steps * 1e6:.1f} us/step)")  # fmt: skip
    sc = benchmark_scenario()
    obstacles = np.array([[o.x, o.y, o.radius] for o in sc.obstacles])
    tr = rollout(CLFCBFQP(vessel=v, thrusters=th, obstacles=obstacles), sc, v, th, steps=steps)
    print(f"closed loop via rollout (plant core):  {steps} steps in {tr.wall_time:.2f} s "
          f"({tr.wall_time / steps * 1e6:.1f} us/step)")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30_000)
    args = ap.parse_args()
    v, th = VesselParams(), ThrusterParams()
    sc = benchmark_scenario()
    obs = np.array([[o.x, o.y, o.radius] for o in sc.obstacles])
    bench_filter(v, th, obs)
    bench_closed_loop(v, th, args.steps)


if __name__ == "__main__":
    main()
