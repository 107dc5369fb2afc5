"""Wrappers for ``ASVFerry-v0``.

:class:`ActionRepeat` is the documented way to decide at a slower rate than the physics:
the base env always advances exactly one physics sample per step, so a safety shield wrapped
inside (``ActionRepeat(Shield(env), n)``) still filters every physics step.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from asv_gym.errors import ConfigError

__all__ = ["ActionRepeat"]


class ActionRepeat(gym.Wrapper):
    """Repeat each action for ``repeat`` inner steps (a decision period of repeat * dt s).

    The reward and ``info["cost"]`` are summed over the substeps; the loop stops early on
    termination or truncation. The returned info is the last substep's, with ``"cost"`` the
    sum, ``"d_min"`` the minimum over the substeps (m), ``"collision"`` True if any substep
    collided, and ``"substeps"`` the number of inner steps taken.

    Substep protocol: when the env directly inside defines ``substep(action, last)`` (e.g.
    :class:`train.wrappers.SafetyInfo`), it is called instead of ``step``, with ``last`` True
    for the final planned substep. It returns what ``step`` would, except that the info of a
    substep with ``last`` False that neither terminates nor truncates (of which only
    ``"cost"``, ``"d_min"`` and ``"collision"`` are read here before it is discarded) may
    omit what the wrapper materialises only for the returned info.

    Delegation protocol: when the env directly inside defines ``repeat_step(action, n)``
    (:class:`train.wrappers.SafetyInfo`, which runs the substeps in one compiled loop when
    it was given the stack below as a :class:`safety_filter.repeat.FusedChain`, as
    :func:`train.decision.make_decision_env` builds it), it is called first; a result other
    than None is returned as is, and must be exactly what the loop here would return
    (trajectory, summed reward, termination and truncation at the same substep, the returned
    info). None means nothing was done, and the loop here runs.
    """

    def __init__(self, env: gym.Env, repeat: int) -> None:
        if isinstance(repeat, bool) or not isinstance(repeat, (int, np.integer)) or repeat < 1:
            raise ConfigError(f"repeat must be an int >= 1, got {repeat!r}")
        super().__init__(env)
        self.repeat = int(repeat)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        env = self.env
        fused = getattr(type(env), "repeat_step", None)
        if fused is not None:
            out = fused(env, action, self.repeat)
            if out is not None:
                return out
        total = 0.0
        cost = 0.0
        d_min = math.inf
        collision = False
        n = 0
        obs: Any = None
        terminated = truncated = False
        info: dict[str, Any] = {}
        sub = getattr(type(env), "substep", None)
        last = self.repeat - 1
        for i in range(self.repeat):
            if sub is None:
                obs, r, terminated, truncated, info = env.step(action)
            else:
                obs, r, terminated, truncated, info = sub(env, action, i == last)
            n += 1
            total += float(r)
            cost += float(info.get("cost", 0.0))
            d_min = min(d_min, float(info.get("d_min", math.inf)))
            collision = collision or bool(info.get("collision", False))
            if terminated or truncated:
                break
        info = dict(info)
        info["cost"] = cost
        info["d_min"] = d_min
        info["collision"] = collision
        info["substeps"] = n
        return obs, total, terminated, truncated, info
