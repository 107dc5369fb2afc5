"""Bad input fails loudly and early: actions, configuration, reset options, blown-up plants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_gym import ActionError, ASVGymError, Circle, ConfigError, Path, StartState
from asv_gym.env import ASVFerryEnv
from asv_gym.params import ThrusterParams, VesselParams, vessel_preset
from asv_gym.reward import RewardWeights
from asv_gym.scenario import Randomization, Scenario, benchmark_scenario
from asv_gym.wrappers import ActionRepeat


def test_error_classes_are_value_errors():
    for cls in (ActionError, ConfigError):
        assert issubclass(cls, ASVGymError) and issubclass(cls, ValueError)


# ------------------------------------------------------------------ actions
@pytest.mark.parametrize(
    ("action", "shown"),
    [
        (np.array([np.nan, 0.0, 0.0, 0.0], dtype=np.float32), "nan"),
        (np.array([0.0, np.inf, 0.0, 0.0]), "inf"),
        ([0.0, 0.0, -np.inf, 0.0], "-inf"),
        (np.array([0.1, 0.2, 0.3]), "0.3"),
        (np.zeros((2, 2)), "(2, 2)"),
        ([0.0] * 5, "(5,)"),
        (np.float32(0.5), "()"),
    ],
)
def test_bad_actions_raise_naming_the_value(env, action, shown):
    before = env.s.copy()
    with pytest.raises(ActionError) as err:
        env.step(action)
    msg = str(err.value)
    assert shown in msg and "(4,)" in msg
    np.testing.assert_array_equal(env.s, before)  # nothing was stepped
    assert env.step_count == 0


def test_non_numeric_action_raises_action_error(env):
    with pytest.raises(ActionError, match="'a'"):
        env.step(["a", "b", "c", "d"])


# ------------------------------------------------------------------ configuration
@pytest.mark.parametrize(
    ("make", "named"),
    [
        (lambda: Circle(0.0, 0.0, -1.0), "-1.0"),
        (lambda: Circle(0.0, math.nan, 1.0), "nan"),
        (lambda: Path(np.array([[0.0, 0.0]])), "two waypoints"),
        (lambda: Path(np.array([[0.0, 0.0], [0.0, 0.0]])), "distinct"),
        (lambda: benchmark_scenario(duration=-1.0), "-1.0"),
        (lambda: benchmark_scenario(U_c=-0.5), "-0.5"),
        (lambda: vessel_preset("Z"), "'Z'"),
        (lambda: ASVFerryEnv(vessel="Z"), "'Z'"),
        (lambda: ASVFerryEnv(vessel=3), "3"),
        (lambda: ASVFerryEnv(dt=0.0), "dt"),
        (lambda: ASVFerryEnv(dt=-0.01), "-0.01"),
        (lambda: ASVFerryEnv(dt=math.nan), "nan"),
        (lambda: ASVFerryEnv(dt="fast"), "'fast'"),
        (lambda: ASVFerryEnv(scenario="benchmark"), "'benchmark'"),
        (lambda: ASVFerryEnv(thrusters="default"), "'default'"),
        (lambda: ASVFerryEnv(randomization={"beta_c": (0, 1)}), "beta_c"),
        (lambda: ASVFerryEnv(terminate_on_collision="yes"), "'yes'"),
        (lambda: ASVFerryEnv(n_obstacles_obs=-1), "-1"),
        (lambda: ASVFerryEnv(n_obstacles_obs=1.5), "1.5"),
        (lambda: ASVFerryEnv(render_mode="rgb"), "'rgb'"),
        (lambda: ASVFerryEnv(reward_weights=RewardWeights(effort=-1.0)), "effort"),
        (lambda: ASVFerryEnv(current_direction_deg=math.inf), "current_direction_deg"),
        (lambda: Randomization(beta_c=(1.0, -1.0)), "beta_c"),
        (lambda: Randomization(start_position=-2.0), "start_position"),
        (lambda: ThrusterParams(mu_max=-5.0), "mu_max=-5.0"),
        (lambda: ThrusterParams(deadband=600.0), "600.0"),
        (lambda: VesselParams(m11=-1.0), "-1.0"),
        (lambda: StartState(nu=(0.0, math.nan, 0.0)), "nu"),
        (lambda: ActionRepeat(ASVFerryEnv(), 0), "repeat"),
    ],
)
def test_invalid_config_fails_at_construction_naming_it(make, named):
    with pytest.raises(ConfigError) as err:
        make()
    assert named in str(err.value)


@pytest.mark.parametrize(
    ("options", "named"),
    [
        ({"U_c": 1.0, "curent": 2.0}, "curent"),
        ({"seed": 3}, "seed"),
        ({"U_c": -1.0}, "-1.0"),
        ({"U_c": "fast"}, "'fast'"),
        ({"beta_c": 0.1, "beta_c_deg": 5.0}, "beta_c_deg"),
        ({"obstacles": [(1.0, 2.0)]}, "(1.0, 2.0)"),
        ({"obstacles": [(1.0, 2.0, -3.0)]}, "-3.0"),
        ({"waypoints": [[0.0, 0.0]]}, "two waypoints"),
        ({"start": {"eta": (0, 0, 0), "speed": 1}}, "speed"),
        ({"start": {"mu": (600.0, 0.0)}}, "600.0"),  # above mu_max = 500 N
        ({"start": {"mu": (0.0, -300.0)}}, "mu_2"),  # below mu_min = -293 N
        ({"scenario": "benchmark"}, "'benchmark'"),
    ],
)
def test_bad_reset_options_raise_naming_them(env, options, named):
    with pytest.raises(ConfigError) as err:
        env.reset(options=options)
    assert named in str(err.value)


def test_reset_options_must_be_a_mapping(env):
    with pytest.raises(ConfigError, match="mapping"):
        env.reset(options=[("U_c", 1.0)])


def test_scenario_rejects_non_circle_obstacles():
    with pytest.raises(ConfigError, match="Circle"):
        Scenario(waypoints=np.array([[0.0, 0.0], [1.0, 0.0]]), obstacles=((1.0, 2.0, 3.0),))


# ------------------------------------------------------------------ non-finite plant
def test_injected_nan_terminates_with_reason_and_a_finite_observation(env):
    obs0, *_ = env.step(np.array([0.5, 0.5, 0.0, 0.0]))
    env.s[4] = math.nan
    obs, r, term, _trunc, info = env.step(np.array([0.5, 0.5, 0.0, 0.0]))
    assert term and info["termination"] == "non_finite_state"
    assert info["termination_code"] == 4
    assert np.isfinite(obs).all() and r == 0.0
    np.testing.assert_array_equal(obs, obs0)  # the last finite observation
    assert not np.isfinite(info["state"]).all()  # the truth is reported, not hidden


def test_a_blown_up_plant_terminates_with_reason():
    """RK4 of (13) at dt = 5 s is unstable: the state overflows and the episode ends."""
    sc = benchmark_scenario(max_cross_track=1e300, duration=1e6)
    env = ASVFerryEnv(scenario=sc, dt=5.0)
    env.reset(seed=0)
    for _ in range(200):
        obs, r, term, _trunc, info = env.step(np.array([1.0, 1.0, 0.3, -0.3]))
        assert np.isfinite(obs).all() and math.isfinite(r)
        if term:
            break
    assert term and info["termination"] == "non_finite_state"
