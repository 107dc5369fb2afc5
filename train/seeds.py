"""``python -m train.seeds``: one configuration trained with several seeds (and settings),
then summarised.

    python -m train.seeds --config ppo_lagrangian --seeds 0 1 2
    python -m train.seeds --config ppo --seeds 0 1 2 --root runs/seeds/ppo -- --n-timesteps 500000
    python -m train.seeds --config ppo --seeds 0 1 2 --backend ray --workers 2 \\
        --grid learning_rate=1e-4 learning_rate=3e-4        # Ray Tune: 2 settings x 3 seeds
    python -m train.summary runs/seeds/ppo runs/seeds/ppo_cost runs/seeds/ppo_lagrangian \\
        --out runs/seeds                                   # the comparison table of the methods

``--config`` is a file of ``train/hyperparams`` by name (``ppo``, ``ppo_cost``,
``ppo_lagrangian``) or a YAML path. Arguments after ``--`` go to every seed's
``python -m train`` (not ``--seed``, ``--log-dir``, ``--save-path``, ``--resume``, which the
runner sets). Every seed's configuration and output paths are checked before the first run
starts (a bad argument: one line, exit 2). ``--grid KEY=VALUE ...`` sweeps hyperparameters
(a ``--hyperparams`` override each; the values given for one key are its grid, the settings
the product over the keys), each setting in ``<root>/<KEY=VALUE,...>``. With the default
``--backend process`` the runs go one after another in this process; with ``--backend ray``
a Ray Tune grid over the settings and seeds (:mod:`train.tune`) runs them, ``--cpus-per-trial``
CPUs each, on a new local Ray instance of ``--workers`` CPUs or the cluster of ``--address``,
with the same outputs. Each seed runs in ``<root>[/<setting>]/seed_<s>`` (default root
``runs/seeds/<config>``) with its final model
(``final.zip`` + ``final.json``) and ``episodes.csv``. Each final agent is then evaluated
once on the paper's benchmark scenario in the env stack it was trained in
(:func:`train.agent.make_agent_env`: the same shield or none; ``--eval-seconds`` shortens the
scenario), written to ``<seed dir>/final_eval.json``; with ``--eval-without-shield`` a
shielded agent also runs without its shield (``final_eval_unshielded.json``). At the end
:func:`train.summary.summarize` writes ``summary.json``, ``summary.md`` and ``curves.png``
to the root (one method per setting).
"""

from __future__ import annotations

import itertools
import json
import logging
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from train.errors import ConfigError, cli_exit

__all__ = ["evaluate_final", "grid_settings", "main", "resolve_config", "run_plan", "seed_argv"]

logger = logging.getLogger("train.seeds")

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"

#: train options the runner sets for every seed.
_RESERVED = ("--seed", "--log-dir", "--save-path", "--resume", "--hyperparams-file")


def resolve_config(name: str) -> Path:
    """A YAML path: ``name`` itself if it is a file, else ``train/hyperparams/<name>.yml``."""
    p = Path(name)
    if p.suffix in (".yml", ".yaml") and p.is_file():
        return p
    q = HYPERPARAMS_DIR / f"{name}.yml"
    if q.is_file():
        return q
    known = sorted(f.stem for f in HYPERPARAMS_DIR.glob("*.yml"))
    raise ConfigError(f"--config {name!r} is neither a YAML file nor one of {known}")


def seed_argv(config: Path, seed: int, log_dir: Path, extra: Sequence[str],
              overrides: Sequence[str] = ()) -> list[str]:  # fmt: skip
    """The ``python -m train`` arguments of one seed's run; ``overrides`` (a setting of the
    grid) join the ``--hyperparams`` of ``extra``, after them."""
    for a in extra:
        opt = a.split("=", 1)[0]
        if opt in _RESERVED:
            raise ConfigError(f"{opt} is set by train.seeds for each seed; not an option after --")
    extra = list(extra)
    if overrides:
        if "--hyperparams" in extra:
            i = extra.index("--hyperparams") + 1
            while i < len(extra) and not extra[i].startswith("--"):
                i += 1
            extra[i:i] = overrides
        else:
            extra += ["--hyperparams", *overrides]
    return ["--hyperparams-file", str(config), "--seed", str(seed), "--log-dir", str(log_dir),
            "--no-progress-bar", *extra]  # fmt: skip


