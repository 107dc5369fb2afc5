"""Hyperparameters: the YAML file keyed by env id, ``key=value`` overrides, validation.

The file (``train/hyperparams/ppo.yml`` by default) maps an env id to a block with
``n_envs``, ``n_timesteps``, ``policy``, the :class:`stable_baselines3.PPO` keyword arguments
(:data:`PPO_KEYS`) and ``env_wrapper`` (:class:`train.envs.EnvSettings` fields). Overrides
use dotted keys and YAML values: ``learning_rate=1e-4``, ``env_wrapper.action_repeat=5``,
``policy_kwargs.net_arch=[32,32]``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from train.envs import EnvSettings
from train.errors import ConfigError, HyperparamsError

__all__ = [
    "DEFAULT_HYPERPARAMS",
    "PPO_KEYS",
    "TrainConfig",
    "apply_overrides",
    "build_policy_kwargs",
    "load_hyperparams",
    "parse_override",
]

#: The shipped hyperparameter file.
DEFAULT_HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams" / "ppo.yml"

#: Keys passed to stable_baselines3.PPO.
PPO_KEYS = frozenset(
    {"n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "learning_rate", "ent_coef",
     "clip_range", "clip_range_vf", "normalize_advantage", "vf_coef", "max_grad_norm",
     "use_sde", "sde_sample_freq", "target_kl", "policy_kwargs"}
)  # fmt: skip
_TOP_KEYS = PPO_KEYS | {"n_envs", "n_timesteps", "policy", "env_wrapper"}
_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")


def load_hyperparams(path: str | Path | None = None, env_id: str = "ASVFerry-v0") -> dict:
    """The block of ``env_id`` in the YAML file ``path`` (default :data:`DEFAULT_HYPERPARAMS`)."""
    p = Path(DEFAULT_HYPERPARAMS if path is None else path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise HyperparamsError(f"cannot read hyperparameter file {str(p)!r}: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise HyperparamsError(f"{str(p)!r} is not valid YAML: {exc}") from None
    if not isinstance(data, Mapping):
        raise HyperparamsError(f"{str(p)!r} must map env ids to hyperparameters")
    if env_id not in data:
        raise HyperparamsError(f"no hyperparameters for {env_id!r} in {str(p)!r}: {sorted(data)}")
    block = data[env_id]
    if not isinstance(block, Mapping):
        raise HyperparamsError(f"hyperparameters of {env_id!r} must be a mapping, got {block!r}")
    return copy.deepcopy(dict(block))


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """``"a.b=value"`` -> (("a", "b"), YAML value of ``value``)."""
    if not isinstance(text, str) or "=" not in text:
        raise HyperparamsError(f"override must look like key=value, got {text!r}")
    key, _, raw = text.partition("=")
    parts = tuple(k.strip() for k in key.split("."))
    if not all(parts):
        raise HyperparamsError(f"override key must be dotted names, got {key!r}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise HyperparamsError(f"override value of {key!r} is not valid YAML: {exc}") from None
    if isinstance(value, str):  # YAML 1.1 reads 1e-4 (no dot) as a string
        try:
            value = float(value)
        except ValueError:
            pass
    return parts, value


def apply_overrides(hyperparams: Mapping[str, Any], overrides: Iterable[str]) -> dict:
    """A deep copy of ``hyperparams`` with every ``key=value`` override applied in order."""
    out = copy.deepcopy(dict(hyperparams))
    for text in overrides:
        parts, value = parse_override(text)
        if parts[0] not in _TOP_KEYS:
            raise HyperparamsError(
                f"unknown hyperparameter {parts[0]!r}; expected one of {sorted(_TOP_KEYS)}"
            )
        node = out
        for k in parts[:-1]:
            nxt = node.get(k)
            if nxt is None:
                nxt = node[k] = {}
            elif not isinstance(nxt, dict):
                raise HyperparamsError(f"cannot set {text!r}: {k!r} is not a mapping")
            node = nxt
        node[parts[-1]] = value
    return out


def build_policy_kwargs(spec: Mapping[str, Any] | None) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` from the YAML form (``activation_fn`` given by name)."""
    if spec is None:
        return {}
    if not isinstance(spec, Mapping):
        raise ConfigError(f"policy_kwargs must be a mapping, got {spec!r}")
    kw = dict(spec)
    act = kw.get("activation_fn")
    if act is not None:
        import torch.nn as nn

        classes = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}
        if act not in classes:
            raise ConfigError(f"activation_fn must be one of {list(_ACTIVATIONS)}, got {act!r}")
        kw["activation_fn"] = classes[act]
    return kw


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"{name} must be an int >= 1, got {value!r}")
    return value


