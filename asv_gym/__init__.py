"""asv_gym: the milliAmpere double-ended ferry in an ocean current as Gymnasium environments.

``import asv_gym`` registers ``ASVFerry-v0`` and ``ASVFerryShielded-v0``;
``gymnasium.make("asv_gym:ASVFerry-v0")`` works without the import.

- ``ASVFerry-v0``: :class:`asv_gym.env.ASVFerryEnv`. No ``TimeLimit`` is registered: the env
  truncates itself at its scenario's duration (42 000 steps of 0.01 s in the default 420 s),
  so ``gymnasium.make("ASVFerry-v0", duration=480.0)`` runs 480 s. Its
  ``vector_entry_point`` is :class:`asv_gym.vector.ASVFerryVectorEnv`, the compiled vector
  env: ``gymnasium.make_vec("ASVFerry-v0", num_envs=N, vectorization_mode=
  "vector_entry_point", barrier="full+lag", action_repeat=10)``.
- ``ASVFerryShielded-v0``: the same env under :class:`safety_filter.shield.Shield` with the
  barrier :data:`SHIELDED_BARRIER` (the wrapper is an ``EnvSpec.additional_wrappers`` entry,
  so ``gymnasium.make(env.spec)`` rebuilds a shielded stack; ``barrier=`` is the Shield's
  argument, e.g. ``gymnasium.make("ASVFerryShielded-v0").spec`` shows it).
"""

from __future__ import annotations

from gymnasium.envs.registration import WrapperSpec, register, registry

from asv_gym import _numba_cache  # noqa: F401  (first: the kernels' cache directory)
from asv_gym.allocation import ForceActions
from asv_gym.errors import ActionError, ASVGymError, ConfigError, EpisodeOverError
from asv_gym.obstacles import Circle
from asv_gym.params import PRESETS, ThrusterParams, VesselParams, vessel_preset
from asv_gym.path import Path, SpeedProfile
from asv_gym.residual import ResidualActions
from asv_gym.scenario import Randomization, Scenario, StartState, benchmark_scenario
from asv_gym.state import PlantState
from asv_gym.wrappers import ActionRepeat

__all__ = [
    "PRESETS",
    "SHIELDED_BARRIER",
    "ASVGymError",
    "ActionError",
    "ActionRepeat",
    "Circle",
    "ConfigError",
    "EpisodeOverError",
    "ForceActions",
    "Path",
    "PlantState",
    "Randomization",
    "ResidualActions",
    "Scenario",
    "SpeedProfile",
    "StartState",
    "ThrusterParams",
    "VesselParams",
    "benchmark_scenario",
    "register_envs",
    "vessel_preset",
]

#: The barrier of ``ASVFerryShielded-v0`` (a :func:`safety_filter.named.barrier_config` name).
SHIELDED_BARRIER = "full+lag"


def register_envs() -> None:
    """Register ``ASVFerry-v0`` and ``ASVFerryShielded-v0`` with Gymnasium (idempotent)."""
    if "ASVFerry-v0" not in registry:
        register(
            id="ASVFerry-v0",
            entry_point="asv_gym.env:ASVFerryEnv",
            vector_entry_point="asv_gym.vector:ASVFerryVectorEnv",
        )
    if "ASVFerryShielded-v0" not in registry:
        register(
            id="ASVFerryShielded-v0",
            entry_point="asv_gym.env:ASVFerryEnv",
            additional_wrappers=(
                WrapperSpec("Shield", "safety_filter.shield:Shield", {"barrier": SHIELDED_BARRIER}),
            ),
        )


register_envs()
