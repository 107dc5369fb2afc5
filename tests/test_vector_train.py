"""Training on the compiled vector env (``python -m train --vec-env vector``) against SB3's
DummyVecEnv of the single training stacks (:func:`train.envs.make_env`, Monitor-wrapped,
:class:`train.cost.CostPenalty` outside), as :func:`train.cli.make_vec` builds both.

With the same settings, seeds and actions, both give the same observations, rewards (float32),
costs, dones, infos (``info["safety"]``, the intervention / cost penalties, the tracking bonus,
SB3's ``info["episode"]`` record, terminal observations, the shield's report) and reset infos,
bit for bit, over a few hundred agent steps with autoresets. Exceptions, both wall-clock
times: Monitor's ``info["episode"]["t"]`` and the QP's ``solve_time`` (only "a solve or none"
is compared). PPO trained on either with the same seed ends with the same parameters.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import asv_gym  # noqa: F401  (registers ASVFerry-v0)
from asv_gym.obstacles import Circle
from asv_gym.scenario import StartState, benchmark_scenario
from asv_gym.wrappers import ActionRepeat
from safety_filter.named import barrier_config
from safety_filter.params import ShieldParams
from safety_filter.shield import Shield
from train.agent import load_agent, make_agent_env
from train.cli import build_model, main, make_vec
from train.config import DEFAULT_HYPERPARAMS, TrainConfig, apply_overrides, load_hyperparams
from train.envs import EnvSettings
from train.errors import ConfigError
from train.vec_env import SB3VectorEnv, TrainingVectorEnv, make_training_vec_env
from train.wrappers import SafetyInfo

HYPERPARAMS = DEFAULT_HYPERPARAMS.parent
#: short episodes (autoresets within a few hundred agent steps) on ppo.yml's settings
SHORT = ["n_envs=3", "env_wrapper.episode_seconds=8"]
#: obstacles right ahead of the start in a strong current: the shield intervenes
AHEAD = [
    "env_wrapper.randomization.obstacle_s=[19.0,24.0]",
    "env_wrapper.randomization.obstacle_offset=[-1.0,1.0]",
    "env_wrapper.randomization.U_c=[0.8,1.1]",
    "env_wrapper.episode_seconds=12",
]


def _same(x: Any, y: Any, where: str = "") -> None:
    """Exact equality (dicts, arrays, numbers; NaN equal to NaN), but wall-clock times."""
    if isinstance(x, dict):
        assert isinstance(y, dict) and sorted(x) == sorted(y), (
            f"{where}: {sorted(x)} != {sorted(y)}"
        )
        for k in x:
            if k == "t" and where.endswith("episode"):
                continue  # Monitor's wall-clock time since it was made
            if k == "solve_time":  # the QP's wall-clock time: "a solve or none" only
                assert (x[k] > 0.0) == (y[k] > 0.0), f"{where}.{k}"
                continue
            _same(x[k], y[k], f"{where}.{k}")
    elif isinstance(x, np.ndarray):
        assert isinstance(y, np.ndarray), f"{where}: {type(y)}"
        assert x.dtype == y.dtype and x.shape == y.shape, f"{where}: {x!r} vs {y!r}"
        assert np.array_equal(x, y, equal_nan=True), f"{where}: {x} != {y}"
    elif isinstance(x, float) and math.isnan(x):
        assert isinstance(y, float) and math.isnan(y), f"{where}: {y!r}"
    else:
        assert x == y, f"{where}: {x!r} != {y!r}"
        assert isinstance(y, bool) == isinstance(x, bool), f"{where}: {x!r} vs {y!r}"


def _config(*overrides: str, file: Path | None = None) -> TrainConfig:
    hp = apply_overrides(load_hyperparams(file), [*SHORT, *overrides])
    return TrainConfig.from_hyperparams(hp, seed=0, progress_bar=False)


def _drive(dummy: Any, vec: Any, steps: int, seed: int) -> dict[str, float]:
    """Step both with the same random actions; every result identical. Returns counts."""
    n = dummy.num_envs
    dummy.seed(seed)
    vec.seed(seed)
    _same(dummy.reset(), vec.reset(), "reset obs")
    rng = np.random.default_rng(seed)
    seen = {"episodes": 0, "interventions": 0, "penalty": 0.0, "collisions": 0.0}
    for t in range(steps):
        a = rng.uniform(-1.0, 1.0, (n, *dummy.action_space.shape)).astype(np.float32)
        ref, mine = dummy.step(a), vec.step(a)
        for name, x, y in zip(("obs", "rewards", "dones"), ref[:3], mine[:3], strict=False):
            _same(x, y, f"{name} {t}")
        for i in range(n):
            _same(ref[3][i], mine[3][i], f"info {t} env {i}")
            _same(dummy.reset_infos[i], vec.reset_infos[i], f"reset info {t} env {i}")
            if ref[2][i]:
                st = ref[3][i]["safety"]
                seen["episodes"] += 1
                seen["interventions"] += st["interventions"]
                seen["penalty"] += st["penalty"]
                seen["collisions"] += st["collisions"]
    return seen


@pytest.mark.parametrize(
    "overrides",
    [
        pytest.param([], id="ppo.yml"),
        pytest.param(
            [
                *AHEAD,
                "env_wrapper.intervention_penalty=0.5",
                "env_wrapper.cost_penalty=2.0",
                "env_wrapper.shield_report=true",
                "env_wrapper.actions=force",
            ],
            id="interventions",
        ),
        pytest.param(
            [
                *AHEAD,
                "env_wrapper.robust=null",
                "env_wrapper.cost_penalty=1.5",
                "env_wrapper.actions=residual",
                "env_wrapper.episode_seconds=14",
                "env_wrapper.randomization.obstacle_s=[16.5,18.0]",
                "env_wrapper.reward_scale=0.3",
                "env_wrapper.tracking_bonus=0.0",
            ],
            id="unshielded",
        ),
    ],
)
def test_vector_training_env_matches_dummy_vec_env(overrides: list[str]) -> None:
    cfg = _config(*overrides)
    dummy = make_vec(cfg, cfg.n_envs, 0, vec_env="dummy")
    vec = make_vec(cfg, cfg.n_envs, 0, vec_env="vector")
    assert isinstance(vec, SB3VectorEnv)
    seen = _drive(dummy, vec, 300, 4)
    assert seen["episodes"] >= 2 * cfg.n_envs  # autoresets of every env
    if cfg.env.shielded and cfg.env.intervention_penalty > 0.0:
        assert seen["interventions"] > 0 and seen["penalty"] > 0.0
    if not cfg.env.shielded:
        assert seen["collisions"] > 0.0  # the cost penalty bites
    dummy.close()
    vec.close()


def test_substeps_finished_in_python_match() -> None:
    """always_solve: safe substeps' QPs are solved in the Shield's Python path, which the
    vector env accounts by SafetyInfo's rule (statistics, intervention penalty)."""
    # the ferry at 1.5 m/s heading for an obstacle 9 m ahead (tests/test_vector.py's course)
    scenario = benchmark_scenario(
        obstacles=(Circle(7.5, -12.99, 4.0),), start=StartState(nu=(1.5, 0.0, 0.0)), duration=3.0
    )
    robust, cbf = barrier_config("full+lag")
    shield_kw = {"robust": robust, "cbf": cbf, "params": ShieldParams(always_solve=True)}
    n, k, lam = 2, 5, 0.7

    def single() -> gym.Env:
        env = gym.make("ASVFerry-v0", scenario=scenario, disable_env_checker=True)
        return Monitor(ActionRepeat(SafetyInfo(Shield(env, **shield_kw), lam), k))

    dummy = DummyVecEnv([single for _ in range(n)])
    base = TrainingVectorEnv(n, action_repeat=k, scenario=scenario, intervention_penalty=lam,
                             shield_kwargs=shield_kw)  # fmt: skip
    calls = []
    hook = base._python_substep
    base._python_substep = lambda i, info: calls.append(i) or hook(i, info)  # type: ignore[method-assign]
    seen = _drive(dummy, SB3VectorEnv(base), 70, 1)
    assert len(calls) >= 10 and seen["episodes"] >= n
    assert seen["interventions"] > 0 and seen["penalty"] > 0.0


