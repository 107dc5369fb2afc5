"""The force and residual action layers over :class:`asv_gym.vector.ASVFerryVectorEnv`.

:class:`VectorForceActions` and :class:`VectorResidualActions` are Gymnasium vector action
wrappers: each env's action is mapped to a thruster action by that env's own single-env
layer (:class:`asv_gym.allocation.ForceActions`, :class:`asv_gym.residual.ResidualActions`
bound to the env's plant), once per decision and at the env's state when ``step`` is called,
exactly as the layer maps it above ``ActionRepeat(Shield(env), k)``; the shield inside the
vector env still filters every resulting thruster command. The mapping runs in Python (one
call of the single env's layer per env and decision); the physics and shield stay compiled.
The residual law's integral state resets whenever its env's time goes back (every reset,
autoresets included), as the single layer's does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import VectorActionWrapper
from gymnasium.vector.utils import batch_space

from asv_gym.allocation import ForceActions
from asv_gym.errors import ActionError, ConfigError
from asv_gym.residual import ResidualActions, TrackingGains

__all__ = ["VectorForceActions", "VectorResidualActions"]


def _vector_base(env: Any) -> Any:
    """The ASVFerryVectorEnv under ``env`` (its ``unwrapped``), else ConfigError."""
    from asv_gym.vector import ASVFerryVectorEnv

    base = getattr(env, "unwrapped", None)
    if not isinstance(base, ASVFerryVectorEnv):
        raise ConfigError(
            f"the vector action layers need an ASVFerryVectorEnv (or a vector wrapper of one), "
            f"got {type(env).__name__}"
        )
    return base


class VectorForceActions(VectorActionWrapper):
    """Actions (N, 3) as normalised body-frame forces, each env's row mapped by its
    :class:`~asv_gym.allocation.ForceActions` (``tau_max`` N, N, N m as there)."""

    def __init__(self, env: Any, tau_max: tuple[float, float, float] | None = None) -> None:
        super().__init__(env)
        self._layers = self._build(_vector_base(env), tau_max)
        self.single_action_space = self._layers[0].action_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def _build(self, vec: Any, tau_max: Any) -> list[ForceActions]:
        return [ForceActions(b, tau_max=tau_max) for b in vec.base_envs]

    def actions(self, actions: Any) -> np.ndarray:
        n = self.num_envs
        a = np.asarray(actions)
        if a.shape != (n, 3):
            raise ActionError(f"actions must have shape ({n}, 3), got shape {a.shape}")
        return np.stack([layer.action(a[i]) for i, layer in enumerate(self._layers)])


class VectorResidualActions(VectorForceActions):
    """Actions (N, 3) as normalised residual forces on each env's tracking law, mapped by
    its :class:`~asv_gym.residual.ResidualActions` (``tau_max``, ``gains``, and the law's
    period ``T``, by default the vector env's decision period dt * action_repeat, s)."""

    def __init__(
        self,
        env: Any,
        tau_max: tuple[float, float, float] | None = None,
        gains: TrackingGains | None = None,
        T: float | None = None,
    ) -> None:
        self._gains, self._T = gains, T
        super().__init__(env, tau_max=tau_max)

    def _build(self, vec: Any, tau_max: Any) -> list[ForceActions]:
        T = vec.dt * vec.action_repeat if self._T is None else self._T
        return [ResidualActions(b, tau_max=tau_max, gains=self._gains, T=T) for b in vec.base_envs]
