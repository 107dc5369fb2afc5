"""The shipped PPO agent in the benchmark: availability, loading, and its closed loop.

The agent (default :data:`DEFAULT_AGENT`) is loaded with :func:`train.agent.load_agent` and
run in the env stack of :func:`train.agent.make_agent_env` built from its metadata (the
shield's barrier overridable: ``None`` for "ppo", "full+lag" as trained, "full", "paper"). The
benchmark applies the metadata's action repeat itself (``ActionRepeat`` outside a per-step
recorder, see :mod:`benchmarks.runner`), so the stack below it is built with
``action_repeat=1``; it is otherwise the agent's stack. Two evaluation settings are made
common to every controller of the benchmark: the scenario's own operating area
(``max_cross_track`` of the scenario, not the training value) and its own duration (the
registered ``ASVFerry-v0`` adds a 42 000-step TimeLimit, 420 s; the benchmark builds the same
env under :data:`BENCHMARK_ENV_ID`, registered without that cap: the env truncates itself
at the scenario's duration).
"""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path
from typing import Any

from gymnasium.envs.registration import register, registry

from asv_gym.scenario import Scenario
from benchmarks.controllers import Rig

__all__ = ["BENCHMARK_ENV_ID", "DEFAULT_AGENT", "agent_unavailable", "ppo_rig"]

#: The agent the PPO rows evaluate: PPO trained under the "full+lag" shield (residual actions).
DEFAULT_AGENT = Path(__file__).resolve().parent.parent / "agents" / "ppo_residual_full_lag.zip"
#: ``ASVFerry-v0`` without the registration's step cap (the env ends itself at the duration).
BENCHMARK_ENV_ID = "ASVFerryBenchmark-v0"


def _register() -> None:
    if BENCHMARK_ENV_ID not in registry:
        register(id=BENCHMARK_ENV_ID, entry_point="asv_gym.env:ASVFerryEnv")


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ImportError:  # a parent package or an import hook refuses it
        return False


def agent_unavailable(path: str | Path) -> str | None:
    """Why the agent at ``path`` cannot be used (None when it can)."""
    p = Path(path)
    if not _installed("train.agent"):
        return "the loader train.agent is not available"
    if not p.is_file():
        return f"no agent file {str(p)!r}"
    from train.agent import metadata_path

    if not metadata_path(p).is_file():
        return f"no agent metadata {str(metadata_path(p))!r}"
    for mod in ("stable_baselines3", "torch"):
        if not _installed(mod):
            return f"{mod} is not installed (it comes with the rl extra: pip install -e '.[rl]')"
    return None


@functools.lru_cache(maxsize=2)
def _load(path: str) -> tuple[Any, dict[str, Any]]:
    import torch

    from train.agent import load_agent

    torch.set_num_threads(1)  # one core per benchmark worker
    return load_agent(path)


def ppo_rig(path: str | Path, scenario: Scenario, shield: str | None) -> Rig:
    """The agent's closed loop on ``scenario`` with the shield's robust term ``shield``."""
    from asv_gym.allocation import ForcePolicy
    from asv_gym.residual import ResidualPolicy
    from train.agent import make_agent_env
    from train.envs import EnvSettings

    _register()
    model, meta = _load(str(path))
    settings = EnvSettings(**meta["env_settings"])
    env = make_agent_env(
        meta,
        scenario,
        robust=shield,
        action_repeat=1,
        intervention_penalty=0.0,
        max_cross_track=None,
        env_id=BENCHMARK_ENV_ID,
        actions="thrusters",
    )
    # A force- or residual-action agent is allocated once per decision, as in training
    # (ForceActions / ResidualActions above the action repeat); the runner's ActionRepeat
    # sits above this env.
    if settings.actions == "force":
        policy: Any = ForcePolicy(model, env)
    elif settings.actions == "residual":
        detour = settings.detour_params  # the geometry it was trained with
        policy = ResidualPolicy(
            model, env, T=env.unwrapped.dt * settings.action_repeat,
            detour=False if detour is None else detour,
        )  # fmt: skip
    else:
        policy = model
    return Rig(env, policy, settings.action_repeat, None, shield is not None)
