"""Critic warm-up (train.warmup): the actor frozen for the first agent steps of a run, the
value function learning meanwhile; recorded, validated, refused where the actor shares
weights with the critic."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

from train.cli import build_model, make_vec
from train.config import TrainConfig, apply_overrides, load_hyperparams
from train.errors import ConfigError, HyperparamsError
from train.warmup import CriticWarmup, actor_parameters

#: 1 env x 64 steps a rollout, 20 s episodes: three rollouts in 192 agent steps.
TINY = [
    "n_envs=1", "n_steps=64", "batch_size=32", "n_epochs=2",
    "policy_kwargs.net_arch=[8,8]", "env_wrapper.episode_seconds=20",
]  # fmt: skip


def _config(tmp_path: Path, *extra: str) -> TrainConfig:
    hp = apply_overrides(load_hyperparams(), [*TINY, *extra])
    hp["n_timesteps"] = 192
    return TrainConfig.from_hyperparams(
        hp, seed=0, log_dir=str(tmp_path), eval_freq=0, checkpoint_freq=0, progress_bar=False
    )


class _Snapshots(BaseCallback):
    """The actor's and critic's weights at every rollout's end (before its update)."""

    def __init__(self) -> None:
        super().__init__()
        self.actor: list[list[np.ndarray]] = []
        self.critic: list[list[np.ndarray]] = []

    def _on_rollout_end(self) -> None:
        policy = self.model.policy
        self.actor.append([p.detach().numpy().copy() for p in actor_parameters(policy)])
        critic = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
        self.critic.append([p.detach().numpy().copy() for p in critic])

    def _on_training_end(self) -> None:
        self._on_rollout_end()  # the weights after the last update

    def _on_step(self) -> bool:
        return True


def _same(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_actor_frozen_until_the_warmup_ends_critic_learns(tmp_path: Path) -> None:
    cfg = _config(tmp_path, "critic_warmup=128")
    torch.set_num_threads(1)
    env = make_vec(cfg, cfg.n_envs, cfg.seed)
    model = build_model(cfg, env)
    warm, snap = CriticWarmup(cfg.critic_warmup), _Snapshots()
    model.learn(cfg.n_timesteps, callback=[warm, snap])  # snapshots run after the warm-up check
    env.close()
    # rollouts end at 64, 128, 192 steps; snapshot k is before update k (k = 0, 1, 2), 3 after
    assert len(snap.actor) == 4
    assert _same(snap.actor[0], snap.actor[1])  # update 0 (64 < 128 steps): actor frozen
    assert not _same(snap.critic[0], snap.critic[1])  # ... while the value function learns
    assert not _same(snap.actor[2], snap.actor[3])  # update 2: freed at 128 steps
    assert warm.frozen_updates == 1 and warm.released_at == 128
    assert all(p.requires_grad for p in actor_parameters(model.policy))


def test_warmup_zero_and_past_the_run_length(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    cfg = _config(tmp_path)
    assert cfg.critic_warmup == 0
    env = make_vec(cfg, cfg.n_envs, cfg.seed)
    model = build_model(cfg, env)
    snap = _Snapshots()
    model.learn(64, callback=[CriticWarmup(0), snap])
    assert not _same(snap.actor[0], snap.actor[1])  # never frozen
    warm, snap = CriticWarmup(10_000), _Snapshots()
    model.learn(128, callback=[warm, snap], reset_num_timesteps=False)
    env.close()
    assert _same(snap.actor[0], snap.actor[-1]) and warm.released_at is None
    assert all(p.requires_grad for p in actor_parameters(model.policy))  # whole after training


def test_warmup_recorded_and_validated(tmp_path: Path) -> None:
    from train.agent import load_metadata
    from train.cli import main

    save = tmp_path / "agent.zip"
    argv = ["--hyperparams", *TINY, "critic_warmup=64", "--n-timesteps", "128", "--log-dir",
            str(tmp_path / "log"), "--save-path", str(save), "--eval-freq", "0",
            "--checkpoint-freq", "0", "--no-progress-bar"]  # fmt: skip
    assert main(argv) == 0
    assert load_metadata(save)["critic_warmup"] == 64
    for bad in ("-1", "1.5", "true", "'64'"):
        with pytest.raises((ConfigError, HyperparamsError), match="critic_warmup must be an int"):
            _config(tmp_path, f"critic_warmup={bad}")
    with pytest.raises(ConfigError, match="critic_warmup must be an int >= 0"):
        CriticWarmup(-5)


def test_shared_weights_refused() -> None:
    class Extractor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.w = torch.nn.Linear(2, 2)

    class Policy:
        features_extractor = Extractor()
        share_features_extractor = True

    with pytest.raises(ConfigError, match="shares no weights with the critic"):
        actor_parameters(Policy())
