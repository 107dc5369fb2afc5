"""The thrust-lag barrier h_tau = h + k_tau (J a_tau - a_b) (safety_filter.thrust_lag; design
note docs/robust_barrier.md, Section 9): the terms against brute force and finite differences,
the one-sample error bound, the QP row it builds, and the shield from its safe set's boundary.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_gym.core import Plant, Reference, new_plant_core
from asv_gym.model import B_matrix
from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.path import reference
from asv_gym.scenario import benchmark_scenario
from asv_gym.state import STATE_SIZE, step_plant_core
from safety_filter.cbf import barrier_terms
from safety_filter.design_model import DesignModel, design_nu_dot
from safety_filter.errors import ParameterError
from safety_filter.mismatch import FullMismatchBound
from safety_filter.mismatch_kernels import sample_bounds
from safety_filter.params import CBFParams
from safety_filter.qp import filter_arrays
from safety_filter.robust import make_robust
from safety_filter.thrust_lag import K_TAU, lag_sample_margin, thrust_lag_terms

VESSEL = VesselParams()
THR = ThrusterParams(deadband=0.0)
M, M_INV, D_L, D = VESSEL.arrays()
THA = THR.array()
T = 0.01
OBS = np.array([0.0, 0.0, 13.0])


def _J(s: np.ndarray) -> tuple[float, float, float, float]:
    """(J0, J1, Jd0, Jd1) of the barrier at the plant state s (13,)."""
    a, G = design_nu_dot(s[3:6], s[6:8], s[8:10], M, M_INV, D_L, THA)
    _, _, J, J_dot, _, _ = barrier_terms(s[0:3], s[3:6], OBS, 20.0 / 3.0, a, G)
    return J[0], J[1], J_dot[0], J_dot[1]


def _lag(s: np.ndarray) -> float:
    """L = J a_tau - a_b at s."""
    J0, J1, Jd0, Jd1 = _J(s)
    Ja, _, a_b, _ = thrust_lag_terms(J0, J1, Jd0, Jd1, s[6:8], s[8:10], M_INV, THA)
    return Ja - a_b


def _random_state(rng: np.random.Generator) -> np.ndarray:
    s = np.zeros(STATE_SIZE)
    ang = rng.uniform(-math.pi, math.pi)
    rho = 13.0 + rng.uniform(1.0, 30.0)
    s[0:2] = rho * np.array([math.cos(ang), math.sin(ang)])
    s[2] = rng.uniform(-math.pi, math.pi)
    s[3:6] = [rng.uniform(-1.0, 2.5), rng.uniform(-0.8, 0.8), rng.uniform(-0.2, 0.2)]
    s[6:8] = rng.uniform(THR.mu_min, THR.mu_max, 2)
    s[8:10] = rng.uniform(-math.pi, math.pi, 2)
    return s


def test_a_b_is_the_largest_along_J_acceleration_of_the_thrusters() -> None:
    """a_b = max over (mu, alpha) in the thruster box of J M^-1 B(alpha) mu; so J a_tau <= a_b
    and h_tau <= h for every thrust (module docstring)."""
    rng = np.random.default_rng(0)
    grid = np.linspace(-math.pi, math.pi, 721)
    for _ in range(50):
        s = _random_state(rng)
        J0, J1, Jd0, Jd1 = _J(s)
        Ja, _, a_b, _ = thrust_lag_terms(J0, J1, Jd0, Jd1, s[6:8], s[8:10], M_INV, THA)
        assert Ja <= a_b + 1e-12
        g = M_INV.T @ np.array([J0, J1, 0.0])
        best = 0.0
        for i in range(2):  # the thrusters act independently: maximise each over alpha
            cols = np.array([B_matrix(THA, np.array([al, 0.0]) if i == 0 else
                                      np.array([0.0, al]))[:, i] for al in grid])  # fmt: skip
            best += THR.mu_max * float(np.max(cols @ g))
        assert a_b == pytest.approx(best, rel=1e-4)


def test_lag_rates_are_the_time_derivatives_along_the_motion() -> None:
    """J_dot a_tau and a_b_dot of thrust_lag_terms are the derivatives of J a_tau and a_b
    along the plant's motion at constant thrust (central differences, no current)."""
    rng = np.random.default_rng(1)
    sc = benchmark_scenario()
    br, coef, spd = sc.path.breaks, sc.path.coef, sc.speed.array()
    core = new_plant_core(Plant(M, M_INV, D_L, D, THA), Reference(br, coef, spd))
    for _ in range(30):
        s = _random_state(rng)
        cmd = s[6:10].copy()
        J0, J1, Jd0, Jd1 = _J(s)
        _, Jda, _, a_b_dot = thrust_lag_terms(J0, J1, Jd0, Jd1, s[6:8], s[8:10], M_INV, THA)
        vals = []
        for sign in (-1.0, 1.0):
            x = s.copy()
            x[3:6] *= sign  # backwards in time = forwards with reversed velocities (kinematics)
            eta_d = reference(br, coef, x[10:13])
            step_plant_core(core, np.zeros(2), 1e-4, x, cmd, eta_d, np.zeros(3))
            x[3:6] *= sign
            j = _J(x)
            vals.append(thrust_lag_terms(*j, x[6:8], x[8:10], M_INV, THA))
        (Ja_m, _, ab_m, _), (Ja_p, _, ab_p, _) = vals
        assert (Ja_p - Ja_m) / 2e-4 == pytest.approx(Jda, abs=2e-4 + 1e-3 * abs(Jda))
        assert (ab_p - ab_m) / 2e-4 == pytest.approx(a_b_dot, abs=2e-4 + 1e-3 * abs(a_b_dot))


