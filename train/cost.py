"""The collision cost in the reward with a fixed weight (the unconstrained safe-RL baseline).

:class:`CostPenalty` subtracts ``weight * info["cost"]`` from every agent step's reward.
``info["cost"]`` of an agent step is the number of its physics steps (0.01 s) in collision
by the env's rule (the env's cost, summed by the action repeat): by default
(``collision="hull"``) the hull footprint overlapping an obstacle, with
``collision="point"`` some obstacle distance d_j < 0 (57). So the weight is
the reward lost per physics step in collision, in the agent-step reward's units. It is
training-only shaping and sits outside SB3's ``Monitor``, so the logged episode return is
the env's (shaped) reward without the penalty, comparable with the other methods.
``info["cost_penalty"]`` reports the step's penalty.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym

from train.errors import ConfigError

__all__ = ["CostPenalty", "cost_penalty"]


def cost_penalty(cost: Any, weight: float) -> Any:
    """The penalty ``weight * cost`` of an agent step's cost (a float or an array over envs);
    the reward is ``r - cost_penalty(cost, weight)``."""
    return weight * cost


class CostPenalty(gym.Wrapper):
    """``r <- r - weight * info["cost"]`` (``weight`` >= 0, finite)."""

    def __init__(self, env: gym.Env, weight: float) -> None:
        ok = not isinstance(weight, bool) and isinstance(weight, (int, float))
        if not ok or not math.isfinite(float(weight)) or float(weight) < 0.0:
            raise ConfigError(f"cost_penalty must be a finite number >= 0, got {weight!r}")
        super().__init__(env)
        self.weight = float(weight)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        penalty = float(cost_penalty(float(info.get("cost", 0.0)), self.weight))
        info["cost_penalty"] = penalty
        return obs, float(reward) - penalty, terminated, truncated, info