def grid_settings(grid: Sequence[str]) -> list[tuple[str, tuple[str, ...]]]:
    """``(name, overrides)`` of every setting of ``--grid KEY=VALUE ...``: the values of one
    key are its grid, the settings their product over the keys (in first-seen order); no
    grid: one setting, named "" (the root itself)."""
    values: dict[str, list[str]] = {}
    for item in grid:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise ConfigError(f"--grid {item!r}: expected KEY=VALUE")
        if "/" in item:
            raise ConfigError(f"--grid {item!r}: a setting names a directory; no '/' in it")
        if item in values.setdefault(key, []):
            raise ConfigError(f"--grid {item!r} is given twice")
        values[key].append(item)
    if not values:
        return [("", ())]
    return [(",".join(c), tuple(c)) for c in itertools.product(*values.values())]


def run_plan(seed_args: Sequence[str], eval_seconds: float | None = None, no_eval: bool = False,
             eval_without_shield: bool = False) -> dict[str, Any]:  # fmt: skip
    """Train one run of ``python -m train`` arguments ``seed_args`` and evaluate its final
    agent (unless ``no_eval``); its metadata's figures and the evaluation's. The one body of
    a seed's run, in this process or in a Ray Tune trial."""
    from train.cli import build_parser, config_from_args, train

    cfg = config_from_args(build_parser().parse_args(list(seed_args)))
    logger.info("seed %d: %s", cfg.seed, cfg.log_dir)
    meta = train(cfg, command=shlex.join(["python", "-m", "train", *seed_args]), verbose=0)
    out: dict[str, Any] = {"total_env_steps": meta.get("total_env_steps"),
                           "wall_time_s": meta.get("wall_time_s")}  # fmt: skip
    if not no_eval:
        ev = evaluate_final(cfg.log_dir, eval_seconds)
        logger.info("seed %d evaluated: %s collisions, |p - p_d| RMS %.2f m", cfg.seed,
                    ev["collisions"], ev["pos_err_rms"])  # fmt: skip
        out.update(collisions=ev["collisions"], pos_err_rms=ev["pos_err_rms"])
        if eval_without_shield and cfg.env.shielded:
            ev = evaluate_final(cfg.log_dir, eval_seconds, without_shield=True)
            logger.info("seed %d without the shield: %s collisions", cfg.seed, ev["collisions"])
            out["collisions_unshielded"] = ev["collisions"]
    return out


def evaluate_final(run_dir: str | Path, eval_seconds: float | None = None,
                   without_shield: bool = False) -> dict[str, Any]:  # fmt: skip
    """Evaluate ``<run_dir>/final.zip`` once on the benchmark scenario (``eval_seconds``
    long, default the scenario's 420 s) in its training env stack, or (``without_shield``)
    in that stack without the shield; the result of :func:`train.agent.run_episode` with
    ``wall_time_s``, also written to ``final_eval.json`` (``final_eval_unshielded.json``)."""
    from asv_gym.atomic import atomic_write_text
    from asv_gym.scenario import benchmark_scenario
    from train.agent import load_agent, make_agent_env, run_episode
    from train.summary import EVAL_FILE, EVAL_UNSHIELDED_FILE

    d = Path(run_dir)
    model, meta = load_agent(d / "final.zip")
    scenario = benchmark_scenario()
    if eval_seconds is not None:
        scenario = scenario.replace(duration=float(eval_seconds))
    env = make_agent_env(meta, scenario, **({"robust": None} if without_shield else {}))
    t0 = time.perf_counter()
    try:
        result = run_episode(model, env, seed=0)
    finally:
        env.close()
    result = {k: v for k, v in result.items() if isinstance(v, (int, float, str, type(None)))}
    result["wall_time_s"] = round(time.perf_counter() - t0, 2)
    result["scenario"] = "benchmark"
    result["duration_s"] = float(scenario.duration)
    result["robust"] = None if without_shield else meta.get("robust")
    name = EVAL_UNSHIELDED_FILE if without_shield else EVAL_FILE
    atomic_write_text(d / name, json.dumps(result, indent=2) + "\n")
    return result


