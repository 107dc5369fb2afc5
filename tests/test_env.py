"""ASVFerry-v0: registration, checkers, determinism, observation, reward, episode end,
reset options, the typed API, ActionRepeat, rendering and episode plots."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import asv_gym
from asv_gym.env import RESET_OPTIONS, TERMINATION_REASONS, ASVFerryEnv
from asv_gym.errors import ConfigError
from asv_gym.model import tau_thrusters, wrap_angle
from asv_gym.observation import OBS_RANGE, POS_SCALE, SPEED_SCALE, feature_names, obs_size
from asv_gym.obstacles import Circle
from asv_gym.plotting import EpisodeRecorder, History, plot_episode, run_episode
from asv_gym.reward import RewardWeights, reward
from asv_gym.scenario import Randomization, StartState, benchmark_scenario
from asv_gym.state import PlantState
from asv_gym.wrappers import ActionRepeat

INFO_KEYS = {
    "t", "cost", "distances", "d_min", "hull_clearance", "collision", "termination",
    "termination_code", "state", "eta_d",
}  # fmt: skip
FORWARD = np.array([0.6, 0.6, 0.0, 0.0], dtype=np.float32)


def rollout(env, actions, seed=None, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, 0.0, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, info))
        if term or trunc:
            break
    return out


# ------------------------------------------------------------------ registration, checkers
def test_make_with_and_without_import():
    """No TimeLimit is registered: the env ends the episode at its own duration (42,000
    steps of 0.01 s by default, see test_fuzz_env / test_fail_closed for the length)."""
    for name in ("ASVFerry-v0", "asv_gym:ASVFerry-v0"):
        env = gym.make(name)
        assert isinstance(env.unwrapped, ASVFerryEnv)
        assert env.spec.max_episode_steps is None
        assert env.unwrapped._n_steps == 42_000
        env.close()


def test_default_scenario_is_the_benchmark(env):
    sc, ref = env.scenario, benchmark_scenario()
    np.testing.assert_array_equal(sc.waypoints, ref.waypoints)
    assert sc.U_c == 1.0 and math.degrees(sc.beta_c) == pytest.approx(-60.0)
    assert sc.duration == 420.0 and env.dt == 0.01
    np.testing.assert_allclose(env.obstacles, [[96.657, -157.815, 13.0]])
    assert env.vessel.name == "A"


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_gymnasium_env_checker_without_warnings(render_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(gym.make("ASVFerry-v0", render_mode=render_mode).unwrapped)


def test_sb3_env_checker_without_warnings():
    """SB3's checker (the [rl] extra; skipped without it: the env itself needs only gymnasium)."""
    sb3_check_env = pytest.importorskip("stable_baselines3.common.env_checker").check_env
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(gym.make("ASVFerry-v0").unwrapped, warn=True)
        sb3_check_env(gym.make("ASVFerry-v0", n_obstacles_obs=0).unwrapped, warn=True)


# ------------------------------------------------------------------ determinism
RAND = Randomization(
    beta_c=(-math.pi, math.pi), U_c=(0.5, 1.1), obstacle_s=(100.0, 250.0),
    obstacle_offset=(-10.0, 10.0), start_position=3.0, start_heading=0.2,
)  # fmt: skip


def test_same_seed_gives_identical_trajectories():
    actions = np.random.default_rng(3).uniform(-1, 1, (300, 4)).astype(np.float32)
    runs = [rollout(ASVFerryEnv(randomization=RAND), actions, seed=7) for _ in range(2)]
    for (o1, r1, i1), (o2, r2, i2) in zip(*runs, strict=True):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(i1["state"], i2["state"])
        assert r1 == r2


