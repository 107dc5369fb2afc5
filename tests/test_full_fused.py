"""The "full" robust term fused into the compiled kernels equals its Python ``margin`` path.

:class:`~safety_filter.mismatch.FullMismatchBound` exposes its arrays packed
(``kernel_full_params``) and the QP kernels call the same ``margin_kernel`` on them; a
third-party wrapper without that attribute goes through ``apply_python_margins``. Both must
give the same QP data, the same commands and the same bookkeeping.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.scenario import benchmark_scenario
from baselines.clf_qp import CLFQP
from baselines.rollout import rollout
from baselines.two_stage import TwoStage
from safety_filter.design_model import DesignModel
from safety_filter.filter import RobustCBFFilter
from safety_filter.mismatch import FullMismatchBound
from safety_filter.params import CBFParams, ShieldParams
from safety_filter.qp import filter_arrays, kernel_full_params, python_margin, unified_arrays
from safety_filter.qp_arrays import packed_full_margin
from safety_filter.robust import RobustTerm, make_robust
from safety_filter.solvers import DaqpBackend
from safety_filter.solvers import daqp_compiled as dc
from safety_filter.unified_qp import UnifiedQP

V, TH = VesselParams(), ThrusterParams()
DM = DesignModel(V, TH)
FULL = make_robust("full", V, TH, 0.01)
WDIAG = ShieldParams().weights(0.01, TH.mu_rate, TH.alpha_rate)


class _PythonFull:
    """A third-party strategy: the same margin, through the Python Protocol only."""

    name = "full-python"
    kernel_estimates = None
    margin_needs_radius = True

    def __init__(self, inner: FullMismatchBound) -> None:
        self.inner = inner

    def margin(self, psi: float, nu: np.ndarray, c: np.ndarray,
               radius: float) -> tuple[float, int]:  # fmt: skip
        return self.inner.margin(psi, nu, c, radius)


class _PythonDaqp(DaqpBackend):
    """``daqp.solve`` from Python (a subclass, so the compiled path does not apply)."""


def _random_state(rng: np.random.Generator, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ang = rng.uniform(-math.pi, math.pi)
    rho = obs[0, 2] + rng.uniform(0.5, 30.0)
    s = np.zeros(13)
    s[0:2] = obs[0, :2] + rho * np.array([math.cos(ang), math.sin(ang)])
    s[2] = math.remainder(ang + math.pi + rng.uniform(-0.6, 0.6), 2 * math.pi)
    s[3:6] = [rng.uniform(-0.5, 2.5), rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1)]
    s[6:8] = rng.uniform(TH.mu_min, TH.mu_max, 2)
    s[8:10] = rng.uniform(-math.pi, math.pi, 2)
    cmd = np.concatenate([rng.uniform(TH.mu_min, TH.mu_max, 2), rng.uniform(-4, 4, 2)])
    return s, cmd


class _Recorder(TwoStage):
    def __init__(self, *args: object) -> None:
        super().__init__(*args)
        self.items: list[tuple[float, np.ndarray, np.ndarray]] = []

    def command(self, s: np.ndarray, eta_d: np.ndarray, t: float) -> np.ndarray:
        nom = self.nominal.command(s, eta_d, t)
        self.items.append((t, s.copy(), nom.copy()))
        return self.filter.filter(s, nom)


@pytest.fixture(scope="module")
def cases() -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """(one obstacle, three obstacles, (state, nominal) pairs): the recorded avoidance of the
    benchmark scenario with the "full" shield (175-215 s) and random states near it."""
    sc = benchmark_scenario()
    obs = np.array([[o.x, o.y, o.radius] for o in sc.obstacles])
    rec = _Recorder(CLFQP(vessel=V, thrusters=TH), RobustCBFFilter(V, TH, obs, robust="full"))
    rollout(rec, sc, V, TH, steps=21_500)
    items = [(s, c) for t, s, c in rec.items if 175.0 <= t <= 215.0][::10]
    rng = np.random.default_rng(5)
    items += [_random_state(rng, obs) for _ in range(300)]
    obs3 = np.vstack([obs, obs[0] + [25.0, 10.0, -4.0], obs[0] + [-20.0, 18.0, -6.0]])
    return obs, obs3, items


def test_packed_parameters_are_the_margin_arrays():
    rp = FULL.kernel_full_params
    assert rp.dtype == np.float64 and rp.ndim == 1 and rp.flags.c_contiguous
    assert kernel_full_params(FULL) is rp and not python_margin(FULL)
    assert python_margin(_PythonFull(FULL)) and kernel_full_params(_PythonFull(FULL)).size == 0
    assert isinstance(FULL, RobustTerm) and FULL.kernel_estimates is None
    assert not python_margin(make_robust("paper", V))
    g = pickle.loads(pickle.dumps(FULL))
    np.testing.assert_array_equal(g.kernel_full_params, rp)


def test_packed_margin_is_bit_identical_to_margin(cases):
    rng = np.random.default_rng(3)
    variants = [FULL, FullMismatchBound(V, TH, U_c_hat=0.6, n_directions=17, n_speeds=3,
                                        sample_margin=False, deadband_margin=False)]  # fmt: skip
    for strat in variants:
        for _ in range(1500):
            psi = float(rng.uniform(-math.pi, math.pi))
            nu = np.array([rng.uniform(-1, 3), rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)])
            c = rng.normal(size=3) * np.array([6.0, 6.0, 0.5])
            radius = float(rng.choice([1.0, 5.0, 13.0, 30.0]))
            want = strat.margin(psi, nu, c, radius)
            got = packed_full_margin(psi, nu, c, strat.kernel_full_params, radius)
            assert got[0] == want[0] and got[1] == want[1]


@pytest.mark.parametrize("n_obs", [1, 3])
def test_filter_arrays_fused_equal_python_margins(cases, n_obs):
    obs1, obs3, items = cases
    obs = obs1 if n_obs == 1 else obs3
    slow_term = _PythonFull(FULL)
    assert len(items) >= 600
    certified = 0
    for s, c in items:
        fast, du_f = filter_arrays(s, c, DM, CBFParams(), FULL, WDIAG, 0.01, obs)
        slow, du_s = filter_arrays(s, c, DM, CBFParams(), slow_term, WDIAG, 0.01, obs)
        np.testing.assert_array_equal(du_f, du_s)
        # Rows the shield certified with the crude bound (binding -1, a valid lower bound over
        # the disc: test_crude_bound_is_a_lower_bound_over_the_disc) are met by the nominal;
        # every other entry is equal.
        cert = fast.binding == -1
        certified += int(cert.sum())
        for name in ("Hq", "f", "A", "bu", "h", "c"):
            np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))
        rows = 4 + np.flatnonzero(~cert)
        np.testing.assert_array_equal(fast.bl[:4], slow.bl[:4])
        np.testing.assert_array_equal(fast.bl[rows], slow.bl[rows])
        np.testing.assert_array_equal(fast.feas[~cert], slow.feas[~cert])
        np.testing.assert_array_equal(fast.binding[~cert], slow.binding[~cert])
        for j in np.flatnonzero(cert):
            assert fast.A[j] @ du_f >= fast.bl[4 + j]
    assert 0 < certified < len(items) * obs.shape[0]  # both paths exercised


@pytest.mark.parametrize("n_obs", [1, 3])
def test_unified_arrays_fused_equal_python_margins(cases, n_obs):
    obs1, obs3, items = cases
    obs = obs1 if n_obs == 1 else obs3
    from safety_filter.clf import IntegralCLF
    from safety_filter.params import CLFParams, QPWeights

    cp = CLFParams()
    clf1, clf2 = IntegralCLF(tuple(cp.Q1), 2), IntegralCLF(tuple(cp.Q2), 1)
    slow_term = _PythonFull(FULL)
    for i, (s, _) in enumerate(items):
        eta_d, z = _reference(s, i)
        args = (s, eta_d, z, DM, clf1, clf2, CBFParams())
        fast = unified_arrays(*args, FULL, QPWeights(), 0.01, obs)
        slow = unified_arrays(*args, slow_term, QPWeights(), 0.01, obs)
        for a, b in zip(fast, slow, strict=True):
            np.testing.assert_array_equal(a, b)


def _reference(s: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
    eta_d = np.zeros((3, 3))
    eta_d[0] = s[0:3] + np.array([5.0, -3.0, 0.1])
    eta_d[1, :2] = [0.5, -0.8]
    return eta_d, np.array([0.5, -0.3, 0.1]) * (i % 7)


def _solvers() -> list[object]:
    return ["daqp", _PythonDaqp()] if dc.compiled_available() else [_PythonDaqp()]


@pytest.mark.parametrize("always", [False, True])
@pytest.mark.parametrize("solver_index", [0, 1])
def test_filter_fused_equals_python_margin_path(cases, always, solver_index):
    obs1, obs3, items = cases
    solvers = _solvers()
    if solver_index >= len(solvers):
        pytest.skip("compiled DAQP path off")
    solver = solvers[solver_index]
    for obs in (obs1, obs3):
        p = ShieldParams(always_solve=always, certify=False)  # certification: own test
        fast = RobustCBFFilter(V, TH, obs, params=p, robust="full", solver=solver)
        slow = RobustCBFFilter(V, TH, obs, params=p, robust=_PythonFull(fast.robust),
                               solver=solver)  # fmt: skip
        assert not fast._python_margin and slow._python_margin
        for s, c in items:
            a, b = fast.filter(s, c), slow.filter(s, c)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
            assert (fast.status, fast.found, fast.fallback, fast.intervened) == (
                slow.status, slow.found, slow.fallback, slow.intervened)  # fmt: skip
            assert fast.violation == pytest.approx(slow.violation, abs=1e-12)
            assert (a is c) == (b is c)
            np.testing.assert_array_equal(fast.h, slow.h)
            np.testing.assert_array_equal(fast.binding, slow.binding)
            np.testing.assert_array_equal(fast.buf.bl, slow.buf.bl)
            np.testing.assert_array_equal(fast.buf.feas, slow.buf.feas)
        assert fast.counters == slow.counters
        assert fast.counters["interventions"] > 0 and fast.counters["fallbacks"] > 0


@pytest.mark.skipif(not dc.compiled_available(), reason="compiled DAQP path off")
def test_compiled_fused_filter_equals_the_all_python_path(cases):
    """Compiled build, margin, solve and fallback vs daqp.solve, Python margins and
    safety_filter.fallback.max_effort from Python."""
    obs1, obs3, items = cases
    for obs in (obs1, obs3):
        fast = RobustCBFFilter(V, TH, obs, robust="full", params=ShieldParams(certify=False))
        slow = RobustCBFFilter(V, TH, obs, robust=_PythonFull(fast.robust), solver=_PythonDaqp())
        assert fast._mem is not None and slow._mem is None
        for s, c in items:
            a, b = fast.filter(s, c), slow.filter(s, c)
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9)
            assert (fast.status, fast.found, fast.fallback, fast.intervened) == (
                slow.status, slow.found, slow.fallback, slow.intervened)  # fmt: skip
            assert fast.violation == pytest.approx(slow.violation, abs=1e-9)
            np.testing.assert_allclose(fast.Delta_u, slow.Delta_u, rtol=1e-10, atol=1e-9)
        assert fast.counters == slow.counters
        assert fast.counters["fallbacks"] > 0


@pytest.mark.skipif(not dc.compiled_available(), reason="compiled DAQP path off")
def test_compiled_fused_unified_qp_equals_the_all_python_path(cases):
    obs1, obs3, items = cases
    for obs in (obs1, obs3):
        fast = UnifiedQP(V, TH, obs, robust="full")
        slow = UnifiedQP(V, TH, obs, robust=_PythonFull(fast.robust), solver=_PythonDaqp())
        for i, (s, _) in enumerate(items):
            eta_d, z = _reference(s, i)
            a, b = fast.step(s, eta_d, z), slow.step(s, eta_d, z)
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9)
            np.testing.assert_allclose(fast.slack, slow.slack, rtol=1e-10, atol=1e-9)
            assert (fast.status, fast.found, fast.fallback) == (
                slow.status, slow.found, slow.fallback)  # fmt: skip
            assert fast.violation == pytest.approx(slow.violation, abs=1e-9)
        assert (fast.n_fallback, fast.n_infeasible, fast.n_failed) == (
            slow.n_fallback, slow.n_infeasible, slow.n_failed)  # fmt: skip
        assert fast.n_fallback > 0


@pytest.mark.parametrize("solver_index", [0, 1])
def test_unified_qp_fused_equals_python_margin_path(cases, solver_index):
    obs1, obs3, items = cases
    solvers = _solvers()
    if solver_index >= len(solvers):
        pytest.skip("compiled DAQP path off")
    solver = solvers[solver_index]
    for obs in (obs1, obs3):
        fast = UnifiedQP(V, TH, obs, robust="full", solver=solver)
        slow = UnifiedQP(V, TH, obs, robust=_PythonFull(fast.robust), solver=solver)
        assert not fast._python_margin and slow._python_margin
        for i, (s, _) in enumerate(items):
            eta_d, z = _reference(s, i)
            a, b = fast.step(s, eta_d, z), slow.step(s, eta_d, z)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(fast.slack, slow.slack, rtol=1e-12, atol=1e-12)
            assert (fast.status, fast.found, fast.fallback) == (
                slow.status, slow.found, slow.fallback)  # fmt: skip
            np.testing.assert_array_equal(fast.buf.bl, slow.buf.bl)
            np.testing.assert_array_equal(fast.buf.binding, slow.buf.binding)
        assert (fast.n_fallback, fast.n_infeasible, fast.n_failed) == (
            slow.n_fallback, slow.n_infeasible, slow.n_failed)  # fmt: skip


def test_certification_skips_the_cover_only_where_the_nominal_is_safe(cases):
    """ShieldParams.certify: a row the cheap bound certifies (binding -1) leaves the nominal
    command applied; every step the cover's margin finds safe is also safe with
    certification; steps that need the QP are solved on the same rows as without it."""
    obs1, obs3, items = cases
    for obs in (obs1, obs3):
        on = RobustCBFFilter(V, TH, obs, robust="full")
        off = RobustCBFFilter(V, TH, obs, robust="full", params=ShieldParams(certify=False))
        n_cert = 0
        for s, c in items:
            a, b = on.filter(s, c), off.filter(s, c)
            cert = on.binding == -1
            n_cert += bool(cert.any())
            if not off.intervened and not off.fallback:
                assert not on.intervened and not on.fallback
                np.testing.assert_array_equal(a, b)
            if on.intervened or on.fallback:
                rows = np.flatnonzero(~cert)
                np.testing.assert_array_equal(on.buf.bl[4 + rows], off.buf.bl[4 + rows])
                if not cert.any():
                    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        assert n_cert > len(items) // 10


def test_fused_filter_pickles(cases):
    obs, _, items = cases
    f = RobustCBFFilter(V, TH, obs, robust="full", params=ShieldParams(always_solve=True))
    g = pickle.loads(pickle.dumps(f))
    assert not g._python_margin
    for s, c in items[:50]:
        np.testing.assert_array_equal(f.filter(s, c), g.filter(s, c))


# ------------------------------------------------------------------ Shield.step in one call
def _shield_pair(robust: str, obstacle_shift: float = 0.0):
    from asv_gym.env import ASVFerryEnv
    from safety_filter.shield import Shield

    fast = Shield(ASVFerryEnv(), robust=robust, params=ShieldParams(certify=False))
    term = make_robust(robust, V, TH, 0.01)
    slow = Shield(ASVFerryEnv(), robust=_PythonFull(term) if robust == "full" else term,
                  solver=_PythonDaqp())  # fmt: skip
    return fast, slow


@pytest.mark.skipif(not dc.compiled_available(), reason="compiled DAQP path off")
@pytest.mark.parametrize("robust", ["paper", "full"])
def test_shield_step_in_one_call_equals_the_python_glue(robust):
    """Shield.step through solve.shield_step vs check_action + action maps + the Python
    filter path: same actions, commands, reports; the caller's array is never written."""
    fast, slow = _shield_pair(robust)
    assert fast.filter._mem is not None and slow.filter._mem is None
    rng = np.random.default_rng(1 if robust == "paper" else 2)
    fast.reset(seed=0)
    slow.reset(seed=0)
    obstacles = np.asarray(fast.env.unwrapped.obstacles, dtype=float).reshape(-1, 3)
    n_int = 0
    for i in range(600):
        state, _ = _random_state(rng, obstacles)  # near the obstacle: interventions
        for env in (fast, slow):
            env.env.unwrapped.s[0:10] = state[0:10]
        action = rng.uniform(-1.3, 1.3, 4)
        if i % 7 == 0:
            action = action.tolist()  # the generic conversion path
        elif i % 5 == 0:
            action = action.astype(np.float32)  # a PPO agent's dtype
        keep = np.array(action, dtype=float)
        out_f = fast.step(action)
        out_s = slow.step(action)
        np.testing.assert_array_equal(np.asarray(action, dtype=float), keep)
        np.testing.assert_allclose(out_f[0], out_s[0], rtol=1e-9, atol=1e-9)
        rf, rs = out_f[4]["shield"], out_s[4]["shield"]
        assert rf.keys() == rs.keys()
        for key in rf:
            if key == "solve_time":
                continue
            if isinstance(rf[key], np.ndarray):
                np.testing.assert_allclose(rf[key], rs[key], rtol=1e-9, atol=1e-9)
                assert rf[key] is not action
            else:
                assert rf[key] == (pytest.approx(rs[key], abs=1e-9)
                                   if isinstance(rs[key], float) else rs[key])  # fmt: skip
        keys = ("nominal_action", "applied_action", "nominal_command", "applied_command")
        for k1 in keys:
            for k2 in keys:
                if k1 != k2:
                    assert not np.shares_memory(rf[k1], rf[k2])
        n_int += rf["intervened"]
        if out_f[2] or out_f[3]:
            fast.reset(seed=i)
            slow.reset(seed=i)
    assert n_int > 0


