"""Shipped agents: metadata, loading, the env stack they expect, and one-episode evaluation.

An agent is an SB3 zip plus a JSON file of the same stem (``agents/ppo_residual_full_lag.zip`` and
``agents/ppo_residual_full_lag.json``). The JSON holds the exact training command, seed, wall
time, steps, the env settings (:class:`train.envs.EnvSettings`: action repeat, robust term,
...), the spaces, library versions and the training-time safety counts.

    model, meta = load_agent("agents/ppo_residual_full_lag.zip")
    env = make_agent_env(meta)                  # ActionRepeat(SafetyInfo(Shield(env)), k)
    result = run_episode(model, env)            # the paper scenario, 420 s
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from asv_gym.atomic import atomic_path, atomic_write_text
from asv_gym.scenario import Scenario
from asv_gym.state import POS, THETA
from asv_gym.tracking import position_error
from train.envs import EnvSettings, make_env
from train.errors import AgentError, one_line

__all__ = [
    "load_agent",
    "load_metadata",
    "make_agent_env",
    "metadata_path",
    "read_agent_zip",
    "run_episode",
    "save_agent",
]


def metadata_path(path: str | Path) -> Path:
    """The JSON metadata path of an agent zip (same stem, ``.json``)."""
    p = Path(path)
    return p.with_suffix(".json") if p.suffix == ".zip" else Path(str(p) + ".json")


def load_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata of an agent (its zip path or the JSON path itself)."""
    p = Path(path)
    mp = p if p.suffix == ".json" else metadata_path(p)
    try:
        meta = json.loads(mp.read_text())
    except OSError as exc:
        raise AgentError(f"cannot read agent metadata {str(mp)!r}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise AgentError(f"agent metadata {str(mp)!r} is not valid JSON: {exc}") from None
    if not isinstance(meta, dict) or "env_settings" not in meta:
        raise AgentError(f"agent metadata {str(mp)!r} has no 'env_settings'")
    return meta


def read_agent_zip(path: str | Path) -> dict[str, Any]:
    """The SB3 data (hyperparameters, spaces, ``num_timesteps``) of the model zip at ``path``,
    checked to be a readable SB3 model with its parameters: an :class:`AgentError` naming the
    path for a missing, truncated or foreign file."""
    from stable_baselines3.common.save_util import load_from_zip_file

    p = Path(path)
    if not p.is_file():
        what = "a directory" if p.is_dir() else "no such file"
        raise AgentError(f"no agent at {str(p)!r} ({what}); expected an SB3 model zip")
    try:
        data, params, _ = load_from_zip_file(p, device="cpu")
    except Exception as exc:  # zipfile, pickle and torch.load errors of a damaged file
        raise AgentError(
            f"{str(p)!r} is not a readable SB3 model zip ({type(exc).__name__}: {one_line(exc)})"
        ) from None
    if data is None or params is None:
        raise AgentError(
            f"{str(p)!r} is not an SB3 model zip (no model data or parameters in it; truncated?)"
        )
    return data


def load_agent(path: str | Path, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """(PPO model, metadata dict) of the agent zip at ``path``; an :class:`AgentError` naming
    the path if either cannot be read."""
    from stable_baselines3 import PPO

    p = Path(path)
    read_agent_zip(p)
    meta = load_metadata(p)
    try:
        model = PPO.load(p, device=device)
    except Exception as exc:
        raise AgentError(
            f"cannot load the PPO model {str(p)!r}: {type(exc).__name__}: {one_line(exc)}"
        ) from None
    return model, meta


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold a SIGINT (Ctrl-C) that arrives inside the block; raise it when the block is done."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if held:
        if callable(previous):  # Python's default handler raises KeyboardInterrupt
            previous(signal.SIGINT, None)
        elif previous != signal.SIG_IGN:
            raise KeyboardInterrupt


def save_agent(model: Any, meta: dict[str, Any], path: str | Path) -> Path:
    """Save ``model`` to ``path`` (a .zip) and ``meta`` as its JSON (:func:`metadata_path`).

    Each file is written atomically (``asv_gym.atomic``), the JSON last, so a reader finds
    the old pair, or the new model with the old JSON, never a partial file. A SIGINT while
    saving is held until both are written, then raised.
    """
    p = Path(path)
    text = json.dumps(meta, indent=2) + "\n"
    with _sigint_held():
        with atomic_path(p) as tmp:
            model.save(tmp)
        atomic_write_text(metadata_path(p), text)
    return p


def make_agent_env(
    meta: dict[str, Any],
    scenario: Scenario | None = None,
    *,
    training: bool = False,
    **overrides: Any,
) -> gym.Env:
    """The env stack the agent of ``meta`` expects (same action repeat and shield).

    By default the evaluation stack: ``scenario`` (default the paper's benchmark scenario,
    420 s) without randomisation, penalty or reward scale. ``overrides`` change
    :class:`~train.envs.EnvSettings` fields, e.g. ``robust="paper"`` or ``robust=None``.
    """
    try:
        settings = EnvSettings(**meta["env_settings"])
    except TypeError as exc:
        raise AgentError(f"agent env_settings do not match EnvSettings: {exc}") from None
    return make_env(settings, scenario=scenario, training=training, **overrides)


def run_episode(
    policy: Any, env: gym.Env, *, seed: int | None = 0, deterministic: bool = True
) -> dict[str, Any]:
    """Run one episode of ``policy.predict`` in ``env``; tracking and safety figures.

    Tracking is sampled at every agent step: ``cross_track_*`` is the distance to the nearest
    path point (path following), ``pos_err_*`` is |p - p_d| to the moving reference point (m).
    Safety: ``collisions`` (physics steps with d < 0), ``min_d``, ``min_h`` (m),
    ``interventions``, ``fallbacks``, ``infeasible`` from ``info["safety"]`` when present.
    """
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    cross: list[float] = []
    pos: list[float] = []
    ret = 0.0
    episode_start = np.ones((1,), dtype=bool)
    collisions = 0.0
    min_d = float(info.get("d_min", math.inf))
    while True:
        action, _ = policy.predict(obs, episode_start=episode_start, deterministic=deterministic)
        episode_start[:] = False
        obs, r, terminated, truncated, info = env.step(action)
        ret += float(r)
        collisions += float(info.get("cost", 0.0))
        min_d = min(min_d, float(info.get("d_min", math.inf)))
        cross.append(float(base.cross_track))
        pos.append(float(position_error(base.s[POS], base.eta_d[0, 0:2])))
        if terminated or truncated:
            break
    c, p = np.asarray(cross), np.asarray(pos)
    out: dict[str, Any] = {
        "t": float(base.t),
        "termination": info.get("termination"),
        "return": ret,
        "collisions": collisions,
        "min_d": min_d,
        "cross_track_mean": float(c.mean()),
        "cross_track_rms": float(np.sqrt((c * c).mean())),
        "cross_track_max": float(c.max()),
        "pos_err_mean": float(p.mean()),
        "pos_err_rms": float(np.sqrt((p * p).mean())),
        "pos_err_max": float(p.max()),
        "progress_m": float(base.s[THETA]),
    }
    safety = info.get("safety")
    if safety is not None:
        for k in ("interventions", "fallbacks", "infeasible", "steps"):
            out[k] = int(safety[k])
        out["min_h"] = float(safety["min_h"]) if math.isfinite(safety["min_h"]) else None
    return out
