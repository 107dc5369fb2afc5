"""``python -m train``: SB3 PPO on ASVFerry-v0 with the robust CBF shield in the loop.

    python -m train                                   # train/hyperparams/ppo.yml, shield "full"
    python -m train --robust paper --seed 3
    python -m train --no-shield --n-timesteps 200000
    python -m train --hyperparams learning_rate=1e-4 env_wrapper.episode_seconds=200
    python -m train --save-path agents/ppo_residual_full_lag.zip --log-dir runs/full
    python -m train --resume runs/ppo/final.zip --log-dir runs/ppo2   # continue a run
    python -m train --hyperparams-file train/hyperparams/ppo_lagrangian.yml   # PPO-Lagrangian

Writes TensorBoard logs (``<log-dir>/PPO_*``), evaluations on the shielded benchmark scenario
(``<log-dir>/eval``, best model in ``<log-dir>/best``), checkpoints
(``<log-dir>/checkpoints``), every training episode (``<log-dir>/episodes.csv``,
:mod:`train.episode_log`), the final model (``--save-path``, default
``<log-dir>/final.zip``) and its JSON metadata next to it; every model zip with its metadata,
each written atomically. The output paths are checked before anything is built, and an
earlier run there is not overwritten without ``--overwrite``. On Ctrl-C (SIGINT) or an
exception after the first update the model is saved with its metadata (status
"interrupted" / "failed"); ``--resume`` continues from such a save or a checkpoint.
"""

from __future__ import annotations

import argparse
import functools
import json
import logging
import platform
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from asv_gym.atomic import check_writable_dir
from asv_gym.provenance import git_commit
from train.config import (
    DEFAULT_HYPERPARAMS,
    VEC_ENVS,
    TrainConfig,
    algorithm_class,
    apply_overrides,
    build_policy_kwargs,
    load_hyperparams,
    policy_class,
)
from train.envs import ROBUST_TERMS, make_env
from train.errors import ConfigError, cli_exit, one_line

__all__ = [
    "ConfigErrorParser",
    "RunPaths",
    "build_parser",
    "check_resume",
    "check_run_paths",
    "config_from_args",
    "main",
    "train",
]

logger = logging.getLogger("train")


