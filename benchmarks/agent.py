"""The shipped PPO agent in the benchmark: availability, loading, and its closed loop.

The agent (default :data:`DEFAULT_AGENT`) is loaded with :func:`train.agent.load_agent` and
run in the env stack of :func:`train.agent.make_agent_env` built from its metadata (the
shield's barrier overridable: ``None`` for "ppo", "full+lag" as trained, "full", "paper"). The
benchmark applies the metadata's action repeat itself (``ActionRepeat``, see
:mod:`benchmarks.runner`), so the stack below it is built with ``action_repeat=1``; it is
otherwise the agent's stack. Two evaluation settings are made
common to every controller of the benchmark: the scenario's own operating area
(``max_cross_track`` of the scenario, not the training value) and its own duration (the
registered ``ASVFerry-v0`` adds a 42 000-step TimeLimit, 420 s; the benchmark builds the same
env under :data:`BENCHMARK_ENV_ID`, registered without that cap: the env truncates itself
at the scenario's duration). The intervention penalty is 0 (the env's reward). By default
the stack keeps its fused decision loop (:mod:`safety_filter.repeat`): the runner wraps its
:class:`train.wrappers.SafetyInfo`, the seat of the fused loop (built without the shield's
per-step report: its statistics are not read), in the ``ActionRepeat``, and the loop writes
the per-physics-step record (:mod:`safety_filter.step_log`). With ``fused=False`` the
SafetyInfo is left out (it only adds training statistics to the infos) and the runner's
recorder sits below the ``ActionRepeat`` and sees every physics step; the episode and its
record are the same.
"""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.envs.registration import register, registry

from asv_gym.scenario import Scenario
from benchmarks.controllers import Rig

__all__ = ["BENCHMARK_ENV_ID", "DEFAULT_AGENT", "agent_unavailable", "ppo_rig", "qp_residual_rig"]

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


class MeanAction:
    """SB3's ``model.predict(obs, deterministic=True)`` of a PPO agent whose policy is a
    diagonal Gaussian on a flat Box observation, without the per-call set-up of SB3's
    ``predict`` (the eval-mode switch over every module, the distribution object and its
    argument checks), which costs more than the network. The action is computed by the same
    modules in the same order as SB3's (``BasePolicy.predict``, ``get_distribution``, the
    distribution's mode): the observation as a float32 batch of one, the actor's features,
    latent and action net (the Gaussian's mean), then clipped to the action box, so it is the
    same float32 action. Any other call (stochastic, a batch, another policy) goes to
    ``model.predict``.

    When the actor is SB3's default MLP (a flatten extractor, then only ``Linear``, ``Tanh``
    and ``ReLU`` layers and a ``Linear`` action net, no hooks), its layers are called as
    the functions their ``forward`` calls (``F.linear(x, weight, bias)``, ``torch.tanh``,
    ``F.relu``) on the same tensors (the weights detached: views of the same storage, so
    no autograd graph is built and ``no_grad`` is not needed), in the same order: the same
    operations without the module call machinery, so the same float32 mean."""

    def __init__(self, model: Any) -> None:
        from gymnasium import spaces
        from stable_baselines3.common.distributions import DiagGaussianDistribution
        from stable_baselines3.common.preprocessing import is_image_space

        self.model = model
        p = model.policy
        obs_space, act_space = p.observation_space, p.action_space
        self._fast = (
            isinstance(p.action_dist, DiagGaussianDistribution)
            and not p.squash_output
            and isinstance(obs_space, spaces.Box)
            and not is_image_space(obs_space)
            and isinstance(act_space, spaces.Box)
        )
        self._shape = obs_space.shape
        self._low, self._high = act_space.low, act_space.high
        p.set_training_mode(False)  # what SB3's predict sets on every call
        self._layers = _mlp_layers(p) if self._fast else None
        self._device = p.device
        import torch

        self._as_tensor = torch.as_tensor

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:  # fmt: skip
        """SB3's ``predict`` seam (see the class docstring)."""
        obs = np.asarray(observation)
        if not (self._fast and deterministic and obs.shape == self._shape):
            return self.model.predict(observation, state, episode_start, deterministic)
        layers = self._layers
        if layers is not None:  # detached weights: no autograd graph, no no_grad needed
            x = self._as_tensor(obs.reshape((1, *self._shape)), device=self._device)
            mean = x.float()  # preprocess_obs of a Box; flattening (1, n) is the identity
            for f, args in layers:
                mean = f(mean, *args)
        else:
            import torch
            from stable_baselines3.common.policies import BaseModel

            p = self.model.policy
            with torch.no_grad():
                x = torch.as_tensor(obs.reshape((1, *self._shape)), device=p.device)
                features = BaseModel.extract_features(p, x, p.pi_features_extractor)
                mean = p.action_net(p.mlp_extractor.forward_actor(features))
        a = mean.cpu().numpy().reshape((-1, *self._low.shape))
        return np.clip(a, self._low, self._high).squeeze(axis=0), state


