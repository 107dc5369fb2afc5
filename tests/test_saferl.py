"""The safe-RL methods beside the shield and multi-seed reporting: the Lagrange multiplier's
PID / dual-ascent rule, PPO-Lagrangian on SB3 (on a toy env with a known cost and short
ASVFerry runs that train, save, load, predict and repeat under a seed), PPO with the
collision cost in the reward, the multi-seed runner, the summary statistics and table, and
the learning curves."""

from __future__ import annotations

import csv
import json
import logging
import math
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.env_util import make_vec_env

from asv_gym.obstacles import Circle
from asv_gym.scenario import StartState, benchmark_scenario
from train.agent import load_agent, make_agent_env
from train.cli import build_model, build_parser, check_resume, config_from_args, main, make_vec
from train.config import TrainConfig, apply_overrides, load_hyperparams
from train.cost import CostPenalty
from train.curves import binned, method_curve
from train.envs import make_env
from train.episode_log import EPISODE_COLUMNS, read_episodes
from train.errors import ConfigError
from train.lagrangian import CostActorCriticPolicy, PPOLagrangian, gae
from train.multiplier import LagrangeSettings, LagrangeState, update_multiplier
from train.seeds import main as seeds_main
from train.summary import METRICS, aggregate, comparison_table, find_runs, summarize

HP = Path(__file__).resolve().parents[1] / "train" / "hyperparams"

#: A tiny but complete ASVFerry run: 1 env x 64 steps a rollout, 3 s episodes.
TINY = [
    "n_envs=1", "n_steps=64", "batch_size=32", "n_epochs=2", "policy_kwargs.net_arch=[8]",
    "env_wrapper.episode_seconds=3",
]  # fmt: skip


def tiny_config(name: str, tmp_path: Path, *extra: str, **run: Any) -> TrainConfig:
    hp = apply_overrides(load_hyperparams(HP / f"{name}.yml"), [*TINY, *extra])
    hp["n_timesteps"] = run.pop("n_timesteps", 128)
    run.setdefault("seed", 0)
    run.setdefault("log_dir", str(tmp_path))
    run.setdefault("eval_freq", 0)
    run.setdefault("checkpoint_freq", 0)
    run.setdefault("progress_bar", False)
    return TrainConfig.from_hyperparams(hp, **run)


# ------------------------------------------------------------------ the multiplier's rule
def test_dual_ascent_rises_above_the_limit_and_falls_to_zero_below() -> None:
    s = LagrangeSettings(cost_limit=4.0, ki=0.1)
    st = LagrangeState.initial(s)
    seen = []
    for jc in [10.0] * 3 + [0.0] * 10:
        st = update_multiplier(s, st, jc)
        seen.append(st.multiplier)
    # lambda <- max(0, lambda + ki (J_c - d)): +0.6 three times, then -0.4 down to 0
    np.testing.assert_allclose(seen[:3], [0.6, 1.2, 1.8])
    np.testing.assert_allclose(seen[3:7], [1.4, 1.0, 0.6, 0.2], atol=1e-12)
    assert seen[7:] == [0.0] * 6 and st.integral == 0.0 and st.updates == 13
    # back above the limit, it rises again at once (the integral never went negative)
    assert update_multiplier(s, st, 5.0).multiplier == pytest.approx(0.1)