class ConfigErrorParser(argparse.ArgumentParser):
    """argparse that raises :class:`ConfigError` instead of exiting (for callers and tests)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise ConfigError(message)


def build_parser() -> argparse.ArgumentParser:
    p = ConfigErrorParser(prog="python -m train", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="ASVFerry-v0", help="env id (the YAML key)")
    p.add_argument("--hyperparams-file", default=str(DEFAULT_HYPERPARAMS),
                   help="YAML file (train/hyperparams/ppo.yml, ppo_cost.yml, ...)")  # fmt: skip
    p.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE",
                   help="overrides, dotted keys, YAML values")  # fmt: skip
    p.add_argument("--n-timesteps", type=int, help="agent steps to train (the run's total)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int)
    p.add_argument("--vec-env", choices=VEC_ENVS, default="dummy",
                   help="SB3 DummyVecEnv / SubprocVecEnv of single envs, or the compiled "
                   "vector env (train.vec_env)")  # fmt: skip
    p.add_argument("--robust", choices=ROBUST_TERMS, help="shield barrier (default full+lag)")
    p.add_argument("--no-shield", action="store_true", help="train without the shield")
    p.add_argument("--intervention-penalty", type=float, help="lambda (see train.wrappers)")
    p.add_argument("--action-repeat", type=int, help="physics steps per agent decision")
    p.add_argument("--log-dir", default="runs/ppo", help="TensorBoard, evals, checkpoints")
    p.add_argument("--save-path", help="final model zip (default <log-dir>/final.zip)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run's files in --log-dir / at --save-path")  # fmt: skip
    p.add_argument("--resume", metavar="ZIP",
                   help="continue from a model zip (a checkpoint or a saved run)")  # fmt: skip
    p.add_argument("--eval-freq", type=int, default=100_000, help="agent steps; 0: off")
    p.add_argument("--n-eval-episodes", type=int, default=1)
    p.add_argument("--checkpoint-freq", type=int, default=200_000, help="agent steps; 0: off")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--no-progress-bar", action="store_true")
    p.add_argument("-v", "--verbose", type=int, default=1)
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """Hyperparameters from the file, then ``--hyperparams``, then the dedicated options."""
    if args.no_shield and args.robust is not None:
        raise ConfigError("--no-shield and --robust exclude each other")
    hp = apply_overrides(load_hyperparams(args.hyperparams_file, args.env), args.hyperparams)
    if args.n_timesteps is not None:
        hp["n_timesteps"] = args.n_timesteps
    if args.n_envs is not None:
        hp["n_envs"] = args.n_envs
    wrapper = hp.get("env_wrapper") or {}
    if not isinstance(wrapper, dict):
        raise ConfigError(f"env_wrapper must be a mapping, got {wrapper!r}")
    wrapper = dict(wrapper)
    if args.no_shield:
        wrapper["robust"] = None
    elif args.robust is not None:
        wrapper["robust"] = args.robust
    if args.intervention_penalty is not None:
        wrapper["intervention_penalty"] = args.intervention_penalty
    if args.action_repeat is not None:
        wrapper["action_repeat"] = args.action_repeat
    hp["env_wrapper"] = wrapper
    return TrainConfig.from_hyperparams(
        hp, args.env, seed=args.seed, vec_env=args.vec_env, log_dir=args.log_dir,
        save_path=args.save_path, eval_freq=args.eval_freq,
        n_eval_episodes=args.n_eval_episodes, checkpoint_freq=args.checkpoint_freq,
        progress_bar=not args.no_progress_bar, threads=args.threads,
        overwrite=args.overwrite, resume=args.resume,
    )  # fmt: skip


def _versions() -> dict[str, str]:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    return {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "numpy": numpy.__version__}  # fmt: skip


def make_vec(cfg: TrainConfig, n_envs: int, seed: int, *, training: bool = True,
             vec_env: str | None = None) -> Any:  # fmt: skip
    """SB3 VecEnv of :func:`train.envs.make_env` (Monitor-wrapped), seeded seed, seed + 1, ...

    Training envs with ``cfg.cost_penalty`` > 0 carry :class:`train.cost.CostPenalty` outside
    the Monitor (the logged return is without the penalty). ``vec_env`` "vector" (default
    ``cfg.vec_env``): the same in one compiled vector env
    (:func:`train.vec_env.make_training_vec_env`)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from train.cost import CostPenalty

    kind = cfg.vec_env if vec_env is None else vec_env
    if kind == "vector":
        from train.vec_env import make_training_vec_env

        venv = make_training_vec_env(cfg.env, n_envs, training=training)
        venv.seed(seed)
        return venv
    cls = SubprocVecEnv if kind == "subproc" else DummyVecEnv
    kwargs = {"start_method": "forkserver"} if cls is SubprocVecEnv else None
    fn = functools.partial(make_env, cfg.env, training=training)
    penalised = training and cfg.cost_penalty > 0.0
    return make_vec_env(
        fn, n_envs=n_envs, seed=seed, vec_env_cls=cls, vec_env_kwargs=kwargs,
        wrapper_class=CostPenalty if penalised else None,
        wrapper_kwargs={"weight": cfg.cost_penalty} if penalised else None,
    )  # fmt: skip


def _algo_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    ppo = dict(cfg.ppo)
    ppo["policy_kwargs"] = build_policy_kwargs(ppo.get("policy_kwargs"))
    if cfg.algo == "ppo_lagrangian":
        ppo["lagrangian"] = cfg.lagrangian
    return ppo


