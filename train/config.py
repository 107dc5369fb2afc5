"""Hyperparameters: the YAML file keyed by env id, ``key=value`` overrides, validation.

The file (``train/hyperparams/ppo.yml`` by default) maps an env id to a block with
``n_envs``, ``n_timesteps``, ``policy``, the :class:`stable_baselines3.PPO` keyword arguments
(:data:`PPO_KEYS`) and ``env_wrapper`` (:class:`train.envs.EnvSettings` fields). Overrides
use dotted keys and YAML values: ``learning_rate=1e-4``, ``env_wrapper.action_repeat=5``,
``policy_kwargs.net_arch=[32,32]``.

Three more top-level keys: ``algo`` (:data:`ALGOS`: ``ppo``, or ``ppo_lagrangian`` for
:class:`train.lagrangian.PPOLagrangian`) and ``lagrangian`` (its multiplier's settings,
:class:`train.multiplier.LagrangeSettings`; only with ``ppo_lagrangian``) choose the
safe-RL method, and ``critic_warmup`` (agent steps at the start of a run in which only the
value function learns, :class:`train.warmup.CriticWarmup`; 0: off). The collision cost in
the reward is ``env_wrapper.cost_penalty``
(:class:`train.envs.EnvSettings`, :class:`train.cost.CostPenalty`; 0: off).

The env seeds of a run are ``seed`` ... ``seed + n_envs - 1`` (the training envs) and
``seed +`` :data:`EVAL_SEED_OFFSET` (the evaluation env); none may be the held-out suite's
generator seed (:data:`benchmarks.suite.HELDOUT_SEED`, the final test that no training run
may see).

A :class:`TrainConfig` is checked when it is made, before any env is built: the type and range
of every PPO argument (:func:`check_ppo`), and ``policy`` / ``policy_kwargs`` against SB3's
policy class itself (:func:`check_policy`), so what SB3 or torch would reject when training
starts is a :class:`~train.errors.ConfigError` naming the key, the value and what is expected.
"""

from __future__ import annotations

import copy
import inspect
import itertools
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

from train.envs import EnvSettings
from train.errors import ConfigError, HyperparamsError, one_line, show

__all__ = [
    "ACTIVATIONS",
    "ALGOS",
    "DEFAULT_HYPERPARAMS",
    "EVAL_SEED_OFFSET",
    "MAX_ENVS",
    "MAX_POLICY_LAYERS",
    "MAX_POLICY_WEIGHTS",
    "MAX_ROLLOUT",
    "PPO_KEYS",
    "TrainConfig",
    "algorithm_class",
    "apply_overrides",
    "build_policy_kwargs",
    "check_policy",
    "check_ppo",
    "load_hyperparams",
    "parse_override",
    "policy_class",
]

#: The shipped hyperparameter file.
DEFAULT_HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams" / "ppo.yml"

#: Keys passed to stable_baselines3.PPO.
PPO_KEYS = frozenset(
    {"n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "learning_rate", "ent_coef",
     "clip_range", "clip_range_vf", "normalize_advantage", "vf_coef", "max_grad_norm",
     "use_sde", "sde_sample_freq", "target_kl", "policy_kwargs"}
)  # fmt: skip
_TOP_KEYS = PPO_KEYS | {
    "n_envs", "n_timesteps", "policy", "env_wrapper", "algo", "lagrangian", "critic_warmup",
}  # fmt: skip

#: The evaluation env of a run is seeded seed + EVAL_SEED_OFFSET (train.cli).
EVAL_SEED_OFFSET = 10_000

#: The training algorithms by name (``algo``): SB3's PPO, and PPO-Lagrangian on it.
ALGOS = ("ppo", "ppo_lagrangian")

#: ``policy_kwargs.activation_fn`` by name -> the torch.nn class.
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU"}

#: The largest policy accepted: hidden layers per network, and weights of the hidden layers.
MAX_POLICY_LAYERS = 32
MAX_POLICY_WEIGHTS = 10_000_000
#: The most envs a run steps at once, and agent steps a rollout (n_steps * n_envs; SB3 keeps
#: the rollout buffer in memory: about 150 bytes an agent step here).
MAX_ENVS = 256
MAX_ROLLOUT = 2**20

