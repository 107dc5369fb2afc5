"""The manoeuvring reference of Section IV-A: spline (36), theta law (37), filter (38),
eta_d_dot (39) and eta_d_ddot (40)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_gym.path import Path, SpeedProfile, path_eval, reference, reference_step
from asv_gym.scenario import BENCHMARK_WAYPOINTS

CURVED = np.array([[0.0, 0.0], [40.0, 30.0], [80.0, 10.0], [120.0, 60.0], [150.0, 40.0]])


@pytest.mark.parametrize("waypoints", [BENCHMARK_WAYPOINTS, CURVED, CURVED[:2]])
def test_spline_passes_through_the_waypoints(waypoints):
    path = Path(waypoints)
    for theta, wp in zip(path.breaks, waypoints, strict=True):
        np.testing.assert_allclose(path_eval(path.breaks, path.coef, theta)[0], wp, atol=1e-9)
    # a regular parametrisation: (37) divides by |p_d'|
    speeds = [np.linalg.norm(path.eval(th)[1]) for th in np.linspace(0, path.length, 200)]
    assert min(speeds) > 0.3


def test_straight_path_heading_is_the_leg_direction():
    path = Path(BENCHMARK_WAYPOINTS)
    assert math.degrees(path.heading(0.5 * path.length)) == pytest.approx(-60.0, abs=1e-3)


def run_reference(path, spd, ref0, dt, n):
    refs = [np.array(ref0, dtype=float)]
    for _ in range(n):
        refs.append(reference_step(path.breaks, path.coef, refs[-1], spd, dt))
    return np.array(refs)


def test_theta_law_moves_the_reference_at_the_commanded_speed():
    """(37): theta_dot = u_d / |p_d'(theta)|, so |d p_d / dt| = u_d on any path."""
    path = Path(CURVED)
    U = 1.7
    spd = SpeedProfile(U_r=U).array()
    dt = 0.01
    refs = run_reference(path, spd, [0.0, U, 0.0], dt, 5000)
    pts = np.array([path_eval(path.breaks, path.coef, r[0])[0] for r in refs])
    speed = np.hypot(*np.diff(pts, axis=0).T) / dt
    np.testing.assert_allclose(speed, U, rtol=1e-4)
    for r in refs[::250]:
        eta_d = reference(path.breaks, path.coef, r)
        assert np.hypot(*eta_d[1, :2]) == pytest.approx(U, rel=1e-12)


def test_speed_filter_converges_to_the_step():
    """(38) with zeta = 1: u_d(t) = U_r (1 - (1 + w t) e^(-w t)) from rest."""
    path = Path(BENCHMARK_WAYPOINTS)
    sp = SpeedProfile(U_r=1.5, zeta=1.0, omega_n=0.3)
    dt = 0.01
    refs = run_reference(path, sp.array(), [0.0, 0.0, 0.0], dt, 6000)
    t = np.arange(refs.shape[0]) * dt
    w = sp.omega_n
    exact = sp.U_r * (1.0 - (1.0 + w * t) * np.exp(-w * t))
    np.testing.assert_allclose(refs[:, 1], exact, atol=1e-9)
    assert refs[-1, 1] == pytest.approx(1.5, abs=1e-5)
    assert abs(refs[-1, 2]) < 1e-5


def test_underdamped_filter_settles_on_the_step():
    path = Path(BENCHMARK_WAYPOINTS)
    spd = SpeedProfile(U_r=0.8, zeta=0.4, omega_n=0.5).array()
    refs = run_reference(path, spd, [0.0, 0.0, 0.0], 0.01, 8000)
    assert refs[:, 1].max() > 0.8  # overshoot, as a 2nd-order filter with zeta < 1 must
    assert refs[-1, 1] == pytest.approx(0.8, abs=1e-4)


def test_reference_rates_match_finite_differences_on_a_curved_path():
    """eta_d_dot (39) and eta_d_ddot (40) are the time derivatives of eta_d (36) along the
    simulated reference, with u_d still accelerating (the dv_d/dt term of (40))."""
    path = Path(CURVED)
    spd = SpeedProfile(U_r=2.0, zeta=1.0, omega_n=0.3).array()
    dt = 0.001
    refs = run_reference(path, spd, [0.0, 0.2, 0.0], dt, 40000)
    eta = np.array([reference(path.breaks, path.coef, r) for r in refs])
    pose = eta[:, 0].copy()
    pose[:, 2] = np.unwrap(pose[:, 2])
    fd1 = (pose[2:] - pose[:-2]) / (2 * dt)
    fd2 = (eta[2:, 1] - eta[:-2, 1]) / (2 * dt)
    # skip samples next to spline knots, where the third derivative jumps
    theta = refs[1:-1, 0]
    near_knot = np.min(np.abs(theta[:, None] - path.breaks[None, :]), axis=1) < 0.05
    keep = ~near_knot & (theta < path.length - 0.1)
    assert keep.sum() > 30000
    np.testing.assert_allclose(fd1[keep], eta[1:-1, 1][keep], atol=1e-6)
    np.testing.assert_allclose(fd2[keep], eta[1:-1, 2][keep], atol=1e-5)
    assert np.abs(eta[:, 2, 2]).max() > 1e-3  # the path is really curved


def test_reference_stops_at_the_end_of_the_path():
    path = Path(CURVED[:2])
    spd = SpeedProfile(U_r=2.0).array()
    refs = run_reference(path, spd, [0.0, 2.0, 0.0], 0.1, 400)
    assert refs[-1, 0] == pytest.approx(path.length)
    eta_d = reference(path.breaks, path.coef, refs[-1])
    np.testing.assert_allclose(eta_d[1:], 0.0, atol=1e-12)


def test_project_finds_the_nearest_path_point():
    path = Path(CURVED)
    for theta in (5.0, 50.0, 120.0):
        q = path.eval(theta)
        normal = np.array([-q[1, 1], q[1, 0]]) / np.linalg.norm(q[1])
        assert path.project(q[0] + 2.0 * normal) == pytest.approx(theta, abs=0.05)