def build_model(cfg: TrainConfig, env: Any, tensorboard_log: str | None = None) -> Any:
    """The model of ``cfg`` on ``env`` (PPO or PPO-Lagrangian, ``cfg.algo``; CPU, seeded)."""
    cls = algorithm_class(cfg.algo)
    return cls(cfg.policy, env, seed=cfg.seed, device="cpu", tensorboard_log=tensorboard_log,
               verbose=0, **_algo_kwargs(cfg))  # fmt: skip


# ------------------------------------------------------------------ before anything is built
@dataclass(frozen=True)
class RunPaths:
    """Where a run writes (the directories None when their callback is off)."""

    log_dir: Path  # TensorBoard logs (PPO_<n>), episodes.csv
    save_path: Path  # the final model zip; its metadata beside it
    checkpoint_dir: Path | None  # <prefix>_<steps>_steps.zip + .json
    eval_dir: Path | None  # SB3's evaluations.npz
    best_dir: Path | None  # best_model.zip + .json

    @classmethod
    def of(cls, cfg: TrainConfig) -> RunPaths:
        log_dir = Path(cfg.log_dir)
        evaluating = cfg.eval_freq > 0
        return cls(
            log_dir=log_dir,
            save_path=Path(cfg.save_path) if cfg.save_path else log_dir / "final.zip",
            checkpoint_dir=log_dir / "checkpoints" if cfg.checkpoint_freq > 0 else None,
            eval_dir=log_dir / "eval" if evaluating else None,
            best_dir=log_dir / "best" if evaluating else None,
        )

    def earlier_run(self) -> list[Path]:
        """Files of an earlier run that this run would overwrite or mix with."""
        from train.agent import metadata_path

        found = [p for p in (self.save_path, metadata_path(self.save_path)) if p.exists()]
        found += [p for p in (self.log_dir / EPISODES_FILE,) if p.exists()]
        if self.checkpoint_dir is not None:
            found += sorted(self.checkpoint_dir.glob("*.zip"))
        if self.eval_dir is not None:
            found += [p for p in (self.eval_dir / "evaluations.npz",) if p.exists()]
        if self.best_dir is not None:
            found += [p for p in (self.best_dir / "best_model.zip",) if p.exists()]
        return found


#: The per-episode log in the log directory (:mod:`train.episode_log`).
EPISODES_FILE = "episodes.csv"

#: A file name in a directory to check (never created): check_writable_dir checks its parent.
_PROBE = ".write-check"


def _check_dir(d: Path, what: str) -> None:
    if d.exists() and not d.is_dir():
        raise ConfigError(f"{what} {str(d)!r} is a file; expected a directory")
    try:
        check_writable_dir(d / _PROBE)
    except OSError as exc:
        raise ConfigError(f"{what} {str(d)!r} cannot be written: {one_line(exc)}") from None


def check_run_paths(cfg: TrainConfig) -> RunPaths:
    """The run's output paths, checked before any env is built: the save path a writable
    ``.zip`` file path (not a directory), the log directories writable, and no earlier run
    there unless ``cfg.overwrite``. A :class:`ConfigError` otherwise."""
    from train.agent import metadata_path

    paths = RunPaths.of(cfg)
    save = paths.save_path
    if save.suffix != ".zip":
        raise ConfigError(f"save path must end in .zip, got {str(save)!r}")
    for f in (save, metadata_path(save)):
        if f.is_dir():
            raise ConfigError(f"save path {str(f)!r} is a directory; expected a file path")
    if not cfg.overwrite:
        earlier = paths.earlier_run()
        if earlier:
            shown = ", ".join(repr(str(p)) for p in earlier[:3])
            more = f" and {len(earlier) - 3} more" if len(earlier) > 3 else ""
            raise ConfigError(
                f"an earlier run is there ({shown}{more}); pass --overwrite to replace it, "
                "or choose another --log-dir / --save-path"
            )
    _check_dir(paths.log_dir, "log directory")
    for d in (paths.checkpoint_dir, paths.eval_dir, paths.best_dir):
        if d is not None:
            _check_dir(d, "log directory")
    _check_dir(save.parent if str(save.parent) else Path("."), "save directory")
    return paths