@pytest.mark.parametrize("bad", [np.array([0.0, np.inf, 0.0, 0.0]), np.array([np.nan] * 4)])
def test_shield_step_in_one_call_rejects_non_finite_actions(bad):
    from asv_gym.env import ASVFerryEnv
    from safety_filter.errors import CommandError
    from safety_filter.shield import Shield

    env = Shield(ASVFerryEnv(), robust="full")
    env.reset(seed=0)
    keep = bad.copy()
    with pytest.raises(CommandError, match="action must be finite"):
        env.step(bad)
    np.testing.assert_array_equal(bad, keep)
    assert env.filter.n_steps == 0


@pytest.mark.parametrize("n_obs", [0, 1, 3])
def test_filter_views_are_the_buffer_views_of_the_filter(n_obs):
    """qp_arrays.filter_views (the filter kernel's subset) views the same memory as
    buffer_views(w, 4, n_obs, n_obs)."""
    from safety_filter.qp_arrays import buffer_size, buffer_views, filter_views

    w = np.arange(buffer_size(4, n_obs, n_obs), dtype=float)
    full = buffer_views(w, 4, n_obs, n_obs)
    sub = filter_views(w, n_obs)
    assert sub._fields == tuple(f for f in full._fields if f in sub._fields)
    for name in sub._fields:
        got, want = getattr(sub, name), getattr(full, name)
        assert got.shape == want.shape
        assert (got.size == 0 or np.shares_memory(got, w)) and np.array_equal(got, want)
        assert got.__array_interface__["data"][0] == want.__array_interface__["data"][0]
