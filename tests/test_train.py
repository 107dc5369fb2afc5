"""The training package: CLI and YAML parsing, bad input, short shielded PPO runs (save, load,
predict, seeding, SubprocVecEnv), the learning signal (proposed actions in the rollout
buffer, the intervention penalty) and the shipped agent on the paper scenario."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

from asv_gym.obstacles import Circle
from asv_gym.scenario import StartState, benchmark_scenario
from safety_filter.shield import Shield
from train.agent import load_agent, load_metadata, make_agent_env, run_episode
from train.callbacks import SafetyMetricsCallback
from train.cli import build_model, build_parser, config_from_args, main, make_vec
from train.config import (
    TrainConfig,
    apply_overrides,
    load_hyperparams,
    parse_override,
)
from train.envs import EnvSettings, make_env, parse_randomization
from train.errors import AgentError, ConfigError, HyperparamsError, TrainError
from train.wrappers import ActionPenalty, SafetyInfo, TrackingBonus, action_gap

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "agents" / "ppo_residual_full_lag.zip"

#: A tiny but complete run: 2 envs x 64 steps a rollout, 20 s episodes.
TINY = [
    "n_envs=2", "n_steps=64", "batch_size=64", "n_epochs=2",
    "policy_kwargs.net_arch=[16,16]", "env_wrapper.episode_seconds=20",
]  # fmt: skip


def tiny_config(tmp_path: Path, *extra: str, **run: object) -> TrainConfig:
    hp = apply_overrides(load_hyperparams(), [*TINY, *extra])
    hp["n_timesteps"] = run.pop("n_timesteps", 256)
    run.setdefault("seed", 0)
    run.setdefault("log_dir", str(tmp_path))
    run.setdefault("eval_freq", 0)
    run.setdefault("checkpoint_freq", 0)
    run.setdefault("progress_bar", False)
    return TrainConfig.from_hyperparams(hp, **run)


def args(*argv: str) -> TrainConfig:
    return config_from_args(build_parser().parse_args(list(argv)))


# ------------------------------------------------------------------ YAML and overrides
def test_yaml_defaults_and_overrides() -> None:
    cfg = args()
    assert cfg.env.robust == "full+lag" and cfg.env.shielded and cfg.env.actions == "residual"
    assert cfg.env.obstacles == 3 and cfg.ppo["gamma"] == 0.995
    assert cfg.env.action_repeat == 10 and cfg.n_envs == 4 and cfg.policy == "MlpPolicy"
    rand = parse_randomization(cfg.env.randomization)
    assert rand.beta_c == pytest.approx((-math.pi, math.pi))
    assert rand.U_c == (0.0, 1.1)
    cfg = args(
        "--hyperparams", "learning_rate=1e-4", "env_wrapper.action_repeat=5",
        "policy_kwargs.net_arch=[32,32]", "--n-timesteps", "1000", "--seed", "7",
        "--n-envs", "2", "--robust", "paper", "--intervention-penalty", "0.5",
        "--vec-env", "subproc",
    )  # fmt: skip
    assert cfg.ppo["learning_rate"] == 1e-4  # YAML reads 1e-4 as a string; coerced
    assert cfg.ppo["policy_kwargs"]["net_arch"] == [32, 32]
    assert cfg.ppo["policy_kwargs"]["activation_fn"] == "tanh"  # sibling key kept
    assert cfg.env.action_repeat == 5
    assert (cfg.n_timesteps, cfg.seed, cfg.n_envs, cfg.vec_env) == (1000, 7, 2, "subproc")
    assert cfg.env.robust == "paper" and cfg.env.intervention_penalty == 0.5
    # the dedicated option wins over --hyperparams
    cfg = args("--hyperparams", "env_wrapper.action_repeat=5", "--action-repeat", "3")
    assert cfg.env.action_repeat == 3
    cfg = args("--no-shield")
    assert cfg.env.robust is None and not cfg.env.shielded
    assert parse_override("a.b.c=[1, 2]") == (("a", "b", "c"), [1, 2])
    assert parse_override("x=") == (("x",), None)


def test_hyperparams_file_errors(tmp_path: Path) -> None:
    with pytest.raises(HyperparamsError, match="cannot read"):
        load_hyperparams(tmp_path / "missing.yml")
    f = tmp_path / "h.yml"
    f.write_text("Other-v0: {n_envs: 1}\n")
    with pytest.raises(HyperparamsError, match="no hyperparameters for 'ASVFerry-v0'"):
        load_hyperparams(f)
    f.write_text("ASVFerry-v0: [1, 2\n")
    with pytest.raises(HyperparamsError, match="not valid YAML"):
        load_hyperparams(f)
    f.write_text("ASVFerry-v0: {n_envs: 1, policy: MlpPolicy}\n")
    with pytest.raises(HyperparamsError, match="must give 'n_timesteps'"):
        TrainConfig.from_hyperparams(load_hyperparams(f), seed=0)


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--no-shield", "--robust", "full"], "exclude each other"),
        (["--robust", "none"], "invalid choice"),
        (["--vec-env", "forked"], "invalid choice"),
        (["--n-envs", "0"], "n_envs must be an int >= 1"),
        (["--n-timesteps", "-5"], "n_timesteps must be an int >= 1"),
        (["--n-timesteps", "many"], "invalid int value"),
        (["--seed", "-1"], "seed must be an int >= 0"),
        (["--action-repeat", "0"], r"action_repeat must be an int in \[1, 10000\], got 0"),
        (["--intervention-penalty", "-1"], "intervention_penalty must be >= 0"),
        (["--intervention-penalty", "1", "--no-shield"], "needs the shield"),
        (["--hyperparams", "learning_rat=1"], "unknown hyperparameter 'learning_rat'"),
        (["--hyperparams", "gamma"], "key=value"),
        (["--hyperparams", "gamma=1.5"], r"gamma must be in \[0, 1\]"),
        (["--hyperparams", "learning_rate=fast"], "learning_rate must be a finite number"),
        (["--hyperparams", "batch_size=99999"], "exceeds the rollout"),
        (["--hyperparams", "env_wrapper.frame_skip=2"], "unknown env_wrapper key"),
        (["--hyperparams", "env_wrapper.episode_seconds=0"], "episode_seconds must be positive"),
        (["--hyperparams", "env_wrapper.randomization.U_c=[1, 0]"], "low <= high"),
        (["--hyperparams", "env_wrapper.randomization.wind=[0, 1]"], "unknown randomization"),
        (["--hyperparams", "env_wrapper.randomization.U_c=[-1, 1]"], ">= 0 m/s"),
        (["--hyperparams", "policy_kwargs.activation_fn=sigmoid"], "activation_fn must be"),
        (["--eval-freq", "-1"], "eval_freq must be an int >= 0"),
    ],
)
def test_bad_arguments_rejected(argv: list[str], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        args(*argv)


def test_bad_input_elsewhere(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    assert issubclass(HyperparamsError, ConfigError) and issubclass(ConfigError, TrainError)
    assert main(["--n-envs", "0"]) == 2  # the CLI reports and exits with status 2
    assert "n_envs must be an int >= 1" in caplog.text
    with pytest.raises(ConfigError, match="robust must be one of"):
        EnvSettings(robust="none")
    with pytest.raises(ConfigError, match="scenario must be a Scenario"):
        make_env(scenario="paper")
    with pytest.raises(ConfigError, match="intervention_penalty must be finite"):
        SafetyInfo(make_env(robust=None), intervention_penalty=math.nan)
    with pytest.raises(AgentError, match="no agent"):
        load_agent(tmp_path / "none.zip")
    with pytest.raises(AgentError, match="cannot read agent metadata"):
        load_metadata(tmp_path / "none.zip")


# ------------------------------------------------------------------ training runs
def test_short_shielded_run_trains_saves_loads_predicts(tmp_path: Path) -> None:
    save = tmp_path / "agent.zip"
    argv = [
        "--hyperparams", *TINY, "--n-timesteps", "256", "--log-dir", str(tmp_path / "log"),
        "--save-path", str(save), "--eval-freq", "256", "--checkpoint-freq", "128",
        "--no-progress-bar", "--seed", "3",
    ]  # fmt: skip
    assert main(argv) == 0
    model, meta = load_agent(save)
    assert meta["command"].startswith("python -m train --hyperparams n_envs=2")
    assert meta["seed"] == 3 and meta["robust"] == "full+lag" and meta["action_repeat"] == 10
    assert meta["total_env_steps"] == 256 and meta["total_physics_steps"] >= 2000
    assert meta["training_safety"]["collisions"] == 0.0
    assert meta["versions"]["stable_baselines3"] and meta["versions"]["torch"]
    from train.cli import git_commit

    assert meta["git_commit"] == git_commit()  # the checkout that trained it (None outside git)
    assert "Box(-1.0, 1.0, (28,), float32)" in meta["observation_space"]
    assert len(list((tmp_path / "log" / "checkpoints").glob("ppo_*_steps.zip"))) >= 1
    assert (tmp_path / "log" / "eval" / "evaluations.npz").is_file()  # EvalCallback ran
    events = list((tmp_path / "log").glob("PPO_*/events.out.tfevents.*"))
    assert events and b"safety/total_interventions" in events[0].read_bytes()
    env = make_agent_env(meta)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape == (3,) and np.all(np.abs(action) <= 1.0)
    obs2, _, _, _, info = env.step(action)
    assert info["substeps"] == 10 and "shield" in info and obs2.shape == (28,)


def _params(model: object) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in model.policy.parameters()]  # type: ignore[attr-defined]


def test_same_seed_same_parameters(tmp_path: Path) -> None:
    def run(seed: int) -> list[np.ndarray]:
        cfg = tiny_config(tmp_path, seed=seed, n_timesteps=128)
        torch.set_num_threads(1)
        env = make_vec(cfg, cfg.n_envs, cfg.seed)
        model = build_model(cfg, env)
        model.learn(cfg.n_timesteps)
        env.close()
        return _params(model)

    a, b, c = run(11), run(11), run(12)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_shielded_env_pickles_and_trains_in_subprocesses(tmp_path: Path) -> None:
    env = make_env(intervention_penalty=0.1)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    a = np.full(4, 0.3, dtype=np.float32)
    assert np.array_equal(env.step(a)[0], clone.step(a)[0])
    cfg = tiny_config(tmp_path, vec_env="subproc", n_timesteps=128)
    venv = make_vec(cfg, cfg.n_envs, cfg.seed)
    assert type(venv).__name__ == "SubprocVecEnv"
    model = build_model(cfg, venv)
    cb = SafetyMetricsCallback()
    model.learn(cfg.n_timesteps, callback=cb)
    venv.close()
    assert model.num_timesteps == 128
    assert cb.totals["steps"] == 128 * 10  # no episode ended in 64 steps of 20 s episodes


# ------------------------------------------------------------------ the learning signal
def _collision_course(**settings: object) -> object:
    """The ferry starts at 1.5 m/s heading for an obstacle 9 m ahead: the shield must act."""
    sc = benchmark_scenario(
        obstacles=(Circle(7.5, -12.99, 4.0),), start=StartState(nu=(1.5, 0.0, 0.0)), duration=5.0
    )
    return make_env(scenario=sc, **settings)


class _Recorder(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.raw: list[np.ndarray] = []
        self.nominal: list[np.ndarray] = []
        self.applied: list[np.ndarray] = []
        self.intervened: list[np.ndarray] = []
        self.buffer: np.ndarray | None = None

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        self.raw.append(np.array(self.locals["actions"]))
        self.nominal.append(np.array([i["shield"]["nominal_action"] for i in infos]))
        self.applied.append(np.array([i["shield"]["applied_action"] for i in infos]))
        self.intervened.append(np.array([i["shield"]["intervened"] for i in infos]))
        return True

    def _on_rollout_end(self) -> None:
        self.buffer = self.model.rollout_buffer.actions.copy()


def test_rollout_buffer_holds_proposed_actions(tmp_path: Path) -> None:
    """SB3 learns from the action the policy proposed, not the one the shield applied."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(lambda: _collision_course(action_repeat=1), n_envs=1, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=200, batch_size=100, n_epochs=1, seed=0,
                device="cpu", policy_kwargs={"net_arch": [8]})  # fmt: skip
    rec, safety = _Recorder(), SafetyMetricsCallback()
    model.learn(200, callback=[rec, safety])
    buf = rec.buffer[:, 0, :]
    raw = np.concatenate(rec.raw)
    nominal, applied = np.concatenate(rec.nominal), np.concatenate(rec.applied)
    hit = np.concatenate(rec.intervened)
    assert hit.sum() >= 20, "the shield should intervene on the collision course"
    np.testing.assert_array_equal(buf, raw.astype(np.float32))  # the proposal, unclipped
    np.testing.assert_allclose(np.clip(buf, -1, 1), nominal, atol=1e-6)
    gap = np.abs(applied - nominal).max(axis=1)
    assert np.all(gap[hit] > 1e-6) and np.all(gap[~hit] == 0.0)
    assert np.abs(buf[hit] - applied[hit]).max() > 0.1  # the applied action is not stored
    assert safety.totals["interventions"] == hit.sum()
    assert safety.totals["collisions"] == 0.0