def check_resume(cfg: TrainConfig) -> tuple[int, dict[str, Any] | None]:
    """(steps trained, metadata or None) of the model ``cfg.resume``, checked to continue
    ``cfg``'s run: a readable SB3 zip (:func:`train.agent.read_agent_zip`) with fewer steps
    than ``n_timesteps``, the same policy and policy_kwargs, and, if it has metadata, the same
    env settings. A :class:`TrainError` otherwise."""
    from train.agent import load_metadata, metadata_path, read_agent_zip

    path = str(cfg.resume)
    data = read_agent_zip(path)
    steps = int(data.get("num_timesteps", 0))
    if steps >= cfg.n_timesteps:
        raise ConfigError(
            f"resume: {path!r} has trained {steps} steps; n_timesteps ({cfg.n_timesteps}, the "
            "run's total, counting the resumed steps) must be larger"
        )
    if data.get("policy_class") is not policy_class(cfg.policy, cfg.algo):
        raise ConfigError(
            f"resume: {path!r} holds a {getattr(data.get('policy_class'), '__name__', '?')}; "
            f"the config gives policy {cfg.policy!r}"
        )
    stored = {k: v for k, v in (data.get("policy_kwargs") or {}).items() if k != "device"}
    given = build_policy_kwargs(cfg.ppo.get("policy_kwargs"))
    if stored != given:
        raise ConfigError(
            f"resume: {path!r} was trained with policy_kwargs {stored!r}; the config gives "
            f"{given!r}"
        )
    meta = None
    if metadata_path(path).is_file():
        meta = load_metadata(path)
        for key, ours_v in (("algo", cfg.algo), ("cost_penalty", cfg.cost_penalty)):
            theirs_v = meta.get(key, {"algo": "ppo", "cost_penalty": 0.0}[key])
            if theirs_v != ours_v:
                raise ConfigError(
                    f"resume: {path!r} was trained with {key} {theirs_v!r}; the config gives "
                    f"{ours_v!r}"
                )
        ours = json.loads(json.dumps(cfg.env.to_dict()))
        theirs = meta["env_settings"]
        if not isinstance(theirs, dict):
            raise ConfigError(f"resume: the env_settings of {path!r} are not a mapping")
        diff = sorted(k for k in set(ours) | set(theirs) if ours.get(k) != theirs.get(k))
        if diff:
            shown = ", ".join(f"{k}: {theirs.get(k)!r} != {ours.get(k)!r}" for k in diff)
            raise ConfigError(
                f"resume: {path!r} was trained with other env settings ({shown}); "
                "give the same env_wrapper settings"
            )
    return steps, meta


# ------------------------------------------------------------------ the run
def load_model(cfg: TrainConfig, env: Any, path: str, tensorboard_log: str | None = None) -> Any:
    """The model saved at ``path`` on ``env``, with its step count, to continue training;
    ``cfg``'s PPO arguments (and Lagrangian settings) replace the saved ones (policy_kwargs
    must match); a PPO-Lagrangian model keeps its multiplier's state."""
    cls = algorithm_class(cfg.algo)
    try:
        return cls.load(path, env=env, device="cpu", tensorboard_log=tensorboard_log,
                        seed=cfg.seed, verbose=0, **_algo_kwargs(cfg))  # fmt: skip
    except (ValueError, KeyError) as exc:  # spaces or policy_kwargs that do not match
        raise ConfigError(f"cannot resume from {path!r}: {one_line(exc)}") from None