def test_pid_terms() -> None:
    s = LagrangeSettings(cost_limit=1.0, ki=1e-9, kp=0.5, kd=2.0, multiplier_init=0.0)
    st = update_multiplier(s, LagrangeState.initial(s), 3.0)  # e = 2; no derivative yet
    assert st.multiplier == pytest.approx(1.0, abs=1e-6)
    st2 = update_multiplier(s, st, 4.0)  # e = 3, rising by 1: kp 3 + kd 1
    assert st2.multiplier == pytest.approx(0.5 * 3 + 2.0 * 1.0, abs=1e-6)
    st3 = update_multiplier(s, st2, 2.0)  # falling: no derivative push, kp e = 0.5
    assert st3.multiplier == pytest.approx(0.5, abs=1e-6)
    assert update_multiplier(s, st3, 0.0).multiplier == 0.0  # below the limit: clamped at 0
    smooth = LagrangeSettings(cost_limit=0.0, ki=1e-9, kd=1.0, d_smoothing=0.5)
    a = update_multiplier(smooth, LagrangeState.initial(smooth), 4.0)
    assert a.smoothed_cost == 4.0
    b = update_multiplier(smooth, a, 8.0)  # J~ = 6: D = 2
    assert b.smoothed_cost == 6.0 and b.multiplier == pytest.approx(2.0, abs=1e-6)
    init = LagrangeSettings(multiplier_init=0.7, ki=0.1, cost_limit=1.0)
    assert LagrangeState.initial(init).multiplier == 0.7
    assert update_multiplier(init, LagrangeState.initial(init), 1.0).multiplier == pytest.approx(
        0.7
    )


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ({"cost_limit": -1.0}, r"lagrangian.cost_limit must be a finite number >= 0, got -1.0"),
        ({"ki": 0.0}, r"lagrangian.ki must be a finite number > 0, got 0.0"),
        ({"kp": float("nan")}, r"lagrangian.kp must be a finite number >= 0, got nan"),
        ({"d_smoothing": 1.5}, r"lagrangian.d_smoothing must be in \(0, 1\], got 1.5"),
        ({"cost_gamma": 2.0}, r"lagrangian.cost_gamma must be in \[0, 1\] or null, got 2.0"),
        ({"kd": "1"}, r"lagrangian.kd must be a finite number >= 0, got '1'"),
        ({"limit": 1.0}, r"unknown lagrangian key\(s\) \['limit'\]; expected some of"),
        ([1, 2], r"lagrangian must be a mapping or null, got \[1, 2\]"),
    ],
)
def test_bad_lagrangian_settings(spec: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        LagrangeSettings.from_mapping(spec)


def test_update_rejects_a_bad_cost() -> None:
    s = LagrangeSettings()
    with pytest.raises(ValueError, match="episode cost must be a finite number >= 0, got nan"):
        update_multiplier(s, LagrangeState.initial(s), math.nan)


# ------------------------------------------------------------------ GAE and the cost critic
def test_gae_is_sb3s_recursion() -> None:
    rng = np.random.default_rng(0)
    n, e = 17, 3
    rewards = rng.normal(size=(n, e)).astype(np.float32)
    values = rng.normal(size=(n, e)).astype(np.float32)
    starts = (rng.random((n, e)) < 0.2).astype(np.float32)
    last_v = rng.normal(size=e).astype(np.float32)
    dones = np.array([True, False, True])
    buf = RolloutBuffer(n, spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), gamma=0.97,
                        gae_lambda=0.9, n_envs=e)  # fmt: skip
    for t in range(n):
        buf.add(np.zeros((e, 1)), np.zeros((e, 1)), rewards[t], starts[t],
                torch.as_tensor(values[t]), torch.zeros(e))  # fmt: skip
    buf.compute_returns_and_advantage(torch.as_tensor(last_v), dones)
    adv, ret = gae(rewards, values, starts, last_v, dones, 0.97, 0.9)
    np.testing.assert_allclose(adv, buf.advantages, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ret, buf.returns, rtol=1e-5, atol=1e-6)


class CostToy(gym.Env):
    """10-step episodes; reward a (the action), cost ``cost`` per step, or 1 where a > 0 when
    ``cost`` is None (the cost the constrained agent has to give up reward for)."""

    observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, cost: float | None = 1.0) -> None:
        self.cost = cost
        self.t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action: np.ndarray) -> tuple:
        self.t += 1
        a = float(np.clip(action[0], -1.0, 1.0))
        cost = float(a > 0.0) if self.cost is None else self.cost
        return np.zeros(1, np.float32), a, self.t >= 10, False, {"cost": cost}


