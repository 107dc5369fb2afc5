"""The detour base law alone (residual a = 0) under the full+lag shield on a suite.

The closed loop is the benchmark's PPO rig for the detour agent (benchmarks.agent.ppo_rig:
make_agent_env of agents/ppo_residual_detour_full_lag.json, ResidualPolicy with the detour),
with the model replaced by a = 0 and the detour's DetourParams given here. The suite is the
held-out generator (benchmarks.suite.HeldoutSuite) with a chosen seed; the validation seed
is not the held-out one. Metrics are the benchmark's (benchmarks.metrics).

    python results/detour_base/sweep.py --suite-seed 20261217 --config margin=20 --out X.json
    python results/detour_base/sweep.py --suite-seed 20261218 --config mode=level,margin=20 \
        --out Y.json

Each ``--config`` is a comma-separated list of :class:`asv_gym.detour.DetourParams` fields
(``lead`` in deg, ``mode`` carrot or level), the ``env_wrapper.detour`` mapping of
:class:`train.envs.EnvSettings` that trains an agent on the same base law.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict

import numpy as np

from train.envs import parse_detour
from train.errors import ConfigError

AGENT = "agents/ppo_residual_detour_full_lag.zip"


class Zero:
    """a = 0 through SB3's predict seam."""

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        """The zero residual force, whatever the observation."""
        return np.zeros(3, dtype=np.float32), state


def _rig(case, params, shield, agent):
    from asv_gym.residual import ResidualPolicy
    from benchmarks.agent import BENCHMARK_ENV_ID, _register
    from benchmarks.controllers import Rig
    from train.agent import load_agent, make_agent_env
    from train.envs import EnvSettings

    _register()
    model, meta = load_agent(agent)
    settings = EnvSettings(**meta["env_settings"])
    env = make_agent_env(
        meta, case.scenario, robust=shield, action_repeat=1, intervention_penalty=0.0,
        max_cross_track=None, env_id=BENCHMARK_ENV_ID, actions="thrusters",
    )  # fmt: skip
    pol = model if params.get("_agent") else Zero()
    dp = parse_detour({k: v for k, v in params.items() if not k.startswith("_")})
    policy = ResidualPolicy(pol, env, T=env.unwrapped.dt * settings.action_repeat, detour=dp)
    return Rig(env, policy, settings.action_repeat, None, shield is not None)


def _one(args):
    case, params, shield, agent = args
    import torch

    torch.set_num_threads(1)
    from benchmarks.runner import run_episode

    rig = _rig(case, params, shield, agent)
    m, _, _ = run_episode(rig, "base", 0)
    d = m.as_dict()
    d["case"] = case.name
    d["U_c"] = case.scenario.U_c
    return d


def main(argv=None) -> int:
    """Run every ``--config`` on the suite; one summary line each, all in ``--out``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite-seed", type=int, required=True)
    ap.add_argument("--heldout", action="store_true", help="the held-out suite itself")
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument(
        "--config",
        action="append",
        default=None,
        help="one setting: comma-separated DetourParams field=value (lead in deg); repeatable",
    )
    ap.add_argument("--shield", default="full+lag", help="barrier name, or 'none'")
    ap.add_argument("--agent", default=AGENT)
    ap.add_argument("--with-agent", action="store_true", help="run the agent, not a = 0")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    from benchmarks.suite import HELDOUT, HELDOUT_SEED, HeldoutSuite

    if a.heldout:
        suite = HELDOUT
    else:
        if a.suite_seed == HELDOUT_SEED:
            print("validation seed must not be the held-out seed", file=sys.stderr)
            return 2
        suite = HeldoutSuite(seed=a.suite_seed, size=a.size)
    cases = suite.cases()[: a.size]
    configs = a.config or ["default"]
    allp = []
    for conf in configs:
        try:
            params = _settings(conf)
        except (ValueError, ConfigError) as exc:
            print(f"--config {conf!r}: {exc}", file=sys.stderr)
            return 2
        if a.with_agent:
            params["_agent"] = True
        allp.append(params)
    shield = None if a.shield == "none" else a.shield
    jobs = [(c, p, shield, a.agent) for p in allp for c in cases]
    with ProcessPoolExecutor(a.workers) as ex:
        it = ex.map(_one, jobs)
        results = []
        for conf in configs:
            rows = [next(it) for _ in cases]
            results.append(_report(conf, rows, suite, cases, a))
            with open(a.out, "w") as f:
                json.dump(results, f, indent=1, default=float)
    with open(a.out, "w") as f:
        json.dump(results, f, indent=1, default=float)
    return 0


def _settings(conf: str) -> dict:
    """The ``detour`` mapping of one ``--config`` (``lead`` in deg; ``mode`` a name), checked
    by :func:`train.envs.parse_detour`."""
    params: dict = {}
    for kv in conf.split(","):
        if kv in ("default", ""):
            continue
        k, sep, v = kv.partition("=")
        if not sep:
            raise ValueError(f"{kv!r} is not field=value")
        params["lead_deg" if k == "lead" else k] = v if k == "mode" else float(v)
    parse_detour(params)
    return params


def _report(conf, rows, suite, cases, a):
    from benchmarks.metrics import EpisodeMetrics, summarize

    fields = set(EpisodeMetrics.__dataclass_fields__)
    eps = [EpisodeMetrics(**{k: v for k, v in r.items() if k in fields}) for r in rows]
    s = summarize("base", eps)
    out = {
        "suite_seed": suite.seed,
        "size": len(cases),
        "config": conf,
        "shield": a.shield,
        "agent": a.agent if a.with_agent else None,
        "summary": asdict(s),
        "episodes": rows,
    }
    unfinished = [(r["case"], round(r["U_c"], 2)) for r in rows if not math.isfinite(r["t_finish"])]
    print(
        f"{conf} shield={a.shield} collisions={s.collisions}/{s.episodes} "
        f"finished={100 * s.finished:.0f}% rmse_med={s.pos_rmse_median:.2f} "
        f"worst={s.pos_rmse_worst:.1f} impulse={s.thrust_impulse_median / 1e3:.1f}kNs "
        f"interv={100 * s.intervention_rate:.1f}% stuck_worst={s.t_stuck_worst:.1f} "
        f"unfinished={unfinished}",
        flush=True,
    )
    return out


if __name__ == "__main__":
    sys.exit(main())
