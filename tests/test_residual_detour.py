"""Residual actions on the detour base law (``ResidualActions(..., detour=True)``,
``EnvSettings.residual_base = "detour"``): a = 0 is the detour law's command; short
training runs train, save, load and predict, deterministic under a seed."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from asv_gym.allocation import ForceActions
from asv_gym.detour import Detour, DetourParams
from asv_gym.env import ASVFerryEnv
from asv_gym.errors import ConfigError as GymConfigError
from asv_gym.obstacles import Circle
from asv_gym.residual import ResidualActions, ResidualPolicy, TrackingLaw
from asv_gym.scenario import benchmark_scenario
from asv_gym.wrappers import ActionRepeat
from train.agent import load_agent, make_agent_env
from train.cli import main
from train.envs import EnvSettings, make_env
from train.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
DETOUR_YML = ROOT / "train" / "hyperparams" / "ppo_detour.yml"

#: A tiny but complete run: 2 envs x 64 steps a rollout, 20 s episodes.
TINY = [
    "n_envs=2", "n_steps=64", "batch_size=64", "n_epochs=2",
    "policy_kwargs.net_arch=[16,16]", "env_wrapper.episode_seconds=20",
]  # fmt: skip


def _blocked_env(detour: bool | DetourParams = True) -> ResidualActions:
    """The benchmark path with one obstacle dead on it 40 m ahead, a weak current."""
    base = benchmark_scenario()
    c = base.path.point(40.0)
    sc = base.replace(obstacles=(Circle(float(c[0]), float(c[1]), 13.0),), U_c=0.3)
    return ResidualActions(ActionRepeat(ASVFerryEnv(scenario=sc), 10), detour=detour)


@pytest.mark.parametrize("params", [None, DetourParams(mode="level", upstream=6.0)])
def test_zero_residual_is_the_detour_law(params: DetourParams | None) -> None:
    """With a = 0 the thruster action is the allocation of the PID law's saturated force
    for the reference of asv_gym.detour.Detour (the one DetourPolicy passes on; the level
    reference with the law's integral action as the current's force), step by step along
    the trajectory; the detour is active on the way and changes the command."""
    env = _blocked_env(True if params is None else params)
    env.reset(seed=0)
    b = env.unwrapped
    law, detour = TrackingLaw(b.vessel, None, 0.1), Detour(params)
    pid = TrackingLaw(b.vessel, None, 0.1)  # the plain law, for the difference
    alloc = ForceActions(env.env)
    zero = np.zeros(3, dtype=np.float32)
    differs = 0
    for _ in range(400):
        s, eta_d = b.s.copy(), b.eta_d.copy()
        push = np.clip(law.K_i * law.z, -law.tau_i_max, law.tau_i_max)[0:2]
        ref = detour(s, eta_d, b.obstacles, push)
        tau_0 = np.clip(law(s, ref), -env.tau_max, env.tau_max)
        want = alloc.action(tau_0 / env.tau_max)
        got = env.action(zero)
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-6)
        plain = alloc.action(np.clip(pid(s, eta_d), -env.tau_max, env.tau_max) / env.tau_max)
        differs += not np.allclose(plain, got, atol=1e-3)
        env.env.step(got)
    assert detour.active_steps > 50 and differs > 50
    np.testing.assert_array_equal(env.law.z, law.z)
    assert env._residual.detour.active_steps == detour.active_steps


def test_detour_base_goes_round_where_the_pid_base_stops() -> None:
    """a = 0 under the "full+lag" shield with an obstacle dead on the path: the PID base
    stops in front of it (the deadlock), the detour base passes it without a collision."""
    base = benchmark_scenario()
    c = base.path.point(60.0)
    sc = base.replace(obstacles=(Circle(float(c[0]), float(c[1]), 13.0),), duration=120.0,
                      U_c=0.3)  # fmt: skip
    progress = {}
    for kind in ("pid", "detour"):
        settings = EnvSettings(robust="full+lag", actions="residual", residual_base=kind)
        env = make_env(settings, scenario=sc, training=False)
        env.reset(seed=0)
        zero = np.zeros(3, dtype=np.float32)
        for _ in range(1200):
            _, _, term, trunc, info = env.step(zero)
            assert info["cost"] == 0
            if term or trunc:
                break
        progress[kind] = base.path.project(env.unwrapped.s[0:2])
    assert progress["pid"] < 60.0 < 100.0 < progress["detour"]


def test_residual_policy_with_detour_maps_as_residual_actions() -> None:
    """The benchmark's adapter with detour=True gives ResidualActions' action."""

    class Fixed:
        a = np.zeros(3, dtype=np.float32)

        def predict(self, obs, state=None, episode_start=None, deterministic=False):
            return self.a, state

    env = _blocked_env()
    env.reset(seed=0)
    fixed = Fixed()
    policy = ResidualPolicy(fixed, env, T=0.1, detour=True)
    rng = np.random.default_rng(3)
    for _ in range(300):
        fixed.a = rng.uniform(-0.1, 0.1, 3).astype(np.float32)
        got, _ = policy.predict(None)
        want = env.action(fixed.a)
        np.testing.assert_array_equal(got, want)
        env.env.step(want)
    assert policy._residual.detour.active_steps == env._residual.detour.active_steps > 0


def test_bad_residual_base_and_detour_raise() -> None:
    with pytest.raises(ConfigError, match="residual_base must be one of"):
        EnvSettings(actions="residual", residual_base="carrot")
    with pytest.raises(GymConfigError, match="detour must be true, false or DetourParams"):
        ResidualActions(ASVFerryEnv(), detour="yes")  # type: ignore[arg-type]
    with pytest.raises(GymConfigError, match="params must be DetourParams"):
        Detour(params=3.0)  # type: ignore[arg-type]
    ResidualActions(ASVFerryEnv(), detour=DetourParams(margin=20.0))  # accepted


def _detour_of(env: object) -> Detour | None:
    """The detour of the ResidualActions layer in ``env``'s wrapper chain."""
    while not isinstance(env, ResidualActions):
        env = env.env  # type: ignore[attr-defined]
    return env._residual.detour


