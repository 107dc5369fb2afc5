"""The adversarial falsifier (benchmarks.falsify): tiny runs, replay, the objective and the
known boundary start of the thrust-lag barrier.

Distances are d of (57) for the ferry's reference point; h is the shield's barrier value
((58), with the thrust-lag term of the "+lag" barriers).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from benchmarks.falsify.case import Case
from benchmarks.falsify.cli import main
from benchmarks.falsify.episode import (
    D_START_MIN,
    H_TOL,
    UNSHIELDED,
    Task,
    boundary_distance,
    evaluate,
    run_case,
)
from benchmarks.falsify.errors import FalsifyError
from benchmarks.falsify.policies import FAMILIES
from benchmarks.falsify.report import load_cases
from benchmarks.falsify.search import SearchConfig, run_search
from benchmarks.falsify.space import SCENARIO_DIM, StartBox, decode_scenario

# A start exactly on the boundary of the "full+lag" safe set (h_tau ~ 0, d = 10.41 m) in a
# 1.04 m/s current, Set A, obstacle (0, 0) with r = 13 m: (x, y, psi, u, v, r, mu1, mu2,
# alpha1, alpha2) in m, rad, m/s, rad/s, N, rad.
HOLE_BARRIER = "full+lag"
HOLE_S0 = (-17.754396, -15.260412, 1.7385, 1.79237, -0.047509, -0.219, 500.0, 500.0,
           -2.5992, 0.5424)  # fmt: skip
HOLE_V_C = (0.99543, 0.308032)  # m/s, NED
FULL_AT_OBSTACLE = (1.0, 1.0, 0.0, 0.0)  # "seek": both at 500 N, azimuths at the obstacle
FULL_AWAY = (1.0, 1.0, math.pi, math.pi)  # both at 500 N pointing away from the obstacle


def _hole_case(params: tuple[float, ...], horizon: float = 30.0) -> Case:
    s = HOLE_S0
    return Case(
        barrier=HOLE_BARRIER, family="seek", params=params, eta=s[0:3], nu=s[3:6],
        mu=s[6:8], alpha=s[8:10], U_c=math.hypot(*HOLE_V_C),
        beta_c=math.atan2(HOLE_V_C[1], HOLE_V_C[0]), obstacles=((0.0, 0.0, 13.0),),
        horizon=horizon, decision_period=0.01,
    )  # fmt: skip


def test_tiny_run_writes_json_whose_replay_reproduces_min_d_exactly(tmp_path) -> None:
    pytest.importorskip("cma")
    out = tmp_path / "falsify.json"
    argv = ["--barrier", "full+lag", "--budget", "4", "--mc", "2", "--horizon", "4",
            "--mc-horizon", "3", "--workers", "1", "--restarts", "1", "--keep", "3",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    data = json.loads(out.read_text())
    summary = data["summary"]
    assert summary["finished"] and data["barrier"] == "full+lag"
    assert summary["adversarial"]["episodes"] == 4 and summary["monte_carlo"]["episodes"] == 2
    cases = data["cases"]
    assert len(cases) == 5  # the 3 worst adversarial and both Monte Carlo, worst first
    assert [c["objective"] for c in cases] == sorted(c["objective"] for c in cases)
    assert {c["family"] for c in cases} <= set(FAMILIES)
    for c in cases:
        assert c["h0"] >= 0.0 and c["d0"] > 0.0  # started in the safe set
        assert math.hypot(*c["V_c"]) <= StartBox().U_c_max + 1e-12
        assert 1.0 <= c["obstacles"][0][2] <= 30.0
    # replayed in another order than they were found, on the same process's env
    loaded = load_cases(out)
    for case, recorded in reversed(loaded):
        o = run_case(case)
        assert (o.min_d, o.t_min_d, o.min_h) == (recorded.min_d, recorded.t_min_d,
                                                 recorded.min_h)  # fmt: skip
    assert main(["--replay", str(out), "--case", "0"]) == 0  # the CLI's check of the worst


def test_cma_runs_tell_and_the_budget_is_spent_exactly() -> None:
    """One whole CMA-ES generation of "seek" (17 coordinates, population 12) is told, then
    the second run gets the rest of the budget."""
    pytest.importorskip("cma")
    cfg = SearchConfig(barrier="paper", budget=14, mc=0, horizon=1.0, families=("seek",),
                       restarts=2, keep=2)  # fmt: skip
    res = run_search(cfg, progress=False)
    adv = res.tallies["adversarial"]
    assert res.finished and res.cma_runs == 2 and adv.episodes == 14
    assert res.tallies["monte_carlo"].episodes == 0
    assert len(adv.worst()) == 2 and adv.worst()[0].outcome.objective == adv.min_objective


def _head_on_z(margin: float) -> np.ndarray:
    """Unit-cube vector: ferry due west of a 13 m obstacle, heading at it at 1 m/s, both
    thrusters at 500 N ahead, no current, margin (m) beyond the boundary; policy "seek"
    full thrust at the obstacle."""
    box = StartBox()
    z = np.empty(SCENARIO_DIM + 4)
    z[0] = 1.0  # bearing pi: the ferry at (-rho, 0)
    z[1] = (margin - box.margin[0]) / (box.margin[1] - box.margin[0])
    z[2] = 0.5  # psi = 0
    z[3] = (1.0 - box.u[0]) / (box.u[1] - box.u[0])  # u = 1 m/s
    z[4] = z[5] = 0.5  # v = r = 0
    z[6] = z[7] = 1.0  # mu = 500 N
    z[8] = z[9] = 0.5  # alpha = 0
    z[10], z[11] = 0.0, 0.5  # no current
    z[12] = (13.0 - box.radius[0]) / (box.radius[1] - box.radius[0])
    z[13:] = (1.0, 1.0, 0.5, 0.5)  # seek: levels 1, offsets 0
    return z


def test_full_thrust_at_the_obstacle_collides_without_a_shield_and_not_with_one() -> None:
    z = tuple(_head_on_z(20.0))
    draw = decode_scenario(np.array(z), StartBox())
    assert (draw.psi, draw.nu, draw.mu, draw.alpha) == (0.0, (1.0, 0.0, 0.0), (500.0, 500.0),
                                                       (0.0, 0.0))  # fmt: skip
    bare = evaluate(Task(UNSHIELDED, "seek", z, 0, 40.0, "adversarial"))
    assert bare.status == "ok"
    # the bare env's boundary is d = D_START_MIN: the start is 20 m beyond it
    assert bare.outcome.d0 == pytest.approx(20.0 + D_START_MIN, abs=1e-9)
    assert bare.outcome.min_d < 0.0 and bare.outcome.collided
    shielded = evaluate(Task("full+lag", "seek", z, 0, 40.0, "adversarial"))
    assert shielded.status == "ok" and 0.0 <= shielded.outcome.h0
    assert shielded.outcome.min_d > 0.0


def test_the_known_boundary_start_is_in_the_safe_set_and_recoverable() -> None:
    """The start has h ~ 0 and d = 10.41 m, and both thrusters at 500 N pointed away from
    the obstacle keep d >= 6.8 m: the start is recoverable, so a collision from it is the
    barrier's fault, not the start's."""
    away = run_case(_hole_case(FULL_AWAY, horizon=20.0))
    assert 0.0 <= away.h0 <= 1e-5
    assert away.d0 == pytest.approx(10.4115, abs=1e-3)
    assert away.min_d >= 6.8


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="known hole of the thrust-lag barrier: from this start on the boundary of its "
    "safe set, full thrust at the obstacle reaches d = -0.14 m at 18.5 s (h_tau is not a "
    "CBF under the thruster's rate and force limits); flips when the barrier is invariant",
)
def test_full_thrust_at_the_obstacle_from_the_boundary_start_does_not_collide() -> None:
    o = run_case(_hole_case(FULL_AT_OBSTACLE, horizon=25.0))
    assert o.h0 >= 0.0
    assert o.min_d >= 0.0, f"min d {o.min_d:.4f} m at {o.t_min_d:.2f} s"


def test_boundary_search_lands_on_the_boundary() -> None:
    calls: list[float] = []

    def h_affine(rho: float) -> float:  # boundary at rho = 21.5 m
        calls.append(rho)
        return 0.9 * (rho - 21.5)

    rho, n = boundary_distance(h_affine, 13.0)
    assert rho is not None and 0.0 <= h_affine(rho) <= H_TOL and n == len(calls) - 1
    assert n <= 5  # an affine h is closed in one secant step

    rho, _ = boundary_distance(lambda r: math.tanh(r - 40.0) + 0.02 * (r - 40.0), 13.0)
    assert rho is not None and 0.0 <= math.tanh(rho - 40.0) + 0.02 * (rho - 40.0) <= H_TOL
    rho, _ = boundary_distance(lambda r: 1.0, 13.0)  # moving away: d > 0 is what binds
    assert rho == 13.0 + D_START_MIN
    rho, n = boundary_distance(lambda r: -1.0, 13.0)  # never in the safe set
    assert rho is None and n > 1


def test_policy_families_decode_in_range_and_seek_points_at_the_obstacle() -> None:
    from asv_gym.state import PlantState

    rng = np.random.default_rng(3)
    ps = PlantState(0.0, np.array([-20.0, 0.0, math.pi / 2]), np.zeros(3), np.zeros(2),
                    np.zeros(2), 0.0, 0.0, 0.0, np.zeros((3, 3)), np.zeros(3))  # fmt: skip
    obstacle = np.array([0.0, 0.0, 13.0])
    for name, fam in FAMILIES.items():
        params = fam.decode(rng.uniform(size=fam.n_params()), 60.0)
        assert len(params) == fam.n_params(), name
        pol = fam.policy(params, 60.0)
        for t in (0.0, 17.3, 59.9):
            a = pol(t, ps, obstacle)
            assert a.shape == (4,) and np.all(np.abs(a) <= 1.0), name
    # the obstacle is due north of the ferry at (-20, 0); heading east (psi = pi/2) puts it
    # at -pi/2 in the body frame (to port): azimuth action -1/2
    a = FAMILIES["seek"].policy(FULL_AT_OBSTACLE, 60.0)(0.0, ps, obstacle)
    assert a[0:2].tolist() == [1.0, 1.0] and a[2:4] == pytest.approx([-0.5, -0.5])


def test_bad_input_is_a_typed_error_or_exit_2(tmp_path, capsys) -> None:
    with pytest.raises(FalsifyError, match="params must be 4 finite numbers"):
        _hole_case((1.0, 1.0))
    with pytest.raises(FalsifyError, match="unknown policy family"):
        Case.from_dict({**_hole_case(FULL_AWAY).to_dict(), "family": "nope"})
    with pytest.raises(FalsifyError, match="budget"):
        SearchConfig(barrier="paper", budget=-1, mc=0)
    for argv in (["--barrier", "nope+x"], ["--budget", "-3", "--barrier", "paper"],
                 ["--replay", str(tmp_path / "missing.json")], ["--budget", "3"],
                 ["--barrier", "paper", "--horizon", "500"]):  # fmt: skip
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "unknown barrier 'nope+x'" in err and "cannot read cases" in err


def test_the_objective_skips_the_first_seconds_unless_they_collide() -> None:
    """A start at the edge moving away scores its later distance, not its start distance."""
    from benchmarks.falsify.case import Outcome

    edge = Outcome(min_d=0.03, t_min_d=0.0, min_h=0.5, d0=0.03, h0=0.5, steps=100,
                   termination=None, min_d_late=12.0)  # fmt: skip
    hit = Outcome(min_d=-0.2, t_min_d=2.0, min_h=-3.0, d0=4.0, h0=0.0, steps=100,
                  termination=None, min_d_late=1.5)  # fmt: skip
    assert edge.objective == 12.0 and not edge.collided
    assert hit.objective == -0.2 and hit.collided
    assert Outcome.from_dict(edge.to_dict()) == edge
    gone = Outcome(min_d=3.0, t_min_d=0.0, min_h=1.0, d0=3.0, h0=1.0, steps=1,
                   termination="non_finite_state")  # fmt: skip
    assert gone.to_dict()["min_d_late"] is None and Outcome.from_dict(gone.to_dict()) == gone


def test_tiny_run_against_the_invariant_shield_measures_its_hull_and_safe_set(tmp_path) -> None:
    """``--barrier invariant`` attacks ``InvariantShield(gym.make("ASVFerry-v0"))``: starts
    in its safe set S (margin of S >= 0, docs/invariance.md (S)), the distance is the hull
    disc's clearance (the point distance (57) less R_hull for one obstacle), the run's
    margin that of S_{V_c} at the decision states, which the invariance theorem keeps >= 0."""
    pytest.importorskip("cma")
    from safety_filter.invariant.params import InvariantParams

    r_hull = InvariantParams().hull_radius(5.0, 2.8)
    out = tmp_path / "falsify_invariant.json"
    argv = ["--barrier", "invariant", "--budget", "2", "--mc", "1", "--horizon", "2",
            "--mc-horizon", "1", "--workers", "1", "--restarts", "1", "--families", "seek",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    data = json.loads(out.read_text())
    assert (data["barrier"], data["distance"], data["margin"]) == ("invariant", "hull", "S_V")
    assert data["summary"]["adversarial"]["episodes"] == 2
    assert data["cases"]
    for c in data["cases"]:
        assert c["distance"] == "hull" and c["h0"] >= 0.0  # started in S
        assert c["min_point_d"] == pytest.approx(c["min_d"] + r_hull, abs=1e-9)
        assert c["min_h"] >= 0.0  # S_{V_c} never left
        assert c["min_d"] >= 0.0
    case, recorded = load_cases(out)[0]
    o = run_case(case)
    assert (o.min_d, o.t_min_d, o.min_h) == (recorded.min_d, recorded.t_min_d, recorded.min_h)
