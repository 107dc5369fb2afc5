"""Azimuth thruster dynamics: rate and magnitude limits, deadband, short-way slewing, mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_gym.actions import action_to_command, command_to_action
from asv_gym.model import B_matrix, tau_thrusters, wrap_angle
from asv_gym.params import ThrusterParams
from asv_gym.thrusters import thruster_step

THR = ThrusterParams()
A = THR.array()
EPS = 1e-9


def random_commands(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4) commands mixing wild values, limits, small forces and holds."""
    cmds = np.column_stack([rng.uniform(-2000, 2000, (n, 2)), rng.uniform(-20, 20, (n, 2))])
    kind = rng.integers(0, 4, n)
    cmds[kind == 1, :2] = rng.uniform(-15, 15, (np.sum(kind == 1), 2))  # near the deadband
    cmds[kind == 2, :2] = rng.choice([-293.0, 500.0], (np.sum(kind == 2), 2))
    for i in np.flatnonzero(kind == 3)[1:]:
        cmds[i] = cmds[i - 1]  # hold the previous command
    return cmds


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("dt", [0.001, 0.01, 0.2])
def test_limits_hold_for_any_command_sequence(seed, dt):
    """Force in [mu_min, mu_max], |mu_dot| <= 160 N/s, |alpha_dot| <= 30 deg/s (Table I),
    alpha wrapped to (-pi, pi], and zero produced force inside the deadband, eq. (15)."""
    rng = np.random.default_rng(seed)
    mu = rng.uniform(THR.mu_min, THR.mu_max, 2)
    alpha = rng.uniform(-math.pi, math.pi, 2)
    for c in random_commands(rng, 400):
        mu_new, alpha_new = thruster_step(mu, alpha, c[:2], c[2:], A, dt)
        assert np.all(mu_new >= THR.mu_min - EPS) and np.all(mu_new <= THR.mu_max + EPS)
        assert np.all(np.abs(mu_new - mu) <= THR.mu_rate * dt + EPS)
        for i in range(2):
            assert abs(wrap_angle(alpha_new[i] - alpha[i])) <= THR.alpha_rate * dt + EPS
            assert -math.pi < alpha_new[i] <= math.pi
        f = np.where(np.abs(mu_new) >= THR.deadband, mu_new, 0.0)
        np.testing.assert_allclose(
            tau_thrusters(A, mu_new, alpha_new), B_matrix(A, alpha_new) @ f, atol=1e-9
        )
        mu, alpha = mu_new, alpha_new


def test_deadband_zeroes_small_forces():
    alpha = np.array([0.3, -1.2])
    assert np.all(tau_thrusters(A, np.array([9.99, -9.99]), alpha) == 0.0)
    assert np.all(tau_thrusters(A, np.array([0.0, 0.0]), alpha) == 0.0)
    assert tau_thrusters(A, np.array([10.0, 0.0]), np.zeros(2))[0] == 10.0


def test_azimuth_takes_the_short_way_across_pi():
    """From +170 deg to -170 deg the azimuth turns 20 deg through +-180, not 340 deg back."""
    dt = 0.01
    mu = np.zeros(2)
    alpha = np.radians([170.0, -170.0])
    cmd = np.radians([-170.0, 170.0])
    steps = 0
    while (
        np.max(np.abs(np.array([wrap_angle(c - a) for c, a in zip(cmd, alpha, strict=True)])))
        > 1e-9
    ):
        mu, alpha = thruster_step(mu, alpha, np.zeros(2), cmd, A, dt)
        assert np.all(np.abs(alpha) >= math.radians(170.0) - 1e-9)
        steps += 1
        assert steps < 1000
    # 20 deg at 30 deg/s
    assert steps == math.ceil(20.0 / 30.0 / dt - 1e-9)


def test_force_ramps_at_the_rate_limit():
    mu, alpha = np.zeros(2), np.zeros(2)
    for _ in range(100):  # 1 s
        mu, alpha = thruster_step(mu, alpha, np.array([500.0, -293.0]), np.zeros(2), A, 0.01)
    np.testing.assert_allclose(mu, [160.0, -160.0], atol=1e-9)


def test_action_mapping_is_piecewise_linear_with_zero_at_zero():
    mu, alpha = action_to_command(np.array([0.0, 0.0, 0.0, 0.0]), A)
    assert np.all(mu == 0.0) and np.all(alpha == 0.0)
    mu, alpha = action_to_command(np.array([1.0, -1.0, 0.5, -1.0]), A)
    np.testing.assert_allclose(mu, [500.0, -293.0])
    np.testing.assert_allclose(alpha, [math.pi / 2, -math.pi])
    rng = np.random.default_rng(0)
    for a in rng.uniform(-1, 1, size=(50, 4)):
        mu, alpha = action_to_command(a, A)
        back = command_to_action(mu, alpha, A)
        np.testing.assert_allclose(back[:2], a[:2], atol=1e-12)
        np.testing.assert_allclose(np.cos(np.pi * back[2:]), np.cos(np.pi * a[2:]), atol=1e-12)