def _toy_model(venv: Any, lr: float = 3e-4, **lagrangian: Any) -> PPOLagrangian:
    settings = LagrangeSettings(**lagrangian)
    return PPOLagrangian(
        "MlpPolicy", venv, lagrangian=settings, n_steps=20, batch_size=20, n_epochs=2, seed=0,
        device="cpu", policy_kwargs={"net_arch": [8]}, learning_rate=lr,
    )  # fmt: skip


def test_multiplier_follows_the_known_episode_cost() -> None:
    venv = make_vec_env(lambda: CostToy(1.0), n_envs=1, seed=0)
    model = _toy_model(venv, cost_limit=4.0, ki=0.05)
    assert isinstance(model.policy, CostActorCriticPolicy)
    model.learn(60)  # 3 rollouts of 2 episodes of cost 10: +0.05 * 6 each
    assert model.episode_costs == [10.0] * 6
    assert model.lagrange_state.multiplier == pytest.approx(0.9)
    venv.envs[0].unwrapped.cost = 0.0  # now below the limit: -0.05 * 4 a rollout
    model.learn(100, reset_num_timesteps=False)
    assert model.episode_costs[6:] == [0.0] * 10
    assert model.lagrange_state.multiplier == 0.0 and model.lagrange_state.updates == 8
    venv.close()


def test_cost_critic_learns_the_cost_to_go() -> None:
    venv = make_vec_env(lambda: CostToy(1.0), n_envs=1, seed=0)
    model = _toy_model(venv, lr=0.01, cost_limit=100.0, ki=0.01, cost_gamma=0.0)
    with torch.no_grad():
        before = float(model.policy.predict_costs(torch.zeros((1, 1)))[0])
    model.learn(1000)  # cost_gamma 0: V_c = the step's cost, 1 everywhere
    with torch.no_grad():
        vc = model.policy.predict_costs(torch.zeros((1, 1)))
    assert abs(before - 1.0) > 0.5 and abs(float(vc[0]) - 1.0) < 0.05
    venv.close()


def test_a_large_multiplier_gives_up_reward_for_cost() -> None:
    """Reward a, cost [a > 0]: without a multiplier PPO pushes the mean action up; with
    lambda = 5 (held) the combined advantage pushes it down."""

    def mean_action(mult: float) -> float:
        venv = make_vec_env(lambda: CostToy(None), n_envs=1, seed=0)
        model = _toy_model(venv, lr=0.01, cost_limit=1e6, ki=1e-12, multiplier_init=mult)
        model.learn(600)
        a, _ = model.predict(np.zeros((1, 1), np.float32), deterministic=True)
        venv.close()
        return float(a[0, 0])

    free, constrained = mean_action(0.0), mean_action(5.0)
    assert free > 0.1 and constrained < -0.1


# ------------------------------------------------------------------ on ASVFerry
def _collision_course(**settings: Any) -> gym.Env:
    """The ferry starts at 1.5 m/s heading for an obstacle (d = 3 m) on the path: unshielded
    it collides within 3 s."""
    sc = benchmark_scenario(
        obstacles=(Circle(3.5, -6.06, 4.0),), start=StartState(nu=(1.5, 0.0, 0.0)), duration=3.0
    )
    return make_env(scenario=sc, **settings)


def test_cost_penalty_subtracts_the_weighted_collision_cost() -> None:
    plain = _collision_course(robust=None, action_repeat=10)
    penalised = CostPenalty(_collision_course(robust=None, action_repeat=10), 0.3)
    plain.reset(seed=0)
    penalised.reset(seed=0)
    costs = []
    for _ in range(30):
        a = np.zeros(4, np.float32)
        _, r0, *_, i0 = plain.step(a)
        _, r1, *_, i1 = penalised.step(a)
        assert i1["cost"] == i0["cost"] and r1 == pytest.approx(float(r0) - 0.3 * i0["cost"])
        assert i1["cost_penalty"] == pytest.approx(0.3 * i0["cost"])
        costs.append(i0["cost"])
    assert sum(costs) > 0  # it did collide: the penalty was exercised
    with pytest.raises(ConfigError, match=r"cost_penalty must be a finite number >= 0, got -1"):
        CostPenalty(plain, -1)