#: the unshielded ferry into an obstacle right ahead: collision costs for the multiplier
COLLIDING = [
    *AHEAD, "env_wrapper.robust=null", "env_wrapper.episode_seconds=14",
    "env_wrapper.randomization.obstacle_s=[16.5,18.0]",
]  # fmt: skip


@pytest.mark.parametrize("algo", ["ppo", "ppo_lagrangian"])
def test_same_seed_same_parameters(algo: str) -> None:
    """PPO (and PPO-Lagrangian, which reads the costs from the infos) on either VecEnv with
    the same seed: the same rollouts, hence the same weights (and multiplier)."""
    lag = algo == "ppo_lagrangian"

    def run(kind: str) -> tuple[list[np.ndarray], Any]:
        cfg = _config(
            "n_steps=64", "batch_size=64", "n_epochs=2", "policy_kwargs.net_arch=[16,16]",
            *(COLLIDING if lag else []), file=HYPERPARAMS / f"{algo}.yml",
        )  # fmt: skip
        assert cfg.algo == algo
        torch.set_num_threads(1)
        env = make_vec(cfg, cfg.n_envs, cfg.seed, vec_env=kind)
        model = build_model(cfg, env)
        model.learn(3 * 64 * cfg.n_envs)
        env.close()
        state = (model.lagrange_state.to_dict(), list(model.episode_costs)) if lag else None
        return [p.detach().numpy().copy() for p in model.policy.parameters()], state

    (a, sa), (b, sb) = run("dummy"), run("vector")
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert sa == sb
    if lag:
        assert sum(sa[1]) > 0.0  # costs were seen


