"""The compiled tracking law and allocation against their numpy matrix form, bit for bit.

The references below are the law of ``asv_gym.residual`` (Fossen's nonlinear PID on the
errors of eq. (41)) and the extended-thrust allocation of ``asv_gym.allocation`` written as
numpy matrix products, as they were before the compiled scalar kernels replaced them. The
kernels sum each product in the order numpy's BLAS does (``asv_gym.float_order``); where
numpy's BLAS sums a 3-vector row differently (another OpenBLAS kernel), the products agree
to rounding only and the comparison is to 1e-12 relative.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from asv_gym.allocation import allocate, extended_thrust_matrix, normalised_force, tau_to_action
from asv_gym.float_order import col_dot3, hypot, row_dot3
from asv_gym.model import wrap_angle
from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.residual import TrackingGains, TrackingLaw, tracking_force
from baselines.dp_allocation import DPAllocation

V, TH = VesselParams(), ThrusterParams()
_wrap = wrap_angle.py_func


@njit
def _rows(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    for i in range(A.shape[0]):
        out[i] = row_dot3(A[i, 0], A[i, 1], A[i, 2], x[0], x[1], x[2])


@njit
def _cols(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    for i in range(3):
        out[i] = col_dot3(A[0, i], A[1, i], A[2, i], x[0], x[1], x[2])


@njit
def _hypots(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    for i in range(a.shape[0]):
        out[i] = hypot(a[i], b[i])


def _numpy_sums_as_float_order() -> bool:
    """Whether this numpy's BLAS sums ``A @ x`` and ``A.T @ x`` as asv_gym.float_order."""
    rng = np.random.default_rng(7)
    out = np.empty(4)
    for _ in range(200):
        A, x = rng.normal(size=(4, 3)) * 100.0, rng.normal(size=3)
        _rows(A, x, out)
        if not np.array_equal(out, A @ x):
            return False
        _cols(A[:3], x, out[:3])
        if not np.array_equal(out[:3], A[:3].T @ x):
            return False
    return True


EXACT = _numpy_sums_as_float_order()


def _same(got: np.ndarray, want: np.ndarray) -> None:
    if EXACT:
        np.testing.assert_array_equal(got, want)
    else:
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


# ------------------------------------------------------------------ the numpy references
def _ref_tracking_force(s, eta_d, M, D_l, K_p, K_d, i_term):
    psi, nu = s[2], s[3:6]
    c, sn = math.cos(psi), math.sin(psi)
    R = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    y = s[0:3] - eta_d[0]
    y[2] = wrap_angle(y[2])
    y_dot = R @ nu - eta_d[1]
    r = nu[2]
    R_dot_nu = r * np.array([-(sn * nu[0] + c * nu[1]), c * nu[0] - sn * nu[1], 0.0])
    u, v = nu[0], nu[1]
    c13 = -M[1, 1] * v - M[1, 2] * r
    c23 = M[0, 0] * u
    C_nu = np.array([-c13 * r, -c23 * r, c13 * u + c23 * v])
    return (
        M @ (R.T @ (eta_d[2] - R_dot_nu)) + C_nu + D_l @ nu - R.T @ (K_p * y + i_term + K_d * y_dot)
    )


class _RefLaw:
    def __init__(self, gains: TrackingGains, T: float) -> None:
        self.T = T
        self.K_p, self.K_i, self.K_d = gains.matrices(V)
        self.tau_i_max = np.asarray(gains.tau_i_max, dtype=float)
        self.z = np.zeros(3)

    def __call__(self, s, eta_d):
        i_term = np.clip(self.K_i * self.z, -self.tau_i_max, self.tau_i_max)
        tau = _ref_tracking_force(s, eta_d, V.M, V.D_l, self.K_p, self.K_d, i_term)
        y = s[0:3] - eta_d[0]
        y[2] = wrap_angle(y[2])
        z_new = self.z + self.T * y
        inside = np.abs(self.K_i * z_new) <= self.tau_i_max
        self.z = np.where(inside, z_new, self.z)
        return tau


def _ref_allocate(tau, alpha0, B_e_pinv, th):
    f = B_e_pinv @ tau
    cmd = np.empty(4)
    for i in range(2):
        fx, fy = f[2 * i], f[2 * i + 1]
        mag = math.hypot(fx, fy)
        if mag < 1e-9:
            mu, alpha = 0.0, float(alpha0[i])
        else:
            alpha, mu = math.atan2(fy, fx), mag
            if abs(_wrap(alpha - alpha0[i])) > 0.5 * math.pi:
                alpha, mu = _wrap(alpha + math.pi), -mag
        cmd[i] = min(max(mu, th.mu_min), th.mu_max)
        cmd[2 + i] = alpha
    return cmd


def _ref_dp_rate_limits(cmd, mu0, alpha0, T, th):
    cmd = cmd.copy()
    dmu, dal = T * th.mu_rate, T * th.alpha_rate
    for i in range(2):
        cmd[i] = mu0[i] + min(max(cmd[i] - mu0[i], -dmu), dmu)
        cmd[2 + i] = _wrap(alpha0[i] + min(max(_wrap(cmd[2 + i] - alpha0[i]), -dal), dal))
    return cmd


