"""The hull footprint of :mod:`asv_gym.hull`: the clearance of a circle from the rectangle
length x beam about the reference point, against closed forms and a dense boundary sample,
under rotation; the zero footprint is the point distance d of eq. (57)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_gym.errors import ConfigError
from asv_gym.hull import Footprint, hull_clearance, hull_clearances, rectangle_clearance
from asv_gym.obstacles import distances
from asv_gym.params import PRESETS, VesselParams
from asv_gym.render import hull_outline

A, B = 2.5, 1.4  # m, half length and half beam of milliAmpere (docs/model.md)


def _brute(a: float, b: float, eta: np.ndarray, c: np.ndarray, r: float) -> float:
    """min over a dense sample of the rectangle's boundary of |q - c| - r, negative (the
    depth) when c is inside: the rectangle in NED at the pose eta = (x, y, psi)."""
    t = np.linspace(-1.0, 1.0, 4001)
    edges = np.concatenate([
        np.column_stack([a * t, np.full_like(t, b)]), np.column_stack([a * t, np.full_like(t, -b)]),
        np.column_stack([np.full_like(t, a), b * t]), np.column_stack([np.full_like(t, -a), b * t]),
    ])  # fmt: skip
    cs, sn = math.cos(eta[2]), math.sin(eta[2])
    ned = eta[:2] + edges @ np.array([[cs, sn], [-sn, cs]])  # R(psi) q for each row q
    dist = float(np.hypot(*(ned - c).T).min())
    q = np.array([[cs, sn], [-sn, cs]]) @ (c - eta[:2])  # R(psi)^T (c - p)
    inside = abs(q[0]) <= a and abs(q[1]) <= b
    return (-dist if inside else dist) - r


def test_footprint_of_milliampere():
    """5.0 m x 2.8 m (docs/model.md), centred on the reference point; the circumscribed disc
    (2.865 m) and the drawn outline lie within / around it."""
    for vessel in PRESETS.values():
        fp = Footprint.of(vessel)
        assert (fp.half_length, fp.half_beam) == (A, B)
    fp = Footprint.of(VesselParams())
    assert fp.circumradius == pytest.approx(math.hypot(2.5, 1.4)) and fp.circumradius < 2.87
    np.testing.assert_array_equal(fp.array(), [A, B])
    out = hull_outline(VesselParams().length, VesselParams().beam)
    assert np.all(np.abs(out[:, 0]) <= A) and np.all(np.abs(out[:, 1]) <= B)
    assert Footprint.of(VesselParams(length=8.0, beam=3.0)).array().tolist() == [4.0, 1.5]


@pytest.mark.parametrize("bad", [-0.1, math.nan, "2.5", True])
def test_footprint_rejects_bad_sizes(bad):
    with pytest.raises(ConfigError, match="half_length"):
        Footprint(bad, 1.0)


def test_closed_forms_heading_north():
    """psi = 0 (bow North): ahead, abeam, at the corner, inside."""
    eta = np.array([0.0, 0.0, 0.0])
    r = 13.0
    assert rectangle_clearance(A, B, *eta, 20.0, 0.0, r) == pytest.approx(20.0 - A - r)
    assert rectangle_clearance(A, B, *eta, -20.0, 0.0, r) == pytest.approx(20.0 - A - r)
    assert rectangle_clearance(A, B, *eta, 0.0, 20.0, r) == pytest.approx(20.0 - B - r)
    assert rectangle_clearance(A, B, *eta, 0.0, -20.0, r) == pytest.approx(20.0 - B - r)
    corner = rectangle_clearance(A, B, *eta, 12.0, 9.0, 1.0)
    assert corner == pytest.approx(math.hypot(12.0 - A, 9.0 - B) - 1.0)
    # a centre inside the footprint: minus the depth to the nearest side, minus r
    assert rectangle_clearance(A, B, *eta, 1.0, 0.5, 0.2) == pytest.approx(-(B - 0.5) - 0.2)


def test_rotation_turns_the_footprint():
    """An obstacle 10 m North: the bow (psi = 0), the beam (psi = +-pi/2), or the corner
    direction (psi = pi/4) faces it; translation does not matter."""
    r, p = 2.0, np.array([30.0, -40.0])
    c = p + np.array([10.0, 0.0])
    got = [rectangle_clearance(A, B, p[0], p[1], psi, c[0], c[1], r)
           for psi in (0.0, math.pi / 2, -math.pi / 2, math.pi, math.pi / 4)]  # fmt: skip
    s = 10.0 / math.sqrt(2.0)
    want = [10.0 - A - r, 10.0 - B - r, 10.0 - B - r, 10.0 - A - r, math.hypot(s - A, s - B) - r]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_against_a_dense_boundary_sample():
    """Random poses and circles (outside, touching, overlapping, centre inside)."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        eta = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-4, 4)])
        c = eta[:2] + rng.uniform(-8.0, 8.0, 2)
        r = rng.uniform(0.1, 5.0)
        got = rectangle_clearance(A, B, eta[0], eta[1], eta[2], c[0], c[1], r)
        assert got == pytest.approx(_brute(A, B, eta, c, r), abs=2e-3)