def test_intervention_penalty_exactly_when_intervened() -> None:
    lam = 2.0
    plain = _collision_course(action_repeat=1)
    pen = _collision_course(action_repeat=1, intervention_penalty=lam)
    assert isinstance(pen.unwrapped, type(plain.unwrapped))
    plain.reset(seed=0)
    pen.reset(seed=0)
    rng = np.random.default_rng(0)
    n_hit = 0
    total = 0.0
    for _ in range(300):
        a = rng.uniform(-1.2, 1.2, 4).astype(np.float32)
        _, r0, *_, i0 = plain.step(a)
        _, r1, *_, i1 = pen.step(a)
        rep = i1["shield"]
        expected = lam * action_gap(rep["applied_action"], rep["nominal_action"])
        if rep["intervened"]:
            n_hit += 1
            assert i1["intervention_penalty"] == pytest.approx(expected) and expected > 0.0
        else:
            assert i1["intervention_penalty"] == 0.0
        # with the 1 / action_repeat = 1 scale the reward drops by exactly the penalty
        assert r0 - r1 == pytest.approx(i1["intervention_penalty"], abs=1e-12)
        total += i1["intervention_penalty"]
        assert i1["safety"]["penalty"] == pytest.approx(total) and i0["safety"]["penalty"] == 0.0
    assert n_hit >= 20
    assert pen.get_wrapper_attr("intervention_penalty") == lam
    # the azimuth components are compared on the circle: +-1 is the same angle (pi)
    assert action_gap([0, 0, 1, 0], [0, 0, -1, 0]) == 0.0
    assert action_gap([1, -1, 0, 0], [-1, 1, 0, 0]) == 0.5
    assert action_gap([0, 0, 0.5, 0], [0, 0, -0.5, 0]) == pytest.approx(1 / 16)


