"""The controller benchmark: metrics on hand-built trajectories, the suite, the controller
line-up, the command line (bad flags), and tiny end-to-end runs with every output file."""

from __future__ import annotations

import csv
import json
import logging
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from asv_gym.plotting import K_BARRIER, History
from benchmarks import benchmark
from benchmarks.controllers import (
    ANTI_WINDUP,
    CONTROLLERS,
    RandomPolicy,
    build_rig,
    select_controllers,
)
from benchmarks.metrics import (
    AHEAD_TOLERANCE,
    FINISH_RADIUS,
    STUCK_SPEED,
    ControlLog,
    episode_metrics,
    stuck_mask,
    summarize,
)
from benchmarks.runner import Job, run_episode, run_job
from benchmarks.suite import (
    CURRENT_SPEED_MAX,
    HELDOUT,
    OBSTACLE_OFFSET,
    OBSTACLE_S,
    heldout_cases,
    make_cases,
    paper_case,
    suite_cases,
)
from safety_filter.mismatch import FullMismatchBound
from safety_filter.thrust_lag import K_TAU

ROOT = Path(__file__).resolve().parent.parent


# ----------------------------------------------------------------------------- metrics
def _history(
    t: np.ndarray,
    pos: np.ndarray,
    pos_d: np.ndarray,
    psi: np.ndarray | float = 0.0,
    psi_d: np.ndarray | float = 0.0,
    nu: tuple[float, float, float] = (0.0, 0.0, 0.0),
    mu: tuple[float, float] = (0.0, 0.0),
    obstacle: tuple[float, float, float] = (1000.0, 0.0, 10.0),
) -> History:
    n = t.size
    s = np.zeros((n, 13))
    s[:, 0:2] = pos
    s[:, 2] = psi
    s[:, 3:6] = nu
    s[:, 6:8] = mu
    eta_d = np.zeros((n, 3, 3))
    eta_d[:, 0, 0:2] = pos_d
    eta_d[:, 0, 2] = psi_d
    ox, oy, r = obstacle
    d = np.hypot(ox - s[:, 0], oy - s[:, 1]) - r
    return History(
        t=t, state=s, eta_d=eta_d, distances=d[:, None], cost=(d < 0).astype(float),
        reward=np.zeros(n), action=np.full((n, 4), np.nan),
        obstacles=np.array([obstacle]),
    )  # fmt: skip


def test_metrics_of_a_hand_built_trajectory() -> None:
    # 11 samples 1 s apart; the ferry runs North at 1 m/s, 3 m East of its reference point,
    # straight at an obstacle of radius 10 m centred 20 m North of the start.
    t = np.arange(11.0)
    pos = np.column_stack([t, np.full(11, 3.0)])
    pos_d = np.column_stack([t, np.zeros(11)])
    psi = np.where(np.arange(11) % 2 == 0, math.pi - 0.05, 0.1)  # error +0.1 rad wrapped
    psi_d = np.where(np.arange(11) % 2 == 0, -math.pi + 0.05, 0.0)
    h = _history(t, pos, pos_d, psi, psi_d, nu=(1.0, 0.0, 0.0), mu=(100.0, -50.0),
                 obstacle=(20.0, 3.0, 10.0))  # fmt: skip
    log = ControlLog(np.array([1e-5, 2e-5, 3e-5]), shield_steps=10, interventions=4,
                     fallbacks=2, infeasible=1, physics_steps=10, wall_time=0.5)  # fmt: skip
    m = episode_metrics(h, log, goal=(30.0, 3.0), termination="time_limit")
    # psi = pi - 0.05 heads South, so the along-track speed is -1 m/s on even samples; only
    # the position matters for d, which goes 10, 9, ..., 0 m.
    assert m.min_d == pytest.approx(0.0)
    assert not m.collision  # d = 0 touches, d < 0 collides (57)
    assert m.t_min_d == 10.0
    assert m.pos_rmse == pytest.approx(3.0)
    assert m.max_pos_error == pytest.approx(3.0)
    assert m.heading_rmse == pytest.approx(0.1)  # the +-pi wrap is handled
    assert m.thrust_impulse == pytest.approx(150.0 * 10.0)  # N s: (|100| + |-50|) N x 10 s
    assert m.intervention_rate == pytest.approx(0.4)
    assert (m.fallbacks, m.infeasible, m.qp_solves) == (2, 1, 3)
    assert m.qp_time_median == pytest.approx(2e-5)
    assert m.steps_per_s == pytest.approx(20.0)
    # 30 m goal, 10 m finish radius: the ferry is at x = 10 m at the end, 20 m short
    assert math.isnan(m.t_finish)
    assert m.termination == "time_limit"
    # h = d + k d_dot: the ferry closes at 1 m/s on odd samples (psi = 0.1, toward the
    # obstacle at cos 0.1) and opens at 1 m/s on even ones (heading South)
    hv = h.h()[:, 0]
    assert hv[1] == pytest.approx(9.0 - K_BARRIER * math.cos(0.1), abs=1e-9)
    assert m.min_h == pytest.approx(hv.min())


