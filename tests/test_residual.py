"""Residual force actions on the tracking law (asv_gym.residual)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from asv_gym.allocation import ForceActions, force_limits
from asv_gym.env import ASVFerryEnv
from asv_gym.errors import ConfigError
from asv_gym.params import VesselParams
from asv_gym.residual import (
    ResidualActions,
    ResidualPolicy,
    TrackingGains,
    TrackingLaw,
    tracking_force,
)
from asv_gym.wrappers import ActionRepeat

V = VesselParams()


def _on_reference(u: float, psi_deg: float = -60.0) -> tuple[np.ndarray, np.ndarray]:
    """A plant state exactly on a straight reference moving at u m/s along psi."""
    psi = math.radians(psi_deg)
    s = np.zeros(13)
    s[0:3] = (10.0, -20.0, psi)
    s[3] = u
    eta_d = np.zeros((3, 3))
    eta_d[0] = s[0:3]
    eta_d[1, 0:2] = u * math.cos(psi), u * math.sin(psi)
    return s, eta_d


def test_on_the_reference_the_law_is_its_feedforward() -> None:
    """y = 0, y_dot = 0 and a straight reference: tau_0 = C(nu) nu + D_l nu = D_l nu
    (pure surge, C(nu) nu = 0), the design model's steady-state force (eq. (41) errors)."""
    s, eta_d = _on_reference(1.2)
    K_p, _, K_d = TrackingGains().matrices(V)
    tau = tracking_force(s, eta_d, V.M, V.D_l, K_p, K_d, np.zeros(3))
    np.testing.assert_allclose(tau, V.D_l @ s[3:6], atol=1e-9)


def test_the_law_pushes_back_towards_the_reference() -> None:
    """A 5 m offset to port of a reference at rest heading north: the force points to
    starboard, K_p y in size; a heading error gives a restoring yaw moment."""
    s, eta_d = _on_reference(0.0, psi_deg=0.0)
    K_p, _, K_d = TrackingGains().matrices(V)
    s[1] -= 5.0  # 5 m west: port of a northward heading
    tau = tracking_force(s, eta_d, V.M, V.D_l, K_p, K_d, np.zeros(3))
    np.testing.assert_allclose(tau, [0.0, 5.0 * K_p[1], 0.0], atol=1e-9)
    s, _ = _on_reference(0.0, psi_deg=0.0)
    s[2] += 0.2
    tau = tracking_force(s, eta_d, V.M, V.D_l, K_p, K_d, np.zeros(3))
    assert tau[2] == pytest.approx(-0.2 * K_p[2])


def test_the_integral_state_is_clamped_and_resets() -> None:
    """z integrates y (forward Euler, period T) only while K_i z is inside tau_i_max."""
    law = TrackingLaw(V, TrackingGains(tau_i_max=(50.0, 50.0, 50.0)), T=0.1)
    s, eta_d = _on_reference(0.0)
    s[0] += 2.0
    for _ in range(3):
        law(s, eta_d)
    np.testing.assert_allclose(law.z, [0.6, 0.0, 0.0])
    for _ in range(100_000):
        law(s, eta_d)
    assert law.K_i[0] * law.z[0] <= 50.0 < law.K_i[0] * (law.z[0] + 0.2)
    law.reset()
    np.testing.assert_array_equal(law.z, 0.0)


def _copies(n: int, T: float | None = None) -> list[ResidualActions]:
    """n residual envs at the same plant state, one law each."""
    envs = []
    for _ in range(n):
        env = ResidualActions(ASVFerryEnv(), T=T)
        env.reset(seed=3)
        env.unwrapped.s[3:6] = (0.7, -0.2, 0.02)
        envs.append(env)
    return envs


def test_a_residual_adds_to_the_law_and_the_sum_is_clipped() -> None:
    """tau(a) = clip(tau_0 + a tau_max, -tau_max, tau_max): a small a shifts tau_0 by
    exactly a tau_max; a = +-1 shifts it by +-tau_max, clipped to the box."""
    a = np.array([0.1, -0.05, 0.02], dtype=np.float32)
    e0, e1, e2, e3 = _copies(4)
    tau0 = e0.tau(np.zeros(3))
    tau_max = force_limits(e1._thrusters)
    assert np.all(np.abs(tau0) < tau_max) and np.any(tau0 != 0.0)
    np.testing.assert_allclose(e1.tau(a), tau0 + a * tau_max, rtol=1e-12)
    np.testing.assert_allclose(e2.tau(np.ones(3)), np.minimum(tau0 + tau_max, tau_max))
    np.testing.assert_allclose(e3.tau(-np.ones(3)), np.maximum(tau0 - tau_max, -tau_max))


