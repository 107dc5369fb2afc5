"""Physics steps per second of the compiled vector env next to its kernels and SB3's DummyVecEnv.

At N envs (default 64) and k physics substeps per decision (default 10), on the benchmark
scenario (one obstacle), with the same seeds and actions on every side (uniform in
[-1, 1]^4, one row per env and decision):

- the vector env :class:`asv_gym.vector.ASVFerryVectorEnv` unshielded and with the shield
  ``--barrier`` (default "full+lag") inside: ``step`` of the whole batch, info included;
- the kernels alone on the same start states: a compiled loop of the physics step
  (:func:`asv_gym.env.advance`) over the envs and substeps, and one of the shield step
  (:func:`safety_filter.solve.shield_step`) plus the physics step (no bookkeeping, no info);
- the SB3 adapter (:class:`train.vec_env.SB3VectorEnv`, infos unbatched to one dict per env)
  and SB3's ``DummyVecEnv`` of N single ``ActionRepeat(Shield(env), k)`` envs (shielded).

Each figure is the least CPU time of the process over ``--rounds`` runs of ``--steps``
decisions (``--dummy-steps`` for the DummyVecEnv): one process on one core (``--cpu`` pins
it on Linux), CPU time so that other processes' load on the machine does not count as ours
(it still slows the caches); compare the ratios, which are measured side by side.

    python benchmarks/bench_vector.py --steps 100 --rounds 3
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import numpy as np
from numba import njit
from numba.typed import List

import asv_gym  # noqa: F401  (registers ASVFerry-v0)
from asv_gym.env import advance
from asv_gym.vector import ASVFerryVectorEnv
from benchmarks.cli_args import OneLineParser, at_least
from safety_filter.core import INTERVENED
from safety_filter.solve import CODE_INACTIVE, shield_step


@njit(cache=True)
def physics_loop(envs, actions, k):
    """k physics steps of every env with its action row (the physics kernel alone)."""
    for i in range(len(envs)):
        env = envs[i]
        a = actions[i]
        for _ in range(k):
            advance(env, a)


@njit(cache=True)
def shield_physics_loop(envs, filts, actions, k, a, cmd, act):
    """k shielded physics steps of every env: shield_step, then the physics step with the
    action it applies (the two kernels alone)."""
    for i in range(len(envs)):
        env, filt = envs[i], filts[i]
        s = env.buf.s
        for _ in range(k):
            code = shield_step(filt, actions[i], s, a[i], cmd[i], act[i])
            if code != CODE_INACTIVE and filt.dec[INTERVENED] > 0.0:
                advance(env, act[i])
            else:
                advance(env, a[i])


def _best(setup: Callable[[], None], body: Callable[[], None], rounds: int) -> float:
    """The least CPU time of this process (s, ``time.process_time``: one core, whatever the
    machine's other load) over ``rounds`` runs of ``body``, each after an untimed ``setup``
    (the resets)."""
    best = float("inf")
    for _ in range(rounds):
        setup()
        t0 = time.process_time()
        body()
        best = min(best, time.process_time() - t0)
    return best


def _vector(n: int, k: int, barrier: str | None, seed: int) -> ASVFerryVectorEnv:
    vec = ASVFerryVectorEnv(n, barrier=barrier, action_repeat=k)
    vec.reset(seed=seed)
    return vec


def main(argv: list[str] | None = None) -> None:
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num-envs", type=at_least(1), default=64, help="N envs")
    ap.add_argument("--action-repeat", type=at_least(1), default=10, help="k substeps")
    ap.add_argument("--steps", type=at_least(1), default=100, help="timed decisions per run")
    ap.add_argument("--dummy-steps", type=at_least(0), default=10,
                    help="timed decisions of the DummyVecEnv (0: skip it)")  # fmt: skip
    ap.add_argument("--rounds", type=at_least(1), default=3, help="timed runs (best of)")
    ap.add_argument("--barrier", default="full+lag", help="the shield's barrier name")
    ap.add_argument("--cpu", type=int, default=None, help="pin the process to this core")
    args = ap.parse_args(argv)
    if args.cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.cpu})
    n, k, steps, seed = args.num_envs, args.action_repeat, args.steps, 0
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1.0, 1.0, (steps, n, 4))
    phys = steps * n * k  # physics steps per timed run

    def stepper(vec: ASVFerryVectorEnv) -> tuple[Callable[[], None], Callable[[], None]]:
        def body() -> None:
            for t in range(steps):
                vec.step(acts[t])

        return lambda: vec.reset(seed=seed), body

    def kernel(shielded: bool) -> tuple[Callable[[], None], Callable[[], None]]:
        vec = _vector(n, k, args.barrier if shielded else None, seed)
        envs = List([b.core for b in vec.base_envs])
        filts = List([sh.filter.core for sh in vec.shields]) if shielded else None
        a, cmd, act = np.zeros((n, 4)), np.zeros((n, 4)), np.zeros((n, 4))

        def setup() -> None:
            vec.reset(seed=seed)  # the same start states as the vector env's runs
            for i, b in enumerate(vec.base_envs):
                envs[i] = b.core
                if shielded:
                    filts[i] = vec.shields[i].filter.core

        def body() -> None:
            for t in range(steps):
                if shielded:
                    shield_physics_loop(envs, filts, acts[t], k, a, cmd, act)
                else:
                    physics_loop(envs, acts[t], k)

        return setup, body

    print(f"N = {n} envs, k = {k} substeps per decision, {steps} decisions per run "
          f"({phys} physics steps), least CPU time of {args.rounds}, barrier "
          f"{args.barrier!r}, cpu={args.cpu}")  # fmt: skip
    plain_vec = _vector(n, k, None, seed)
    shield_vec = _vector(n, k, args.barrier, seed)
    plain_k, shield_k = kernel(False), kernel(True)
    runs = {"plain": stepper(plain_vec), "shield": stepper(shield_vec), "kp": plain_k,
            "ks": shield_k}  # fmt: skip
    for setup, body in runs.values():
        setup()
        body()  # compile and warm the caches
    t_plain, t_shield, t_kp, t_ks = (_best(*runs[key], args.rounds) for key in runs)
    us = 1e6 / phys
    print(f"physics kernel alone              : {t_kp * us:7.3f} us per physics step")
    print(f"physics + shield kernels alone    : {t_ks * us:7.3f} us per physics step")
    print(f"vector env, shielded              : {t_shield * us:7.3f} us per physics step "
          f"= {t_shield / t_ks:.2f} x the kernels (goal <= 1.5)")  # fmt: skip
    print(f"vector env, unshielded            : {t_plain * us:7.3f} us per physics step "
          f"= {t_plain / t_kp:.2f} x the physics kernel")  # fmt: skip
    print(
        f"vector env unshielded             : {phys / t_plain:10.0f} physics steps/s "
        "(goal >= 500,000)"
    )
    print(
        f"vector env shielded               : {phys / t_shield:10.0f} physics steps/s "
        "(goal >= 150,000)"
    )
    try:
        from stable_baselines3.common.vec_env import DummyVecEnv

        from train.vec_env import make_sb3_vec_env
    except ImportError:
        print("stable-baselines3 not installed (the [rl] extra): SB3 figures skipped")
        return
    sb3 = make_sb3_vec_env(n, barrier=args.barrier, action_repeat=k)

    acts32 = acts.astype(np.float32)

    def sb3_setup() -> None:
        sb3.seed(seed)
        sb3.reset()

    def sb3_body() -> None:
        for t in range(steps):
            sb3.step(acts32[t])

    sb3_setup()
    sb3_body()
    t_sb3 = _best(sb3_setup, sb3_body, args.rounds)
    print(
        f"SB3 adapter over the vector env   : {phys / t_sb3:10.0f} physics steps/s "
        f"({t_sb3 / t_shield:.2f} x the vector env's time)"
    )
    if args.dummy_steps == 0:
        return
    import gymnasium as gym

    from asv_gym.wrappers import ActionRepeat
    from safety_filter.shield import Shield

    dummy = DummyVecEnv(
        [lambda: ActionRepeat(Shield(gym.make("ASVFerry-v0"), barrier=args.barrier), k)] * n
    )
    d_steps = args.dummy_steps

    def dummy_setup() -> None:
        dummy.seed(seed)
        dummy.reset()

    def dummy_body() -> None:
        for t in range(d_steps):
            dummy.step(acts32[t % steps])

    dummy_setup()
    dummy_body()
    t_dummy = _best(dummy_setup, dummy_body, args.rounds)
    rate_dummy = d_steps * n * k / t_dummy
    print(
        f"SB3 DummyVecEnv of {n} ActionRepeat(Shield(env), {k}): {rate_dummy:10.0f} "
        f"physics steps/s ({d_steps} decisions)"
    )
    print(f"vector env shielded / DummyVecEnv : {phys / t_shield / rate_dummy:6.2f} x (goal >= 3)")
    print(f"SB3 adapter / DummyVecEnv         : {phys / t_sb3 / rate_dummy:6.2f} x")


if __name__ == "__main__":
    main()