def test_settings_the_vector_env_cannot_do() -> None:
    with pytest.raises(ConfigError, match="fused=false"):
        make_training_vec_env(EnvSettings(fused=False), 2)
    with pytest.raises(ConfigError, match="action_repeat=1"):
        make_training_vec_env(EnvSettings(action_repeat=1), 2)
    with pytest.raises(ConfigError, match="env_id 'ASVFerryShielded-v0'"):
        make_training_vec_env(EnvSettings(env_id="ASVFerryShielded-v0"), 2)
    with pytest.raises(ConfigError, match="intervention_penalty needs the shield"):
        TrainingVectorEnv(2, intervention_penalty=0.1)
    with pytest.raises(ConfigError, match="vec_env must be one of"):
        TrainConfig.from_hyperparams(load_hyperparams(), seed=0, vec_env="ray")
    assert main(["--vec-env", "threads"]) == 2


def test_cli_vector_run_trains_saves_loads_predicts(tmp_path: Path) -> None:
    save = tmp_path / "agent.zip"
    argv = [
        "--hyperparams", "n_envs=2", "n_steps=64", "batch_size=64", "n_epochs=2",
        "policy_kwargs.net_arch=[16,16]", "env_wrapper.episode_seconds=5",
        "--n-timesteps", "256", "--vec-env", "vector", "--log-dir", str(tmp_path / "log"),
        "--save-path", str(save), "--eval-freq", "256", "--checkpoint-freq", "0",
        "--no-progress-bar", "--seed", "3",
    ]  # fmt: skip
    assert main(argv) == 0
    model, meta = load_agent(save)
    assert meta["vec_env"] == "vector" and meta["total_env_steps"] == 256
    assert meta["total_physics_steps"] == 2560  # every episode ends on a decision boundary
    assert (tmp_path / "log" / "episodes.csv").read_text().count("\n") >= 1 + 2
    env = make_agent_env(meta)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape == (3,) and np.all(np.abs(action) <= 1.0)