def test_tracking_bonus_is_training_only_and_linear() -> None:
    env = make_env(tracking_bonus=0.5, tracking_scale=20.0, reward_scale=1.0)
    ref = make_env(tracking_bonus=0.0, reward_scale=1.0)
    assert isinstance(env, TrackingBonus)
    assert not isinstance(make_env(tracking_bonus=0.5, training=False), TrackingBonus)
    start = {"start": StartState(eta=(6.0, 8.0, -1.0472))}  # 10 m from p_d = (0, 0)
    env.reset(seed=0, options=start)
    ref.reset(seed=0, options=start)
    a = np.zeros(4, dtype=np.float32)
    _, r1, *_, info = env.step(a)
    _, r0, *_ = ref.step(a)
    base = env.unwrapped
    e = math.hypot(*(base.s[0:2] - base.eta_d[0, 0:2]))
    assert 9.0 < e < 11.0
    assert info["tracking_bonus"] == pytest.approx(0.5 * (1.0 - e / 20.0))
    assert r1 - r0 == pytest.approx(info["tracking_bonus"])
    far = make_env(tracking_bonus=0.5, tracking_scale=5.0)
    far.reset(seed=0, options=start)
    assert far.step(a)[4]["tracking_bonus"] == 0.0  # never negative beyond the scale
    with pytest.raises(ConfigError, match="tracking_scale must be positive"):
        EnvSettings(tracking_scale=0.0)


