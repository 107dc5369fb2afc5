"""Training sweeps on Ray Tune: one trial per (setting, seed) of :mod:`train.seeds`.

A :class:`ray.tune.Tuner` runs a grid over the settings (``--grid`` overrides) and the seeds;
each trial calls the same function as the local runner (:func:`train.seeds.run_plan`: train,
then evaluate) with that run's ``python -m train`` arguments, so a trial's outputs are the
local run's, in the same directory (``<root>[/<setting>]/seed_<s>``). Tune schedules the
trials over the CPUs of a local Ray instance (``--workers``) or of an existing cluster
(``--address``), ``cpus`` each, and keeps its own experiment state in ``<root>/tune``. Every
node must have this project installed and reach ``root`` (a shared file system on a cluster).
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from train.errors import ConfigError, TrainError

__all__ = ["TUNE_DIR", "tune_plans"]

logger = logging.getLogger("train.tune")

#: Tune's experiment directory under the sweep's root.
TUNE_DIR = "tune"


def _trial(config: Mapping[str, Any], plans: Mapping[str, Sequence[str]],
           run: Callable[..., dict[str, Any]], options: Mapping[str, Any]) -> None:  # fmt: skip
    from ray import tune

    argv = plans[_key(config["setting"], config["seed"])]
    metrics = run(list(argv), **options)
    tune.report({k: v for k, v in metrics.items() if isinstance(v, (int, float))})


def _key(setting: str, seed: int) -> str:
    return f"{setting}|{seed}"


def tune_plans(
    plans: Sequence[tuple[str, int, Sequence[str]]],
    run: Callable[..., dict[str, Any]],
    root: Path,
    backend: Any,
    cpus: int = 1,
    options: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Run ``run(argv, **options)`` for every ``(setting, seed, argv)`` of ``plans`` as one
    Tune trial of ``cpus`` CPUs on ``backend`` (a :class:`benchmarks.backend.Backend` of kind
    ``ray``); the trials' reported metrics, in no particular order. A failed trial raises
    :class:`train.errors.TrainError` naming it, after the others finished."""
    from benchmarks.backend import BackendError, start_ray

    try:
        owned = start_ray(backend)
    except BackendError as exc:
        raise ConfigError(str(exc)) from None
    import ray
    from ray import tune

    settings = list(dict.fromkeys(s for s, _, _ in plans))
    seeds = list(dict.fromkeys(seed for _, seed, _ in plans))
    table = {_key(s, seed): tuple(argv) for s, seed, argv in plans}
    missing = [(s, seed) for s in settings for seed in seeds if _key(s, seed) not in table]
    if missing:
        raise ConfigError(f"the grid of settings x seeds lacks {missing}")
    trainable = tune.with_resources(
        tune.with_parameters(_trial, plans=table, run=run, options=dict(options or {})),
        {"cpu": cpus},
    )
    tuner = tune.Tuner(
        trainable,
        param_space={"setting": tune.grid_search(settings), "seed": tune.grid_search(seeds)},
        tune_config=tune.TuneConfig(reuse_actors=False),
        run_config=tune.RunConfig(
            name=TUNE_DIR, storage_path=str(Path(root).resolve()), verbose=1,
            failure_config=tune.FailureConfig(max_failures=0),
        ),
    )  # fmt: skip
    # Tune installs its own SIGINT handler for the run and restores the previous one only
    # when a SIGINT arrives; put it back, so Ctrl-C interrupts this process afterwards
    sigint = signal.getsignal(signal.SIGINT)
    try:
        grid = tuner.fit()
    finally:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, sigint)
        if owned:
            ray.shutdown()
    failed = [(r.config, r.error) for r in grid if r.error is not None]
    if failed:
        (config, error), *_ = failed
        raise TrainError(f"{len(failed)} of {len(grid)} Tune trials failed, e.g. setting "
                         f"{config['setting']!r} seed {config['seed']}: {error}")  # fmt: skip
    return [dict(r.metrics, **r.config) for r in grid]
