"""The unified QP (61a)-(61f) and the filter QP: build, solve, fallback, backends."""

from __future__ import annotations

import math

import numpy as np
import pytest
import qpsolvers

from asv_gym.params import ThrusterParams, VesselParams
from safety_filter.clf import IntegralCLF
from safety_filter.design_model import DesignModel
from safety_filter.errors import SolverError
from safety_filter.fallback import max_effort
from safety_filter.params import CBFParams, CLFParams, QPWeights, RobustParams
from safety_filter.qp import build_filter_qp, build_qp, filter_arrays, unified_arrays
from safety_filter.robust import make_robust
from safety_filter.solve import solve_qp
from safety_filter.solvers import BackendResult, ClarabelBackend, DaqpBackend, make_backend
from safety_filter.unified_qp import UnifiedQP

V, TH = VesselParams(), ThrusterParams()
DM = DesignModel(V, TH)
CLF1, CLF2 = IntegralCLF(CLFParams().Q1, 2), IntegralCLF(CLFParams().Q2, 1)
CBF = CBFParams()
W = QPWeights()
ROBUST = make_robust("paper", V)
OBS = np.array([[0.0, 0.0, 13.0]])
T = 0.01


def _state(rng, gap=(2.0, 25.0), speed=(0.3, 2.0)):
    """A plant state heading roughly at the obstacle, gap m from its edge."""
    ang = rng.uniform(-math.pi, math.pi)
    rho = 13.0 + rng.uniform(*gap)
    p = rho * np.array([math.cos(ang), math.sin(ang)])
    psi = ang + math.pi + rng.uniform(-0.4, 0.4)
    s = np.zeros(13)
    s[0:2], s[2] = p, math.remainder(psi, 2 * math.pi)
    s[3:6] = [rng.uniform(*speed), rng.uniform(-0.2, 0.2), rng.uniform(-0.05, 0.05)]
    s[6:8] = rng.uniform(-250, 450, 2)
    s[8:10] = rng.uniform(-0.5, 0.5, 2)
    eta_d = np.zeros((3, 3))
    eta_d[0] = [p[0] + rng.uniform(-3, 3), p[1] + rng.uniform(-3, 3), s[2]]
    eta_d[1, :2] = 1.0 * np.array([math.cos(s[2]), math.sin(s[2])])
    return s, eta_d, rng.uniform(-5, 5, 3)


def _row_window(s):
    """(lower, min, max) of the (61d) row L_gh Delta_u >= lower over the box at s."""
    arr, _ = filter_arrays(s, s[6:10].copy(), DM, CBF, ROBUST, np.ones(4), T, OBS)
    a, lo, hi = arr.A[0], arr.bl[:4], arr.bu[:4]
    return arr.bl[4], np.minimum(a * lo, a * hi).sum(), np.maximum(a * lo, a * hi).sum()


def _near_boundary(rng, frac):
    """A state whose (61d) bound sits at ``frac`` of the row's range over the box (frac in
    (0, 1): feasible; frac > 1: infeasible), found by moving the ferry along its line of
    approach (bisection on the distance)."""
    s, eta_d, z = _state(rng, speed=(0.3, 1.5))
    s[6:8] = rng.uniform(-100, 150, 2)
    direction = s[0:2] / np.linalg.norm(s[0:2])

    def gap(rho):
        s2 = s.copy()
        s2[0:2] = rho * direction
        lower, rmin, rmax = _row_window(s2)
        return lower - (rmin + frac * (rmax - rmin)), s2

    lo, hi = 13.2, 400.0
    if gap(lo)[0] < 0 or gap(hi)[0] > 0:
        return None
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid)[0] > 0 else (lo, mid)
    s2 = gap(hi)[1]
    eta_d[0, :2] = s2[0:2]
    return s2, eta_d, z