def test_action_penalty_is_training_only_outermost_and_quadratic() -> None:
    env = make_env(action_penalty=0.8, actions="force", reward_scale=1.0)
    ref = make_env(actions="force", reward_scale=1.0)
    assert isinstance(env, ActionPenalty)  # outermost: it sees the agent's own action
    evaluation = _wrappers(make_env(action_penalty=0.8, training=False))
    assert evaluation and not any(isinstance(w, ActionPenalty) for w in evaluation)
    env.reset(seed=0)
    ref.reset(seed=0)
    a = np.array([0.5, -1.0, 0.25], dtype=np.float32)
    _, r1, *_, info = env.step(a)
    _, r0, *_ = ref.step(a)
    expected = 0.8 * (0.25 + 1.0 + 0.0625) / 3.0
    assert info["action_penalty"] == pytest.approx(expected)
    assert r0 - r1 == pytest.approx(expected)
    _, _, *_, info = env.step(np.array([3.0, 0.0, 0.0], dtype=np.float32))
    assert info["action_penalty"] == pytest.approx(0.8 / 3.0)  # clipped to the box: <= weight
    _, _, *_, info = env.step(np.zeros(3, dtype=np.float32))
    assert info["action_penalty"] == 0.0
    with pytest.raises(ConfigError, match=r"action_penalty must be >= 0, got -0\.1"):
        EnvSettings(action_penalty=-0.1)
    with pytest.raises(ConfigError, match="action_penalty must be a finite number"):
        EnvSettings(action_penalty=float("nan"))


