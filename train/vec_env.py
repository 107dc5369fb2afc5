"""An SB3 ``VecEnv`` over :class:`asv_gym.vector.ASVFerryVectorEnv` (the compiled vector env).

:class:`SB3VectorEnv` adapts a Gymnasium vector env of ASVFerry (the compiled vector env,
or a vector wrapper of it such as :class:`asv_gym.vector_actions.VectorResidualActions`) to
stable-baselines3's ``VecEnv`` conventions: ``reset()`` returns only the observations (the
seeds of :meth:`seed` and the options of ``set_options`` used once, env i seeded
``seed + i``); ``step_wait`` returns ``(obs, rewards, dones, infos)`` with ``infos`` a list
of one dict per env, and an env that ended is reset in the same step (SB3's autoreset): its
observation is the new episode's, ``infos[i]["terminal_observation"]`` the final one,
``infos[i]["TimeLimit.truncated"]`` (every step, as SB3's DummyVecEnv sets it) True when it
was truncated and not terminated, its reset info in ``reset_infos[i]``. This needs the vector
env's ``SAME_STEP`` autoreset mode (:func:`make_sb3_vec_env` builds it so).

:class:`TrainingVectorEnv` adds the training layers of :func:`train.envs.make_env`'s stack
to the compiled vector env, batched: :class:`train.wrappers.SafetyInfo`'s episode statistics
(``info["safety"]``, kept in the decision loop's tally) and intervention penalty,
:class:`~train.wrappers.RewardScale`, :class:`~train.wrappers.TrackingBonus`, SB3's
``Monitor`` record (``info["episode"]``) and :class:`train.cost.CostPenalty`, each by the
single wrapper's own rule (:mod:`train.wrappers`, :mod:`train.cost`). With
:func:`make_training_vec_env` the SB3 VecEnv gives the observations, rewards, costs, dones and
infos of an SB3 ``DummyVecEnv`` of the single training stacks (``python -m train --vec-env
vector``; tests/test_vector_train.py compares them).

Needs the ``[rl]`` extra (stable-baselines3).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import fields
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from asv_gym.vector import ASVFerryVectorEnv
from asv_gym.vector_actions import VectorForceActions, VectorResidualActions
from asv_gym.vector_info import all_reported, interleave
from safety_filter.core import COUNTERS
from safety_filter.named import barrier_config
from train.cost import cost_penalty
from train.envs import ACTION_KINDS, EnvSettings, episode_setup
from train.errors import ConfigError
from train.wrappers import (
    SAFETY_COUNTERS,
    SHIELD_COUNTERS,
    TALLIED_STATS,
    account_step,
    episode_stats,
    safety_stats,
    scale_reward,
    stats_to_tally,
    tally_to_stats,
    tracking_bonus,
)

__all__ = [
    "SB3VectorEnv",
    "TrainingVectorEnv",
    "make_sb3_vec_env",
    "make_training_vec_env",
    "unbatch_infos",
]


#: (key, column of the filter's counters) of info["safety"]'s copies of the shield's counters
_SHIELD_COLUMNS = tuple((key, COUNTERS.index(key)) for key in SHIELD_COUNTERS)

#: the info keys TrainingVectorEnv adds that every env reports
_LAYER_KEYS = ("safety", "intervention_penalty", "tracking_bonus", "cost_penalty")

#: the SAME_STEP autoreset's keys of the batched info (not part of an env's reset info)
_FINAL_KEYS = frozenset({"final_obs", "_final_obs", "final_info", "_final_info"})


def unbatch_infos(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """The n envs' info dicts from a batched Gymnasium vector info (``info[key]`` an array
    over the envs, ``info["_" + key]`` the mask of the envs that have it; nested dicts
    likewise). Numbers become Python scalars, array rows independent of the batch."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    _fill(info, out, n)
    return out


def _fill(info: dict[str, Any], out: list[dict[str, Any]], n: int) -> None:
    get = info.get
    for key, val in info.items():
        if key[:1] == "_":
            continue
        if isinstance(val, dict):
            items: list[Any] = [{} for _ in range(n)]
            _fill(val, items, n)
        elif isinstance(val, np.ndarray) and val.dtype.kind != "O":
            items = list(val.copy()) if val.ndim > 1 else val.tolist()
        else:
            items = list(val)
        mask = get("_" + key)
        on = None if mask is None else mask.tolist()
        if on is None or False not in on:
            for d, x in zip(out, items, strict=True):
                d[key] = x
        else:
            for i, has in enumerate(on):
                if has:
                    out[i][key] = items[i]


