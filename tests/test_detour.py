"""The deadlock remedy of the nominal layer (baselines.detour): the detoured reference on
hand-built geometry, and that under the shield it ends a deadlock that the plain nominal
does not leave (time stuck, benchmarks.metrics)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from asv_gym.detour import PUSH_REF, Detour, level_reference
from asv_gym.env import ASVFerryEnv
from asv_gym.errors import ConfigError as GymConfigError
from asv_gym.obstacles import Circle
from asv_gym.scenario import benchmark_scenario
from baselines.detour import DetourParams, DetourPolicy, detour_reference
from baselines.dp_allocation import DPAllocation
from benchmarks.controllers import Rig
from benchmarks.runner import run_episode
from safety_filter.errors import ParameterError
from safety_filter.named import barrier_config
from safety_filter.shield import Shield

OBSTACLE = np.array([[0.0, 0.0, 13.0]])  # x_N, y_E, r_obs (m)
NO_PREVIEW = DetourParams(preview=0.0)


def _state(x: float, y: float, u_d: float = 1.0) -> np.ndarray:
    s = np.zeros(13)
    s[0:2] = (x, y)
    s[11] = u_d  # the path speed of (38)
    return s


def _ref(x: float, y: float, psi: float = 0.0) -> np.ndarray:
    eta_d = np.zeros((3, 3))
    eta_d[0] = (x, y, psi)
    eta_d[1] = (math.cos(psi), math.sin(psi), 0.0)
    return eta_d


def test_a_clear_segment_leaves_the_reference_unchanged() -> None:
    eta_d = _ref(-20.0, 40.0)  # heading North, 40 m East of the obstacle: clear
    out, hit, side = detour_reference(_state(-30.0, 40.0), eta_d, OBSTACLE, DetourParams())
    assert out is eta_d and hit == -1 and side == 0.0


def test_a_blocked_segment_detours_on_the_ferry_side() -> None:
    # ferry 30 m South of the obstacle and 1 m East; its reference beyond the obstacle
    p = DetourParams(preview=0.0)
    out, hit, side = detour_reference(_state(-30.0, 1.0), _ref(30.0, 0.0), OBSTACLE, p)
    assert hit == 0 and side == -1.0
    step = out[0, 0:2] - np.array([-30.0, 1.0])
    assert np.hypot(*step) == pytest.approx(p.carrot)  # the carrot, not the far point
    assert step[0] > 0.0 and step[1] > 0.0  # forward, on the East side the ferry is on
    assert np.hypot(*out[1, 0:2]) == pytest.approx(1.0)  # u_d along the detour
    assert np.all(out[1, 0:2] / np.hypot(*out[1, 0:2]) == pytest.approx(step / p.carrot))
    assert np.all(out[2, 0:2] == 0.0) and out[0, 2] == 0.0  # heading rows kept
    # 1 m West instead: the West side; dead behind the centre: port (West when heading North)
    assert detour_reference(_state(-30.0, -1.0), _ref(30.0, 0.0), OBSTACLE, p)[0][0, 1] < -1.0
    tie = detour_reference(_state(-30.0, 0.0), _ref(30.0, 0.0), OBSTACLE, p)
    assert tie[2] == 1.0 and tie[0][0, 1] < 0.0


def test_the_detour_speed_scales_only_the_reference_velocity() -> None:
    # speed k: the velocity row is k u_d along the same direction, the carrot is unchanged
    s, eta_d = _state(-30.0, 1.0, u_d=0.8), _ref(30.0, 0.0)
    one = detour_reference(s, eta_d, OBSTACLE, DetourParams(preview=0.0))[0]
    slow = detour_reference(s, eta_d, OBSTACLE, DetourParams(preview=0.0, speed=0.5))[0]
    assert np.hypot(*one[1, 0:2]) == pytest.approx(0.8)
    assert np.all(slow[1] == pytest.approx(0.5 * one[1]))
    assert np.all(slow[0] == one[0]) and np.all(slow[2] == one[2])


def test_the_detour_point_lies_beyond_the_tangent_point() -> None:
    # the far point w = c + R rot(q, sigma (beta + lead)), here reached (carrot larger)
    p = DetourParams(preview=0.0, carrot=1e3, lead=0.0)
    R = 13.0 + p.margin
    out, _, _ = detour_reference(_state(-50.0, 0.0), _ref(50.0, 0.0), OBSTACLE, p)
    w = out[0, 0:2]
    assert np.hypot(*w) == pytest.approx(R)  # on the detour circle
    assert (w - np.array([-50.0, 0.0])) @ w == pytest.approx(0.0, abs=1e-9)  # tangent


def test_preview_and_hysteresis() -> None:
    # the reference point itself is clear of r + margin = 28 m, its 30 m preview is not
    s, eta_d = _state(-60.0, 25.0), _ref(-40.0, 25.0)
    assert detour_reference(s, eta_d, OBSTACLE, NO_PREVIEW)[1] == -1
    assert detour_reference(s, eta_d, OBSTACLE, DetourParams())[1] == 0
    # a segment 29 m from the centre: clear for a new detour, still blocked for a running one
    s, eta_d = _state(-30.0, 29.0), _ref(30.0, 29.0)
    assert detour_reference(s, eta_d, OBSTACLE, NO_PREVIEW)[1] == -1
    held = detour_reference(s, eta_d, OBSTACLE, NO_PREVIEW, active=0, side=-1.0)
    assert held[1] == 0 and held[2] == -1.0  # the side is kept
    # once the centre is abeam or behind, a running detour ends even within the release gap
    s, eta_d = _state(5.0, 28.0), _ref(40.0, 28.0)
    assert detour_reference(s, eta_d, OBSTACLE, NO_PREVIEW, active=0, side=-1.0)[1] == -1
    s, eta_d = _state(-5.0, 28.0), _ref(40.0, 28.0)  # 5 m short of abeam: still held
    assert detour_reference(s, eta_d, OBSTACLE, NO_PREVIEW, active=0, side=-1.0)[1] == 0
    far = detour_reference(_state(-300.0, 0.0), _ref(30.0, 0.0), OBSTACLE, NO_PREVIEW)
    assert far[1] == -1  # beyond the lookahead


LEVEL = DetourParams(mode="level", margin=15.0, slope=1.0, smooth=2.0)


def _level_pass(obstacles: np.ndarray, params: DetourParams = LEVEL, step: float = 0.01):
    """The level reference along a pass of p_d North along x = -150 ... 150 m at 1 m/s:
    (p_d x (m), reference rows (n, 3, 3), blocking obstacle (n,), side (n,))."""
    xs = np.arange(-150.0, 150.0, step)
    rows, hits, sides = [], [], []
    for x in xs:
        out, hit, side = level_reference(_ref(x, 0.0), obstacles, params)
        rows.append(out)
        hits.append(hit)
        sides.append(side)
    return xs, np.array(rows), np.array(hits), np.array(sides)


@pytest.mark.parametrize("e", [0.0, 5.0, -12.0, 27.0])
def test_the_level_reference_stays_level_and_clears_the_circle(e: float) -> None:
    # an obstacle e m East (starboard) of a path heading North: the reference point moves
    # only sideways from p_d (never along the path), keeps |p - c| >= r + margin, rises at
    # most `slope` m per m, goes to the side away from the centre (on the path: port, West)
    obstacle = np.array([[0.0, e, 13.0]])
    xs, rows, hits, sides = _level_pass(obstacle)
    R = 13.0 + LEVEL.margin
    offset = rows[:, 0, 1]
    np.testing.assert_array_equal(rows[:, 0, 0], xs)  # level with p_d along the path
    assert np.all(np.hypot(rows[:, 0, 0], offset - e) >= R - 1e-9)  # clears the circle
    assert np.all(np.abs(rows[:, 1, 1]) <= LEVEL.slope + 1e-9)  # |o_dot| <= k u_d
    np.testing.assert_array_equal(rows[:, 0, 2], 0.0)  # heading rows kept
    np.testing.assert_array_equal(rows[:, 1, 0], 1.0)
    away = -1.0 if e >= 0.0 else 1.0
    assert np.all(offset * away >= 0.0) and np.all(sides[hits >= 0] == away)
    # the widest offset, abeam of the centre: R - |e| rounded, l ln(1 + exp((R - |e|) / l))
    ell = LEVEL.smooth
    peak = ell * math.log1p(math.exp((R - abs(e)) / ell))
    assert np.max(offset * away) == pytest.approx(peak, rel=1e-6)
    assert offset[np.argmin(np.abs(xs))] * away == pytest.approx(peak, rel=1e-6)
    # far off the obstacle: the path reference itself
    far = level_reference(_ref(-150.0, 0.0), obstacle, LEVEL)
    assert far[1] == -1 and far[2] == 0.0
    # the velocity and acceleration rows are the rates of the rows above them
    v_num = np.gradient(offset, xs)  # d/dt at 1 m/s
    a_num = np.gradient(rows[:, 1, 1], xs)
    cut = np.abs(offset) > 1e-2  # the cut of a foot's last 1e-3 m is left out
    assert np.max(np.abs(v_num - rows[:, 1, 1])[cut]) < 1e-3
    assert np.median(np.abs(a_num - rows[:, 2, 1])[cut]) < 1e-3


def test_the_level_offset_rounds_its_foot_and_obeys_the_slope() -> None:
    # an obstacle on the path: the offset starts smoothly (no jump of the reference
    # velocity), its steepest part is the slope k, and a gentler slope makes it longer
    obstacle = np.array([[0.0, 0.0, 13.0]])
    xs, rows, _, _ = _level_pass(obstacle)
    assert np.max(np.abs(np.diff(rows[:, 1, 1]))) < 0.01 * 0.2  # |o_ddot| dt, no jump
    assert np.max(np.abs(rows[:, 1, 1])) == pytest.approx(1.0, abs=1e-3)
    half = replace(LEVEL, slope=0.5)
    xs2, rows2, _, _ = _level_pass(obstacle, half)
    assert np.max(np.abs(rows2[:, 1, 1])) == pytest.approx(0.5, abs=1e-3)
    width = [float(np.ptp(x[np.abs(r[:, 0, 1]) > 1e-2])) for x, r in ((xs, rows), (xs2, rows2))]
    assert width[1] > width[0]


def test_the_level_offset_of_two_obstacles_is_continuous() -> None:
    # obstacles 40 m apart on either side of the path: the reference slaloms, never jumps,
    # and each obstacle is cleared where it alone needs the offset
    obstacles = np.array([[-20.0, 6.0, 13.0], [20.0, -6.0, 13.0]])
    xs, rows, hits, _ = _level_pass(obstacles)
    offset = rows[:, 0, 1]
    assert np.max(np.abs(np.diff(offset))) < 0.02  # 0.01 m steps of p_d, slope <= 1
    assert offset[np.argmin(np.abs(xs + 20.0))] < -20.0  # West of the first one
    assert offset[np.argmin(np.abs(xs - 20.0))] > 20.0  # East of the second
    assert set(hits[hits >= 0]) == {0, 1}


def test_the_level_margin_widens_where_the_current_pushes_onto_the_obstacle() -> None:
    # obstacle 5 m East of the path (passed on the West): a current force pushing East,
    # onto it, widens the circle by `upstream` times its East component over PUSH_REF (at
    # most 1); pushing West, not
    obstacle = np.array([[0.0, 5.0, 13.0]])
    p = replace(LEVEL, upstream=6.0)
    eta_d = _ref(0.0, 0.0)  # abeam of the centre: the offset is the circle's top

    def offset(push: np.ndarray | None, params: DetourParams = p) -> float:
        return float(level_reference(eta_d, obstacle, params, push)[0][0, 1])

    plain = offset(None)
    assert plain == pytest.approx(-(13.0 + 15.0 - 5.0), abs=1e-3)
    assert offset(np.array([0.0, PUSH_REF])) == pytest.approx(plain - 6.0, abs=1e-3)
    assert offset(np.array([0.0, 3.0 * PUSH_REF])) == pytest.approx(plain - 6.0, abs=1e-3)
    half = np.array([-200.0, 0.5 * PUSH_REF])  # the along-path part does not count
    assert offset(half) == pytest.approx(plain - 3.0, abs=1e-3)
    assert offset(np.array([0.0, -80.0])) == plain  # away from the obstacle
    assert offset(np.array([0.0, 80.0]), LEVEL) == plain  # upstream 0: off


def test_detour_dispatches_on_the_mode() -> None:
    s, eta_d = _state(-6.0, -26.0), _ref(-5.0, 0.0)  # the ferry near its level point
    level = Detour(LEVEL)
    got = level(s, eta_d, OBSTACLE)
    want = level_reference(eta_d, OBSTACLE, LEVEL)
    np.testing.assert_array_equal(got, want[0])
    assert (level.active, level.side, level.active_steps) == (0, -1.0, 1)
    assert got[0, 0] == eta_d[0, 0] and got[0, 1] < -20.0  # level with p_d, West
    carrot = Detour(DetourParams())(s, eta_d, OBSTACLE)  # the default: the carrot
    assert np.hypot(*(carrot[0, 0:2] - s[0:2])) == pytest.approx(DetourParams().carrot)


def test_a_ferry_cut_off_from_the_level_point_goes_round_by_the_carrot() -> None:
    # the level point is beside the obstacle (West), the ferry still 30 m South of it on the
    # path: the straight way to the point passes within r + guard of the centre, so the
    # reference is the carrot round the circle, on the level point's side; from beside the
    # obstacle the way is clear and the level point itself is passed on
    level = Detour(LEVEL)
    eta_d = _ref(0.0, 0.0)
    behind = level(_state(-30.0, 0.0), eta_d, OBSTACLE)
    assert level.cut_off == 0 and level.cut_off_steps == 1 and level.side == -1.0
    step = behind[0, 0:2] - np.array([-30.0, 0.0])
    assert np.hypot(*step) == pytest.approx(LEVEL.carrot) and step[1] < 0.0  # West
    beside = level(_state(-2.0, -27.0), eta_d, OBSTACLE)
    assert level.cut_off == -1 and level.active == 0 and level.cut_off_steps == 1
    np.testing.assert_array_equal(beside, level_reference(eta_d, OBSTACLE, LEVEL)[0])
    # the cut-off's circle: r + cut_margin (here its tangent point, the carrot being longer)
    wide = Detour(replace(LEVEL, cut_margin=25.0, guard=12.0, carrot=1e3, lead=0.0))
    w = wide(_state(-50.0, 0.0), eta_d, OBSTACLE)[0, 0:2]
    assert wide.cut_off == 0 and np.hypot(*w) == pytest.approx(13.0 + 25.0)
    assert (w - np.array([-50.0, 0.0])) @ w == pytest.approx(0.0, abs=1e-9) and w[1] < 0.0
    # a ferry a little inside the circle on the way round (within guard) is not cut off
    close = Detour(LEVEL)
    close(_state(-5.0, -20.0), _ref(-3.0, 0.0), OBSTACLE)
    assert close.cut_off == -1 and close.active == 0


@pytest.mark.parametrize(
    "kw",
    [
        {"margin": -1.0}, {"guard": -1.0}, {"cut_margin": -2.0}, {"cut_margin": "5"},
        {"lead": 2.0}, {"carrot": 0.0}, {"preview": math.nan}, {"speed": -0.1},
        {"mode": "zigzag"}, {"slope": 0.0}, {"smooth": -1.0}, {"slope": "1"},
    ],
)  # fmt: skip
def test_bad_detour_settings(kw: dict) -> None:
    with pytest.raises(GymConfigError, match="detour"):
        DetourParams(**kw)
    with pytest.raises(ParameterError, match="inner must be a PlantPolicy"):
        DetourPolicy(object())  # type: ignore[arg-type]


@pytest.mark.slow
def test_detour_ends_the_shield_deadlock() -> None:
    # an obstacle dead on the path 60 m ahead, a weak following current (0.3 m/s): under
    # the "full+lag" shield the plain DP law stops in front of it for good; detoured, the
    # ferry goes round, never stuck and without a collision
    base = benchmark_scenario()
    c = base.path.point(60.0)
    sc = base.replace(obstacles=(Circle(float(c[0]), float(c[1]), 13.0),), duration=150.0,
                      U_c=0.3)  # fmt: skip
    robust, cbf = barrier_config("full+lag")
    out = {}
    for detour in (False, True):
        env = Shield(ASVFerryEnv(scenario=sc), robust=robust, cbf=cbf)
        pol = DPAllocation(env)
        if detour:
            pol = DetourPolicy(pol)
        m, _, h = run_episode(Rig(env, pol, 1, None, True), seed=0, keep_history=True)
        out[detour] = (m, base.path.project(h.eta[-1, 0:2]), pol)
    (plain, theta_plain, _), (det, theta_det, pol) = out[False], out[True]
    assert plain.t_stuck_max > 60.0 and theta_plain < 60.0  # stopped before the obstacle
    assert det.t_stuck == 0.0 and not det.collision and theta_det > 120.0  # went round
    assert pol.active_steps > 0