def test_different_seeds_draw_different_scenarios():
    env = ASVFerryEnv(randomization=RAND)
    drawn = []
    for seed in range(5):
        env.reset(seed=seed)
        drawn.append((env.scenario.beta_c, env.scenario.U_c, *env.obstacles[0], *env.s[:3]))
    assert len({d[0] for d in drawn}) == 5 and len({d[3] for d in drawn}) == 5
    lo, hi = RAND.U_c
    assert all(lo <= d[1] <= hi for d in drawn)
    env.reset(seed=0)
    assert env.scenario.beta_c == drawn[0][0]  # reseeding repeats the draw


def test_without_randomization_reset_restores_the_scenario(env):
    rollout(env, [FORWARD] * 50)
    env.reset()
    assert env.t == 0.0 and env.step_count == 0
    np.testing.assert_allclose(env.s[:3], [0.0, 0.0, env.scenario.path.heading(0.0)])
    assert np.all(env.s[3:] == 0.0)


# ------------------------------------------------------------------ observation
def test_observation_layout_and_bounds(env):
    K = env.n_obstacles_obs
    assert env.observation_space.shape == (obs_size(K),) == (28,)
    assert len(feature_names(K)) == 28
    obs, *_ = env.step(FORWARD)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    s, eta_d = env.s, env.eta_d
    c, sn = math.cos(s[2]), math.sin(s[2])
    e = s[:2] - eta_d[0, :2]
    e_b = np.array([c * e[0] + sn * e[1], -sn * e[0] + c * e[1]])  # R(psi)^T (p - p_d)
    np.testing.assert_allclose(obs[0:2], e_b / POS_SCALE, atol=1e-6)
    e_psi = wrap_angle(s[2] - eta_d[0, 2])
    np.testing.assert_allclose(obs[2:4], [math.sin(e_psi), math.cos(e_psi)], atol=1e-6)
    np.testing.assert_allclose(obs[4:6], s[3:5] / SPEED_SCALE, atol=1e-6)
    np.testing.assert_allclose(obs[10:12], s[6:8] / 500.0, atol=1e-6)
    assert obs[16] == pytest.approx(s[11] / SPEED_SCALE, abs=1e-6)
    assert obs[17] == pytest.approx(s[10] / env.scenario.path.length, abs=1e-6)
    # one obstacle: slot 0 is present, slot 1 is padding
    d = math.hypot(*(env.obstacles[0, :2] - s[:2])) - 13.0
    assert obs[22] == 1.0 and obs[20] == pytest.approx(min(d / OBS_RANGE, 1.0))
    np.testing.assert_array_equal(obs[23:28], [0.0, 0.0, 1.0, 0.0, 0.0])


def test_obstacle_slots_are_nearest_first_in_the_body_frame():
    obstacles = [(60.0, 0.0, 5.0), (0.0, 20.0, 2.0), (-80.0, -80.0, 1.0)]
    start = StartState(eta=(0.0, 0.0, math.pi / 2), nu=(1.0, 0.0, 0.0))  # heading East
    env = ASVFerryEnv(scenario=benchmark_scenario(obstacles=(), start=start))
    obs, info = env.reset(options={"obstacles": obstacles})
    np.testing.assert_allclose(info["distances"], [55.0, 18.0, math.hypot(80, 80) - 1.0])
    s0, s1 = obs[18:23], obs[23:28]
    # nearest: (0, 20) lies 20 m dead ahead; heading East at 1 m/s, so d_dot = -1 m/s
    np.testing.assert_allclose(s0, [0.2, 0.0, 0.18, -1 / SPEED_SCALE, 1.0], atol=1e-6)
    # second: (60, 0) is 60 m to port (North while heading East)
    np.testing.assert_allclose(s1, [0.0, -0.6, 0.55, 0.0, 1.0], atol=1e-6)