def test_build_qp_is_the_paper_objective_and_rows(rng):
    """(61a): P = 2 diag(H + Omega, W), q = (2 H u0, 0); (61e)-(61f) as lb/ub."""
    s, eta_d, z = _state(rng)
    prob = build_qp(s, eta_d, z, DM, CLF1, CLF2, CBF, ROBUST, W, T, OBS)
    assert isinstance(prob, qpsolvers.Problem)
    expect = 2 * np.diag([0.5 + 1e-4, 0.5 + 1e-4, 2500, 2500, 1.5e4, 1.5e4])
    assert np.allclose(prob.P, expect)
    assert np.allclose(prob.q, [s[6], s[7], 0, 0, 0, 0])  # 2 * 0.5 * mu0
    assert prob.G.shape == (3, 6)  # (61b), (61c), one (61d)
    assert np.allclose(prob.G[0:2, 4:], -np.eye(2))
    dmu, dal = 1.6, math.radians(30) * T
    assert np.allclose(prob.lb[:4], [max(-293 - s[6], -dmu), max(-293 - s[7], -dmu), -dal, -dal])
    assert np.allclose(prob.ub[:4], [min(500 - s[6], dmu), min(500 - s[7], dmu), dal, dal])
    assert np.all(np.isinf(prob.lb[4:])) and np.all(np.isinf(prob.ub[4:]))


def test_barrier_row_carries_the_robust_term(rng):
    """(61d): the row's bound differs between "paper" and "none" by min_i k J phi_i."""
    s, eta_d, z = _state(rng)
    a_p = unified_arrays(s, eta_d, z, DM, CLF1, CLF2, CBF, ROBUST, W, T, OBS)
    a_n = unified_arrays(s, eta_d, z, DM, CLF1, CLF2, CBF, make_robust("none", V), W, T, OBS)
    m, idx = ROBUST.margin(s[2], s[3:6], a_p.c[0])
    assert a_n.bl[6] - a_p.bl[6] == pytest.approx(m)
    assert a_p.binding[0] == idx and a_n.binding[0] == -1
    assert np.allclose(a_p.A, a_n.A)


def test_daqp_matches_clarabel_at_tight_tolerance(rng):
    """Optimality: DAQP (active set) and Clarabel (interior point, 1e-10) agree."""
    daqp, clar = DaqpBackend(), ClarabelBackend(tol=1e-9)
    n = 0
    for i in range(60):
        st = _near_boundary(rng, 0.2 + 0.6 * (i % 5) / 4) if i % 2 else _state(rng, gap=(40, 60))
        if st is None:
            continue
        s, eta_d, z = st
        arr = unified_arrays(s, eta_d, z, DM, CLF1, CLF2, CBF, ROBUST, W, T, OBS)
        if arr.feas.min() < 0:
            continue
        x1 = daqp.solve(*arr[:5])
        x2 = clar.solve(*arr[:5])
        assert x1.found and x2.found
        Hq, f, A, bu, bl = arr[:5]

        def obj(x, Hq=Hq, f=f):
            return 0.5 * x @ Hq @ x + f @ x

        # same optimum (the QP can be flat along some directions: compare objectives)
        assert obj(x1.x) <= obj(x2.x) + 1e-7 * max(1.0, abs(obj(x2.x)))
        assert obj(x2.x) - obj(x1.x) <= 1e-5 * max(1.0, abs(obj(x1.x)))
        for x in (x1.x, x2.x):
            assert np.all(A @ x <= bu[4:] + 1e-6) and np.all(A @ x >= bl[4:] - 1e-6)
        assert np.allclose(x1.x[:2], x2.x[:2], atol=1e-3)
        n += 1
    assert n > 30


@pytest.mark.filterwarnings("ignore::qpsolvers.warnings.SparseConversionWarning")
def test_kkt_conditions_hold_at_the_filter_solution(rng):
    """The filter's x satisfies stationarity, primal and dual feasibility, complementarity."""
    w = np.array([1e-4, 1e-4, 2500.0, 2500.0])
    checked = 0
    for _ in range(40):
        st = _near_boundary(rng, rng.uniform(0.1, 0.9))
        if st is None:
            continue
        s = st[0]
        s[8:10] = 0.0
        cmd = np.array([500.0, 500.0, s[8], s[9]])
        arr, du_nom = filter_arrays(s, cmd, DM, CBF, ROBUST, w, T, OBS)
        if arr.feas.min() < 0 or (arr.A @ du_nom - arr.bl[4:]).min() >= 0:
            continue
        prob = build_filter_qp(s, cmd, DM, CBF, ROBUST, w, T, OBS)
        sol = qpsolvers.solve_problem(prob, solver="clarabel", tol_gap_abs=1e-11,
                                      tol_gap_rel=1e-11, tol_feas=1e-11)  # fmt: skip
        assert sol.found
        x = DaqpBackend().solve(*arr[:5]).x
        assert np.allclose(x, sol.x, rtol=1e-5, atol=1e-7)
        assert sol.primal_residual() < 1e-7 and sol.dual_residual() < 1e-6
        row = arr.A[0] @ x - arr.bl[4]
        assert row >= -1e-6  # (61d) holds
        checked += 1
    assert checked >= 10