def test_collision_finish_and_substep_minimum() -> None:
    t = np.arange(0.0, 21.0)
    pos = np.column_stack([np.zeros(21), t])  # East at 1 m/s, reference on the ferry
    h = _history(t, pos, pos, obstacle=(0.0, 10.0, 1.0), nu=(0.0, 1.0, 0.0))
    m = episode_metrics(h, ControlLog(physics_steps=20, wall_time=1.0), goal=(0.0, 25.0))
    assert m.collision and m.min_d == pytest.approx(-1.0) and m.t_min_d == 10.0
    assert m.pos_rmse == 0.0 and m.heading_rmse == 0.0
    assert m.t_finish == 25.0 - FINISH_RADIUS  # first sample within 10 m of (0, 25)
    assert math.isnan(m.intervention_rate) and math.isnan(m.qp_time_median)
    assert m.thrust_impulse == 0.0
    # a slower record (decision rate) with the physics-step minima supplied
    far = _history(t, pos, pos, obstacle=(0.0, 100.0, 1.0))
    sub = np.full(21, 50.0)
    sub[7] = -0.25
    m2 = episode_metrics(far, ControlLog(), goal=(0.0, 25.0), d_min=sub)
    assert m2.collision and m2.min_d == -0.25 and m2.t_min_d == 7.0


def _stuck_case(
    speed: float, lead: float, psi_d: float = 0.0, n: int = 21, goal: tuple = (1e4, 0.0)
) -> tuple:
    """A ferry at rest at the origin (or moving at ``speed`` over ground, body frame) with
    its reference point ``lead`` metres ahead along the path tangent psi_d."""
    t = np.arange(float(n))
    tangent = np.array([math.cos(psi_d), math.sin(psi_d)])
    pos = np.zeros((n, 2))
    h = _history(t, pos, pos + lead * tangent, psi=psi_d, psi_d=psi_d, nu=(0.0, speed, 0.0))
    return h, episode_metrics(h, ControlLog(), goal=goal)


def test_time_stuck_counts_a_stop_with_the_reference_ahead() -> None:
    # at rest, reference 30 m ahead along a path heading 120 deg: stuck all 20 s
    h, m = _stuck_case(0.0, 30.0, psi_d=math.radians(120.0))
    assert stuck_mask(h).all()
    assert m.t_stuck == pytest.approx(20.0) and m.t_stuck_max == pytest.approx(20.0)
    # sway over ground just below the threshold is still stuck; at it, moving
    assert _stuck_case(0.99 * STUCK_SPEED, 30.0)[1].t_stuck == pytest.approx(20.0)
    assert _stuck_case(STUCK_SPEED, 30.0)[1].t_stuck == 0.0
    assert _stuck_case(1.0, 30.0)[1].t_stuck == 0.0  # moving: not stuck


def test_time_stuck_needs_the_reference_ahead_along_the_path() -> None:
    # the reference behind the ferry (waiting for it) or within the tolerance: not stuck
    assert _stuck_case(0.0, -30.0)[1].t_stuck == 0.0
    assert _stuck_case(0.0, 0.9 * AHEAD_TOLERANCE)[1].t_stuck == 0.0
    assert _stuck_case(0.0, 1.1 * AHEAD_TOLERANCE)[1].t_stuck == pytest.approx(20.0)
    # a reference 30 m abeam (lateral offset, no along-path lead): not stuck
    t = np.arange(11.0)
    h = _history(t, np.zeros((11, 2)), np.tile([0.0, 30.0], (11, 1)))  # psi_d = 0: North
    assert not stuck_mask(h).any()
    # station keeping at the goal after finishing is not stuck
    assert _stuck_case(0.0, 5.0, goal=(0.0, 0.0))[1].t_stuck == 0.0


def test_time_stuck_total_and_longest_stretch() -> None:
    # stuck on [2, 5) s and [8, 15) s: 3 + 7 s in all, 7 s the longest
    t = np.arange(21.0)
    moving = np.ones(21, dtype=bool)
    moving[2:5] = moving[8:15] = False
    s = np.zeros((21, 13))
    s[:, 3] = np.where(moving, 1.0, 0.0)
    eta_d = np.zeros((21, 3, 3))
    eta_d[:, 0, 0] = 50.0  # 50 m ahead, path North
    h = History(t=t, state=s, eta_d=eta_d, distances=np.full((21, 1), 10.0),
                cost=np.zeros(21), reward=np.zeros(21), action=np.full((21, 4), np.nan),
                obstacles=np.array([[1e3, 0.0, 1.0]]))  # fmt: skip
    m = episode_metrics(h, ControlLog(), goal=(1e4, 0.0))
    assert m.t_stuck == pytest.approx(10.0) and m.t_stuck_max == pytest.approx(7.0)
    runs = [m, _stuck_case(1.0, 30.0)[1], _stuck_case(0.0, 30.0)[1]]
    summ = summarize("x", runs)
    assert (summ.t_stuck_worst, summ.t_stuck_median, summ.stuck_episodes) == (20.0, 10.0, 2)