def test_shield_sits_inside_the_action_repeat() -> None:
    env = make_env(action_repeat=10)
    chain = []
    e = env
    while hasattr(e, "env"):
        chain.append(type(e).__name__)
        e = e.env
    assert chain.index("ActionRepeat") < chain.index("SafetyInfo") < chain.index("Shield")
    assert Shield in [type(w) for w in _wrappers(env)]


def _wrappers(env: object) -> list[object]:
    out = []
    while hasattr(env, "env"):
        out.append(env)
        env = env.env  # type: ignore[attr-defined]
    return out


# ------------------------------------------------------------------ the shipped agent
def test_shipped_agent_finishes_the_paper_scenario_safely() -> None:
    model, meta = load_agent(SHIPPED)
    assert SHIPPED.stat().st_size < 5 * 2**20
    assert meta["robust"] == "full+lag" and meta["command"].startswith("python -m train")
    assert meta["training_safety"]["collisions"] == 0.0
    assert meta["env_settings"]["actions"] == "residual"
    env = make_agent_env(meta)  # benchmark scenario, 420 s, shield "full+lag"
    sc = env.unwrapped.scenario
    assert sc.duration == 420.0 and sc.U_c == 1.0
    res = run_episode(model, env)
    assert res["collisions"] == 0.0 and res["min_d"] > 0.0
    assert res["t"] == pytest.approx(420.0) and res["termination"] == "time_limit"
    assert res["cross_track_mean"] < 10.0  # follows the path (6.9 m when shipped)
    assert res["pos_err_mean"] < 15.0  # and the moving reference point (8.5 m when shipped)
    json.dumps(res)