# ------------------------------------------------------------------ random states
def _state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    s = np.zeros(13)
    s[0:2] = rng.uniform(-200.0, 200.0, 2)
    s[2] = rng.uniform(-math.pi, math.pi)
    s[3:5] = rng.normal(0.0, 1.0, 2)
    s[5] = rng.normal(0.0, 0.2)
    s[6:8] = rng.uniform(TH.mu_min, TH.mu_max, 2)
    s[8:10] = rng.uniform(-math.pi, math.pi, 2)
    s[10:13] = rng.uniform(0.0, 300.0), rng.uniform(0.0, 1.0), rng.normal(0.0, 0.1)
    eta_d = np.empty((3, 3))
    eta_d[0] = s[0:3] + rng.normal(0.0, [5.0, 5.0, 1.0]) * rng.choice([0.01, 1.0, 30.0])
    eta_d[0, 2] = wrap_angle(eta_d[0, 2])
    eta_d[1] = rng.normal(0.0, [1.0, 1.0, 0.1])
    eta_d[2] = rng.normal(0.0, [0.1, 0.1, 0.01])
    return s, eta_d


def test_float_order_sums_as_numpy_and_math_hypot() -> None:
    """The kernels' sums are numpy's A @ x, A.T @ x; hypot is CPython's math.hypot, also for
    magnitudes over 30 decades, zeros, subnormals and non-finite values."""
    rng = np.random.default_rng(0)
    A, x, out = rng.normal(size=(4, 3)), rng.normal(size=3), np.empty(4)
    _rows(A, x, out)
    _same(out, A @ x)
    _cols(A[:3], x, out[:3])
    _same(out[:3], A[:3].T @ x)
    n = 20000
    a = rng.normal(size=n) * 10.0 ** rng.uniform(-15, 15, n)
    b = rng.normal(size=n) * 10.0 ** rng.uniform(-15, 15, n)
    special = [0.0, -0.0, 5e-324, -3e-310, 1e-300, 1e308, math.inf, -math.inf, math.nan]
    a = np.concatenate([a, np.repeat(special, len(special))])
    b = np.concatenate([b, np.tile(special, len(special))])
    got = np.empty(a.shape[0])
    _hypots(a, b, got)
    want = np.array([math.hypot(p, q) for p, q in zip(a.tolist(), b.tolist(), strict=True)])
    np.testing.assert_array_equal(got, want)


def test_tracking_force_equals_the_matrix_form() -> None:
    """tracking_force (the law of (41) without its state) on 3000 random states and integral
    actions equals the numpy matrix form."""
    rng = np.random.default_rng(1)
    K_p, _, K_d = TrackingGains().matrices(V)
    for _ in range(3000):
        s, eta_d = _state(rng)
        i_term = rng.uniform(-500.0, 500.0, 3)
        _same(tracking_force(s, eta_d, V.M, V.D_l, K_p, K_d, i_term),
              _ref_tracking_force(s, eta_d, V.M, V.D_l, K_p, K_d, i_term))  # fmt: skip


@pytest.mark.parametrize("tim", [(300.0, 300.0, 500.0), (20.0, 20.0, 5.0)])
def test_tracking_law_and_its_anti_windup_equal_the_matrix_form(tim: tuple) -> None:
    """TrackingLaw over 40 episodes of 50 steps (tight clamps: the anti-windup holds z)
    gives the numpy form's forces and integral states."""
    rng = np.random.default_rng(2)
    gains = TrackingGains(omega=0.2, tau_i_max=tim)
    law, ref = TrackingLaw(V, gains, 0.1), _RefLaw(gains, 0.1)
    held = 0
    for _ in range(40):
        law.reset()
        ref.z = np.zeros(3)
        for _ in range(50):
            s, eta_d = _state(rng)
            z0 = law.z.copy()
            _same(law(s, eta_d), ref(s, eta_d))
            _same(law.z, ref.z)
            held += int(np.any(law.z == z0))
    if tim[2] < 100.0:  # the tight clamp holds some axis of z on some step
        assert held > 0


def test_allocation_equals_the_matrix_form() -> None:
    """allocate / tau_to_action at random forces (from far beyond the thrusters' reach down to
    nothing) and azimuths equal the numpy pseudo-inverse allocation, the reversal and the
    magnitude limits included; DPAllocation's rate limits too."""
    rng = np.random.default_rng(3)
    pinv = np.linalg.pinv(extended_thrust_matrix(TH))
    thr = TH.array()
    from asv_gym.actions import command_to_action

    reversed_ = 0
    pol = DPAllocation(vessel=V, thrusters=TH, T=0.01)
    for _ in range(5000):
        tau = rng.normal(0.0, [600.0, 600.0, 1500.0]) * rng.choice([1e-13, 1e-3, 1.0, 10.0])
        alpha0 = rng.uniform(-math.pi, math.pi, 2)
        want = _ref_allocate(tau, alpha0, pinv, TH)
        _same(allocate(tau, alpha0, pinv, TH), want)
        reversed_ += int(np.any(want[0:2] < 0.0))
        act = command_to_action(want[0:2], want[2:4], thr).astype(np.float32)
        _same(tau_to_action(tau, alpha0, pinv, TH), act)
        mu0 = rng.uniform(TH.mu_min, TH.mu_max, 2)
        _same(pol._allocate(tau, mu0, alpha0), _ref_dp_rate_limits(want, mu0, alpha0, 0.01, TH))
    assert reversed_ > 100


def test_normalised_force_clips_and_scales() -> None:
    """tau = clip(a, -1, 1) tau_max, and a bad action raises ActionError."""
    from asv_gym.errors import ActionError

    tmax = np.array([1000.0, 1000.0, 1800.0])
    a = np.array([0.3, -2.0, 7.0], dtype=np.float32)
    np.testing.assert_array_equal(normalised_force(a, tmax), np.clip(a.astype(float), -1, 1) * tmax)
    with pytest.raises(ActionError, match="3 finite"):
        normalised_force([0.0, math.nan, 0.0], tmax)
