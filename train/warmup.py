"""Critic warm-up: train the value function alone for the first agent steps of a run.

A residual agent starts at its base law (SB3 initialises the policy's output layer with gain
0.01, so the mean action is about 0). Its first updates follow advantages from an untrained
value function: noise, which moves the mean away from a base that may already be good
(Silver, Allen, Tenenbaum and Kaelbling 2018, "Residual policy learning", burn in the critic
for the same reason). :class:`CriticWarmup` freezes the actor for the first ``steps`` agent
steps of the run (``requires_grad`` off, so PPO's optimiser leaves it alone), while the value
function learns the returns of the base law plus exploration noise; then it frees the actor.

The actor is :func:`actor_parameters`: the policy network of SB3's ``mlp_extractor``, the
action head and the log standard deviation (``log_std``). A features extractor with weights
that the actor shares with the critic would go on changing the actor; it is refused.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from train.errors import ConfigError

__all__ = ["CriticWarmup", "actor_parameters"]


def actor_parameters(policy: Any) -> list[Any]:
    """The parameters that only the actor of an SB3 ``ActorCriticPolicy`` uses.

    ConfigError if the policy shares a features extractor with weights between actor and
    critic (the critic's updates would move the actor).
    """
    extractor = getattr(policy, "features_extractor", None)
    shared = getattr(policy, "share_features_extractor", True)
    if shared and extractor is not None and any(True for _ in extractor.parameters()):
        raise ConfigError(
            "critic_warmup needs an actor that shares no weights with the critic; the policy's "
            f"features extractor {type(extractor).__name__} has weights and is shared "
            "(policy_kwargs.share_features_extractor: false, or critic_warmup: 0)"
        )
    params = [
        *policy.mlp_extractor.policy_net.parameters(),
        *policy.action_net.parameters(),
    ]
    if not shared:
        params.extend(policy.pi_features_extractor.parameters())
    log_std = getattr(policy, "log_std", None)
    if log_std is not None:
        params.append(log_std)
    return params


class CriticWarmup(BaseCallback):
    """Freeze the actor until the run has taken ``steps`` agent steps (0: never frozen).

    The check runs at each rollout's end, before PPO's update of that rollout: the updates of
    rollouts that end before ``steps`` leave the actor as it is, later ones train it. A run
    resumed beyond ``steps`` is not frozen. ``frozen_updates`` counts the updates with the
    actor frozen; ``released_at`` is the step count at which it was freed (None: not yet).
    """

    def __init__(self, steps: int, verbose: int = 0) -> None:
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ConfigError(f"critic_warmup must be an int >= 0 (agent steps), got {steps!r}")
        super().__init__(verbose)
        self.steps = steps
        self.frozen_updates = 0
        self.released_at: int | None = None
        self._params: list[Any] = []

    @property
    def frozen(self) -> bool:
        return bool(self._params) and not self._params[0].requires_grad

    def _set(self, trainable: bool) -> None:
        for p in self._params:
            p.requires_grad_(trainable)

    def _on_training_start(self) -> None:
        self._params = actor_parameters(self.model.policy)
        if self.model.num_timesteps < self.steps:
            self._set(False)

    def _on_rollout_end(self) -> None:
        if not self.frozen:
            return
        if self.model.num_timesteps >= self.steps:
            self._set(True)
            self.released_at = int(self.model.num_timesteps)
        else:
            self.frozen_updates += 1

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._set(True)  # a model saved or trained on after this run is whole