@dataclass(frozen=True)
class TrainConfig:
    """A validated training run."""

    env: EnvSettings
    n_envs: int
    n_timesteps: int
    policy: str
    ppo: dict[str, Any]
    seed: int
    vec_env: str = "dummy"
    log_dir: str = "runs"
    save_path: str | None = None
    eval_freq: int = 100_000
    n_eval_episodes: int = 1
    checkpoint_freq: int = 200_000
    progress_bar: bool = True
    threads: int = 1

    @classmethod
    def from_hyperparams(cls, hp: Mapping[str, Any], env_id: str = "ASVFerry-v0",
                         **run: Any) -> TrainConfig:  # fmt: skip
        """Validate a hyperparameter block (plus run settings such as seed, log_dir)."""
        hp = dict(hp)
        unknown = set(hp) - _TOP_KEYS
        if unknown:
            raise HyperparamsError(
                f"unknown hyperparameter(s) {sorted(map(str, unknown))}; "
                f"expected some of {sorted(_TOP_KEYS)}"
            )
        for key in ("n_envs", "n_timesteps", "policy"):
            if key not in hp:
                raise HyperparamsError(f"hyperparameters must give {key!r}")
        wrapper = hp.get("env_wrapper") or {}
        if not isinstance(wrapper, Mapping):
            raise HyperparamsError(f"env_wrapper must be a mapping, got {wrapper!r}")
        fields = set(EnvSettings.__dataclass_fields__) - {"env_id"}
        bad = set(wrapper) - fields
        if bad:
            raise HyperparamsError(
                f"unknown env_wrapper key(s) {sorted(map(str, bad))}; expected {sorted(fields)}"
            )
        env = EnvSettings(env_id=env_id, **wrapper)
        ppo = {k: v for k, v in hp.items() if k in PPO_KEYS}
        for key in ("n_steps", "batch_size", "n_epochs"):
            if key in ppo:
                _positive_int(key, ppo[key])
        for key in ("gamma", "gae_lambda"):
            if key in ppo:
                v = ppo[key]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 1:
                    raise ConfigError(f"{key} must be in [0, 1], got {v!r}")
        for key in ("learning_rate", "clip_range", "ent_coef", "vf_coef", "max_grad_norm"):
            if key in ppo:
                v = ppo[key]
                if (
                    isinstance(v, bool)
                    or not isinstance(v, (int, float))
                    or not (math.isfinite(v) and v >= 0)
                ):
                    raise ConfigError(f"{key} must be a finite number >= 0, got {v!r}")
        build_policy_kwargs(ppo.get("policy_kwargs"))
        if not isinstance(hp["policy"], str):
            raise ConfigError(f"policy must be a policy name, got {hp['policy']!r}")
        cfg = cls(
            env=env,
            n_envs=_positive_int("n_envs", hp["n_envs"]),
            n_timesteps=_positive_int("n_timesteps", hp["n_timesteps"]),
            policy=hp["policy"],
            ppo=ppo,
            **run,
        )
        cfg.validate()
        return cfg

    def validate(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an int >= 0, got {self.seed!r}")
        if self.vec_env not in ("dummy", "subproc"):
            raise ConfigError(f"vec_env must be 'dummy' or 'subproc', got {self.vec_env!r}")
        for name in ("eval_freq", "checkpoint_freq", "n_eval_episodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"{name} must be an int >= 0 (0: off), got {v!r}")
        _positive_int("threads", self.threads)
        n_steps = self.ppo.get("n_steps", 2048)
        batch = self.ppo.get("batch_size", 64)
        if batch > n_steps * self.n_envs:
            raise ConfigError(
                f"batch_size {batch} exceeds the rollout n_steps * n_envs = {n_steps * self.n_envs}"
            )