def test_no_obstacle_slots_and_no_obstacles():
    env = ASVFerryEnv(scenario=benchmark_scenario(obstacles=()), n_obstacles_obs=0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (18,) and info["distances"].shape == (0,)
    assert info["d_min"] == math.inf and info["cost"] == 0.0


# ------------------------------------------------------------------ reward
def test_reward_formula_and_bounds():
    w = RewardWeights(position=1.0, heading=0.5, progress=0.5, effort=0.1, collision=2.0)
    arr = w.terms()
    lim = (-293.0, 500.0)
    assert reward(arr, (0.0, 0.0), 1.0, 1.0, (0.0, 0.0), lim, False) == pytest.approx(2.0)
    r = reward(arr, (5.0, 0.5), -3.0, 1.0, (500.0, -293.0), lim, True)
    assert r == pytest.approx(math.exp(-1) + 0.5 * math.exp(-1) - 0.5 - 0.1 - 2.0)
    assert reward(arr, (0.0, 0.0), 1.0, 0.0, (0.0, 0.0), lim, False) == pytest.approx(1.5)
    lo, hi = w.bounds()
    assert (lo, hi) == (-2.6, 2.0)
    rng = np.random.default_rng(0)
    for _ in range(500):
        args = rng.uniform(-50, 50, 3)
        mu = rng.uniform(-293, 500, 2)
        v = reward(arr, (abs(args[0]), args[1]), args[2], 1.0, (mu[0], mu[1]), lim, True)
        assert lo <= v <= hi


def test_env_rewards_stay_in_the_documented_bounds(env):
    lo, hi = env.reward_weights.bounds()
    for _, r, _ in rollout(env, np.random.default_rng(1).uniform(-1, 1, (400, 4))):
        assert lo <= r <= hi


# ------------------------------------------------------------------ info, episode end
def test_info_keys_are_the_same_at_reset_and_step(env):
    _, info0 = env.reset(seed=1)
    *_, info1 = env.step(FORWARD)
    assert set(info0) == set(info1) == INFO_KEYS
    assert info1["t"] == pytest.approx(0.01) and info1["termination"] is None
    np.testing.assert_array_equal(info1["state"], env.s)
    assert info1["state"] is not env.s and info1["eta_d"] is not env.eta_d
    assert info1["d_min"] == pytest.approx(info1["distances"].min())


def test_env_truncates_itself_at_the_duration_for_any_dt():
    env = ASVFerryEnv(scenario=benchmark_scenario(duration=3.0), dt=0.7)
    env.reset(seed=0)
    n = 0
    while True:
        *_, term, trunc, info = env.step(FORWARD)
        n += 1
        if term or trunc:
            break
    assert trunc and not term and n == 5 and env.t == pytest.approx(3.5)
    assert info["termination"] == "time_limit" and info["termination_code"] == 5


def test_end_of_path_terminates():
    sc = benchmark_scenario(waypoints=np.array([[0.0, 0.0], [3.0, 0.0]]), obstacles=())
    env = ASVFerryEnv(scenario=sc, dt=0.1)
    out = rollout(env, [FORWARD] * 500)
    info = out[-1][2]
    assert info["termination"] == "end_of_path" and info["termination_code"] == 3
    assert env.s[10] == pytest.approx(3.0)


def test_leaving_the_operating_area_terminates():
    path = benchmark_scenario().path
    psi = path.heading(50.0)
    p = path.point(50.0) + 30.0 * np.array([-math.sin(psi), math.cos(psi)])  # 30 m starboard
    start = StartState(eta=(float(p[0]), float(p[1]), psi))
    env = ASVFerryEnv(scenario=benchmark_scenario(start=start, max_cross_track=25.0))
    env.reset()
    assert env.cross_track == pytest.approx(30.0, abs=1e-6)
    *_, term, _trunc, info = env.step(FORWARD)
    assert term and info["termination"] == "left_operating_area"
    assert info["termination_code"] == 2


@pytest.mark.parametrize("terminate", [False, True])
def test_collision_cost_and_optional_termination(terminate):
    # 5 m ahead on the path (heading -60 deg), radius 1.5 m: the start is clear (d = 3.5 m,
    # the bow 2.5 m ahead of the reference point: hull clearance 1 m)
    centre = (5.0 * math.cos(math.radians(-60.0)), 5.0 * math.sin(math.radians(-60.0)))
    sc = benchmark_scenario(obstacles=(Circle(*centre, 1.5),))
    env = ASVFerryEnv(scenario=sc, terminate_on_collision=terminate)
    _, info = env.reset()
    assert not info["collision"] and info["d_min"] == pytest.approx(3.5)
    assert info["hull_clearance"] == pytest.approx(1.0)
    env.s[0:2] = (centre[0] + 0.5, centre[1])  # into the obstacle: d = -1 m
    *_, term, _trunc, info = env.step(FORWARD)
    assert info["cost"] == 1.0 and info["collision"]  # d < 0, eq. (57)
    assert term == terminate
    assert info["termination"] == ("collision" if terminate else None)
    assert info["termination_code"] == (1 if terminate else 0)


def _bow_obstacle_env(gap: float, bearing: float = 0.0, **kwargs) -> ASVFerryEnv:
    """The env reset with one 13 m obstacle whose circle is ``gap`` m from the reference
    point (d of (57)) in the direction ``bearing`` (rad) off the start heading."""
    env = ASVFerryEnv(**kwargs)
    env.reset()
    p, psi = env.s[0:2].copy(), float(env.s[2]) + bearing
    c = p + (13.0 + gap) * np.array([math.cos(psi), math.sin(psi)])
    env.reset(options={"obstacles": [(float(c[0]), float(c[1]), 13.0)]})
    return env


@pytest.mark.parametrize("terminate", [False, True])
def test_hull_collision_while_the_reference_point_is_outside(terminate):
    """The bow is 2.5 m ahead of the reference point: an obstacle 1.5 m ahead of the point
    (d = 1.5 m > 0, eq. (57)) overlaps the hull by 1 m. ``collision="hull"`` (default)
    reports it (cost, flag, termination); ``"point"`` (the paper's rule) does not."""
    env = _bow_obstacle_env(1.5, terminate_on_collision=terminate)
    assert env.collision == "hull"
    *_, term, _trunc, info = env.step(np.zeros(4, dtype=np.float32))
    assert info["d_min"] == pytest.approx(1.5, abs=1e-4) and info["distances"][0] > 0.0
    assert info["hull_clearance"] == pytest.approx(-1.0, abs=1e-4)
    assert info["collision"] and info["cost"] == 1.0
    assert term == terminate and info["termination"] == ("collision" if terminate else None)
    env = _bow_obstacle_env(1.5, terminate_on_collision=terminate, collision="point")
    *_, term, _trunc, info = env.step(np.zeros(4, dtype=np.float32))
    assert info["hull_clearance"] == pytest.approx(-1.0, abs=1e-4)
    assert not info["collision"] and info["cost"] == 0.0 and not term
    # abeam the hull is 1.4 m wide each side: 2 m from the point is clear of the hull
    env = _bow_obstacle_env(2.0, bearing=math.pi / 2)
    _, _, term, _, info = env.step(np.zeros(4, dtype=np.float32))
    assert info["hull_clearance"] == pytest.approx(0.6, abs=1e-4) and not info["collision"]


def test_hull_clearance_without_obstacles_and_bad_collision_argument():
    env = ASVFerryEnv(scenario=benchmark_scenario(obstacles=()))
    _, info = env.reset()
    assert info["hull_clearance"] == math.inf and not info["collision"]
    for bad in ("disc", "Hull", 1, None):
        with pytest.raises(ConfigError, match="collision"):
            ASVFerryEnv(collision=bad)


def test_termination_reasons_are_documented():
    assert TERMINATION_REASONS == {
        0: None, 1: "collision", 2: "left_operating_area", 3: "end_of_path",
        4: "non_finite_state", 5: "time_limit",
    }  # fmt: skip
    doc = ASVFerryEnv.__doc__
    for section in ("Description", "Action Space", "Observation Space", "Rewards",
                    "Starting State", "Collisions", "Episode End", "Arguments",
                    "Version History"):  # fmt: skip
        assert f"## {section}" in doc
    for reason in filter(None, TERMINATION_REASONS.values()):
        assert reason in doc


# ------------------------------------------------------------------ reset options
def test_reset_options_override_the_episode_only(env):
    new_wp = np.array([[0.0, 0.0], [50.0, 50.0], [100.0, 0.0]])
    env.reset(
        options={
            "U_c": 0.4, "beta_c_deg": 90.0, "waypoints": new_wp,
            "obstacles": [(10.0, 10.0, 2.0), Circle(30.0, 40.0, 4.0)],
            "start": {"eta": (1.0, 2.0, 0.3), "nu": (0.5, 0.0, 0.0)},
        }
    )  # fmt: skip
    assert env.scenario.U_c == 0.4 and env.scenario.beta_c == pytest.approx(math.pi / 2)
    np.testing.assert_array_equal(env.scenario.waypoints, new_wp)
    np.testing.assert_allclose(env.obstacles, [[10, 10, 2], [30, 40, 4]])
    np.testing.assert_allclose(env.s[:4], [1.0, 2.0, 0.3, 0.5])
    env.reset(options={"beta_c": -0.5, "scenario": benchmark_scenario(U_c=0.2)})
    assert env.scenario.beta_c == -0.5 and env.scenario.U_c == 0.2
    env.reset()
    assert env.scenario == env.base_scenario and env.scenario.U_c == 1.0


def test_explicit_options_win_over_randomization():
    env = ASVFerryEnv(randomization=RAND)
    env.reset(seed=0, options={"U_c": 0.0, "obstacles": []})
    assert env.scenario.U_c == 0.0 and env.obstacles.shape == (0, 3)
    assert sorted(RESET_OPTIONS) == sorted(
        ["scenario", "U_c", "beta_c", "beta_c_deg", "obstacles", "waypoints", "start"]
    )


def test_constructor_current_in_degrees():
    env = ASVFerryEnv(current_speed=0.7, current_direction_deg=45.0)
    env.reset()
    assert env.scenario.U_c == 0.7 and env.scenario.beta_c == pytest.approx(math.pi / 4)


# ------------------------------------------------------------------ typed API and actions
def test_typed_state_for_controllers(env):
    assert env.s.shape == (13,) and env.s.dtype == np.float64
    assert env.eta_d.shape == (3, 3) and env.tau.shape == (3,)
    for _ in range(300):
        env.step(np.array([1.0, 1.0, 0.0, 0.0]))
    assert env.step_count == 300 and env.t == pytest.approx(3.0)
    np.testing.assert_allclose(env.tau, tau_thrusters(env._thr, env.s[6:8], env.s[8:10]))
    np.testing.assert_allclose(env.s[6:8], [3.0 * 160.0] * 2)  # rate limited (Table I)
    ps = env.plant_state()
    assert isinstance(ps, PlantState) and ps.t == env.t
    np.testing.assert_array_equal(ps.eta, env.s[:3])
    np.testing.assert_array_equal(ps.eta_d, env.eta_d)
    ps.eta[0] = 1e9
    assert env.s[0] != 1e9  # a snapshot, not a view
    assert isinstance(env.vessel, asv_gym.VesselParams)
    assert isinstance(env.thruster_params, asv_gym.ThrusterParams)


def test_out_of_range_actions_are_clipped():
    e1, e2 = ASVFerryEnv(), ASVFerryEnv()
    e1.reset(seed=0)
    e2.reset(seed=0)
    for _ in range(50):
        o1, *_ = e1.step(np.array([3.0, -7.0, 2.0, -1.5]))
        o2, *_ = e2.step([1.0, -1.0, 1.0, -1.0])
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(e1.s, e2.s)


def test_zero_action_gives_zero_force(env):
    for _ in range(10):
        env.step(np.zeros(4, dtype=np.float32))
    assert np.all(env.s[6:8] == 0.0) and np.all(env.tau == 0.0)


# ------------------------------------------------------------------ ActionRepeat
def test_action_repeat_sums_reward_and_cost():
    sc = benchmark_scenario(obstacles=(Circle(3.0, 0.0, 2.0),))  # d = 1 m at the start
    base = ASVFerryEnv(scenario=sc)
    rep = ActionRepeat(ASVFerryEnv(scenario=sc), 10)
    base.reset(seed=0)
    rep.reset(seed=0)
    for e in (base, rep.unwrapped):
        e.s[0] = 2.0  # into the obstacle (d = -1 m): a cost in every substep
    rewards, costs, dmins = [], [], []
    for _ in range(10):
        _, r, _, _, info = base.step(FORWARD)
        rewards.append(r)
        costs.append(info["cost"])
        dmins.append(info["d_min"])
    _obs, r, _term, _trunc, info = rep.step(FORWARD)
    assert r == pytest.approx(sum(rewards)) and info["cost"] == sum(costs)
    assert info["d_min"] == min(dmins) and info["substeps"] == 10
    assert rep.unwrapped.step_count == 10 and rep.unwrapped.t == pytest.approx(0.1)
    np.testing.assert_array_equal(rep.unwrapped.s, base.s)


def test_action_repeat_stops_early_and_composes_with_a_shield():
    class CountingShield(gym.ActionWrapper):
        """Stands in for a safety filter: sees every physics step."""

        calls = 0

        def action(self, action):
            self.calls += 1
            return np.clip(action, -0.5, 0.5)

    sc = benchmark_scenario(duration=0.35)
    shield = CountingShield(ASVFerryEnv(scenario=sc))
    env = ActionRepeat(shield, 10)
    env.reset(seed=0)
    steps = []
    while True:
        *_, term, trunc, info = env.step(np.ones(4, dtype=np.float32))
        steps.append(info["substeps"])
        if term or trunc:
            break
    assert steps == [10, 10, 10, 5] and trunc
    assert shield.calls == 35


# ------------------------------------------------------------------ rendering and plots
def test_rgb_array_frame_is_not_blank():
    env = gym.make("ASVFerry-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(100):
        env.step(FORWARD)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10
    assert (frame < 128).any() and (frame > 200).any()
    env.close()


def test_human_mode_is_headless_safe():
    env = ASVFerryEnv(render_mode="human")
    env.reset(seed=0)
    for _ in range(25):
        env.step(FORWARD)
    assert env.render() is None
    env.close()


def test_plot_episode_writes_a_png(tmp_path):
    env = ASVFerryEnv(scenario=benchmark_scenario(duration=5.0))

    def policy(obs, u):
        return FORWARD

    h1 = run_episode(env, policy, seed=0, label="forward")
    rec = EpisodeRecorder("idle")
    env.reset(seed=0)
    rec.record_env(env)
    for _ in range(200):
        env.step(np.zeros(4))
        rec.record_env(env, np.zeros(4))
    h2 = rec.history()
    assert isinstance(h1, History) and h1.t.size == 501 and h1.state.shape == (501, 13)
    assert h2.distances.shape == (201, 1) and h2.obstacles.shape == (1, 3)
    np.testing.assert_allclose(h1.d_min, h1.distances[:, 0])
    h = h1.h()
    np.testing.assert_allclose(
        h[1:-1, 0],
        h1.distances[1:-1, 0] + 20 / 3 * np.gradient(h1.distances[:, 0], h1.t)[1:-1],
        atol=1e-3,
    )  # fmt: skip  (58): h = d + k d_dot
    out = tmp_path / "episode.png"
    fig = plot_episode([h1, h2], path=env.scenario, file=str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    assert len(fig.axes) == 11