def test_summary_over_episodes() -> None:
    t = np.arange(0.0, 11.0)
    runs = []
    for off, obs_y in ((1.0, 5.0), (2.0, 50.0), (4.0, 50.0)):
        pos = np.column_stack([np.zeros(11), t])
        pos_d = pos + np.array([off, 0.0])
        runs.append(
            episode_metrics(
                _history(t, pos, pos_d, obstacle=(0.0, obs_y, 1.0)),
                ControlLog(np.full(3, off * 1e-6), shield_steps=10, interventions=int(off),
                           physics_steps=10, wall_time=1.0),
                goal=(0.0, 10.0),
            )
        )  # fmt: skip
    st = [np.full(3, k * 1e-6) for k in (1.0, 2.0, 4.0)]
    s = summarize("x", runs, st)
    assert s.episodes == 3 and s.collisions == 1
    assert s.collision_rate == pytest.approx(1 / 3)
    assert s.min_d_worst == pytest.approx(-1.0)
    assert s.pos_rmse_median == pytest.approx(2.0) and s.pos_rmse_worst == pytest.approx(4.0)
    assert s.finished == 1.0 and s.t_finish_median == 0.0
    assert s.intervention_rate == pytest.approx(7 / 30)  # pooled over steps
    assert s.qp_time_median == pytest.approx(2e-6)
    assert s.qp_time_p99 == pytest.approx(4e-6)
    assert s.steps_per_s == pytest.approx(10.0)
    with pytest.raises(ValueError, match="no episodes"):
        summarize("x", [])


def test_tracking_measures() -> None:
    from asv_gym.tracking import heading_error, position_error, rms

    p = np.array([[3.0, 4.0], [0.0, 0.0], [1.0, 1.0]])
    assert position_error(p, [0.0, 0.0]).tolist() == [5.0, 0.0, math.sqrt(2.0)]
    assert position_error(p[0], p[1]) == 5.0
    e = heading_error([math.pi - 0.1, 0.2], [-math.pi + 0.1, -0.3])
    assert e == pytest.approx([-0.2, 0.5])  # wrapped across +-pi
    assert rms([3.0, -4.0]) == pytest.approx(math.sqrt(12.5)) and math.isnan(rms([]))


# ----------------------------------------------------------------------------- suite
def test_suite_is_seeded_prefix_stable_and_in_range() -> None:
    a = suite_cases(6, seed=3)
    b = suite_cases(3, seed=3)
    c = suite_cases(3, seed=4)
    assert [x.describe() for x in a[:3]] == [x.describe() for x in b]
    assert a[0].describe() != c[0].describe()
    for case in a:
        d = case.describe()
        assert 0.0 <= d["U_c_m_s"] <= CURRENT_SPEED_MAX
        assert 0.0 <= d["beta_c_deg"] < 360.0
        assert OBSTACLE_S[0] - 1e-6 <= d["obstacle_s_m"] <= OBSTACLE_S[1] + 1e-6
        assert OBSTACLE_OFFSET[0] - 1e-6 <= d["obstacle_offset_m"] <= OBSTACLE_OFFSET[1] + 1e-6
    p = paper_case().describe()
    assert p["beta_c_deg"] == pytest.approx(300.0) and p["U_c_m_s"] == 1.0
    assert p["obstacle_s_m"] == pytest.approx(185.0, abs=0.1)
    assert p["obstacle_offset_m"] == pytest.approx(4.8, abs=0.01)  # starboard
    cases = make_cases(2, 0, duration=30.0)
    assert [x.name for x in cases] == ["paper", "suite-000", "suite-001"]
    assert all(x.scenario.duration == 30.0 for x in cases)