class _Run:
    """A run's bookkeeping: the metadata of its model at any moment, and its saves."""

    def __init__(self, cfg: TrainConfig, command: str | None, paths: RunPaths,
                 start_steps: int, safety: Any) -> None:  # fmt: skip
        self.cfg, self.command, self.paths = cfg, command, paths
        self.start_steps, self.safety = start_steps, safety
        self.start_updates = 0
        self.t0 = time.perf_counter()

    def metadata(self, model: Any, status: str, error: str | None = None) -> dict[str, Any]:
        """What :func:`train.agent.load_agent` and ``train.evaluate`` read, and the record."""
        cfg = self.cfg
        wall = time.perf_counter() - self.t0
        steps = int(model.num_timesteps)
        counts = self.safety.summary()
        return {
            "command": self.command,
            "status": status,  # complete, checkpoint, best, interrupted or failed
            "error": error,
            "seed": cfg.seed,
            "wall_time_s": round(wall, 1),
            "total_env_steps": steps,
            "total_physics_steps": counts["steps"],
            "env_steps_per_s": round((steps - self.start_steps) / max(wall, 1e-9), 1),
            "n_updates": int(model._n_updates),
            "resumed_from": None if cfg.resume is None else str(cfg.resume),
            "resumed_at_steps": None if cfg.resume is None else self.start_steps,
            "env_id": cfg.env.env_id,
            "action_repeat": cfg.env.action_repeat,
            "decision_period_s": round(cfg.env.action_repeat * 0.01, 6),
            "robust": cfg.env.robust,
            "shielded": cfg.env.shielded,
            "env_settings": cfg.env.to_dict(),
            "n_envs": cfg.n_envs,
            "vec_env": cfg.vec_env,
            "policy": cfg.policy,
            "ppo": cfg.ppo,
            "observation_space": repr(model.observation_space),
            "action_space": repr(model.action_space),
            "versions": _versions(),
            "git_commit": git_commit(),
            "training_safety": counts,
            "algo": cfg.algo,
            "cost_penalty": cfg.cost_penalty,
            "lagrangian": _lagrangian_record(model),
            "critic_warmup": cfg.critic_warmup,
            "learning_signal": "shielded MDP: PPO stores and learns from the proposed action; "
            "the shield is part of the environment",
        }

    def save(self, model: Any, status: str, error: str | None = None) -> dict[str, Any]:
        from train.agent import save_agent

        meta = self.metadata(model, status, error)
        save_agent(model, meta, self.paths.save_path)
        return meta

    def save_after(self, model: Any, exc: BaseException) -> None:
        """On an interrupt or exception: save the model if this run has updated it."""
        status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed"
        if model is None or model._n_updates <= self.start_updates:
            logger.warning("%s before the first update: no model to save", status)
            return
        error = None if status == "interrupted" else f"{type(exc).__name__}: {one_line(exc)}"
        try:
            self.save(model, status, error)
        except Exception as save_exc:
            logger.error("%s, and saving the model to %s failed: %s", status,
                         self.paths.save_path, one_line(save_exc))  # fmt: skip
            return
        logger.warning("%s after %d steps: model and metadata saved to %s", status,
                       model.num_timesteps, self.paths.save_path)  # fmt: skip


def _lagrangian_record(model: Any) -> dict[str, Any] | None:
    """A PPO-Lagrangian model's settings, multiplier state and episode costs (None for PPO)."""
    settings = getattr(model, "lagrangian", None)
    if settings is None:
        return None
    return {"settings": settings.to_dict(), "state": model.lagrange_state.to_dict(),
            "episode_costs": [float(c) for c in model.episode_costs]}  # fmt: skip


def _close(*envs: Any) -> None:
    for env in envs:
        if env is None:
            continue
        try:
            env.close()
        except Exception as exc:  # e.g. subprocess workers already gone after a Ctrl-C
            logger.warning("closing %s failed: %s", type(env).__name__, one_line(exc))


