"""The deadlock remedy of the nominal layer (baselines.detour): the detoured reference on
hand-built geometry, and that under the shield it ends a deadlock that the plain nominal
does not leave (time stuck, benchmarks.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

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


@pytest.mark.parametrize(
    "kw",
    [{"margin": -1.0}, {"lead": 2.0}, {"carrot": 0.0}, {"preview": math.nan}, {"speed": -0.1}],
)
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