#: Arguments of SB3's policy classes that ``policy_kwargs`` cannot give: the spaces and the
#: schedule (PPO's), ``use_sde`` (a PPO key) and classes (``activation_fn`` goes by name).
_NOT_FROM_YAML = frozenset(
    {"self", "observation_space", "action_space", "lr_schedule", "use_sde",
     "features_extractor_class", "optimizer_class"}
)  # fmt: skip
_POLICY_FLAGS = (
    "ortho_init", "full_std", "use_expln", "squash_output", "share_features_extractor",
    "normalize_images",
)  # fmt: skip
_POLICY_MAPPINGS = ("features_extractor_kwargs", "optimizer_kwargs")

_show = show  # messages name a user's value by its bounded repr (train.errors.show)


def load_hyperparams(path: str | Path | None = None, env_id: str = "ASVFerry-v0") -> dict:
    """The block of ``env_id`` in the YAML file ``path`` (default :data:`DEFAULT_HYPERPARAMS`)."""
    p = Path(DEFAULT_HYPERPARAMS if path is None else path)
    import yaml

    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise HyperparamsError(f"cannot read hyperparameter file {str(p)!r}: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError) as exc:  # RecursionError: nested too deep
        raise HyperparamsError(f"{str(p)!r} is not valid YAML: {one_line(exc)}") from None
    if not isinstance(data, Mapping):
        raise HyperparamsError(f"{str(p)!r} must map env ids to hyperparameters")
    if env_id not in data:
        raise HyperparamsError(
            f"no hyperparameters for {_show(env_id)} in {str(p)!r}; it has "
            f"{_show(sorted(map(str, data)))}"
        )
    block = data[env_id]
    if not isinstance(block, Mapping):
        raise HyperparamsError(
            f"hyperparameters of {_show(env_id)} must be a mapping, got {_show(block)}"
        )
    return copy.deepcopy(dict(block))


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """``"a.b=value"`` -> (("a", "b"), YAML value of ``value``)."""
    if not isinstance(text, str) or "=" not in text:
        raise HyperparamsError(f"override must look like key=value, got {_show(text)}")
    import yaml

    key, _, raw = text.partition("=")
    parts = tuple(k.strip() for k in key.split("."))
    if not all(parts):
        raise HyperparamsError(f"override key must be dotted names, got {_show(key)}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except (yaml.YAMLError, RecursionError) as exc:
        raise HyperparamsError(
            f"override value of {_show(key)} is not valid YAML: {one_line(exc)}"
        ) from None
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
                f"unknown hyperparameter {_show(parts[0])}; expected one of {sorted(_TOP_KEYS)}"
            )
        node = out
        for k in parts[:-1]:
            nxt = node.get(k)
            if nxt is None:
                nxt = node[k] = {}
            elif not isinstance(nxt, dict):
                raise HyperparamsError(f"cannot set {_show(text)}: {_show(k)} is not a mapping")
            node = nxt
        node[parts[-1]] = value
    return out


def _finite(value: object) -> float | None:
    """``value`` as a float if it is a finite real number (not a bool), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        x = float(value)
    except OverflowError:  # an int beyond the float range
        return None
    return x if math.isfinite(x) else None


def _int_at_least(name: str, value: object, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"{name} must be an int >= {low}, got {_show(value)}")
    return value


def _positive_int(name: str, value: object) -> int:
    return _int_at_least(name, value, 1)


def _flag(name: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {_show(value)}")
    return value


def _unit(name: str, value: object) -> None:
    x = _finite(value)
    if x is None or not 0.0 <= x <= 1.0:
        raise ConfigError(f"{name} must be in [0, 1], got {_show(value)}")


def _positive(name: str, value: object) -> None:
    x = _finite(value)
    if x is None or x <= 0.0:
        raise ConfigError(f"{name} must be a finite number > 0, got {_show(value)}")


def _non_negative(name: str, value: object) -> None:
    x = _finite(value)
    if x is None or x < 0.0:
        raise ConfigError(f"{name} must be a finite number >= 0, got {_show(value)}")


def _positive_or_off(name: str, value: object) -> None:
    x = None if value is None else _finite(value)
    if value is not None and (x is None or x <= 0.0):
        raise ConfigError(f"{name} must be a finite number > 0 or null (off), got {_show(value)}")


#: The rule of every PPO keyword argument but policy_kwargs (:func:`check_policy`).
_PPO_RULES: dict[str, Callable[[str, object], object]] = {
    "n_steps": _positive_int,
    "batch_size": _positive_int,
    "n_epochs": _positive_int,
    "gamma": _unit,
    "gae_lambda": _unit,
    "learning_rate": _positive,
    "clip_range": _positive,
    "max_grad_norm": _positive,
    "ent_coef": _non_negative,
    "vf_coef": _non_negative,
    "clip_range_vf": _positive_or_off,
    "target_kl": _positive_or_off,
    "normalize_advantage": _flag,
    "use_sde": _flag,
    "sde_sample_freq": lambda name, value: _int_at_least(name, value, -1),
}


def check_ppo(ppo: Mapping[str, Any], n_envs: int) -> None:
    """Every PPO keyword argument of ``ppo`` has its type and range, and they fit together.

    SB3 would assert on some of these only when training starts (``clip_range_vf``,
    ``batch_size``) and silently accept others (``target_kl: -1`` stops every update after
    one mini-batch, ``use_sde: "no"`` turns gSDE on).
    """
    unknown = set(ppo) - PPO_KEYS
    if unknown:
        raise HyperparamsError(
            f"unknown PPO argument(s) {sorted(map(str, unknown))}; expected some of "
            f"{sorted(PPO_KEYS)}"
        )
    for key, rule in _PPO_RULES.items():
        if key in ppo:
            rule(key, ppo[key])
    n_steps, batch = ppo.get("n_steps", 2048), ppo.get("batch_size", 64)
    if n_steps * n_envs > MAX_ROLLOUT:
        raise ConfigError(
            f"the rollout n_steps * n_envs = {n_steps:,} * {n_envs:,} agent steps exceeds "
            f"{MAX_ROLLOUT:,} (SB3 keeps it in memory)"
        )
    if batch > n_steps * n_envs:
        raise ConfigError(
            f"batch_size {batch} exceeds the rollout n_steps * n_envs = {n_steps * n_envs}"
        )
    if ppo.get("normalize_advantage", True) and batch < 2:
        raise ConfigError(
            f"batch_size must be >= 2 with normalize_advantage (advantages are normalised over "
            f"a mini-batch), got {_show(batch)}"
        )


def algorithm_class(algo: object) -> type:
    """The SB3 algorithm class of an ``algo`` name (:data:`ALGOS`)."""
    if algo == "ppo":
        from stable_baselines3 import PPO

        return PPO
    if algo == "ppo_lagrangian":
        from train.lagrangian import PPOLagrangian

        return PPOLagrangian
    raise ConfigError(f"algo must be one of {list(ALGOS)}, got {_show(algo)}")


def policy_class(name: object, algo: str = "ppo") -> type:
    """The SB3 policy class of a policy name for ``algo`` (the class's ``policy_aliases``)."""
    aliases = algorithm_class(algo).policy_aliases
    if not isinstance(name, str) or name not in aliases:
        raise ConfigError(f"policy must be one of {sorted(aliases)}, got {_show(name)}")
    return aliases[name]


def _layer_widths(name: str, value: object) -> list[int]:
    widths = value if isinstance(value, (list, tuple)) else None
    if widths is None or not all(
        isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in widths
    ):
        raise ConfigError(f"{name} must be a list of layer widths (ints >= 1), got {_show(value)}")
    if len(widths) > MAX_POLICY_LAYERS:
        raise ConfigError(f"{name} has {len(widths)} layers; at most {MAX_POLICY_LAYERS} expected")
    return list(widths)


def _check_net_arch(value: object) -> None:
    name = "policy_kwargs.net_arch"
    if value is None:
        return
    if isinstance(value, Mapping):
        if not value or set(value) - {"pi", "vf"}:
            raise ConfigError(
                f"{name} must be a list of layer widths or map 'pi' and 'vf' to such lists, "
                f"got {_show(value)}"
            )
        nets = [_layer_widths(f"{name}.{k}", value[k]) for k in ("pi", "vf") if k in value]
    elif isinstance(value, (list, tuple)):
        nets = [_layer_widths(name, value)] * 2
    else:
        raise ConfigError(
            f"{name} must be a list of layer widths (ints >= 1) or {{pi: [...], vf: [...]}}, "
            f"got {_show(value)}"
        )
    weights = sum(sum(net) + sum(a * b for a, b in itertools.pairwise(net)) for net in nets)
    if weights > MAX_POLICY_WEIGHTS:
        raise ConfigError(
            f"{name} {_show(value)} has {weights:,} hidden-layer weights; at most "
            f"{MAX_POLICY_WEIGHTS:,} expected"
        )


def _plain(x: object) -> bool:
    """A YAML scalar, or a flat list of at most 8 of them (e.g. Adam's ``betas``)."""
    scalar = (type(None), bool, int, float, str)
    if isinstance(x, scalar):
        return True
    return isinstance(x, (list, tuple)) and len(x) <= 8 and all(isinstance(e, scalar) for e in x)


def build_policy_kwargs(spec: Mapping[str, Any] | None) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` from the YAML form (``activation_fn`` given by name).

    Checks the type of every key this module knows (``net_arch``, ``activation_fn``,
    ``log_std_init``, the flags and the keyword-argument mappings); :func:`check_policy`
    checks the keys against the policy class and builds it.
    """
    if spec is None:
        return {}
    if not isinstance(spec, Mapping):
        raise ConfigError(f"policy_kwargs must be a mapping, got {_show(spec)}")
    kw = dict(spec)
    _check_net_arch(kw.get("net_arch"))
    if kw.get("cost_net_arch") is not None:
        _layer_widths("policy_kwargs.cost_net_arch", kw["cost_net_arch"])
    if "log_std_init" in kw and _finite(kw["log_std_init"]) is None:
        raise ConfigError(
            f"policy_kwargs.log_std_init must be a finite number, got {_show(kw['log_std_init'])}"
        )
    for key in _POLICY_FLAGS:
        if key in kw:
            _flag(f"policy_kwargs.{key}", kw[key])
    for key in _POLICY_MAPPINGS:
        v = kw.get(key)
        if v is not None and not (
            isinstance(v, Mapping) and all(isinstance(k, str) and _plain(x) for k, x in v.items())
        ):
            raise ConfigError(
                f"policy_kwargs.{key} must map names to numbers, strings, booleans or flat "
                f"lists of them, got {_show(v)}"
            )
    act = kw.get("activation_fn")
    if act is not None:
        import torch.nn as nn

        if not isinstance(act, str) or act not in ACTIVATIONS:
            raise ConfigError(
                f"policy_kwargs.activation_fn must be one of {list(ACTIVATIONS)}, got {_show(act)}"
            )
        kw["activation_fn"] = getattr(nn, ACTIVATIONS[act])
    return kw


def _policy_keys(cls: type) -> set[str]:
    """The keyword arguments of a policy class, through the ``**kwargs`` of subclasses."""
    keys: set[str] = set()
    for c in cls.__mro__:
        if "__init__" not in vars(c):
            continue
        params = inspect.signature(c.__init__).parameters.values()
        keys |= {p.name for p in params if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            break
    return keys


def check_policy(
    policy: object, spec: Mapping[str, Any] | None, use_sde: bool = False, algo: str = "ppo"
) -> None:
    """``policy`` and ``policy_kwargs`` as SB3 will take them, checked before any env exists.

    The name against ``PPO.policy_aliases``, the keys against the policy class's signature,
    their types (:func:`build_policy_kwargs`), then the policy is built once on stand-in
    1-D box spaces (the env's kinds of space; no orthogonal initialisation, the global torch
    RNG untouched): whatever SB3 or torch would raise when training starts is raised here
    as a :class:`ConfigError`.
    """
    cls = policy_class(policy, algo)
    if isinstance(spec, Mapping):
        allowed = _policy_keys(cls) - _NOT_FROM_YAML
        unknown = set(spec) - allowed
        if unknown:
            raise ConfigError(
                f"unknown policy_kwargs key(s) {sorted(map(str, unknown))} for {policy}; "
                f"expected some of {sorted(allowed)}"
            )
    kw = build_policy_kwargs(spec)
    import warnings

    import numpy as np
    import torch
    from gymnasium import spaces

    obs = spaces.Box(-1.0, 1.0, (4,), np.float32)
    act = spaces.Box(-1.0, 1.0, (2,), np.float32)
    try:
        with torch.random.fork_rng(devices=[]), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cls(obs, act, lambda _: 3e-4, use_sde=use_sde, **{**kw, "ortho_init": False})
    except Exception as exc:
        raise ConfigError(
            f"policy {_show(policy)} with policy_kwargs {_show(dict(spec or {}))} is rejected "
            f"by SB3: {type(exc).__name__}: {one_line(exc)[:500]}"
        ) from None


#: The VecEnv kinds of a training run: SB3's DummyVecEnv / SubprocVecEnv of single stacks,
#: or the compiled vector env with the same training layers (train.vec_env)
VEC_ENVS = ("dummy", "subproc", "vector")


@dataclass(frozen=True)
class TrainConfig:
    """A validated training run (checked when made: :meth:`validate`).

    ``overwrite`` lets the run replace an earlier run's files in ``log_dir`` / at
    ``save_path``; ``resume`` is a model zip (a checkpoint or an interrupted run's save) to
    continue from, with its step count.
    """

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
    overwrite: bool = False
    resume: str | None = None
    algo: str = "ppo"
    lagrangian: Any = None  # train.multiplier.LagrangeSettings with algo "ppo_lagrangian"
    critic_warmup: int = 0  # agent steps with the actor frozen (train.warmup; 0: off)

    def __post_init__(self) -> None:
        self.validate()

    @property
    def cost_penalty(self) -> float:
        """The collision cost's weight in the training reward (``env.cost_penalty``)."""
        return float(self.env.cost_penalty)

    def env_seeds(self) -> list[int]:
        """The seeds of the run's envs: training envs, then the evaluation env."""
        return [*range(self.seed, self.seed + self.n_envs), self.seed + EVAL_SEED_OFFSET]

    @classmethod
    def from_hyperparams(cls, hp: Mapping[str, Any], env_id: str = "ASVFerry-v0",
                         **run: Any) -> TrainConfig:  # fmt: skip
        """Validate a hyperparameter block (plus run settings such as seed, log_dir)."""
        if not isinstance(hp, Mapping):
            raise HyperparamsError(f"hyperparameters must be a mapping, got {_show(hp)}")
        hp = dict(hp)
        unknown = set(hp) - _TOP_KEYS
        if unknown:
            raise HyperparamsError(
                f"unknown hyperparameter(s) {sorted(map(str, unknown))}; "
                f"expected some of {sorted(_TOP_KEYS)}"
            )
        for key in ("n_envs", "n_timesteps", "policy"):
            if key not in hp:
                raise HyperparamsError(f"hyperparameters must give {_show(key)}")
        wrapper = hp.get("env_wrapper") or {}
        if not isinstance(wrapper, Mapping):
            raise HyperparamsError(f"env_wrapper must be a mapping, got {_show(wrapper)}")
        fields = set(EnvSettings.__dataclass_fields__) - {"env_id"}
        bad = set(wrapper) - fields
        if bad:
            raise HyperparamsError(
                f"unknown env_wrapper key(s) {sorted(map(str, bad))}; expected {sorted(fields)}"
            )
        env = EnvSettings(env_id=env_id, **wrapper)
        algo = hp.get("algo", "ppo")
        lagrangian = None
        if algo == "ppo_lagrangian":
            from train.multiplier import LagrangeSettings

            lagrangian = LagrangeSettings.from_mapping(hp.get("lagrangian"))
        elif hp.get("lagrangian") is not None:
            raise HyperparamsError(
                f"lagrangian is set but algo is {_show(algo)}; it needs algo: ppo_lagrangian"
            )
        return cls(
            env=env,
            n_envs=hp["n_envs"],
            n_timesteps=hp["n_timesteps"],
            policy=hp["policy"],
            ppo={k: v for k, v in hp.items() if k in PPO_KEYS},
            algo=algo,
            lagrangian=lagrangian,
            critic_warmup=hp.get("critic_warmup", 0),
            **run,
        )

    def validate(self) -> None:
        """Every field's type and range, the PPO arguments and the policy (:func:`check_ppo`,
        :func:`check_policy`), and the env id registered: a :class:`ConfigError` otherwise."""
        import gymnasium

        if not isinstance(self.env, EnvSettings):
            raise ConfigError(f"env must be an EnvSettings, got {_show(self.env)}")
        if self.env.env_id not in gymnasium.registry:
            raise ConfigError(
                f"env id {_show(self.env.env_id)} is not registered with gymnasium; "
                "expected 'ASVFerry-v0'"
            )
        _positive_int("n_envs", self.n_envs)
        if self.n_envs > MAX_ENVS:
            raise ConfigError(f"n_envs must be at most {MAX_ENVS}, got {_show(self.n_envs)}")
        _positive_int("n_timesteps", self.n_timesteps)
        if not isinstance(self.ppo, dict):
            raise ConfigError(f"ppo must be a dict of PPO arguments, got {_show(self.ppo)}")
        check_ppo(self.ppo, self.n_envs)
        use_sde = self.ppo.get("use_sde", False)
        algorithm_class(self.algo)
        check_policy(self.policy, self.ppo.get("policy_kwargs"), use_sde=use_sde, algo=self.algo)
        if self.algo == "ppo_lagrangian":
            from train.multiplier import LagrangeSettings

            if not isinstance(self.lagrangian, LagrangeSettings):
                raise ConfigError(
                    f"algo ppo_lagrangian needs lagrangian settings, got {_show(self.lagrangian)}"
                )
        elif self.lagrangian is not None:
            raise ConfigError(f"lagrangian is set but algo is {_show(self.algo)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an int >= 0, got {_show(self.seed)}")
        from benchmarks.suite import HELDOUT_SEED

        if HELDOUT_SEED in self.env_seeds():
            raise ConfigError(
                f"seed {self.seed} would seed an env with {HELDOUT_SEED}, the held-out "
                f"suite's seed (env seeds seed .. seed + n_envs - 1 and seed + "
                f"{EVAL_SEED_OFFSET}); expected another seed"
            )
        if self.vec_env not in VEC_ENVS:
            raise ConfigError(f"vec_env must be one of {list(VEC_ENVS)}, got {_show(self.vec_env)}")
        for name in ("eval_freq", "checkpoint_freq", "n_eval_episodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"{name} must be an int >= 0 (0: off), got {_show(v)}")
        if self.eval_freq > 0 and self.n_eval_episodes < 1:
            raise ConfigError("n_eval_episodes must be >= 1 when evaluating (eval_freq > 0)")
        _positive_int("threads", self.threads)
        _int_at_least("critic_warmup", self.critic_warmup, 0)
        for name in ("progress_bar", "overwrite"):
            _flag(name, getattr(self, name))
        if not isinstance(self.log_dir, (str, PathLike)) or not str(self.log_dir):
            raise ConfigError(f"log_dir must be a directory path, got {_show(self.log_dir)}")
        for name in ("save_path", "resume"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, (str, PathLike)) or not str(v)):
                raise ConfigError(f"{name} must be a file path or None, got {_show(v)}")