def test_action_repeat_substep_protocol_keeps_the_episode_statistics():
    """ActionRepeat(SafetyInfo) materialises info["safety"] once per agent step (the substep
    protocol); it equals the per-physics-step SafetyInfo's after the same substeps, also at
    an episode end inside an agent step, and the discarded substeps carry no "safety"."""
    k = 7  # 5 s = 500 physics steps: the episode ends inside an agent step
    rep = _collision_course(action_repeat=k, intervention_penalty=0.5)
    ref = _collision_course(action_repeat=1, intervention_penalty=0.5)
    assert type(rep.env.env).__name__ == "SafetyInfo" and hasattr(type(ref), "substep")
    _, i_rep = rep.reset(seed=0)
    _, i_ref = ref.reset(seed=0)
    assert i_rep["safety"] == i_ref["safety"]
    rng = np.random.default_rng(1)
    done, n_agent = False, 0
    while not done:
        a = rng.uniform(-1.2, 1.2, 4).astype(np.float32)
        _, r_rep, te, tr, i_rep = rep.step(a)
        r_ref = 0.0
        for _ in range(k):
            _, r, te_ref, tr_ref, i_ref = ref.step(a)
            r_ref += r
            if te_ref or tr_ref:
                break
        assert (te, tr) == (te_ref, tr_ref)
        assert r_rep == pytest.approx(r_ref / k, abs=1e-12)
        assert i_rep["safety"] == i_ref["safety"]
        assert i_rep["substeps"] == i_ref["safety"]["steps"] - n_agent * k
        assert i_rep["intervention_penalty"] == i_ref["intervention_penalty"]
        n_agent += 1
        done = te or tr
    assert i_rep["safety"]["interventions"] > 0 and i_rep["safety"]["steps"] == 500
    # the protocol's discarded substeps: no "safety"; the final one and step(): a fresh dict
    inner = rep.env.env
    inner.reset(seed=0)
    *_, i0 = inner.substep(np.zeros(4), False)
    *_, i1 = inner.substep(np.zeros(4), True)
    *_, i2 = inner.step(np.zeros(4))
    assert "safety" not in i0 and i1["safety"]["steps"] == 2 and i2["safety"]["steps"] == 3
    assert i1["safety"]["steps"] == 2  # not changed by the later step


def test_agent_step_infos_deepcopy_independently():
    """DummyVecEnv deep-copies every agent step's infos: the fast deepcopies of the shield
    report and the safety statistics give equal, independent copies."""
    import copy

    env = _collision_course(action_repeat=5)
    env.reset(seed=0)
    for _ in range(20):
        *_, info = env.step(np.array([1.0, 1.0, 0.0, 0.0], dtype=np.float32))
    dup = copy.deepcopy([info])[0]
    assert set(dup) == set(info) and type(dup["safety"]) is type(info["safety"])
    assert isinstance(dup["shield"], dict) and isinstance(dup["safety"], dict)
    assert dup["safety"] == info["safety"] and dup["safety"] is not info["safety"]
    for key, v in info["shield"].items():
        if isinstance(v, np.ndarray):
            assert np.array_equal(dup["shield"][key], v) and dup["shield"][key] is not v
        else:
            assert dup["shield"][key] == v
    assert dup["shield"]["counters"] is not info["shield"]["counters"]
    assert pickle.loads(pickle.dumps(info))["shield"]["counters"] == info["shield"]["counters"]


def test_step_limit_follows_the_scenario_duration() -> None:
    """A 440 s scenario runs past the default 420 s (42,000 steps at 0.01 s): the stack has
    no TimeLimit, the env itself truncates at the duration, reason "time_limit" (the
    reference reaches the end of the 450 m path only at about 457 s)."""
    settings = EnvSettings(action_repeat=50, robust=None)
    env = make_env(settings, scenario=benchmark_scenario(duration=440.0))
    assert "TimeLimit" not in str(env) and env.spec.max_episode_steps is None
    env.reset(seed=0)
    steps, truncated, terminated, info = 0, False, False, {}
    while not (truncated or terminated):
        _, _, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
        steps += 1
    assert truncated and not terminated
    assert info["termination"] == "time_limit"
    assert env.unwrapped.t == pytest.approx(440.0)


def test_env_settings_take_the_thrust_lag_barrier() -> None:
    """robust "full+lag" trains under the thrust-lag barrier (k_tau = K_TAU); unknown names
    are refused when the settings are made."""
    from safety_filter.thrust_lag import K_TAU

    env = make_env(EnvSettings(robust="full+lag"))
    sh = env
    while not isinstance(sh, Shield):
        sh = sh.env
    assert sh.filter.cbf.k_tau == K_TAU and type(sh.filter.robust).__name__ == "FullMismatchBound"
    with pytest.raises(ConfigError, match="robust"):
        EnvSettings(robust="full+fast")


