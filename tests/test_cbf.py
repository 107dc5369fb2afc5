"""The barrier (57)-(60), its J and J_dot, and the robust term (24), (27), (32)-(33), (61d)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_gym.model import nu_dot
from asv_gym.params import ThrusterParams, VesselParams
from safety_filter.cbf import barrier_terms
from safety_filter.design_model import DesignModel, design_nu_dot
from safety_filter.errors import ParameterError, SafetyFilterError
from safety_filter.params import CBFParams, RobustParams
from safety_filter.robust import (
    NoRobust,
    PaperEstimates,
    RobustTerm,
    current_estimates,
    make_robust,
    register_robust,
    robust_names,
)

V = VesselParams()
DM = DesignModel(V, ThrusterParams())
K = 20.0 / 3.0
OBS = np.array([10.0, -20.0, 13.0])


def _state(rng):
    eta = np.array([rng.uniform(-60, 60), rng.uniform(-60, 60), rng.uniform(-math.pi, math.pi)])
    nu = np.array([rng.uniform(-1, 2), rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)])
    return eta, nu, rng.uniform(-250, 450, 2), rng.uniform(-math.pi, math.pi, 2)


def _R(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_d_J_and_J_dot_match_finite_differences(rng):
    """(57)-(58): d_dot = J nu with J = (dd/deta) R(psi); J_dot by differentiation."""
    for _ in range(20):
        eta, nu, mu0, alpha0 = _state(rng)
        a, G = design_nu_dot(nu, mu0, alpha0, DM.M, DM.M_inv, DM.D_l, DM.thr)
        h, d, J, J_dot, _, _ = barrier_terms(eta, nu, OBS, K, a, G)
        assert d == pytest.approx(math.hypot(*(eta[:2] - OBS[:2])) - OBS[2])
        assert h == pytest.approx(d + K * J @ nu)
        eta_dot = _R(eta[2]) @ nu
        eps = 1e-6
        plus = barrier_terms(eta + eps * eta_dot, nu, OBS, K, a, G)
        minus = barrier_terms(eta - eps * eta_dot, nu, OBS, K, a, G)
        assert (plus[1] - minus[1]) / (2 * eps) == pytest.approx(J @ nu, rel=1e-6, abs=1e-8)
        assert np.allclose((plus[2] - minus[2]) / (2 * eps), J_dot, rtol=1e-5, atol=1e-8)
        assert J[2] == 0.0 and J_dot[2] == 0.0


def test_h_dot_matches_finite_differences_of_the_design_model(rng):
    """(59)-(60) without the current: h_dot = L_fh + L_gh Delta_u along (20)."""
    for _ in range(20):
        eta, nu, mu0, alpha0 = _state(rng)
        a, G = design_nu_dot(nu, mu0, alpha0, DM.M, DM.M_inv, DM.D_l, DM.thr)
        du = rng.uniform(-1, 1, 4) * np.array([1.6, 1.6, 0.005, 0.005])
        _, _, _, _, Lfh, Lgh = barrier_terms(eta, nu, OBS, K, a, G)
        eta_dot, nu_d = _R(eta[2]) @ nu, a + G @ du
        eps = 1e-6
        hp = barrier_terms(eta + eps * eta_dot, nu + eps * nu_d, OBS, K, a, G)[0]
        hm = barrier_terms(eta - eps * eta_dot, nu - eps * nu_d, OBS, K, a, G)[0]
        assert (hp - hm) / (2 * eps) == pytest.approx(Lfh + Lgh @ du, rel=1e-5, abs=1e-7)
        assert np.allclose(Lgh, K * (barrier_terms(eta, nu, OBS, K, a, G)[2] @ G))


def test_estimates_are_evenly_spaced_from_beta_hat():
    """(32): V_c_hat_i = U_c_hat (cos, sin)(beta_hat + (i-1) 2 pi / P)."""
    est = current_estimates(12, 1.1, math.radians(15.0))
    assert est.shape == (12, 2)
    assert np.allclose(np.hypot(est[:, 0], est[:, 1]), 1.1)
    ang = np.degrees(np.arctan2(est[:, 1], est[:, 0]))
    assert np.allclose(np.mod(ang - 15.0 + 1e-9, 30.0), 0.0, atol=1e-6)


def test_phi_i_is_the_linear_damping_model_difference(rng):
    """(27) = (24): phi_i equals vartheta(nu, nu_c_hat_i), the full model with LINEAR damping
    minus the design model, computed from the plant's model functions."""
    robust = PaperEstimates(V, RobustParams())
    d_lin = np.zeros_like(V.d)
    for _ in range(20):
        eta, nu, _, _ = _state(rng)
        tau = rng.uniform(-300, 300, 3)
        phi = robust.maps(eta[2], nu)
        design = nu_dot(eta[2], nu, tau, np.zeros(2), DM.M, DM.M_inv, DM.D_l, d_lin)
        for i, Vc in enumerate(robust.kernel_estimates):
            full = nu_dot(eta[2], nu, tau, Vc, DM.M, DM.M_inv, DM.D_l, d_lin)
            assert np.allclose(phi[i], full - design, rtol=1e-10, atol=1e-12)


def test_margin_is_the_min_over_estimates(rng):
    """(61d): the robust term is min_i k J phi_i, with the index of the binding estimate."""
    robust = PaperEstimates(V, RobustParams(P=7, U_c_hat=0.8, beta_c_hat=0.3))
    for _ in range(20):
        eta, nu, _, _ = _state(rng)
        c = rng.normal(size=3) * np.array([5.0, 5.0, 0.0])
        val, idx = robust.margin(eta[2], nu, c)
        vals = robust.maps(eta[2], nu) @ c
        assert val == pytest.approx(vals.min())
        assert idx == int(np.argmin(vals))
    assert NoRobust().margin(0.0, np.zeros(3), np.ones(3)) == (0.0, -1)
    assert PaperEstimates(V, RobustParams(U_c_hat=0.0)).margin(0.1, nu, c)[0] == 0.0


def test_robust_registry_and_protocol():
    assert {"paper", "none"} <= set(robust_names())
    assert isinstance(make_robust("paper", V), RobustTerm)
    assert isinstance(make_robust(RobustParams(name="none"), V), NoRobust)
    with pytest.raises(ParameterError, match="unknown robust term"):
        make_robust("no-such-term", V)

    class Constant:
        name = "constant"
        kernel_estimates = None

        def margin(self, psi, nu, c):
            return -0.5, 0

    register_robust("constant-test", lambda vessel, params, thrusters, T: Constant())
    assert make_robust("constant-test", V).margin(0.0, np.zeros(3), np.zeros(3)) == (-0.5, 0)


@pytest.mark.parametrize(
    "kwargs",
    [{"P": 0}, {"P": 1.5}, {"U_c_hat": -0.1}, {"U_c_hat": float("nan")}, {"name": ""}],
)
def test_invalid_robust_parameters_raise(kwargs):
    with pytest.raises(ParameterError):
        RobustParams(**kwargs)


@pytest.mark.parametrize("kwargs", [{"phi": 0.0}, {"phi": -1.0}, {"k": 0.0}, {"k": math.inf}])
def test_invalid_barrier_parameters_raise(kwargs):
    with pytest.raises(SafetyFilterError):
        CBFParams(**kwargs)
    with pytest.raises(ValueError):
        CBFParams(**kwargs)
