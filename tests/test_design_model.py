"""The control design model (17)-(22) and the corrected error dynamics (41)-(42)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_gym.model import B_matrix, R, nu_dot
from asv_gym.params import ThrusterParams, VesselParams
from safety_filter.design_model import B_bar, DesignModel, design_f, design_nu_dot, error_dynamics
from safety_filter.errors import ParameterError, SafetyFilterError

V = VesselParams()
TH = ThrusterParams()
DM = DesignModel(V, TH)


def _random_state(rng: np.random.Generator):
    eta = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-math.pi, math.pi)])
    nu = np.array([rng.uniform(-1.5, 2.0), rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)])
    mu0 = rng.uniform(-250, 450, 2)
    alpha0 = rng.uniform(-math.pi, math.pi, 2)
    return eta, nu, mu0, alpha0


def test_B_bar_is_the_jacobian_of_B_alpha_mu(rng):
    """(18): B_bar = [B(alpha0), d(B(alpha) mu)/d alpha] at (alpha0, mu0)."""
    for _ in range(20):
        _, _, mu0, alpha0 = _random_state(rng)
        Bb = B_bar(DM.thr, mu0, alpha0)
        assert np.allclose(Bb[:, :2], B_matrix(DM.thr, alpha0))
        eps = 1e-6
        for i in range(2):
            da = np.zeros(2)
            da[i] = eps
            fd = (B_matrix(DM.thr, alpha0 + da) @ mu0 - B_matrix(DM.thr, alpha0 - da) @ mu0) / (
                2 * eps
            )
            assert np.allclose(Bb[:, 2 + i], fd, rtol=1e-6, atol=1e-6)


def test_design_model_is_the_plant_without_current_and_quadratic_damping(rng):
    """(17): at Delta_u = 0, nu_dot equals the plant (13b) with V_c = 0 and d_1..d_9 = 0."""
    d0 = np.zeros_like(V.d)
    for _ in range(20):
        eta, nu, mu0, alpha0 = _random_state(rng)
        a, G = design_nu_dot(nu, mu0, alpha0, DM.M, DM.M_inv, DM.D_l, DM.thr)
        tau = B_matrix(DM.thr, alpha0) @ mu0
        ref = nu_dot(eta[2], nu, tau, np.zeros(2), DM.M, DM.M_inv, DM.D_l, d0)
        assert np.allclose(a, ref, rtol=1e-12, atol=1e-12)
        assert np.allclose(G, DM.M_inv @ B_bar(DM.thr, mu0, alpha0))


def test_linearisation_error_is_second_order(rng):
    """(18)-(19): f + g Delta_u matches the unlinearised model up to O(|Delta_u|^2)."""
    eta, nu, mu0, alpha0 = _random_state(rng)
    x = np.concatenate([eta, nu])
    f, g = design_f(x, mu0, alpha0, DM.M, DM.M_inv, DM.D_l, DM.thr)
    d0 = np.zeros_like(V.d)
    direction = np.array([1.0, -1.0, 0.01, -0.02])
    errs = []
    for s in (1.0, 0.5, 0.25):
        du = s * direction
        tau = B_matrix(DM.thr, alpha0 + du[2:]) @ (mu0 + du[:2])
        exact = nu_dot(eta[2], nu, tau, np.zeros(2), DM.M, DM.M_inv, DM.D_l, d0)
        errs.append(np.linalg.norm(f[3:] + g[3:] @ du - exact))
    assert errs[1] / errs[0] == pytest.approx(0.25, rel=0.05)
    assert errs[2] / errs[1] == pytest.approx(0.25, rel=0.05)
    assert np.allclose(f[:3], R(eta[2]) @ nu)


def _y_dot_at(t, eta, nu, eta_d, a, G, du):
    """y_dot after a time t of first-order motion of the design model and the reference."""
    e = eta + t * (R(eta[2]) @ nu)
    n = nu + t * (a + G @ du)
    ed = eta_d.copy()
    ed[1] = eta_d[1] + t * eta_d[2]
    return error_dynamics(e, n, ed, a, G)[1]


def test_error_dynamics_match_finite_differences(rng):
    """(42) with the errata: y_ddot = A Delta_u + b, A = R(psi) M^-1 B_bar (not R^T)."""
    for _ in range(10):
        eta, nu, mu0, alpha0 = _random_state(rng)
        eta_d = np.array([[eta[0] + 3.0, eta[1] - 2.0, 0.3], [0.4, -0.7, 0.01],
                          [0.02, -0.01, 0.001]])  # fmt: skip
        du = rng.uniform(-1, 1, 4) * np.array([1.6, 1.6, 0.005, 0.005])
        a, G = design_nu_dot(nu, mu0, alpha0, DM.M, DM.M_inv, DM.D_l, DM.thr)
        y, _, A, b = error_dynamics(eta, nu, eta_d, a, G)
        assert np.allclose(A, R(eta[2]) @ DM.M_inv @ B_bar(DM.thr, mu0, alpha0))
        assert not np.allclose(A, R(eta[2]).T @ DM.M_inv @ B_bar(DM.thr, mu0, alpha0))
        h = 1e-5
        args = (eta, nu, eta_d, a, G, du)
        fd = (_y_dot_at(h, *args) - _y_dot_at(-h, *args)) / (2 * h)
        assert np.allclose(fd, A @ du + b, rtol=1e-5, atol=1e-7)
        assert y[2] == pytest.approx(math.remainder(eta[2] - 0.3, 2 * math.pi))


def test_heading_error_is_wrapped():
    eta = np.array([0.0, 0.0, math.radians(179.0)])
    eta_d = np.zeros((3, 3))
    eta_d[0, 2] = math.radians(-179.0)
    a, G = np.zeros(3), np.zeros((3, 4))
    y = error_dynamics(eta, np.zeros(3), eta_d, a, G)[0]
    assert y[2] == pytest.approx(math.radians(-2.0))


def test_design_model_rejects_wrong_parameter_types():
    with pytest.raises(ParameterError):
        DesignModel("A", TH)  # type: ignore[arg-type]
    with pytest.raises(SafetyFilterError):
        DesignModel(V, None)  # type: ignore[arg-type]
    assert issubclass(ParameterError, ValueError)