def test_lagrangian_on_asvferry_trains_saves_loads_predicts(tmp_path: Path) -> None:
    save = tmp_path / "lag.zip"
    argv = [
        "--hyperparams-file", str(HP / "ppo_lagrangian.yml"), "--hyperparams", *TINY,
        "policy_kwargs.cost_net_arch=[8]", "--n-timesteps", "128", "--log-dir",
        str(tmp_path / "log"), "--save-path", str(save), "--eval-freq", "0",
        "--checkpoint-freq", "0", "--no-progress-bar", "--seed", "2",
    ]  # fmt: skip
    assert main(argv) == 0
    model, meta = load_agent(save)  # plain PPO.load reads the cost head with the policy
    assert type(model.policy) is CostActorCriticPolicy and meta["algo"] == "ppo_lagrangian"
    assert meta["robust"] is None and meta["lagrangian"]["settings"]["cost_limit"] == 10.0
    # one update a rollout (two of 64 steps), from the 4 episodes (30 steps each) that ended
    assert meta["lagrangian"]["state"]["updates"] == 2
    assert meta["lagrangian"]["episode_costs"] == [0.0] * 4
    rows = read_episodes(tmp_path / "log" / "episodes.csv")
    assert len(rows["agent_steps"]) == meta["training_safety"]["episodes"] == 4  # 30 steps each
    assert rows["interventions"] == [0.0] * 4  # unshielded
    env = make_agent_env(meta)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (3,) and np.all(np.abs(action) <= 1.0)
    resumed = PPOLagrangian.load(save)
    assert resumed.lagrange_state.to_dict() == meta["lagrangian"]["state"]


def test_lagrangian_same_seed_same_parameters_and_multiplier(tmp_path: Path) -> None:
    def run(seed: int) -> tuple[list[np.ndarray], float]:
        cfg = tiny_config("ppo_lagrangian", tmp_path, "lagrangian.cost_limit=0", seed=seed)
        torch.set_num_threads(1)
        from stable_baselines3.common.utils import set_random_seed

        set_random_seed(seed)
        env = make_vec_env(lambda: _collision_course(robust=None, action_repeat=10), 1, seed)
        model = build_model(cfg, env)
        model.learn(cfg.n_timesteps)
        env.close()
        assert model.episode_costs and max(model.episode_costs) > 0  # it collided
        params = [p.detach().numpy().copy() for p in model.policy.parameters()]
        return params, model.lagrange_state.multiplier

    (a, la), (b, lb), (c, _) = run(5), run(5), run(6)
    assert la == lb > 0.0  # the collisions raised it
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_cost_config_trains_with_the_penalty_outside_the_monitor(tmp_path: Path) -> None:
    cfg = tiny_config("ppo_cost", tmp_path)
    assert cfg.algo == "ppo" and cfg.cost_penalty == 1.0 and cfg.env.robust is None
    venv = make_vec(cfg, 1, 0)
    assert isinstance(venv.envs[0], CostPenalty)  # outermost: Monitor sees the plain reward
    venv.close()
    evaluation = make_vec(cfg, 1, 0, training=False)
    assert not isinstance(evaluation.envs[0], CostPenalty)  # training-only
    evaluation.close()


# ------------------------------------------------------------------ configuration and CLI
@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["algo=sac"], r"algo must be one of \['ppo', 'ppo_lagrangian'\], got 'sac'"),
        (["env_wrapper.cost_penalty=-2"], r"cost_penalty must be a finite number >= 0, got -2"),
        (["cost_penalty=1"], r"unknown hyperparameter 'cost_penalty'"),
        (["lagrangian.cost_limit=1"], r"lagrangian is set but algo is 'ppo'"),
        (["policy_kwargs.cost_net_arch=[8]"],
         r"unknown policy_kwargs key\(s\) \['cost_net_arch'\]"),
        (["algo=ppo_lagrangian", "lagrangian.ki=-1"],
         r"lagrangian.ki must be a finite number > 0, got -1"),
        (["algo=ppo_lagrangian", "policy_kwargs.cost_net_arch=[0]"],
         r"policy_kwargs.cost_net_arch must be a list of layer widths \(ints >= 1\), got \[0\]"),
    ],
)  # fmt: skip
def test_bad_safe_rl_config_exits_2_in_one_line(
    overrides: list[str], match: str, caplog: pytest.LogCaptureFixture
) -> None:
    argv = ["--hyperparams", *overrides]
    with pytest.raises(ConfigError, match=match):
        config_from_args(build_parser().parse_args(argv))
    caplog.clear()
    with caplog.at_level(logging.ERROR, logger="train"):
        assert main([*argv, "--log-dir", "/nonexistent/never"]) == 2
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "\n" not in errors[0]