class SB3VectorEnv(VecEnv):
    """SB3's ``VecEnv`` over a Gymnasium vector env of ASVFerry with ``SAME_STEP``
    autoreset (see the module docstring). ``venv.unwrapped`` must be an
    :class:`~asv_gym.vector.ASVFerryVectorEnv`."""

    def __init__(self, venv: Any) -> None:
        base = getattr(venv, "unwrapped", None)
        if not isinstance(base, ASVFerryVectorEnv):
            raise ConfigError(
                f"SB3VectorEnv needs an ASVFerryVectorEnv (or a vector wrapper of one), got "
                f"{type(venv).__name__}"
            )
        if base.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ConfigError(
                "SB3VectorEnv needs the vector env's SAME_STEP autoreset (SB3 resets in the "
                f"step that ends an episode), got {base.autoreset_mode}"
            )
        self.venv = venv
        self._base = base
        self._actions: np.ndarray | None = None
        super().__init__(base.num_envs, venv.single_observation_space, venv.single_action_space)

    def reset(self) -> np.ndarray:
        seeds = list(self._seeds)
        seed: Any = None if all(s is None for s in seeds) else seeds
        opts = self._options[0] if self._options else {}
        obs, info = self.venv.reset(seed=seed, options=dict(opts) or None)
        self.reset_infos = unbatch_infos(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        n = self.num_envs
        if dones.any():
            final, final_obs = unbatch_infos(info["final_info"], n), info["final_obs"]
            info = {k: v for k, v in info.items() if k not in _FINAL_KEYS}
            infos = unbatch_infos(info, n)
            for i in np.flatnonzero(dones).tolist():
                self.reset_infos[i] = infos[i]
                infos[i] = final[i]
                infos[i]["terminal_observation"] = final_obs[i]
        else:
            infos = unbatch_infos(info, n)
        for d, limit in zip(infos, (truncated & ~terminated).tolist(), strict=True):
            d["TimeLimit.truncated"] = limit
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _targets(self, indices: Any) -> list[Any]:
        return [self._base.base_envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The attribute of each (selected) env's ASVFerryEnv."""
        return [getattr(e, attr_name) for e in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for e in self._targets(indices):
            setattr(e, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        return [
            getattr(e, method_name)(*method_args, **method_kwargs) for e in self._targets(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        """No env is wrapped by a Gymnasium wrapper (the layers are vector wrappers); SB3's
        ``Monitor`` counts as wrapped under a :class:`TrainingVectorEnv`, which keeps its
        record (``info["episode"]``) by its rule."""
        monitored = wrapper_class is Monitor and isinstance(self._base, TrainingVectorEnv)
        return [monitored for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]


def make_sb3_vec_env(num_envs: int, actions: str = "thrusters", **kwargs: Any) -> SB3VectorEnv:
    """An :class:`SB3VectorEnv` over ``ASVFerryVectorEnv(num_envs, **kwargs)`` with the
    ``SAME_STEP`` autoreset; ``actions`` one of :data:`train.envs.ACTION_KINDS`: the env's
    thruster actions, or its force / residual layer
    (:mod:`asv_gym.vector_actions`, default parameters)."""
    if actions not in ACTION_KINDS:
        raise ConfigError(f"actions must be one of {list(ACTION_KINDS)}, got {actions!r}")
    venv: Any = ASVFerryVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    if actions == "force":
        venv = VectorForceActions(venv)
    elif actions == "residual":
        venv = VectorResidualActions(venv)
    return SB3VectorEnv(venv)


class TrainingVectorEnv(ASVFerryVectorEnv):
    """:class:`~asv_gym.vector.ASVFerryVectorEnv` (``SAME_STEP`` autoreset) with the
    training layers of each env (see the module docstring), outermost last:
    SafetyInfo (``intervention_penalty`` lambda >= 0, ``shield_report``), RewardScale
    (``reward_scale``; 1: none), TrackingBonus (``tracking_bonus`` weight, 0: none;
    ``tracking_scale`` m), SB3's Monitor, CostPenalty (``cost_penalty`` weight, 0: none).
    The other keyword arguments are the vector env's."""

    def __init__(
        self,
        num_envs: int,
        *,
        intervention_penalty: float = 0.0,
        shield_report: bool = True,
        reward_scale: float = 1.0,
        tracking_bonus: float = 0.0,
        tracking_scale: float = 50.0,
        cost_penalty: float = 0.0,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("autoreset_mode", AutoresetMode.SAME_STEP) != AutoresetMode.SAME_STEP:
            raise ConfigError(
                f"TrainingVectorEnv autoresets in the same step (SB3's convention), got "
                f"autoreset_mode {kwargs['autoreset_mode']!r}"
            )
        kwargs["autoreset_mode"] = AutoresetMode.SAME_STEP
        # the single wrappers' checks of the same values (named errors)
        lam = _weight("intervention_penalty", intervention_penalty)
        if lam > 0.0 and not (kwargs.get("barrier") or kwargs.get("shield_kwargs")):
            raise ConfigError("intervention_penalty needs the shield (it is 0 without one)")
        self._scale = _weight("reward_scale", reward_scale)
        if self._scale == 0.0:
            raise ConfigError("reward_scale must be positive, got 0")
        self._bonus = _weight("tracking_bonus", tracking_bonus)
        self._bonus_scale = _weight("tracking_scale", tracking_scale)
        if self._bonus_scale == 0.0:
            raise ConfigError("tracking_scale must be positive, got 0")
        self._cost_weight = _weight("cost_penalty", cost_penalty)
        super().__init__(num_envs, **kwargs)
        self._returns: list[list[float]] = [[] for _ in range(self.num_envs)]
        self._t_start = time.time()
        self._lam = lam
        self.shield_report = bool(shield_report)

    # SafetyInfo: the episode statistics live in the tally's episode columns
    def _reset_env(
        self, i: int, seed: int | None, options: dict[str, Any] | None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = super()._reset_env(i, seed, options)
        info = dict(info)
        st = episode_stats(info)
        stats_to_tally(st, self._tallies[i])
        info["safety"] = safety_stats(st, None)
        self._returns[i] = []  # Monitor.reset
        return obs, info

    def _python_substep(self, i: int, info: dict[str, Any]) -> float:
        st = dict.fromkeys(SAFETY_COUNTERS, 0)
        tally = self._tallies[i]
        tally_to_stats(tally, st)
        penalty = account_step(st, info, self.info_key, self._lam)
        stats_to_tally(st, tally)
        return penalty

    def _results(
        self, stepped: np.ndarray, py: dict[int, dict[str, Any]],
        reset_infos: dict[int, dict[str, Any]],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:  # fmt: skip
        obs, rewards, terminated, truncated, infos = super()._results(stepped, py, reset_infos)
        n = self.num_envs
        every = all_reported(_LAYER_KEYS, n)  # each key its own mask, as Gymnasium's
        tal = self._tallies
        safety: dict[str, Any] = dict.fromkeys(SAFETY_COUNTERS)
        for key, col, kind in TALLIED_STATS:
            safety[key] = tal[:, col].astype(np.int64 if kind is int else np.float64)
        if self.shields:
            for key, col in _SHIELD_COLUMNS:
                safety[key] = self._counts[:, col].copy()
        for key, val in safety.items():
            if val is None:  # a counter without a source here: 0
                safety[key] = np.zeros(n, dtype=np.int64)
        infos["safety"] = interleave(safety, all_reported(safety, n), True)
        infos["_safety"] = every["safety"]
        infos["intervention_penalty"] = self._pens.copy()
        infos["_intervention_penalty"] = every["intervention_penalty"]
        # RewardScale, TrackingBonus (at the state after the step, before any reset)
        if self._scale != 1.0:
            rewards = scale_reward(rewards, self._scale)
        if self._bonus > 0.0:
            dx = self._s[:, 0] - self._eta_d[:, 0, 0]
            dy = self._s[:, 1] - self._eta_d[:, 0, 1]
            bonus = tracking_bonus(dx, dy, self._bonus, self._bonus_scale)
            rewards = rewards + bonus
            infos["tracking_bonus"], infos["_tracking_bonus"] = bonus, every["tracking_bonus"]
        # SB3's Monitor (the return without the cost penalty)
        done = terminated | truncated
        for i, r in enumerate(rewards.tolist()):
            self._returns[i].append(r)
        if done.any():
            rows = np.flatnonzero(done).tolist()
            ep = {"r": np.zeros(n), "l": np.zeros(n, dtype=np.int64), "t": np.zeros(n)}
            now = time.time()
            for i in rows:
                ep["r"][i] = round(sum(self._returns[i]), 6)
                ep["l"][i] = len(self._returns[i])
                ep["t"][i] = round(now - self._t_start, 6)
            infos["episode"] = interleave(ep, {key: done.copy() for key in ep}, True)
            infos["_episode"] = done.copy()
        if self._cost_weight > 0.0:
            penalty = cost_penalty(infos["cost"], self._cost_weight)
            rewards = rewards - penalty
            infos["cost_penalty"], infos["_cost_penalty"] = penalty, every["cost_penalty"]
        return obs, rewards, terminated, truncated, infos


def _weight(name: str, value: object) -> float:
    """A finite number >= 0, else ConfigError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
    x = float(value)
    if not np.isfinite(x) or x < 0.0:
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
    return x


#: The EnvSettings fields make_training_vec_env builds (any other one, set away from its
#: default, is a ConfigError rather than silently ignored).
_BUILT_FROM = frozenset({
    "env_id", "robust", "action_repeat", "episode_seconds", "max_cross_track", "obstacles",
    "randomization", "intervention_penalty", "cost_penalty", "reward_scale", "tracking_bonus",
    "tracking_scale", "fused", "actions", "shield_report",
})  # fmt: skip


def make_training_vec_env(
    settings: EnvSettings, num_envs: int, *, training: bool = True
) -> SB3VectorEnv:
    """The SB3 VecEnv of ``num_envs`` training stacks of ``settings`` in one compiled vector
    env: what an SB3 ``DummyVecEnv`` of :func:`train.envs.make_env` (each env Monitor-wrapped,
    with :class:`train.cost.CostPenalty` outside when training with ``cost_penalty`` > 0, as
    :func:`train.cli.make_vec` builds it) gives, step for step. Settings the vector env cannot
    do raise ConfigError naming them."""
    if not isinstance(settings, EnvSettings):
        raise ConfigError(f"settings must be EnvSettings, got {type(settings).__name__}")
    default = EnvSettings()
    unknown = sorted(
        f.name for f in fields(EnvSettings)
        if f.name not in _BUILT_FROM and getattr(settings, f.name) != getattr(default, f.name)
    )  # fmt: skip
    if unknown:
        raise ConfigError(
            f"env_wrapper setting(s) {unknown} are not built into the vector env (yet); use "
            "--vec-env dummy or subproc"
        )
    if settings.env_id != "ASVFerry-v0":
        raise ConfigError(
            f"env_id {settings.env_id!r}: the vector env builds ASVFerry-v0 only; use "
            "--vec-env dummy or subproc"
        )
    if not settings.fused:
        raise ConfigError(
            "env_wrapper.fused=false (substep by substep through the Python wrappers) is not "
            "possible in the vector env, which always runs the compiled decision loop; use "
            "--vec-env dummy or subproc"
        )
    if settings.action_repeat < 2:
        raise ConfigError(
            "env_wrapper.action_repeat=1: the single stack then has no ActionRepeat (its "
            "infos lack 'substeps'), the vector env always repeats; use --vec-env dummy or "
            "subproc, or action_repeat >= 2"
        )
    scenario, randomization = episode_setup(settings, None, training)
    kw: dict[str, Any] = {}
    if settings.shielded:
        robust, cbf = barrier_config(settings.robust)
        kw["shield_kwargs"] = {"robust": robust, "cbf": cbf}
    venv: Any = TrainingVectorEnv(
        num_envs,
        action_repeat=settings.action_repeat,
        scenario=scenario,
        randomization=randomization,
        intervention_penalty=settings.intervention_penalty if training else 0.0,
        shield_report=bool(settings.shield_report) or not training,
        reward_scale=settings.effective_reward_scale if training else 1.0,
        tracking_bonus=settings.tracking_bonus if training else 0.0,
        tracking_scale=settings.tracking_scale,
        cost_penalty=settings.cost_penalty if training else 0.0,
        **kw,
    )
    if settings.actions == "force":
        venv = VectorForceActions(venv)
    elif settings.actions == "residual":
        venv = VectorResidualActions(venv)
    return SB3VectorEnv(venv)