def _mlp_layers(policy: Any) -> list[tuple[Any, tuple]] | None:
    """The actor of ``policy`` as (function, extra arguments) per layer, when it is SB3's
    default MLP (see :class:`MeanAction`), else None."""
    import torch
    from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor
    from torch import nn
    from torch.nn import functional as F
    from torch.nn.modules import module

    fe, mlp = policy.pi_features_extractor, policy.mlp_extractor
    if type(fe) is not FlattenExtractor or type(fe.flatten) is not nn.Flatten:
        return None
    if type(mlp) is not MlpExtractor or type(mlp.policy_net) is not nn.Sequential:
        return None
    if module._global_forward_hooks or module._global_forward_pre_hooks:
        return None
    mods = [fe, fe.flatten, mlp, *mlp.policy_net, policy.action_net]
    if any(m._forward_hooks or m._forward_pre_hooks for m in mods):
        return None
    out: list[tuple[Any, tuple]] = []
    for m in [*mlp.policy_net, policy.action_net]:
        t = type(m)
        if t is nn.Linear:
            bias = None if m.bias is None else m.bias.detach()
            out.append((F.linear, (m.weight.detach(), bias)))
        elif t is nn.Tanh:
            out.append((torch.tanh, ()))
        elif t is nn.ReLU and not m.inplace:
            out.append((F.relu, ()))
        else:
            return None
    if type(policy.action_net) is not nn.Linear:
        return None
    return out


@functools.lru_cache(maxsize=2)
def _load(path: str) -> tuple[Any, dict[str, Any]]:
    import torch

    from train.agent import load_agent

    torch.set_num_threads(1)  # one core per benchmark worker
    return load_agent(path)


@functools.lru_cache(maxsize=2)
def _actor(path: str) -> MeanAction:
    return MeanAction(_load(path)[0])


@functools.lru_cache(maxsize=2)
def _agent_settings(path: str) -> Any:
    """The agent's :class:`train.envs.EnvSettings` (checked once per process: the check
    draws its randomisation, which costs more than building an env)."""
    from train.envs import EnvSettings
    from train.errors import AgentError

    try:  # as train.agent.make_agent_env
        return EnvSettings(**_load(path)[1]["env_settings"])
    except TypeError as exc:
        raise AgentError(f"agent env_settings do not match EnvSettings: {exc}") from None


@functools.lru_cache(maxsize=8)
def _eval_settings(path: str, shield: str | None, fused: bool) -> Any:
    """The settings of the benchmark's stack for the agent (see the module docstring)."""
    return _agent_settings(path).replace(
        robust=shield, action_repeat=1, intervention_penalty=0.0, max_cross_track=None,
        env_id=BENCHMARK_ENV_ID, actions="thrusters", fused=fused,
    )  # fmt: skip


def ppo_rig(path: str | Path, scenario: Scenario, shield: str | None, fused: bool = True) -> Rig:
    """The agent's closed loop on ``scenario`` with the shield's robust term ``shield``.

    ``fused`` (the default) runs each decision's physics steps in the fused loop of
    :mod:`safety_filter.repeat`, which writes the per-step record; False (or a filter
    without the compiled core, which the loop cannot run) steps them one by one under the
    runner's :class:`~benchmarks.runner.Recorder`. The episode is the same.
    """
    from asv_gym.allocation import ForcePolicy
    from asv_gym.residual import ResidualPolicy
    from train.envs import make_env
    from train.wrappers import SafetyInfo

    _register()
    model, settings = _actor(str(path)), _agent_settings(str(path))
    if settings.qp_params is not None:
        return qp_residual_rig(settings, scenario, shield, model)
    # train.agent.make_agent_env(meta, scenario, **overrides), its settings checked once
    env = make_env(_eval_settings(str(path), shield, bool(fused)), scenario=scenario,
                   training=False)  # fmt: skip
    chain = None
    if isinstance(env, SafetyInfo):
        chain = env.chain
        if chain is not None and chain.shield is not None and chain.shield.filter.core is None:
            chain = None  # no compiled filter (no native DAQP): every decision in Python
        if chain is None:  # statistics only (see the module docstring)
            env = env.env
        else:  # the fused loop's seat, its statistics unread: without the shield's report
            env = SafetyInfo(env.env, 0.0, chain=chain, shield_report=False)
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
    return Rig(env, policy, settings.action_repeat, None, shield is not None, chain=chain)


def qp_residual_rig(settings: Any, scenario: Scenario, shield: str | None, model: Any) -> Rig:
    """The closed loop of an agent on the QP base (``residual_base: qp``,
    :class:`train.qp_residual.QPResidual`) with the agent's :class:`train.envs.EnvSettings`
    ``settings``, its policy ``model`` (SB3's ``predict`` seam; e.g. one that always returns
    a = 0) and the shield's barrier ``shield`` (None: no shield). The QP runs every physics
    step below the runner's ``ActionRepeat``, so the decisions are stepped substep by
    substep under the runner's recorder (no fused loop); its fallbacks and infeasible
    samples are added to the shield's (``Rig.counters``)."""
    from train.envs import make_env
    from train.qp_residual import QPResidual
    from train.wrappers import SafetyInfo

    _register()
    params = settings.qp_params
    env = make_env(settings.replace(
        robust=shield, action_repeat=1, intervention_penalty=0.0, max_cross_track=None,
        env_id=BENCHMARK_ENV_ID, actions="thrusters", fused=False,
    ), scenario=scenario, training=False)  # fmt: skip
    if isinstance(env, SafetyInfo):  # statistics only (see the module docstring)
        env = env.env
    env = QPResidual(env, params)
    qp = env.qp
    return Rig(env, model, settings.action_repeat, None, shield is not None,
               lambda: qp.counters)  # fmt: skip