def test_shipped_configs_validate() -> None:
    for name, algo, penalty in (
        ("ppo_cost", "ppo", 1.0),
        ("ppo_lagrangian", "ppo_lagrangian", 0.0),
    ):
        cfg = config_from_args(
            build_parser().parse_args(["--hyperparams-file", str(HP / f"{name}.yml")])
        )
        base = config_from_args(build_parser().parse_args([]))
        assert cfg.algo == algo and cfg.cost_penalty == penalty and cfg.env.robust is None
        # same env (but the shield), budget and PPO arguments as the shielded ppo.yml
        assert cfg.env.cost_penalty == penalty  # the one place of the setting
        assert cfg.env.replace(robust="full+lag", cost_penalty=0.0) == base.env.replace(
            intervention_penalty=0.0
        )
        assert cfg.n_timesteps == base.n_timesteps and cfg.n_envs == base.n_envs
        assert {k: v for k, v in cfg.ppo.items() if k != "policy_kwargs"} == {
            k: v for k, v in base.ppo.items() if k != "policy_kwargs"
        }


# ------------------------------------------------------------------ multi-seed runs
def _fake_run(d: Path, seed: int, collisions: float, pos_rms: float, wall: float,
              episodes: list[tuple[int, float, float, int]]) -> None:  # fmt: skip
    """A run directory as train.seeds leaves it: final.json, final_eval.json, episodes.csv."""
    d.mkdir(parents=True)
    meta = {"seed": seed, "env_settings": {}, "algo": "ppo", "robust": None, "wall_time_s": wall,
            "total_env_steps": 1000, "command": f"python -m train --seed {seed}",
            "training_safety": {"steps": 10_000, "collisions": collisions, "interventions": 500,
                                "episodes_with_collision": int(collisions > 0)}}  # fmt: skip
    (d / "final.json").write_text(json.dumps(meta))
    ev = {"collisions": 0.0, "pos_err_rms": pos_rms, "cross_track_rms": 1.0, "return": 5.0}
    (d / "final_eval.json").write_text(json.dumps(ev))
    with (d / "episodes.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(EPISODE_COLUMNS)
        for steps, ret, cost, interventions in episodes:
            w.writerow([steps, 0, ret, 10, cost, interventions, 0, 100, 3.0, ""])


def test_summary_statistics_table_and_curves_from_synthetic_logs(tmp_path: Path) -> None:
    root = tmp_path / "ppo_cost"
    for i, (col, rms, wall) in enumerate([(0.0, 2.0, 100.0), (4.0, 4.0, 110.0), (8.0, 9.0, 120.0)]):
        eps = [(100, 1.0 + i, 2.0, 10), (300, 3.0 + i, 0.0, 4), (900, 5.0 + i, 0.0, 2)]
        _fake_run(root / f"seed_{i}", i, col, rms, wall, eps)
    runs = find_runs(root)
    assert [r.seed for r in runs] == [0, 1, 2]
    result = summarize([root])
    m = result["methods"][0]["metrics"]
    assert m["train_collisions"]["mean"] == 4.0 and m["train_collisions"]["sd"] == 4.0
    assert m["eval_pos_err_rms"]["min"] == 2.0 and m["eval_pos_err_rms"]["max"] == 9.0
    assert m["train_intervention_rate"]["mean"] == pytest.approx(0.05)
    assert m["train_episodes_with_collision"]["mean"] == pytest.approx(2 / 3)
    a = m["eval_pos_err_rms"]
    assert a["min"] <= a["ci_low"] <= a["iqm"] <= a["ci_high"] <= a["max"]
    table = (root / "summary.md").read_text()
    assert table == result["table"] and "| ppo_cost | 3 | 4 ± 4" in table
    assert "| 5.00 ± 3.61" in table and "| 110 ± 10" in table
    # the shield's table: 500 interventions in 10,000 physics steps; the evaluations have no
    # interventions and there is no unshielded one
    assert "| ppo_cost | 0.050 ± 0.000 (IQM 0.050 [0.050, 0.050]) | n/a | n/a |" in table
    assert json.loads((root / "summary.json").read_text())["methods"][0]["seeds"] == [0, 1, 2]
    assert (root / "curves.png").stat().st_size > 10_000
    edges = np.array([0.0, 450.0, 900.0])
    mean, low, high = method_curve([r.path for r in runs], "return", edges)
    # bin 1: episodes at 100 and 300 steps (returns 1+i, 3+i): per seed 2+i; bin 2: 5+i
    np.testing.assert_allclose(mean, [3.0, 6.0])
    np.testing.assert_allclose(low, [2.0, 5.0]) and np.testing.assert_allclose(high, [4.0, 7.0])
    np.testing.assert_array_equal(binned([5, 6], [1.0, 3.0], np.array([0.0, 5.0, 10.0])),
                                  [np.nan, 2.0])  # fmt: skip


def test_aggregate_iqm_and_interval() -> None:
    x = [1.0, 2.0, 3.0, 4.0, 100.0, 5.0, 6.0, 7.0]
    a = aggregate(x)
    assert a["n"] == 8 and a["iqm"] == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert a["ci_low"] < a["iqm"] < a["ci_high"] and a["ci_high"] < a["mean"] + 50
    assert aggregate([3.0, 3.0]) | {} == aggregate([3.0, 3.0])
    assert aggregate([3.0, 3.0])["ci_low"] == aggregate([3.0, 3.0])["ci_high"] == 3.0
    assert aggregate([math.nan])["mean"] is None
    empty = {"method": "x", "seeds": [], "metrics": {k: aggregate([]) for k in METRICS}}
    table = comparison_table([empty])
    assert "| x | 0 | n/a; n/a | n/a | n/a | n/a |" in table and "| x | n/a | n/a | n/a |" in table


def test_seeds_runs_each_seed_evaluates_and_summarises(tmp_path: Path) -> None:
    root = tmp_path / "lag"
    argv = ["--config", "ppo_lagrangian", "--seeds", "0", "1", "--root", str(root),
            "--eval-seconds", "1", "--", "--hyperparams", *TINY, "--n-timesteps", "64",
            "--eval-freq", "0", "--checkpoint-freq", "0"]  # fmt: skip
    assert seeds_main(argv) == 0
    for s in (0, 1):
        meta = json.loads((root / f"seed_{s}" / "final.json").read_text())
        assert meta["seed"] == s and meta["algo"] == "ppo_lagrangian"
        assert f"--seed {s} --log-dir {root / f'seed_{s}'}" in meta["command"]
        ev = json.loads((root / f"seed_{s}" / "final_eval.json").read_text())
        assert ev["duration_s"] == 1.0 and ev["robust"] is None and ev["collisions"] == 0.0
    summary = json.loads((root / "summary.json").read_text())["methods"][0]
    assert summary["seeds"] == [0, 1] and summary["metrics"]["eval_pos_err_rms"]["n"] == 2
    assert (root / "curves.png").is_file() and (root / "summary.md").is_file()
    # run again: every seed's earlier run is found before anything is trained
    assert seeds_main(argv) == 2


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--config", "nope", "--seeds", "0"], "--config 'nope' is neither a YAML file nor one of"),
        (["--config", "ppo", "--seeds", "0", "0"], r"--seeds must be distinct, got \[0, 0\]"),
        (["--config", "ppo", "--seeds", "0", "--", "--seed", "3"], "--seed is set by train.seeds"),
        (["--config", "ppo", "--seeds"], "expected at least one argument"),
        (["--config", "ppo", "--seeds", "1", "--eval-seconds", "-1"], "--eval-seconds must be > 0"),
    ],
)
def test_seeds_bad_arguments_exit_2_in_one_line(
    argv: list[str], match: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.ERROR, logger="train.seeds"):
        assert seeds_main(["--root", str(tmp_path / "runs"), *argv]) == 2
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "\n" not in errors[0] and re.search(match, errors[0])
    assert not (tmp_path / "runs").exists()  # nothing was trained


