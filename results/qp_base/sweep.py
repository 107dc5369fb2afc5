"""The QP base alone (reference offset a = 0) under the shield on a suite of scenarios.

The closed loop is the benchmark's for an agent on the QP base
(:func:`benchmarks.agent.qp_residual_rig`: :class:`train.qp_residual.QPResidual` below the
action repeat of 10, the "full+lag" shield below it) with the policy replaced by a = 0 and
the base's ``qp_residual`` settings given here. The suite is the held-out generator
(:class:`benchmarks.suite.HeldoutSuite`) with a chosen seed, which must not be the held-out
one; ``--final-test`` runs the held-out suite itself, the final measurement of a base chosen
on a validation suite. Metrics are the benchmark's (:mod:`benchmarks.metrics`).

    python results/qp_base/sweep.py --suite-seed 20261218 --config qp --out X.json
    python results/qp_base/sweep.py --suite-seed 20261218 --config detour=level,margin=20,after=5
        --out Y.json
    python results/qp_base/sweep.py --suite-seed 20261218 --agent runs/x/seed_0/final.zip
        --out Z.json

Each ``--config`` is a comma-separated list: ``qp`` (the QP on the path reference),
``detour=level`` or ``detour=carrot`` and :class:`asv_gym.detour.DetourParams` fields
(``lead`` in deg), ``after=N`` (``detour_after_stuck``, s), ``along=L``, ``lateral=L``
(``offset_max``, m): the ``env_wrapper.qp_residual`` mapping of :class:`train.envs.EnvSettings`
that trains an agent on the same base.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict

import numpy as np

from train.envs import EnvSettings
from train.errors import ConfigError

#: The ``--config`` prefix of a trained agent's zip (``--agent ZIP``).
AGENT = "agent:"


class Zero:
    """a = 0 (or the constant ``action``) through SB3's predict seam."""

    def __init__(self, action=(0.0, 0.0)):
        self.action = np.asarray(action, dtype=np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        """The constant reference offset, whatever the observation."""
        return self.action.copy(), state


def settings_of(conf: str) -> EnvSettings:
    """The :class:`EnvSettings` of one ``--config`` (module docstring), checked."""
    qp: dict = {}
    detour: dict = {}
    for kv in conf.split(","):
        if kv in ("qp", ""):
            continue
        k, sep, v = kv.partition("=")
        if not sep:
            raise ValueError(f"{kv!r} is not field=value")
        if k == "detour":
            detour["mode"] = v
        elif k == "after":
            qp["detour_after_stuck"] = float(v)
        elif k in ("along", "lateral"):
            om = list(qp.get("offset_max", (10.0, 20.0)))
            om[0 if k == "along" else 1] = float(v)
            qp["offset_max"] = om
        else:
            detour["lead_deg" if k == "lead" else k] = float(v)
    if detour:
        qp["detour"] = detour
    return EnvSettings(
        robust="full+lag", action_repeat=10, actions="residual", residual_base="qp",
        qp_residual=qp or None,
    )  # fmt: skip


def _one(args):
    case, conf, shield, action = args
    from benchmarks.agent import ppo_rig, qp_residual_rig
    from benchmarks.runner import run_episode

    if conf.startswith(AGENT):  # a trained agent on its own base (its recorded settings)
        rig = ppo_rig(conf.removeprefix(AGENT), case.scenario, shield)
    else:
        rig = qp_residual_rig(settings_of(conf), case.scenario, shield, Zero(action))
    m, _, _ = run_episode(rig, "base", 0)
    d = m.as_dict()
    d["case"] = case.name
    d["U_c"] = case.scenario.U_c
    d["detour_steps"] = int(rig.env.detour_steps)
    return d


def main(argv=None) -> int:
    """Run every ``--config`` on the suite; one summary line each, all in ``--out``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite-seed", type=int)
    ap.add_argument("--final-test", action="store_true",
                    help="the held-out suite itself: the final test of a chosen base, never a "
                    "choice")  # fmt: skip
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--config", action="append", default=None, help="repeatable")
    ap.add_argument("--agent", action="append", default=[], metavar="ZIP",
                    help="a trained agent (its base and settings) instead of a = 0")  # fmt: skip
    ap.add_argument("--action", nargs=2, type=float, default=(0.0, 0.0), metavar=("A0", "A1"),
                    help="the constant action of the base configs (default 0 0)")  # fmt: skip
    ap.add_argument("--shield", default="full+lag", help="barrier name, or 'none'")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    from benchmarks.suite import HELDOUT_SEED, HeldoutSuite

    if a.final_test == (a.suite_seed is not None):
        print("give --suite-seed S (a validation suite) or --final-test", file=sys.stderr)
        return 2
    if a.suite_seed == HELDOUT_SEED:
        print("the held-out seed is the final test: use --final-test", file=sys.stderr)
        return 2
    if a.final_test:
        a.suite_seed = HELDOUT_SEED
    suite = HeldoutSuite(seed=a.suite_seed, size=a.size)
    cases = suite.cases()[: a.size]
    configs = (a.config or ([] if a.agent else ["qp"])) + [AGENT + z for z in a.agent]
    for conf in configs:
        if conf.startswith(AGENT):
            continue
        try:
            settings_of(conf)
        except (ValueError, ConfigError) as exc:
            print(f"--config {conf!r}: {exc}", file=sys.stderr)
            return 2
    shield = None if a.shield == "none" else a.shield
    action = tuple(a.action)
    if not all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in action):
        print(f"--action must be 2 numbers in [-1, 1], got {action}", file=sys.stderr)
        return 2
    jobs = [(c, conf, shield, action) for conf in configs for c in cases]
    results = []
    with ProcessPoolExecutor(a.workers) as ex:
        it = ex.map(_one, jobs)
        for conf in configs:
            rows = [next(it) for _ in cases]
            results.append(_report(conf, rows, suite, cases, a))
            with open(a.out, "w") as f:
                json.dump(results, f, indent=1, default=float)
    return 0


def _report(conf, rows, suite, cases, a):
    from benchmarks.metrics import EpisodeMetrics, summarize

    fields = set(EpisodeMetrics.__dataclass_fields__)
    eps = [EpisodeMetrics(**{k: v for k, v in r.items() if k in fields}) for r in rows]
    s = summarize("base", eps)
    out = {
        "suite_seed": suite.seed,
        "size": len(cases),
        "config": conf,
        "action": list(a.action),
        "shield": a.shield,
        "summary": asdict(s),
        "episodes": rows,
    }
    unfinished = [(r["case"], round(r["U_c"], 2)) for r in rows if not math.isfinite(r["t_finish"])]
    print(
        f"{conf} action={tuple(a.action)} shield={a.shield} collisions={s.collisions}/{s.episodes} "
        f"finished={100 * s.finished:.0f}% rmse_med={s.pos_rmse_median:.2f} "
        f"worst={s.pos_rmse_worst:.1f} impulse={s.thrust_impulse_median / 1e3:.1f}kNs "
        f"interv={100 * s.intervention_rate:.1f}% stuck_worst={s.t_stuck_worst:.1f} "
        f"stuck_cases={s.stuck_episodes} unfinished={unfinished}",
        flush=True,
    )
    return out


if __name__ == "__main__":
    sys.exit(main())
