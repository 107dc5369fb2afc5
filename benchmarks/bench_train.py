"""Training throughput (agent steps/s) of PPO on ASVFerry-v0: shield vs no shield, Dummy vs
Subproc VecEnv vs the compiled vector env (``--vec-env vector``), in one run with the same
hyperparameters and n_envs.

Each configuration builds the VecEnv and PPO model of ``train/hyperparams/ppo.yml`` (via
:func:`train.cli.make_vec` / :func:`train.cli.build_model`), learns one rollout to warm up
(numba caches, torch), then times ``model.learn`` over ``--steps`` agent steps (whole rollouts:
collection and the PPO update) per round. Rounds alternate between the configurations to share
background load; the figure is the median over rounds. On a shared (virtual) machine the wall
time of a round varies by +-15 % with the host's load, so the ratio is also printed as the
median of the rounds' own ratios and per second of this process's CPU time (which the host's
other tenants do not inflate; with SubprocVecEnv it counts the main process only). Goals:
shield / no shield >= 0.8; the faster VecEnv is the default; the vector env >= 1.5 times
DummyVecEnv's agent steps/s (printed as "vector / dummy").

Where the time goes: each round's wall time is split into the PPO update (``model.train``),
the VecEnv's step (``step_wait``: the env, its wrappers and the VecEnv's bookkeeping) and the
rest of SB3's rollout collection (the policy's forward pass, the rollout buffer, callbacks),
printed as seconds per 1,000 agent steps.

``--compare-fused`` adds the same configurations with ``env_wrapper.fused=false`` (each
physics substep through the Python wrappers instead of the compiled loop of
:mod:`safety_filter.repeat`), interleaved in the same rounds, for a before / after figure
under the same load.

    python -m benchmarks.bench_train --steps 16384 --rounds 3
    python -m benchmarks.bench_train --only dummy --compare-fused
    python -m benchmarks.bench_train --only dummy vector
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from train.cli import build_model, make_vec
from train.config import TrainConfig, apply_overrides, load_hyperparams

#: The shielded configurations use the barrier of ``ppo.yml`` (or of ``--hyperparams
#: env_wrapper.robust=...``); the unshielded ones none.
AS_CONFIGURED = "as configured"
CONFIGS = {
    "dummy  shield ": ("dummy", AS_CONFIGURED),
    "dummy  no shield  ": ("dummy", None),
    "subproc shield ": ("subproc", AS_CONFIGURED),
    "subproc no shield  ": ("subproc", None),
    "vector shield ": ("vector", AS_CONFIGURED),
    "vector no shield  ": ("vector", None),
}
KINDS = ("dummy", "subproc", "vector")


def make(
    vec: str, robust: str | None, overrides: list[str], seed: int = 0, fused: bool = True
) -> tuple:
    """(config, VecEnv, PPO model, rollout size) of one configuration, warmed up."""
    hp = apply_overrides(load_hyperparams(), overrides)
    if robust != AS_CONFIGURED:
        hp.setdefault("env_wrapper", {})["robust"] = robust
    if not fused:
        hp["env_wrapper"]["fused"] = False
    cfg = TrainConfig.from_hyperparams(hp, seed=seed, vec_env=vec, progress_bar=False)
    env = make_vec(cfg, cfg.n_envs, cfg.seed)
    model = build_model(cfg, env)
    rollout = cfg.ppo["n_steps"] * cfg.n_envs
    model.learn(rollout)  # warm-up: one rollout and one update
    return cfg, env, model, rollout


class Split:
    """Seconds spent in ``model.train`` (the PPO update) and ``env.step_wait`` (the env
    step), by timing wrappers on the instances."""

    def __init__(self, env: object, model: object) -> None:
        self.train = self.step = 0.0
        self._wrap(model, "train", "train")
        self._wrap(env, "step_wait", "step")

    def _wrap(self, obj: object, method: str, slot: str) -> None:
        inner = getattr(obj, method)

        def timed(*args: object, **kwargs: object) -> object:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                setattr(self, slot, getattr(self, slot) + time.perf_counter() - t0)

        setattr(obj, method, timed)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=16384, help="agent steps per timed round")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--threads", type=int, default=1, help="torch threads (as the trainer)")
    p.add_argument("--only", nargs="+", choices=KINDS, help="these VecEnv kinds only")
    p.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument("--compare-fused", action="store_true",
                   help="also time each configuration with env_wrapper.fused=false")  # fmt: skip
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    names = [n for n, (v, _) in CONFIGS.items() if args.only is None or v in args.only]
    built = {n: make(*CONFIGS[n], args.hyperparams) for n in names}
    if args.compare_fused:
        for n in [n for n in names if not n.startswith("vector")]:  # the vector env: fused
            built[n + " unfused"] = make(*CONFIGS[n], args.hyperparams, fused=False)
            names.append(n + " unfused")
    cfg = next(iter(built.values()))[0]
    print(f"n_envs={cfg.n_envs} n_steps={cfg.ppo['n_steps']} action_repeat="
          f"{cfg.env.action_repeat} batch_size={cfg.ppo['batch_size']} "
          f"n_epochs={cfg.ppo.get('n_epochs', 10)} threads={args.threads} "
          f"shield={cfg.env.robust} actions={cfg.env.actions} "
          f"obstacles={cfg.env.obstacles}")  # fmt: skip
    rates: dict[str, list[float]] = {n: [] for n in names}
    cpu_rates: dict[str, list[float]] = {n: [] for n in names}
    splits = {n: Split(built[n][1], built[n][2]) for n in names}
    walls = dict.fromkeys(names, 0.0)
    counted = dict.fromkeys(names, 0)
    for r in range(args.rounds):
        for n in names if r % 2 == 0 else reversed(names):
            _, _, model, rollout = built[n]
            steps = max(rollout, args.steps // rollout * rollout)
            t0, c0 = time.perf_counter(), time.process_time()
            model.learn(steps, reset_num_timesteps=False)
            wall = time.perf_counter() - t0
            rates[n].append(steps / wall)
            cpu_rates[n].append(steps / (time.process_time() - c0))
            walls[n] += wall
            counted[n] += steps
    med = {n: statistics.median(v) for n, v in rates.items()}
    cpu = {n: statistics.median(v) for n, v in cpu_rates.items()}
    print(f"{'configuration':30s} {'agent steps/s':>14s} {'physics steps/s':>16s} "
          f"{'per CPU s':>10s}  rounds (wall)")  # fmt: skip
    for n in names:
        k = cfg.env.action_repeat
        print(f"{n:30s} {med[n]:14.0f} {med[n] * k:16.0f} {cpu[n]:10.0f}  "
              + " ".join(f"{x:.0f}" for x in rates[n]))  # fmt: skip
    print(f"{'where the time goes (s per 1000 agent steps)':46s} {'update':>7s} "
          f"{'env step':>9s} {'rest of collection':>19s}")  # fmt: skip
    for n in names:
        sp, per = splits[n], 1000.0 / counted[n]
        rest = walls[n] - sp.train - sp.step
        print(f"{n:46s} {sp.train * per:7.3f} {sp.step * per:9.3f} {rest * per:19.3f}")
    for tag in ("", " unfused"):
        for v in KINDS:
            sh = [n for n in names if n.startswith(v) and "no shield" not in n and n.endswith(tag)]
            un = [n for n in names if n.startswith(v) and "no shield" in n and n.endswith(tag)]
            sh = [n for n in sh if tag or not n.endswith(" unfused")]
            un = [n for n in un if tag or not n.endswith(" unfused")]
            if sh and un:
                ratio = med[sh[0]] / med[un[0]]
                paired = statistics.median(
                    a / b for a, b in zip(rates[sh[0]], rates[un[0]], strict=True)
                )
                print(f"{v}{tag}: shield / no shield throughput = {ratio:.3f} (goal >= 0.8); "
                      f"median of the rounds' ratios {paired:.3f}; "
                      f"per CPU second {cpu[sh[0]] / cpu[un[0]]:.3f}")  # fmt: skip
    for kind in ("shield", "no shield"):
        shielded = kind == "shield"
        d = [n for n in names if n.startswith("dummy") and shielded != ("no " in n)]
        v = [n for n in names if n.startswith("vector") and shielded != ("no " in n)]
        if d and v:
            paired = statistics.median(a / b for a, b in zip(rates[v[0]], rates[d[0]], strict=True))
            print(f"{kind}: vector / dummy = {med[v[0]] / med[d[0]]:.3f} (goal >= 1.5); median "
                  f"of the rounds' ratios {paired:.3f}; per CPU second "
                  f"{cpu[v[0]] / cpu[d[0]]:.3f}")  # fmt: skip
    if args.only is None:
        for kind in ("shield", "no shield"):
            shielded = kind == "shield"
            d = next(n for n in names if n.startswith("dummy") and shielded != ("no " in n))
            s = next(n for n in names if n.startswith("subproc") and shielded != ("no " in n))
            if d.endswith(" unfused") or s.endswith(" unfused"):
                continue
            print(f"{kind}: subproc / dummy = {med[s] / med[d]:.3f}")
    for _, env, _, _ in built.values():
        env.close()


if __name__ == "__main__":
    main()