def test_lagrangian_resume_keeps_the_multiplier_and_refuses_another_algo(tmp_path: Path) -> None:
    first = ["--hyperparams-file", str(HP / "ppo_lagrangian.yml"), "--hyperparams", *TINY,
             "lagrangian.cost_limit=0", "lagrangian.multiplier_init=0.25", "--eval-freq", "0",
             "--checkpoint-freq", "0", "--no-progress-bar"]  # fmt: skip
    assert main([*first, "--n-timesteps", "64", "--log-dir", str(tmp_path / "a")]) == 0
    zip_a = tmp_path / "a" / "final.zip"
    state = json.loads((tmp_path / "a" / "final.json").read_text())["lagrangian"]["state"]
    assert state["updates"] == 1 and state["multiplier"] == 0.25  # no cost: it stays
    again = [*first, "--n-timesteps", "128", "--log-dir", str(tmp_path / "b"), "--resume",
             str(zip_a)]  # fmt: skip
    assert main(again) == 0
    meta = json.loads((tmp_path / "b" / "final.json").read_text())
    assert meta["total_env_steps"] == 128 and meta["lagrangian"]["state"]["updates"] == 2
    assert len(meta["lagrangian"]["episode_costs"]) == 4  # the resumed run's too
    plain = ["--hyperparams", *TINY, "--n-timesteps", "128", "--log-dir", str(tmp_path / "c"),
             "--resume", str(zip_a)]  # fmt: skip
    with pytest.raises(ConfigError, match=r"holds a CostActorCriticPolicy; the config gives"):
        check_resume(config_from_args(build_parser().parse_args(plain)))


