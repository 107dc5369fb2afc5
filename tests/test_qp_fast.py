"""The compiled DAQP path: same solutions as ``daqp.solve``, same filter/controller results,
and the guards that fall back to the Python path."""

from __future__ import annotations

import logging
import math
import pickle

import daqp
import numpy as np
import pytest

from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.scenario import benchmark_scenario
from baselines.clf_qp import CLFQP
from baselines.rollout import rollout
from baselines.two_stage import TwoStage
from safety_filter.design_model import DesignModel
from safety_filter.filter import RobustCBFFilter
from safety_filter.params import CBFParams, ShieldParams
from safety_filter.qp import filter_arrays
from safety_filter.robust import make_robust
from safety_filter.solvers import DaqpBackend
from safety_filter.solvers import daqp_compiled as dc
from safety_filter.unified_qp import UnifiedQP

V, TH = VesselParams(), ThrusterParams()
DM = DesignModel(V, TH)
ROBUST = make_robust("paper", V)
WDIAG = ShieldParams().weights(0.01, TH.mu_rate, TH.alpha_rate)
pytestmark = pytest.mark.skipif(not dc.compiled_available(), reason="compiled DAQP path off")


class _PythonDaqp(DaqpBackend):
    """``daqp.solve`` from Python (a subclass, so the compiled path does not apply)."""