def test_zero_footprint_is_the_point_distance_57():
    rng = np.random.default_rng(1)
    obs = np.column_stack([rng.uniform(-50, 50, (6, 2)), rng.uniform(1, 20, 6)])
    for _ in range(50):
        eta = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-4, 4)])
        d = distances(obs, eta[:2])
        np.testing.assert_allclose(hull_clearances(obs, eta, Footprint(0.0, 0.0)), d, atol=1e-9)
        # the hull is never farther than the point, and within the circumradius of it
        h = hull_clearances(obs, eta, Footprint(A, B))
        assert np.all(h <= d + 1e-12) and np.all(h >= d - math.hypot(A, B) - 1e-12)


def test_hull_clearance_is_the_least_over_obstacles():
    obs = np.array([[20.0, 0.0, 13.0], [0.0, 10.0, 1.0], [-40.0, 0.0, 5.0]])
    eta = np.array([0.0, 0.0, 0.0])
    fp = Footprint(A, B)
    each = hull_clearances(obs, eta, fp)
    np.testing.assert_allclose(each, [20.0 - A - 13.0, 10.0 - B - 1.0, 40.0 - A - 5.0])
    assert hull_clearance(obs, eta, fp.array()) == each.min()
    assert hull_clearance(np.zeros((0, 3)), eta, fp.array()) == math.inf


def _history(pos: np.ndarray, psi: float, obstacle: tuple[float, float, float]):
    from asv_gym.plotting import History

    n = pos.shape[0]
    s = np.zeros((n, 13))
    s[:, 0:2], s[:, 2] = pos, psi
    d = np.hypot(obstacle[0] - pos[:, 0], obstacle[1] - pos[:, 1]) - obstacle[2]
    return History(
        t=np.arange(float(n)), state=s, eta_d=np.zeros((n, 3, 3)), distances=d[:, None],
        cost=np.zeros(n), reward=np.zeros(n), action=np.full((n, 4), np.nan),
        obstacles=np.array([obstacle]),
    )  # fmt: skip


def test_benchmark_metrics_record_the_hull_beside_the_point():
    """``min_hull`` / ``hull_collision`` of :mod:`benchmarks.metrics`: heading North at an
    obstacle whose circle the reference point just reaches (d = 0, no collision by (57)),
    the bow is 2.5 m into it; passing it abeam at d = 2 m the side is 0.6 m clear."""
    from benchmarks.metrics import ControlLog, episode_metrics, summarize

    pos = np.column_stack([np.arange(11.0), np.zeros(11)])
    m = episode_metrics(_history(pos, 0.0, (20.0, 0.0, 10.0)), ControlLog(), goal=(10.0, 0.0))
    assert m.min_d == pytest.approx(0.0) and not m.collision
    assert m.min_hull == pytest.approx(-A) and m.hull_collision
    pos = np.column_stack([np.arange(-5.0, 6.0), np.zeros(11)])
    m2 = episode_metrics(_history(pos, 0.0, (0.0, 12.0, 10.0)), ControlLog(), goal=(5.0, 0.0))
    assert m2.min_d == pytest.approx(2.0) and m2.min_hull == pytest.approx(2.0 - B)
    assert not m2.hull_collision
    s = summarize("x", [m, m2])
    assert (s.collisions, s.hull_collisions) == (0, 1)
    assert s.min_hull_worst == pytest.approx(-A)