def test_the_residual_keeps_full_authority_when_the_law_saturates() -> None:
    """200 m behind the reference the law asks for many times tau_max ahead; its force is
    saturated before the residual is added, so a = -1 still cancels it (tau_X = 0) and
    a = +1 cannot exceed the box."""
    env = ResidualActions(ASVFerryEnv())
    env.reset(seed=0)
    base = env.unwrapped
    base.s[0] -= 200.0 * math.cos(base.s[2])
    base.s[1] -= 200.0 * math.sin(base.s[2])
    law = TrackingLaw(V, None, env.law.T)
    assert law(base.s, base.eta_d)[0] > 10.0 * env.tau_max[0]
    assert env.tau(np.array([-1.0, 0.0, 0.0]))[0] == pytest.approx(0.0, abs=1e-9)
    assert env.tau(np.array([1.0, 0.0, 0.0]))[0] == pytest.approx(env.tau_max[0])


def test_zero_residual_is_the_law_and_tracks_the_path() -> None:
    """With a = 0 the ferry runs the tracking law alone: at the decision rate of ten
    physics steps it follows the benchmark path (beta_c = -60 deg, U_c = 1 m/s) within 1 m
    until the obstacle (first 150 s)."""
    env = ResidualActions(ActionRepeat(ASVFerryEnv(), 10))
    assert env.law.T == pytest.approx(0.1)
    env.reset(seed=0)
    base = env.unwrapped
    err = []
    for _ in range(1500):
        env.step(np.zeros(3, dtype=np.float32))
        err.append(math.hypot(base.s[0] - base.eta_d[0, 0], base.s[1] - base.eta_d[0, 1]))
    assert max(err) < 1.0
    assert np.any(env.law.z != 0.0)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.law.z, 0.0)


def test_residual_policy_maps_as_residual_actions() -> None:
    """ResidualPolicy (the benchmark's adapter) gives the thruster action that
    ResidualActions gives along the same trajectory, integral state included, and resets
    that state on episode_start."""

    class Fixed:
        def __init__(self) -> None:
            self.a = np.zeros(3, dtype=np.float32)

        def predict(self, obs, state=None, episode_start=None, deterministic=False):
            return self.a, state

    env = ResidualActions(ASVFerryEnv(), T=0.01)
    env.reset(seed=0)
    fixed = Fixed()
    policy = ResidualPolicy(fixed, env, T=0.01)
    rng = np.random.default_rng(5)
    for _ in range(50):
        fixed.a = rng.uniform(-0.2, 0.2, 3).astype(np.float32)
        got, _ = policy.predict(None)
        want = env.action(fixed.a)  # advances the env's own law the same way
        np.testing.assert_array_equal(got, want)
        env.env.step(want)
    np.testing.assert_array_equal(policy.law.z, env.law.z)
    policy.predict(None, episode_start=np.array([True]))
    fresh = TrackingLaw(V, None, 0.01)
    fresh(env.unwrapped.s, env.unwrapped.eta_d)
    np.testing.assert_array_equal(policy.law.z, fresh.z)


def test_residual_actions_pass_the_env_checker() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(ResidualActions(gym.make("ASVFerry-v0").unwrapped), skip_render_check=True)


def test_bad_tracking_gains_and_periods_raise() -> None:
    with pytest.raises(ConfigError, match="omega"):
        TrackingGains(omega=0.0)
    with pytest.raises(ConfigError, match="zeta"):
        TrackingGains(zeta=float("nan"))
    with pytest.raises(ConfigError, match="tau_i_max"):
        TrackingGains(tau_i_max=(1.0, -1.0, 1.0))
    with pytest.raises(ConfigError, match="period"):
        TrackingLaw(V, None, T=0.0)
    with pytest.raises(ConfigError, match="TrackingGains"):
        ResidualActions(ASVFerryEnv(), gains={"omega": 0.1})  # type: ignore[arg-type]
    assert isinstance(ResidualActions(ASVFerryEnv()), ForceActions)