@pytest.mark.parametrize(
    ("detour", "match"),
    [
        ({"margn": 20.0}, r"unknown detour key\(s\) \['margn'\]"),
        ({"margin": -1.0}, "detour margin, preview, release, guard and upstream must be >= 0"),
        ({"margin": "20"}, "detour margin must be a finite number, got '20'"),
        ({"carrot": 10**400}, "detour carrot must be a finite number"),
        ({"mode": "zigzag"}, "detour mode must be one of"),
        ({"lead": 0.1, "lead_deg": 5.0}, "lead .* or lead_deg"),
        ({"lead_deg": "x"}, "detour lead_deg must be a finite number"),
        ([("margin", 20.0)], "detour must be a mapping"),
    ],
)
def test_bad_detour_geometry_is_refused(detour: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        EnvSettings(actions="residual", residual_base="detour", detour=detour)


def test_detour_geometry_needs_the_detour_base() -> None:
    with pytest.raises(ConfigError, match="needs residual_base 'detour'"):
        EnvSettings(actions="residual", detour={"margin": 20.0})


def test_the_detour_geometry_reaches_the_base_law() -> None:
    """EnvSettings.detour builds the base law's DetourParams (lead_deg in deg); None is the
    default geometry, unchanged."""
    base = EnvSettings(actions="residual", residual_base="detour")
    assert base.detour is None and base.detour_params == DetourParams()
    assert _detour_of(make_env(base, training=False)).params == DetourParams()
    assert EnvSettings(actions="residual").detour_params is None
    geo = base.replace(detour={"margin": 20.0, "carrot": 4.0, "lead_deg": 10.0})
    want = DetourParams(margin=20.0, carrot=4.0, lead=np.radians(10.0))
    assert geo.detour_params == want
    assert _detour_of(make_env(geo, training=False)).params == want
    level = base.replace(detour={"mode": "level", "margin": 12.0})
    assert _detour_of(make_env(level)).params == DetourParams(mode="level", margin=12.0)


def test_detour_run_trains_saves_loads_predicts(tmp_path: Path) -> None:
    """A run with a detour geometry records it in the agent's metadata; the training stack
    and the benchmark's rig rebuilt from the record use it."""
    from benchmarks.agent import ppo_rig

    save = tmp_path / "agent.zip"
    argv = [
        "--hyperparams-file", str(DETOUR_YML), "--hyperparams", *TINY,
        "env_wrapper.detour={mode: level, margin: 12.5, slope: 0.6}", "--n-timesteps", "128",
        "--log-dir", str(tmp_path / "log"), "--save-path", str(save), "--eval-freq", "0",
        "--checkpoint-freq", "0", "--no-progress-bar", "--seed", "3",
    ]  # fmt: skip
    assert main(argv) == 0
    model, meta = load_agent(save)
    assert meta["env_settings"]["residual_base"] == "detour"
    assert meta["env_settings"]["detour"] == {"mode": "level", "margin": 12.5, "slope": 0.6}
    want = DetourParams(mode="level", margin=12.5, slope=0.6)
    env = make_agent_env(meta)
    assert _detour_of(env).params == want
    rig = ppo_rig(save, benchmark_scenario(), "full+lag")
    assert rig.policy._residual.detour.params == want
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (3,) and np.all(np.abs(action) <= 1.0)
    env.step(action)


def test_detour_run_is_deterministic_under_a_seed(tiny_training_weights: Callable) -> None:
    def run(seed: int) -> list[np.ndarray]:
        return tiny_training_weights(DETOUR_YML, TINY, seed)

    a, b, c = run(5), run(5), run(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_saved_detour_agent_runs_on_its_detour_base() -> None:
    """agents/ppo_residual_detour_full_lag: its record rebuilds the detour base law, in the
    training stack and in the benchmark's rig, and it predicts in range."""
    from benchmarks.agent import ppo_rig

    path = ROOT / "agents" / "ppo_residual_detour_full_lag.zip"
    model, meta = load_agent(path)
    assert meta["env_settings"]["residual_base"] == "detour" and meta["robust"] == "full+lag"
    rig = ppo_rig(path, benchmark_scenario(), "full+lag")
    assert isinstance(rig.policy, ResidualPolicy) and rig.policy._residual.detour is not None
    assert "detour" not in meta["env_settings"]  # recorded before the field: the default
    assert rig.policy._residual.detour.params == DetourParams()
    obs, _ = rig.env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (3,) and np.all(np.abs(action) <= 1.0)