def test_summary_leaves_out_unfinished_runs(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = tmp_path / "m"
    _fake_run(root / "seed_0", 0, 0.0, 1.0, 10.0, [(10, 1.0, 0.0, 0)])
    _fake_run(root / "seed_1", 1, 0.0, 9.0, 10.0, [(10, 1.0, 0.0, 0)])
    meta = json.loads((root / "seed_1" / "final.json").read_text())
    (root / "seed_1" / "final.json").write_text(json.dumps({**meta, "status": "interrupted"}))
    with caplog.at_level(logging.WARNING, logger="train.summary"):
        runs = find_runs(root)
    assert [r.seed for r in runs] == [0] and "its run is interrupted" in caplog.text


def test_seeds_evaluates_a_shielded_agent_with_and_without_its_shield(tmp_path: Path) -> None:
    root = tmp_path / "ppo"
    argv = ["--config", "ppo", "--seeds", "4", "--root", str(root), "--eval-seconds", "1",
            "--eval-without-shield", "--no-plot", "--", "--hyperparams", *TINY,
            "--n-timesteps", "64", "--eval-freq", "0", "--checkpoint-freq", "0"]  # fmt: skip
    assert seeds_main(argv) == 0
    shielded = json.loads((root / "seed_4" / "final_eval.json").read_text())
    bare = json.loads((root / "seed_4" / "final_eval_unshielded.json").read_text())
    assert shielded["robust"] == "full+lag" and bare["robust"] is None
    assert "interventions" in shielded and bare.get("interventions", 0) == 0
    m = json.loads((root / "summary.json").read_text())["methods"][0]["metrics"]
    assert m["eval_collisions_unshielded"]["n"] == 1 and m["eval_interventions"]["n"] == 1
    table = (root / "summary.md").read_text()
    assert "| ppo | 1 |" in table and "eval collisions without the shield" in table