def test_fallback_engages_exactly_when_the_row_is_infeasible_in_the_box(rng):
    """Infeasible (61d) inside (61e)-(61f): max-effort fallback, flagged, never the solver x."""
    seen = {True: 0, False: 0}
    for i in range(40):
        st = _near_boundary(rng, (0.5, 0.999, 1.001, 1.5)[i % 4])
        if st is None:
            continue
        s, eta_d, z = st
        arr = unified_arrays(s, eta_d, z, DM, CLF1, CLF2, CBF, ROBUST, W, T, OBS)
        infeasible = bool(arr.feas[0] < 0)
        sol = solve_qp(arr, 2, DaqpBackend())
        assert sol.fallback == infeasible
        lo, hi = arr.bl[:4], arr.bu[:4]
        row = arr.A[2, :4]
        if infeasible:
            assert sol.status == "fallback" and not sol.found
            # the closed-form maximiser of the worst-case h_dot row over the box
            best = np.where(row > 0, hi, lo)
            assert np.allclose(sol.Delta_u, best)
            assert sol.violation == pytest.approx(arr.bl[6] - row @ best)
            assert sol.violation > 0
        else:
            assert sol.found and sol.violation <= 1e-6
        seen[infeasible] += 1
    assert seen[True] >= 3 and seen[False] >= 3


def test_multi_row_fallback_maximises_the_worst_residual(rng):
    rows = rng.normal(size=(3, 4))
    lower = np.array([5.0, 4.0, 6.0])
    lo, hi = -np.ones(4), np.ones(4)
    du = max_effort(rows, lower, lo, hi)
    worst = (rows @ du - lower).min()
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 4)).reshape(4, -1).T
    samples = np.vstack([corners, rng.uniform(-1, 1, (2000, 4))])
    assert worst >= (samples @ rows.T - lower).min(axis=1).max() - 1e-7
    assert np.all(du >= lo - 1e-12) and np.all(du <= hi + 1e-12)


def test_multi_row_fallback_drops_rows_that_never_bind(rng):
    """The pruned fallback (a far obstacle's row has a large slack) reaches the same worst
    residual as the linear program over all rows, and with one binding row left it is the
    closed form of that row."""
    from scipy.optimize import linprog

    lo, hi = -np.ones(4), np.ones(4)
    for _ in range(200):
        rows = rng.normal(size=(3, 4))
        lower = rng.normal(size=3) * 2.0
        lower[rng.integers(3)] -= rng.uniform(0.0, 20.0)  # sometimes a row with a large slack
        du = max_effort(rows, lower, lo, hi)
        c = np.r_[np.zeros(4), -1.0]
        A_ub = np.hstack([-rows, np.ones((3, 1))])
        ref = linprog(c, A_ub=A_ub, b_ub=-lower, bounds=[(-1, 1)] * 4 + [(None, None)])
        assert (rows @ du - lower).min() == pytest.approx(-ref.fun, abs=1e-7)
    rows = np.array([[1.0, -2.0, 0.5, 0.3], [0.2, 0.1, -0.1, 0.4]])
    lower = np.array([3.0, -50.0])  # the second row holds anywhere in the box
    np.testing.assert_array_equal(max_effort(rows, lower, lo, hi), [1.0, -1.0, 1.0, 1.0])


def _highs_worst(rows, lower, lo, hi) -> float:
    """max over the box of min_j (rows_j x - lower_j) by HiGHS (scipy), the reference."""
    from scipy.optimize import linprog

    A_ub = np.hstack([-rows, np.ones((rows.shape[0], 1))])
    bounds = [(float(a), float(b)) for a, b in zip(lo, hi, strict=True)] + [(None, None)]
    ref = linprog(np.r_[np.zeros(4), -1.0], A_ub=A_ub, b_ub=-lower, bounds=bounds)
    assert ref.status == 0
    return -ref.fun


