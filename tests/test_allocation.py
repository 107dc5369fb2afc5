"""Thrust allocation and generalised-force actions (asv_gym.allocation)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from asv_gym.actions import action_to_command
from asv_gym.allocation import ForceActions, allocate, extended_thrust_matrix, force_limits
from asv_gym.env import ASVFerryEnv
from asv_gym.errors import ActionError, ConfigError
from asv_gym.model import B_matrix
from asv_gym.params import ThrusterParams

THR = ThrusterParams()
PINV = np.linalg.pinv(extended_thrust_matrix(THR))


def test_allocation_reproduces_tau_within_the_limits() -> None:
    """B(alpha) mu of the allocated command equals tau whenever no magnitude limit binds,
    and the turn to the new azimuth is never longer than 90 deg."""
    rng = np.random.default_rng(0)
    lim = force_limits(THR)
    for _ in range(500):
        tau = rng.uniform(-0.25, 0.25, 3) * lim
        alpha0 = rng.uniform(-math.pi, math.pi, 2)
        cmd = allocate(tau, alpha0, PINV, THR)
        np.testing.assert_allclose(B_matrix(THR.array(), cmd[2:4]) @ cmd[0:2], tau, atol=1e-6)
        turn = np.abs(np.remainder(cmd[2:4] - alpha0 + math.pi, 2 * math.pi) - math.pi)
        assert np.all(turn <= 0.5 * math.pi + 1e-9)


def test_allocation_clips_to_the_magnitude_limits_and_keeps_zero_force_azimuth() -> None:
    cmd = allocate(np.array([1e5, 0.0, 0.0]), np.zeros(2), PINV, THR)
    np.testing.assert_allclose(cmd, [THR.mu_max, THR.mu_max, 0.0, 0.0])
    cmd = allocate(np.array([1e5, 0.0, 0.0]), np.full(2, math.pi), PINV, THR)  # reversed
    np.testing.assert_allclose(cmd[0:2], [THR.mu_min, THR.mu_min])
    cmd = allocate(np.zeros(3), np.array([0.3, -1.2]), PINV, THR)
    np.testing.assert_allclose(cmd, [0.0, 0.0, 0.3, -1.2])


def test_force_actions_map_to_the_allocated_thruster_action() -> None:
    env = ForceActions(ASVFerryEnv())
    env.reset(seed=0)
    assert env.action_space.shape == (3,)
    a = np.array([0.2, -0.1, 0.05], dtype=np.float32)
    inner = env.action(a)
    mu, alpha = action_to_command(np.asarray(inner, dtype=float), THR.array())
    tau = B_matrix(THR.array(), alpha) @ mu
    np.testing.assert_allclose(tau, a * force_limits(THR), rtol=1e-5, atol=1e-3)
    with pytest.raises(ActionError):
        env.step(np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ActionError):
        env.step(np.zeros(4))
    with pytest.raises(ConfigError, match="tau_max"):
        ForceActions(ASVFerryEnv(), tau_max=(1.0, -1.0, 1.0))


def test_force_actions_pass_the_env_checker() -> None:
    """Every checker warning is an error, except the note that a wrapper is being checked."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(ForceActions(gym.make("ASVFerry-v0").unwrapped), skip_render_check=True)


def test_force_policy_maps_as_force_actions_once_per_call() -> None:
    """ForcePolicy (the benchmark's adapter for force-action agents) gives the thruster
    action that ForceActions gives at the same state, for single and batched actions."""
    from asv_gym.allocation import ForcePolicy

    class Fixed:
        def __init__(self, a: np.ndarray) -> None:
            self.a = a

        def predict(self, obs, state=None, episode_start=None, deterministic=False):
            return self.a, state

    env = ForceActions(ASVFerryEnv())
    env.reset(seed=0)
    rng = np.random.default_rng(4)
    for _ in range(20):
        env.step(rng.uniform(-1, 1, 3).astype(np.float32))  # move the azimuths
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        want = env.action(a)
        got, _ = ForcePolicy(Fixed(a), env).predict(None)
        np.testing.assert_array_equal(got, want)
        got2, _ = ForcePolicy(Fixed(a[None, :]), env).predict(None)
        np.testing.assert_array_equal(got2, want[None, :])