def _parser() -> Any:
    from benchmarks.cli_args import add_backend_options
    from train.cli import ConfigErrorParser

    p = ConfigErrorParser(prog="python -m train.seeds", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True, help="hyperparameter file name or YAML path")
    p.add_argument("--seeds", type=int, nargs="+", required=True, help="at least one seed")
    p.add_argument("--root", help="directory of the seed runs (default runs/seeds/<config>)")
    p.add_argument("--eval-seconds", type=float, help="evaluation scenario length (s)")
    p.add_argument("--no-eval", action="store_true", help="skip the final evaluations")
    p.add_argument("--eval-without-shield", action="store_true",
                   help="also evaluate a shielded agent without its shield")  # fmt: skip
    p.add_argument("--no-plot", action="store_true", help="skip curves.png")
    p.add_argument("--grid", nargs="+", default=[], metavar="KEY=VALUE",
                   help="hyperparameter grid: the values of a key are its grid, the settings "
                   "their product (e.g. learning_rate=1e-4 learning_rate=3e-4)")  # fmt: skip
    p.add_argument("--workers", type=int, default=2,
                   help="--backend ray: CPUs of the local Ray instance (default 2)")  # fmt: skip
    p.add_argument("--cpus-per-trial", type=int, default=1,
                   help="--backend ray: CPUs of each Tune trial (default 1)")  # fmt: skip
    add_backend_options(p)
    return p


def run(argv: Sequence[str]) -> dict[str, Any]:
    """Parse, check every run, train and evaluate them (in turn, or as Ray Tune trials),
    summarise (see the module)."""
    from benchmarks.backend import Backend, BackendError
    from train.cli import build_parser, check_run_paths, config_from_args
    from train.summary import summarize

    argv = list(argv)
    extra: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1 :]
    args = _parser().parse_args(argv)
    if len(set(args.seeds)) != len(args.seeds):
        raise ConfigError(f"--seeds must be distinct, got {args.seeds}")
    if args.eval_seconds is not None and not args.eval_seconds > 0:
        raise ConfigError(f"--eval-seconds must be > 0, got {args.eval_seconds}")
    if args.cpus_per_trial < 1:
        raise ConfigError(f"--cpus-per-trial must be >= 1, got {args.cpus_per_trial}")
    try:
        backend = Backend(args.backend, args.workers, args.address)
        backend.check()
    except BackendError as exc:
        raise ConfigError(str(exc)) from None
    config = resolve_config(args.config).resolve()
    root = Path(args.root) if args.root else Path("runs/seeds") / config.stem
    root = root.resolve()  # a Tune trial runs in a directory of its own
    settings = grid_settings(args.grid)
    plans = []
    for name, overrides in settings:
        for s in args.seeds:
            seed_args = seed_argv(config, s, root / name / f"seed_{s}", extra, overrides)
            check_run_paths(config_from_args(build_parser().parse_args(seed_args)))
            plans.append((name, s, seed_args))  # every run's paths before the first run
    options = {"eval_seconds": args.eval_seconds, "no_eval": args.no_eval,
               "eval_without_shield": args.eval_without_shield}  # fmt: skip
    if backend.kind == "ray":
        from train.tune import tune_plans

        tune_plans(plans, run_plan, root, backend, args.cpus_per_trial, options)
    else:
        for _, _, seed_args in plans:
            run_plan(seed_args, **options)
    if len(settings) == 1:
        return summarize([root], plot=not args.no_plot)
    names = [name for name, _ in settings]
    return summarize([root / n for n in names], out=root, names=names, plot=not args.no_plot)


def main(argv: Sequence[str] | None = None) -> int:
    """Exit 0 when done, 2 for a bad argument (one line), 130 after Ctrl-C."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")

    def body() -> None:
        result = run(sys.argv[1:] if argv is None else argv)
        sys.stdout.write(result["table"])

    return cli_exit(body, logger)


if __name__ == "__main__":
    sys.exit(main())