def test_compiled_fallback_lp_equals_highs(rng):
    """The compiled vertex enumeration of the max-effort LP (safety_filter.fallback) reaches
    HiGHS's optimum on 1,500 random problems with 2-8 rows: scaled rows, zero columns,
    zero-width and off-centre boxes (the actuator box (61e)-(61f) at a thrust limit)."""
    from safety_filter.fallback import MAX_LP_ROWS, max_effort_into

    worst_gap = 0.0
    for _ in range(1500):
        k = int(rng.integers(2, MAX_LP_ROWS + 1))
        rows = rng.normal(size=(k, 4)) * rng.choice([1e-3, 1.0, 1e3])
        if rng.uniform() < 0.2:
            rows[:, rng.integers(4)] = 0.0
        lower = rng.normal(size=k) * 2.0 * np.abs(rows).max()
        lo, hi = -rng.uniform(0.0, 2.0, 4), rng.uniform(0.0, 2.0, 4)
        if rng.uniform() < 0.2:
            i = rng.integers(4)
            lo[i] = hi[i] = rng.normal()
        if rng.uniform() < 0.2:
            lo[rng.integers(4)] = 0.3
        hi = np.maximum(hi, lo)
        du = np.empty(4)
        assert max_effort_into(rows, lower, lo, hi, du) >= 1
        assert np.all(du >= lo) and np.all(du <= hi)
        got = (rows @ du - lower).min()
        scale = np.abs(rows).sum() + np.abs(lower).sum()
        worst_gap = max(worst_gap, (_highs_worst(rows, lower, lo, hi) - got) / scale)
        np.testing.assert_array_equal(max_effort(rows, lower, lo, hi), du)
    assert worst_gap < 1e-12


def test_fallback_lp_beyond_the_compiled_size_uses_highs(rng):
    """More than MAX_LP_ROWS binding rows: the kernel declines (-1, du untouched) and
    max_effort solves the LP with HiGHS."""
    from safety_filter.fallback import MAX_LP_ROWS, max_effort_into

    n = MAX_LP_ROWS + 4
    ang = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    rows = np.zeros((n, 4))
    rows[:, 0], rows[:, 1] = np.cos(ang), np.sin(ang)  # every row binds near the centre
    lower = np.full(n, 0.5)
    lo, hi = -np.ones(4), np.ones(4)
    du = np.full(4, 7.0)
    assert max_effort_into(rows, lower, lo, hi, du) == -1
    np.testing.assert_array_equal(du, 7.0)
    x = max_effort(rows, lower, lo, hi)
    assert (rows @ x - lower).min() == pytest.approx(_highs_worst(rows, lower, lo, hi), abs=1e-9)


class _Failing:
    name = "failing"

    def solve(self, Hq, f, A, bu, bl):
        return BackendResult(np.full(Hq.shape[0], 1e6), False, "iteration_limit", 0.0)


def test_a_failed_solve_is_never_applied(rng):
    s, eta_d, z = _near_boundary(rng, 0.3) or _near_boundary(rng, 0.3)
    qp = UnifiedQP(V, TH, OBS, solver=_Failing())
    du = qp.step(s, eta_d, z)
    assert not qp.found and qp.fallback and qp.n_failed == 1
    assert np.all(np.abs(du) <= np.array([1.6, 1.6, 0.0053, 0.0053]))
    clf_only = UnifiedQP(V, TH, OBS, solver=_Failing(), use_barrier=False)
    assert np.allclose(clf_only.step(s, eta_d, z), 0.0)  # hold the command


def test_solver_backends_by_name(rng):
    assert make_backend("daqp").name == "daqp"
    assert make_backend("clarabel").name == "clarabel"
    assert make_backend("qpsolvers:clarabel").name == "qpsolvers:clarabel"
    with pytest.raises(SolverError):
        make_backend("no-such-solver")
    with pytest.raises(ValueError):
        make_backend("qpsolvers:no-such-solver")
    s, eta_d, z = _state(rng, gap=(40.0, 60.0))
    out = [UnifiedQP(V, TH, OBS, solver=n).step(s, eta_d, z)
           for n in ("daqp", "clarabel", "qpsolvers:clarabel")]  # fmt: skip
    assert np.allclose(out[0], out[1], atol=1e-5) and np.allclose(out[0], out[2], atol=1e-5)


def test_unified_qp_validates_parameters():
    with pytest.raises(ValueError):
        UnifiedQP(V, TH, OBS, T=0.0)
    with pytest.raises(ValueError):
        UnifiedQP(V, TH, OBS, robust=RobustParams(name="nope"))
    with pytest.raises(ValueError):
        UnifiedQP(V, TH, np.array([[0.0, 0.0, -1.0]]))