def _random_state(rng: np.random.Generator, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A state near the first obstacle, heading roughly at it, and a random nominal."""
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
def recorded() -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """(obstacles, (state, nominal) pairs) of the benchmark avoidance (175-215 s)."""
    sc = benchmark_scenario()
    obs = np.array([[o.x, o.y, o.radius] for o in sc.obstacles])
    rec = _Recorder(CLFQP(vessel=V, thrusters=TH), RobustCBFFilter(V, TH, obs))
    rollout(rec, sc, V, TH, steps=21_500)
    items = [(s, c) for t, s, c in rec.items if 175.0 <= t <= 215.0]
    return obs, items[::2]


def _compare(Hq, f, A, bu, bl) -> tuple[int, bool]:
    """Solve with both paths, assert (x, exitflag) agree; (exitflag, found)."""
    want_x, _, want_flag, _ = daqp.solve(Hq, f, A, bu, bl, np.zeros(bu.shape[0], np.int32))
    b = dc.DaqpBinding(Hq, f, A, bu, bl)
    flag, dt = b.solve()
    assert flag == want_flag
    assert dt >= 0.0
    found = flag in (1, 2)
    if found:
        np.testing.assert_allclose(b.x, want_x, rtol=1e-12, atol=1e-12)
    return flag, found


def test_compiled_solve_matches_daqp_solve_on_filter_qps(recorded):
    obs1, items = recorded
    rng = np.random.default_rng(7)
    obs3 = np.vstack([obs1, obs1[0] + [25.0, 10.0, -4.0], obs1[0] + [-20.0, 18.0, -6.0]])
    cases = [(s, c, obs1) for s, c in items]
    cases += [(*_random_state(rng, obs1), obs1) for _ in range(1200)]
    cases += [(*_random_state(rng, obs3), obs3) for _ in range(600)]
    flags = {}
    for s, c, obs in cases:
        arr, _ = filter_arrays(s, c, DM, CBFParams(), ROBUST, WDIAG, 0.01, obs)
        flag, _ = _compare(*(np.array(a) for a in arr[:5]))
        flags[flag] = flags.get(flag, 0) + 1
    assert len(cases) >= 2000
    assert flags.get(1, 0) > 1000 and flags.get(-1, 0) >= 20, flags  # infeasible ones too


def test_compiled_solve_matches_on_fixed_and_unbounded_rows():
    for H, f, A, bu, bl in dc._selftest_problems():
        _compare(H, f, A, bu, bl)


def test_filter_compiled_equals_python_path(recorded):
    obs, items = recorded
    rng = np.random.default_rng(11)
    items = items[:800] + [_random_state(rng, obs) for _ in range(800)]
    for always in (False, True):
        p = ShieldParams(always_solve=always)
        fast = RobustCBFFilter(V, TH, obs, params=p)
        slow = RobustCBFFilter(V, TH, obs, params=p, solver=_PythonDaqp())
        assert fast._mem is not None and slow._mem is None
        for s, c in items:
            a, b = fast.filter(s, c), slow.filter(s, c)
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9)
            assert (fast.status, fast.found, fast.fallback, fast.intervened) == (
                slow.status, slow.found, slow.fallback, slow.intervened)  # fmt: skip
            assert fast.violation == pytest.approx(slow.violation, abs=1e-9)
            assert (a is c) == (b is c)
        assert fast.counters == slow.counters
        assert fast.counters["fallbacks"] > 0 and fast.counters["interventions"] > 0


def test_unified_qp_compiled_equals_python_path(recorded):
    obs, items = recorded
    fast = UnifiedQP(V, TH, obs)
    slow = UnifiedQP(V, TH, obs, solver=_PythonDaqp())
    for i, (s, _) in enumerate(items[:1500]):
        eta_d = np.zeros((3, 3))
        eta_d[0] = s[0:3] + np.array([5.0, -3.0, 0.1])
        eta_d[1, :2] = [0.5, -0.8]
        z = np.array([0.5, -0.3, 0.1]) * (i % 7)
        a, b = fast.step(s, eta_d, z), slow.step(s, eta_d, z)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(fast.slack, slow.slack, rtol=1e-10, atol=1e-9)
        assert (fast.status, fast.found, fast.fallback) == (slow.status, slow.found, slow.fallback)
    assert (fast.n_fallback, fast.n_infeasible, fast.n_failed) == (
        slow.n_fallback, slow.n_infeasible, slow.n_failed)  # fmt: skip


def test_compiled_filter_pickles_and_rebinds(recorded):
    obs, items = recorded
    f = RobustCBFFilter(V, TH, obs, params=ShieldParams(always_solve=True))
    f.filter(*items[0])
    g = pickle.loads(pickle.dumps(f))
    assert g._mem is not None and g._mem.ctypes.data != f._mem.ctypes.data
    assert np.shares_memory(g.buf.Hq, g.buf.work)
    for s, c in items[:50]:
        np.testing.assert_allclose(f.filter(s, c), g.filter(s, c), atol=1e-12)


# ------------------------------------------------------------------ guards and fallback
def test_unverified_version_is_refused():
    assert "not a verified version" in dc.probe("0.10.0")
    assert "not a verified version" in dc.probe("0.12.0")
    assert dc.probe() == ""  # the installed, verified build passes every check


def test_settings_layout_check_catches_a_wrong_layout(monkeypatch):
    monkeypatch.setitem(dc._DEFAULTS, "iter_limit", 1000)
    assert "DAQPSettings.iter_limit" in dc.probe()


def test_selftest_mismatch_is_caught(monkeypatch):
    monkeypatch.setattr(dc.DaqpBinding, "solve", lambda self: (-2, 0.0))
    assert "self-test" in dc.probe()


def test_fallback_is_logged_once_and_the_filter_still_works(monkeypatch, caplog, recorded):
    obs, items = recorded
    monkeypatch.setattr(dc, "_STATE", {})
    monkeypatch.setattr(dc, "probe", lambda version=None: "layout mismatch (test)")
    with caplog.at_level(logging.WARNING, logger=dc.__name__):
        assert not dc.compiled_available()
        assert not dc.compiled_available()
        slow = RobustCBFFilter(V, TH, obs)
        qp = UnifiedQP(V, TH, obs)
    assert sum("compiled DAQP path not used" in r.getMessage() for r in caplog.records) == 1
    assert slow._mem is None and qp._mem is None
    monkeypatch.setattr(dc, "_STATE", {"ok": True})
    fast = RobustCBFFilter(V, TH, obs)
    assert fast._mem is not None
    for s, c in items[:300]:
        np.testing.assert_allclose(fast.filter(s, c), slow.filter(s, c), rtol=1e-10, atol=1e-9)
    assert fast.counters == slow.counters


def test_environment_switch_disables_the_compiled_path(monkeypatch, caplog):
    monkeypatch.setattr(dc, "_STATE", {})
    monkeypatch.setenv("SAFETY_FILTER_DAQP_COMPILED", "0")
    with caplog.at_level(logging.WARNING, logger=dc.__name__):
        assert not dc.compiled_available()
    assert "SAFETY_FILTER_DAQP_COMPILED=0" in caplog.text


def test_binding_rejects_bad_buffers():
    H, f, A, bu, bl = dc._selftest_problems()[0]
    with pytest.raises(ValueError):
        dc.DaqpBinding(H.astype(np.float32), f, A, bu, bl)
    with pytest.raises(ValueError):
        dc.DaqpBinding(np.asfortranarray(np.ones((4, 4)))[:, :3], f, A, bu, bl)
    with pytest.raises(ValueError):
        dc.DaqpBinding(H, f, A, bu[:-1], bl)
    with pytest.raises(ValueError):
        dc.DaqpBinding(H, f, A, bu, bl, x=np.zeros(2))
    with pytest.raises(TypeError):
        pickle.dumps(dc.DaqpBinding(H, f, A, bu, bl))