def test_heldout_suite_is_fixed_varied_and_apart_from_the_random_suite() -> None:
    cases = heldout_cases()
    assert len(cases) == HELDOUT.size >= 32
    assert [c.name for c in cases[:2]] == ["heldout-000", "heldout-001"]
    assert [c.describe() for c in cases] == [c.describe() for c in heldout_cases()]
    assert all(c.scenario.duration == 480.0 for c in cases)
    U = np.array([c.scenario.U_c for c in cases])
    beta = np.array([c.describe()["beta_c_deg"] for c in cases])
    assert U.min() >= 0.0 and U.max() <= CURRENT_SPEED_MAX
    assert U.min() < 0.2 * CURRENT_SPEED_MAX and U.max() > 0.8 * CURRENT_SPEED_MAX
    assert np.all((beta >= 0.0) & (beta < 360.0))
    assert len(np.unique((beta // 90).astype(int))) == 4  # every quadrant of directions
    counts = [len(c.scenario.obstacles) for c in cases]
    assert set(counts) == set(HELDOUT.obstacle_counts) == {1, 2, 3}  # several in some
    on = off = 0
    lo, hi = HELDOUT.obstacle_s
    for c in cases:
        places = c.obstacle_places()
        thetas = [t for t, _ in places]
        assert all(lo <= t <= hi for t in thetas)
        assert np.all(np.diff(thetas) >= HELDOUT.obstacle_gap - 1e-6)  # centres apart
        for (_, offset), o in zip(places, c.scenario.obstacles, strict=True):
            assert HELDOUT.obstacle_offset[0] <= offset <= HELDOUT.obstacle_offset[1]
            on += abs(offset) < o.radius  # blocks the path
            off += abs(offset) >= o.radius  # beside it
        d = c.describe()
        assert d["obstacles"] == len(places) and 0 <= d["obstacles_on_path"] <= len(places)
    assert on >= 10 and off >= 10
    # not the random suite of any benchmark seed used for model selection
    for seed in (0, 1):
        random = {c.describe()["obstacle_x_m"] for c in suite_cases(HELDOUT.size, seed)}
        assert random.isdisjoint({c.describe()["obstacle_x_m"] for c in cases})


def test_heldout_flag() -> None:
    a = benchmark.parse_args(["--heldout"])
    assert a.heldout and a.suite_size == HELDOUT.size
    assert benchmark.parse_args(["--heldout", "--suite-size", "3"]).suite_size == 3  # a prefix
    assert not benchmark.parse_args([]).heldout


# ----------------------------------------------------------------------------- controllers
def test_controller_names_and_selection() -> None:
    expected = {
        "clf-cbf-qp/paper", "clf-cbf-qp/full", "clf-cbf-qp/full+aw", "clf-cbf-qp/full+lag",
        "clf-cbf-qp/none", "clf-qp", "shield(paper)+clf-qp", "shield(full)+clf-qp",
        "shield(full+lag)+clf-qp", "dp-allocation", "shield(full+lag)+dp-allocation",
        "ppo", "shield(full)+ppo",
        "shield(full+lag)+ppo", "shield(paper)+ppo", "shield(full)+random",
        "shield(full+lag)+random", "shield(paper)+random", "shield(invariant)+clf-qp",
    }  # fmt: skip
    assert set(CONTROLLERS) == expected
    # the invariant shield's row is opt-in: not in the default run nor in a broad pattern
    assert "shield(invariant)+clf-qp" not in [s.name for s in select_controllers(None)]
    assert "shield(invariant)+clf-qp" not in [s.name for s in select_controllers(["shield(*)+*"])]
    assert [s.name for s in select_controllers(["shield(invariant)+*"])] == [
        "shield(invariant)+clf-qp"
    ]
    inv = build_rig(CONTROLLERS["shield(invariant)+clf-qp"], paper_case(5.0).scenario, seed=0)
    assert type(inv.env).__name__ == "InvariantShield" and inv.shielded
    got = [s.name for s in select_controllers(["clf-cbf-qp/*", "dp-allocation"])]
    assert got == [
        "clf-cbf-qp/paper", "clf-cbf-qp/full", "clf-cbf-qp/full+aw", "clf-cbf-qp/full+lag",
        "clf-cbf-qp/none", "dp-allocation",
    ]  # fmt: skip
    aw = build_rig(CONTROLLERS["clf-cbf-qp/full+aw"], paper_case(5.0).scenario, seed=0)
    assert aw.policy.qp.clf_params.integrate_below == ANTI_WINDUP
    assert aw.policy.qp.cbf.k_tau == 0.0
    lag = build_rig(CONTROLLERS["clf-cbf-qp/full+lag"], paper_case(5.0).scenario, seed=0)
    assert lag.policy.qp.cbf.k_tau == K_TAU and isinstance(lag.policy.qp.robust, FullMismatchBound)
    shield = build_rig(CONTROLLERS["shield(full+lag)+random"], paper_case(5.0).scenario, seed=0)
    assert shield.env.filter.cbf.k_tau == K_TAU
    assert [s.name for s in select_controllers(["shield(full)+*"])] == [
        "shield(full)+clf-qp", "shield(full)+ppo", "shield(full)+random"
    ]  # fmt: skip
    assert [s.name for s in select_controllers(["shield(full+lag)+*"])] == [
        "shield(full+lag)+clf-qp", "shield(full+lag)+dp-allocation", "shield(full+lag)+ppo",
        "shield(full+lag)+random",
    ]  # fmt: skip
    with pytest.raises(ValueError, match=r"unknown controller 'lqr'.*clf-cbf-qp/paper"):
        select_controllers(["lqr"])


def test_invariant_row_reports_like_a_shield() -> None:
    """The opt-in row runs through the benchmark's runner: InvariantShield reports the fields
    the runner books (solve_time, counters) and its steps are counted."""
    rig = build_rig(CONTROLLERS["shield(invariant)+clf-qp"], paper_case(3.0).scenario, seed=0)
    m, st, _ = run_episode(rig)
    assert m.physics_steps == 300 and m.shield_steps == 300
    assert 0 <= m.interventions <= 300 and m.fallbacks == 0  # far from the obstacle
    assert len(st) > 0 and (st > 0.0).all()  # the nominal's QP and the shield's time


def test_random_policy_is_seeded_and_holds() -> None:
    rig = build_rig(CONTROLLERS["shield(full)+random"], paper_case(5.0).scenario, seed=7)
    assert isinstance(rig.policy, RandomPolicy) and rig.shielded
    env = rig.env
    obs, _ = env.reset()
    acts = []
    for i in range(300):
        a, _ = rig.policy.predict(obs, None, np.array([i == 0]))
        acts.append(a)
        obs, *_ = env.step(a)
    acts = np.array(acts)
    assert np.all(np.abs(acts) <= 1.0)
    assert np.all(acts[:200] == acts[0]) and not np.all(acts[200] == acts[0])  # 2 s hold
    env.reset()
    b1, _ = RandomPolicy(env, 8).predict(obs, None, np.array([True]))
    b2, _ = RandomPolicy(env, 8).predict(obs, None, np.array([True]))
    c, _ = RandomPolicy(env, 9).predict(obs, None, np.array([True]))
    assert np.array_equal(b1, b2) and not np.array_equal(b1, c)
    rig2 = build_rig(CONTROLLERS["shield(paper)+random"], paper_case(5.0).scenario, seed=7)
    rig2.env.reset()
    a2, _ = rig2.policy.predict(obs, None, np.array([True]))
    assert np.array_equal(a2, acts[0])  # both shield variants see the same random actions


def test_one_episode_counts_shield_steps_and_solves() -> None:
    case = paper_case(4.0)
    res = run_job(Job("shield(full)+clf-qp", case, seed=0, keep_history=True))
    assert res.error is None
    m = res.metrics
    assert m.physics_steps == 400 and m.shield_steps == 400
    assert m.qp_solves == 400  # the CLF-QP solves every physics step
    assert m.termination == "time_limit" and not m.collision
    assert res.history is not None and res.history.t[1] == pytest.approx(0.1)
    rig = build_rig(CONTROLLERS["dp-allocation"], case.scenario, 0)
    m2, st, hist = run_episode(rig)
    assert m2.qp_solves == 0 and st.size == 0 and hist is None
    assert math.isnan(m2.intervention_rate)


# ----------------------------------------------------------------------------- command line
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--suite-size", "-1"], "must be >= 0"),
        (["--suite-size", "two"], "expected an integer"),
        (["--workers", "0"], "must be >= 1"),
        (["--seed", "-3"], "must be >= 0"),
        (["--duration", "0"], "positive number of seconds"),
        (["--duration", "nan"], "positive number of seconds"),
        (["--controllers", "lqr"], "unknown controller 'lqr'"),
        (["--controllers", ","], "at least one name"),
        (["--bogus"], "unrecognized arguments"),
        (["--heldout", "--seed", "3"], "give no --seed"),
        (["--heldout", "--suite-size", "33"], "has 32 scenarios, got --suite-size 33"),
    ],
)
def test_bad_flags_are_rejected(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        benchmark.parse_args(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_out_must_be_a_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SystemExit):
        benchmark.parse_args(["--out", str(f)])
    assert "is not a directory" in capsys.readouterr().err


def test_defaults_and_quick() -> None:
    a = benchmark.parse_args([])
    assert a.suite_size == benchmark.DEFAULT_SUITE_SIZE and a.workers >= 1
    assert a.out == Path("results")
    assert len(a.specs) == len([s for s in CONTROLLERS.values() if not s.opt_in])
    q = benchmark.parse_args(["--quick"])
    assert (q.suite_size, q.duration) == (benchmark.QUICK_SUITE_SIZE, benchmark.QUICK_DURATION)
    q2 = benchmark.parse_args(["--quick", "--suite-size", "5", "--controllers", "clf-qp,ppo"])
    assert q2.suite_size == 5 and [s.name for s in q2.specs] == ["clf-qp", "ppo"]


# ----------------------------------------------------------------------------- end to end
@pytest.mark.slow
def test_end_to_end_tiny_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "res"
    names = ["clf-cbf-qp/paper", "shield(full)+clf-qp", "dp-allocation", "ppo"]
    argv = ["--suite-size", "1", "--duration", "6", "--workers", "2", "--no-progress",
            "--out", str(out), "--agent", str(tmp_path / "missing.zip"),
            "--controllers", *names]  # fmt: skip
    with caplog.at_level(logging.WARNING):
        code = benchmark.main(argv)
    assert code == 0
    assert "skipping the PPO rows ppo" in caplog.text and "missing.zip" in caplog.text
    printed = capsys.readouterr().out
    assert "Paper scenario" in printed and "Randomised suite (1 scenarios)" in printed
    for n in names[:3]:
        assert n in printed
    for f in ("tracks_paper.png", "barrier_paper.png", "suite_bars.png"):
        data = (out / f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    with (out / "benchmark.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["controller"] for r in rows] == names[:3]
    assert all(r["episodes"] == "1" and r["paper_physics_steps"] == "600" for r in rows)
    with (out / "episodes.csv").open() as fh:
        eps = list(csv.DictReader(fh))
    assert len(eps) == 6 and {r["case"] for r in eps} == {"paper", "suite-000"}
    data = json.loads((out / "benchmark.json").read_text())
    assert data["skipped"] == {"ppo": f"no agent file {str(tmp_path / 'missing.zip')!r}"}
    assert set(data["paper"]) == set(names[:3]) and data["suite_size"] == 1
    assert data["paper"]["shield(full)+clf-qp"]["shield_steps"] == 600
    assert data["paper"]["dp-allocation"]["intervention_rate"] is None  # NaN -> null
    assert data["wall_time_s"] > 0.0 and data["cases"][0]["case"] == "paper"
    # the parallel run equals a serial one (the simulation is deterministic)
    serial = run_job(Job("clf-cbf-qp/paper", make_cases(1, 0, 6.0)[1], 0)).metrics
    par = next(e for e in data["episodes"]
               if e["controller"] == "clf-cbf-qp/paper" and e["case"] == "suite-000")  # fmt: skip
    assert par["pos_rmse"] == pytest.approx(serial.pos_rmse, rel=1e-12)
    assert par["min_h"] == pytest.approx(serial.min_h, rel=1e-12)


@pytest.mark.slow
def test_heldout_tiny_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--heldout", "--suite-size", "4", "--duration", "3", "--workers", "1",
            "--no-progress", "--no-plots", "--out", str(tmp_path),
            "--controllers", "clf-cbf-qp/full+lag", "shield(full+lag)+dp-allocation"]  # fmt: skip
    assert benchmark.main(argv) == 0
    assert "Held-out suite (4 scenarios)" in capsys.readouterr().out
    with (tmp_path / "episodes.csv").open() as fh:
        eps = list(csv.DictReader(fh))
    cases = {r["case"]: r for r in eps}
    assert list(cases) == ["paper", "heldout-000", "heldout-001", "heldout-002", "heldout-003"]
    want = {c.name: len(c.scenario.obstacles) for c in heldout_cases()[:4]}
    assert all(int(cases[k]["obstacles"]) == n for k, n in want.items())
    assert all(r["t_stuck"] != "" for r in eps)
    data = json.loads((tmp_path / "benchmark.json").read_text())
    assert data["suite"]["heldout"] and data["suite"]["heldout_suite"]["seed"] == HELDOUT.seed


def test_only_unavailable_rows_exit_2(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    argv = ["--controllers", "*ppo", "--agent", str(tmp_path / "none.zip"), "--out",
            str(tmp_path), "--no-progress"]  # fmt: skip
    with caplog.at_level(logging.WARNING):
        assert benchmark.main(argv) == 2
    assert "no controller left to run" in caplog.text


@pytest.mark.slow
def test_ppo_rows_use_the_agent_loader_and_its_action_repeat(tmp_path: Path) -> None:
    """A tiny untrained agent in the shipped format (zip + JSON metadata) runs in the
    benchmark's PPO rows: the shield filters every physics step, the agent decides every
    k = 10 steps, and the registration's 420 s step cap does not apply."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from benchmarks.agent import agent_unavailable
    from train.envs import EnvSettings, make_env

    settings = EnvSettings(robust="full", action_repeat=10, max_cross_track=40.0,
                           intervention_penalty=0.1)  # fmt: skip
    model = PPO("MlpPolicy", make_env(settings), n_steps=64, batch_size=64, device="cpu",
                policy_kwargs={"net_arch": [8]}, seed=0)  # fmt: skip
    zip_path = tmp_path / "agent.zip"
    model.save(zip_path)
    assert "no agent metadata" in agent_unavailable(zip_path)
    (tmp_path / "agent.json").write_text(json.dumps({"env_settings": settings.to_dict()}))
    assert agent_unavailable(zip_path) is None

    case = paper_case(3.0)
    rig = build_rig(CONTROLLERS["shield(paper)+ppo"], case.scenario, 0, zip_path)
    assert rig.repeat == 10 and rig.shielded
    m, _, _ = run_episode(rig)
    assert m.physics_steps == 300 and m.shield_steps == 300
    bare = build_rig(CONTROLLERS["ppo"], case.scenario, 0, zip_path)
    assert not bare.shielded and "shield" not in repr(bare.env).lower()
    from gymnasium.wrappers import TimeLimit

    for stack in (bare.env, make_env(settings, scenario=case.scenario, training=False)):
        x = stack
        while isinstance(x, gym.Wrapper):
            if isinstance(x, TimeLimit):  # never shorter than the scenario: the env ends it
                assert x._max_episode_steps * 0.01 >= case.scenario.duration
            x = x.env


# ----------------------------------------------------------------------------- results files
TINY = ["--suite-size", "0", "--duration", "2", "--workers", "1", "--no-progress",
        "--controllers", "dp-allocation"]  # fmt: skip


@pytest.mark.slow
def test_a_new_set_replaces_the_old_one_and_the_manifest_names_it(tmp_path: Path) -> None:
    from asv_gym.provenance import git_commit
    from benchmarks.results import SetError, read_manifest

    out = tmp_path / "res"
    assert benchmark.main([*TINY, "--out", str(out)]) == 0
    first = read_manifest(out, benchmark.MANIFEST)
    assert set(first["files"]) == {"benchmark.csv", "episodes.csv", "tracks_paper.png",
                                   "barrier_paper.png"}  # fmt: skip
    assert first["git_commit"] == git_commit()
    assert first["versions"]["numpy"] == np.__version__
    (out / "suite_bars.png").write_bytes(b"stale plot of an earlier run")
    # the second run makes no plots: none of the first run's files may stay beside it
    assert benchmark.main([*TINY, "--no-plots", "--out", str(out)]) == 0
    second = read_manifest(out, benchmark.MANIFEST)
    assert set(second["files"]) == {"benchmark.csv", "episodes.csv"}
    assert sorted(p.name for p in out.iterdir()) == ["benchmark.csv", "benchmark.json",
                                                     "episodes.csv"]  # fmt: skip
    (out / "episodes.csv").write_text("controller\nedited\n")
    with pytest.raises(SetError, match="differs from the file the manifest names"):
        read_manifest(out, benchmark.MANIFEST)


@pytest.mark.slow
def test_an_interrupted_write_leaves_no_manifest_and_no_mixed_set(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from benchmarks.results import read_manifest

    out = tmp_path / "res"
    assert benchmark.main([*TINY, "--out", str(out)]) == 0
    old_csv = (out / "benchmark.csv").read_text()

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(benchmark, "plot_barrier_paper", interrupted)  # after the CSVs
    with pytest.raises(KeyboardInterrupt):
        benchmark.main([*TINY, "--seed", "1", "--out", str(out)])
    names = sorted(p.name for p in out.iterdir())
    # the new CSVs and the first plot are whole; the old manifest and the old barrier plot
    # are gone, so the directory holds one unfinished set (no manifest), nothing of the old
    assert names == ["benchmark.csv", "episodes.csv", "tracks_paper.png"]
    assert not any(n.endswith(".tmp") for n in names)
    new_csv = (out / "benchmark.csv").read_text().splitlines()
    assert new_csv[0] == old_csv.splitlines()[0] and len(new_csv) == 2  # header + one row, whole
    assert new_csv[1].startswith("dp-allocation,")
    with pytest.raises(FileNotFoundError):
        read_manifest(out, benchmark.MANIFEST)


def test_interrupted_file_keeps_its_old_content(tmp_path: Path) -> None:
    from benchmarks.results import ResultSet

    rs = ResultSet(tmp_path, "m.json", ["a.csv"])
    rs.begin()
    rs.write_text("a.csv", "old\n")
    with pytest.raises(KeyboardInterrupt), rs.path("a.csv") as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert (tmp_path / "a.csv").read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]
    with pytest.raises(ValueError, match=r"'b\.csv' is not a file of this set"), rs.path("b.csv"):
        pass
    with pytest.raises(ValueError, match="plain names"):
        ResultSet(tmp_path, "m.json", ["../escape.csv"])


def test_an_unwritable_out_fails_before_the_run_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the episodes ran before the output directory was checked")

    monkeypatch.setattr(benchmark, "run_jobs", no_run)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SystemExit) as exc:
        benchmark.main([*TINY, "--out", str(blocker / "sub")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and "cannot be written" in err[0]
    # a missing directory is created at once
    missing = tmp_path / "a" / "b"
    benchmark.parse_args(["--out", str(missing)])
    assert missing.is_dir()


# ----------------------------------------------------------------------------- sweep, paper
def test_sweep_rejects_bad_arguments_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from benchmarks import sweep_currents

    blocker = tmp_path / "file"
    blocker.write_text("x")
    for argv, message in (
        (["--csv", str(blocker / "rows.csv")], "--csv"),
        (["--shield-csv", str(tmp_path)], "is a directory"),
        (["--robust", "fulll"], "unknown barrier 'fulll'"),
        (["--shield-robust", "full+aw+x"], "unknown variant"),
        (["--directions", "0"], "must be >= 1"),
        (["--speeds", "-1"], ">= 0 m/s"),
        (["--duration", "inf"], "positive number of seconds"),
    ):
        with pytest.raises(SystemExit) as exc:
            sweep_currents.parse_args(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], (argv, err)
    a = sweep_currents.parse_args(["--quick", "--directions", "3", "--csv",
                                   str(tmp_path / "new" / "rows.csv")])  # fmt: skip
    assert (a.directions, a.speeds) == (3, [1.0, 1.1])  # explicit wins over --quick
    assert (tmp_path / "new").is_dir()  # created before the sweep


def test_sweep_writes_its_csv_files(tmp_path: Path) -> None:
    from benchmarks import sweep_currents

    c, s = tmp_path / "c" / "controller.csv", tmp_path / "s" / "shield.csv"
    argv = ["--directions", "1", "--speeds", "1.0", "--duration", "2", "--shield-duration", "1",
            "--workers", "1", "--robust", "paper", "--shield-robust", "full+lag", "--part",
            "all", "--csv", str(c), "--shield-csv", str(s)]  # fmt: skip
    assert sweep_currents.main(argv) == 0
    with c.open() as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["name"], r["U_c"], r["beta"]) for r in rows] == [("paper", "1.0", "-180.0")]
    with s.open() as fh:
        shield = list(csv.DictReader(fh))
    assert len(shield) == 2 * 3  # two nominal policies x three start speeds
    assert {r["name"] for r in shield} == {"full+lag"} and float(shield[0]["steps"]) == 100
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["c", "controller.csv", "s",
                                                           "shield.csv"]  # fmt: skip


# ----------------------------------------------------------------------------- without [rl]
#: The ``rl`` extra's modules; a sitecustomize makes every import of them fail as if they
#: were not installed (a finder first on ``sys.meta_path``; ``sys.modules[name] = None``
#: would not do: scipy reads ``sys.modules.get("torch")`` and takes None for the module).
RL_MODULES = ("rich", "tqdm", "torch", "stable_baselines3", "yaml", "tensorboard")
BLOCKER = """
import sys


class _NotInstalled:
    blocked = frozenset({names!r})

    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if name.partition(".")[0] in cls.blocked:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None


sys.meta_path.insert(0, _NotInstalled)
"""


def _without_rl(tmp_path: Path) -> dict[str, str]:
    import os

    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(BLOCKER.format(names=RL_MODULES))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), str(ROOT), env.get("PYTHONPATH", "")])
    return env


@pytest.mark.slow
def test_the_benchmark_runs_without_the_rl_extra(tmp_path: Path) -> None:
    """Rows without PPO run (in worker processes too) with the rl extra's modules blocked;
    the PPO rows are skipped with a one-line reason naming the extra."""
    import subprocess

    env = _without_rl(tmp_path)
    probe = subprocess.run([sys.executable, "-c", "import torch"], env=env,
                           capture_output=True, text=True)  # fmt: skip
    assert probe.returncode != 0 and "ModuleNotFoundError" in probe.stderr  # the block works
    out = tmp_path / "res"
    cmd = [sys.executable, "benchmarks/benchmark.py", "--suite-size", "1", "--duration", "2",
           "--workers", "2", "--controllers", "clf-qp", "shield(full)+ppo",
           "--out", str(out)]  # fmt: skip
    run = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    skip = [line for line in run.stderr.splitlines() if "skipping the PPO rows" in line]
    assert len(skip) == 1 and "shield(full)+ppo" in skip[0]
    assert "is not installed (it comes with the rl extra: pip install -e '.[rl]')" in skip[0]
    assert "no progress bar: tqdm is not installed" in run.stderr
    assert "clf-qp" in run.stdout and "Randomised suite (1 scenarios)" in run.stdout
    from benchmarks.results import read_manifest

    data = read_manifest(out, benchmark.MANIFEST)
    assert set(data["paper"]) == {"clf-qp"} and "shield(full)+ppo" in data["skipped"]
    only_ppo = subprocess.run([*cmd[:-4], "ppo", "--out", str(out)], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=300)  # fmt: skip
    assert only_ppo.returncode == 2 and "no controller left to run" in only_ppo.stderr
