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

Needs the ``[rl]`` extra (stable-baselines3).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from asv_gym.vector import ASVFerryVectorEnv
from asv_gym.vector_actions import VectorForceActions, VectorResidualActions
from train.envs import ACTION_KINDS
from train.errors import ConfigError

__all__ = ["SB3VectorEnv", "make_sb3_vec_env", "unbatch_infos"]


def unbatch_infos(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """The n envs' info dicts from a batched Gymnasium vector info (``info[key]`` an array
    over the envs, ``info["_" + key]`` the mask of the envs that have it; nested dicts
    likewise). Numbers become Python scalars, array rows independent of the batch."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    _fill(info, out, n)
    return out


def _fill(info: dict[str, Any], out: list[dict[str, Any]], n: int) -> None:
    for key, val in info.items():
        if key.startswith("_"):
            continue
        if isinstance(val, dict):
            items: list[Any] = [{} for _ in range(n)]
            _fill(val, items, n)
        elif isinstance(val, np.ndarray) and val.dtype != object:
            items = list(val.copy()) if val.ndim > 1 else val.tolist()
        else:
            items = list(val)
        mask = info.get("_" + key)
        rows = range(n) if mask is None or mask.all() else np.flatnonzero(mask).tolist()
        for i in rows:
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
        infos = unbatch_infos(info, n)
        if dones.any():
            final = unbatch_infos(info["final_info"], n)
            for i in np.flatnonzero(dones).tolist():
                self.reset_infos[i] = infos[i]
                infos[i] = final[i]
                infos[i]["terminal_observation"] = info["final_obs"][i]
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
        """No env is wrapped by a Gymnasium wrapper (the layers are vector wrappers)."""
        return [False for _ in self._get_indices(indices)]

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