def train(cfg: TrainConfig, command: str | None = None, verbose: int = 1,
          callbacks: Sequence[Any] = ()) -> dict[str, Any]:  # fmt: skip
    """Train with ``cfg``; save the model and its metadata; return the metadata.

    Before any env is built, the output paths (:func:`check_run_paths`) and the model to
    resume (:func:`check_resume`) are checked. With ``cfg.resume`` the saved model continues
    (its step count kept, ``reset_num_timesteps=False``) up to ``cfg.n_timesteps`` in all.
    On KeyboardInterrupt (SIGINT) or any exception after this run's first update, the model
    and its metadata (status "interrupted" / "failed") are saved to the save path before the
    exception propagates. ``callbacks``: more SB3 callbacks, run after the project's.
    """
    paths = check_run_paths(cfg)
    start_steps, resumed = check_resume(cfg) if cfg.resume is not None else (0, None)

    import torch
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.utils import set_random_seed

    from train.callbacks import (
        CheckpointWithMetadata,
        SafetyMetricsCallback,
        SaveBestWithMetadata,
    )
    from train.episode_log import EpisodeLog

    torch.set_num_threads(cfg.threads)
    set_random_seed(cfg.seed)
    safety = SafetyMetricsCallback(
        start=None if resumed is None else resumed.get("training_safety")
    )
    run = _Run(cfg, command, paths, start_steps, safety)
    env = eval_env = model = None
    try:
        env = make_vec(cfg, cfg.n_envs, cfg.seed)
        cbs: list[Any] = [safety, EpisodeLog(paths.log_dir / EPISODES_FILE)]
        if paths.eval_dir is not None and paths.best_dir is not None:
            # the paper's benchmark scenario, shielded like training (no randomisation)
            # (the vector env's own kind with --vec-env vector: SB3's EvalCallback expects
            # the training env's type)
            kind = "vector" if cfg.vec_env == "vector" else "dummy"
            eval_env = make_vec(cfg, 1, cfg.env_seeds()[-1], training=False, vec_env=kind)
            cbs.append(EvalCallback(
                eval_env, n_eval_episodes=cfg.n_eval_episodes,
                eval_freq=max(cfg.eval_freq // cfg.n_envs, 1), log_path=str(paths.eval_dir),
                callback_on_new_best=SaveBestWithMetadata(paths.best_dir, run.metadata),
                deterministic=True, verbose=verbose,
            ))  # fmt: skip
        if paths.checkpoint_dir is not None:
            every = max(cfg.checkpoint_freq // cfg.n_envs, 1)
            cbs.append(CheckpointWithMetadata(every, paths.checkpoint_dir, run.metadata))
        if cfg.critic_warmup > 0:
            from train.warmup import CriticWarmup

            cbs.append(CriticWarmup(cfg.critic_warmup))
        cbs.extend(callbacks)
        if cfg.resume is None:
            model = build_model(cfg, env, tensorboard_log=str(paths.log_dir))
        else:
            model = load_model(cfg, env, str(cfg.resume), tensorboard_log=str(paths.log_dir))
            run.start_updates = int(model._n_updates)
        run.t0 = time.perf_counter()
        model.learn(cfg.n_timesteps - start_steps, callback=cbs, progress_bar=cfg.progress_bar,
                    tb_log_name="PPO", reset_num_timesteps=cfg.resume is None)  # fmt: skip
    except BaseException as exc:
        run.save_after(model, exc)
        raise
    finally:
        _close(env, eval_env)
    meta = run.save(model, "complete")
    if verbose:
        logger.info("saved %s (%d steps in %.0f s); training safety: %s", paths.save_path,
                    model.num_timesteps, meta["wall_time_s"], meta["training_safety"])  # fmt: skip
    return meta


def main(argv: Sequence[str] | None = None) -> int:
    """The ``python -m train`` entry point (also usable as an ``asv-train`` script).

    Exit status 0 when done, 2 for a bad argument or a missing ``[rl]`` module (one line on
    stderr), 130 after Ctrl-C (the model saved if it had been updated).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")

    def body() -> None:
        args = build_parser().parse_args(argv)
        cfg = config_from_args(args)
        train(cfg, command=shlex.join(["python", "-m", "train", *argv]), verbose=args.verbose)

    return cli_exit(body, logger)