def test_one_sample_error_of_the_lag_term_is_bounded() -> None:
    """Section 9: over one sample of the exact plant (random states, thrust changes in the
    rate box, currents |V_c| <= U_c_hat), |L(t+T) - L(t) - T (J_dot a_tau - a_b_dot)
    - J G Delta_u| <= T lag_sample_margin / k_tau; and the bound is not vacuous."""
    rng = np.random.default_rng(2)
    fb = FullMismatchBound(vessel=VESSEL, thrusters=THR)
    sc = benchmark_scenario()
    br, coef, spd = sc.path.breaks, sc.path.coef, sc.speed.array()
    core = new_plant_core(Plant(M, M_INV, D_L, D, THA), Reference(br, coef, spd))
    worst = 0.0
    for _ in range(400):
        s = _random_state(rng)
        du = rng.uniform(-1.0, 1.0, 4) * np.array([T * THR.mu_rate] * 2 + [T * THR.alpha_rate] * 2)
        mu1 = np.clip(s[6:8] + du[0:2], THR.mu_min, THR.mu_max)
        du[0:2] = mu1 - s[6:8]
        cmd = np.concatenate([mu1, s[8:10] + du[2:4]])
        bc, Uc = rng.uniform(0, 2 * math.pi), fb.U_c_hat * math.sqrt(rng.uniform())
        V_c = Uc * np.array([math.cos(bc), math.sin(bc)])
        J0, J1, Jd0, Jd1 = _J(s)
        Ja, Jda, a_b, a_b_dot = thrust_lag_terms(J0, J1, Jd0, Jd1, s[6:8], s[8:10], M_INV, THA)
        _, G = design_nu_dot(s[3:6], s[6:8], s[8:10], M, M_INV, D_L, THA)
        predicted = T * (Jda - a_b_dot) + (J0 * G[0] + J1 * G[1]) @ du
        x = s.copy()
        eta_d = reference(br, coef, x[10:13])
        step_plant_core(core, V_c, T, x, cmd, eta_d, np.zeros(3))
        err = abs(_lag(x) - (Ja - a_b) - predicted)
        sb = sample_bounds(s[3:6], fb.U_c_hat, T, fb._p, M_INV, fb._tb)
        rho = math.hypot(s[0], s[1])
        bound = T * lag_sample_margin(1.0, T, J0, J1, rho, sb, M_INV, THA)
        assert err <= bound
        worst = max(worst, err / bound)
    assert worst > 0.01


def test_k_tau_zero_is_the_paper_barrier_and_k_tau_shifts_and_scales_the_row() -> None:
    """k_tau = 0 builds exactly the (61d) row of (58); k_tau > 0 lowers h by
    k_tau (a_b - J a_tau) and scales L_gh by 1 + k_tau / (k T)."""
    dm = DesignModel(VESSEL, THR)
    robust = make_robust("none", VESSEL)
    rng = np.random.default_rng(3)
    obs = OBS[None, :]
    for _ in range(20):
        s = _random_state(rng)
        cmd = s[6:10] + rng.uniform(-1.0, 1.0, 4)
        a0, _ = filter_arrays(s, cmd, dm, CBFParams(), robust, np.ones(4), T, obs)
        a1, _ = filter_arrays(s, cmd, dm, CBFParams(k_tau=0.0), robust, np.ones(4), T, obs)
        np.testing.assert_array_equal(a0.A, a1.A)
        np.testing.assert_array_equal(a0.bl, a1.bl)
        a2, _ = filter_arrays(s, cmd, dm, CBFParams(k_tau=K_TAU), robust, np.ones(4), T, obs)
        J0, J1, Jd0, Jd1 = _J(s)
        Ja, _, a_b, _ = thrust_lag_terms(J0, J1, Jd0, Jd1, s[6:8], s[8:10], M_INV, THA)
        assert a2.h[0] == pytest.approx(a0.h[0] + K_TAU * (Ja - a_b), abs=1e-9)
        assert a2.h[0] <= a0.h[0]
        k = CBFParams().k
        np.testing.assert_allclose(a2.A[0], a0.A[0] * (1.0 + K_TAU / (k * T)), rtol=1e-12)


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, "10"])
def test_invalid_k_tau_raises(bad: object) -> None:
    with pytest.raises(ParameterError, match="k_tau"):
        CBFParams(k_tau=bad)


@pytest.mark.parametrize("V0", [0.5, 1.0])
def test_shield_from_the_boundary_of_its_safe_set(V0: float) -> None:
    """Section 9, the gap of Section 7 closed: the adversarial nominal (full thrust straight at
    the obstacle) from the start state on the barrier's zero (h0 = 0, thrusters at +500 N) in
    a 1.1 m/s current towards the obstacle. With the paper's barrier (58) and the "full" term
    the ferry hits the obstacle; with the thrust-lag barrier it keeps d > 1 m."""
    from benchmarks.sweep_currents import run_shield

    lag = run_shield(("full+lag", "adversarial", V0, 1.1, 0.0, 0))
    plain = run_shield(("full", "adversarial", V0, 1.1, 0.0, 0))
    assert lag["min_d"] > 1.0
    assert plain["min_d"] < 0.0
    assert lag["d0"] > plain["d0"]  # the safe set shrinks by k_tau (a_b - J a_tau)


def test_barrier_names() -> None:
    """The named barrier configurations of the benchmark, sweeps and trainer."""
    from safety_filter.named import barrier_config

    assert barrier_config("full") == ("full", CBFParams())
    assert barrier_config("paper+lag") == ("paper", CBFParams(k_tau=K_TAU))
    for bad in ("full+aw", "fool", "full+lag+lag", "", 3):
        with pytest.raises(ParameterError, match="barrier"):
            barrier_config(bad)