def test_force_action_settings() -> None:
    """env_wrapper.actions: "force" trains on normalised body forces (ForceActions outermost,
    3 actions), "residual" on a residual force over the tracking law sampled at the decision
    period (ResidualActions); anything else is refused when the settings are made."""
    from asv_gym.allocation import ForceActions
    from asv_gym.residual import ResidualActions

    env = make_env(EnvSettings(actions="force"))
    assert isinstance(env, ForceActions) and env.action_space.shape == (3,)
    assert not isinstance(env, ResidualActions)
    env = make_env(EnvSettings(actions="residual", action_repeat=5))
    assert isinstance(env, ResidualActions) and env.action_space.shape == (3,)
    assert env.law.T == pytest.approx(0.05)
    assert make_env(EnvSettings()).action_space.shape == (4,)
    with pytest.raises(ConfigError, match="actions"):
        EnvSettings(actions="tau")


def test_training_obstacle_count() -> None:
    """env_wrapper.obstacles: n copies of the scenario's obstacle, each placed by the
    randomisation (distinct places) in training episodes; evaluation keeps the scenario's one."""
    rand = {"obstacle_s": [60.0, 380.0], "obstacle_offset": [-10.0, 10.0]}
    env = make_env(EnvSettings(obstacles=3, randomization=rand))
    env.reset(seed=1)
    rows = env.unwrapped.obstacles
    assert rows.shape == (3, 3) and len({tuple(r) for r in rows}) == 3
    assert make_env(EnvSettings(obstacles=3), training=False).unwrapped.obstacles.shape == (1, 3)
    for bad in (0, 1.5, True):
        with pytest.raises(ConfigError, match="obstacles"):
            EnvSettings(obstacles=bad)


# ------------------------------------------------------------------ the held-out suite
def _documented_seeds() -> tuple[set[int], set[int]]:
    """(training seeds, benchmark suite seeds) that the docs' commands, the trainer's default
    and the shipped agent's record use."""
    import re

    text = "\n".join(
        p.read_text(encoding="utf-8")
        for p in (ROOT / "README.md", ROOT / "train" / "README.md", *ROOT.glob("docs/*.md"))
    )
    train_seeds = {int(build_parser().parse_args([]).seed), int(load_metadata(SHIPPED)["seed"])}
    bench_seeds = {0}  # benchmark.py's default --seed
    for line in text.splitlines():
        if "benchmark" in line and "--seed" in line:
            bench_seeds |= {int(s) for s in re.findall(r"--seed (\d+)", line)}
        elif "python -m train" in line:
            train_seeds |= {int(s) for s in re.findall(r"--seed (\d+)", line)}
            for group in re.findall(r"--seeds((?: \d+)+)", line):
                train_seeds |= {int(s) for s in group.split()}
    return train_seeds, bench_seeds


def test_heldout_seeds_are_in_no_training_config() -> None:
    from benchmarks.suite import HELDOUT, HELDOUT_SEED

    train_seeds, bench_seeds = _documented_seeds()
    assert {0, 1, 2} <= train_seeds and {0, 1} <= bench_seeds  # the parse found the docs' seeds
    assert HELDOUT.seed == HELDOUT_SEED
    assert HELDOUT_SEED not in bench_seeds  # not the suites the agent was selected on
    for yml in sorted((ROOT / "train" / "hyperparams").glob("*.yml")):
        for seed in sorted(train_seeds):
            cfg = args("--hyperparams-file", str(yml), "--seed", str(seed))
            env_seeds = cfg.env_seeds()  # training envs and the evaluation env
            assert len(env_seeds) == cfg.n_envs + 1 and env_seeds[0] == seed
            assert HELDOUT_SEED not in env_seeds, (yml.name, seed)


def test_trainer_refuses_the_heldout_seed() -> None:
    from benchmarks.suite import HELDOUT_SEED
    from train.config import EVAL_SEED_OFFSET

    n_envs = args().n_envs
    for seed in (HELDOUT_SEED, HELDOUT_SEED - (n_envs - 1), HELDOUT_SEED - EVAL_SEED_OFFSET):
        with pytest.raises(
            ConfigError, match=rf"seed {seed} would seed an env with {HELDOUT_SEED}"
        ):
            args("--seed", str(seed))
    args("--seed", str(HELDOUT_SEED - n_envs))  # the envs just below it: allowed
