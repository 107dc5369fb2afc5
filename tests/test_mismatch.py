"""The "full" robust term: condition (28) over the whole current disc, and the extra margins.

vartheta of (24) is the current's effect in the paper's CBF model (23); vartheta_full
(docs/robust_barrier.md, (V1)) is the whole plant (13) minus design model (17b) mismatch.
Condition (28) asks min_i c phi_i <= c vartheta; the full bound must satisfy it for every
|V_c| <= U_c_hat, and the paper's maps (27) are shown to violate it for milliAmpere.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from asv_gym.integrator import rk4_step
from asv_gym.model import B_matrix, C_matrix, nu_dot
from asv_gym.params import PRESETS, ThrusterParams, VesselParams
from safety_filter.design_model import DesignModel
from safety_filter.errors import ParameterError
from safety_filter.mismatch import RHO_FLOOR, FullMismatchBound, polar_cells
from safety_filter.mismatch_kernels import (
    c_vartheta_coefficients,
    cover_bound,
    crude_lower_bound,
    deadband_bound,
    g_value,
    linearisation_bound,
    sample_data_bound,
)
from safety_filter.params import CBFParams, RobustParams
from safety_filter.qp import filter_arrays
from safety_filter.robust import PaperEstimates, RobustTerm, make_robust

K_GAIN = 20.0 / 3.0  # s, k of (58)
R_OBS = 13.0  # m, the paper's obstacle radius (Table I)


@njit(cache=True)
def _mismatch_min(
    psi: float, nu: np.ndarray, c: np.ndarray, U: np.ndarray, n_beta: int,
    M: np.ndarray, M_inv: np.ndarray, D_l: np.ndarray, d: np.ndarray,
) -> float:  # fmt: skip
    """min over beta_c on n_beta directions and speeds U of c (nu_dot_plant - nu_dot_design),
    both from asv_gym.model's plant (13b) and the design model (17b), tau = 0."""
    tau = np.zeros(3)
    C = C_matrix(M, nu)
    design = M_inv @ (tau - C @ nu - D_l @ nu)  # (17b)
    best = np.inf
    V = np.zeros(3)
    for i in range(n_beta):
        beta = 2.0 * np.pi * i / n_beta
        for s in U:
            V[0], V[1] = s * math.cos(beta), s * math.sin(beta)
            th = nu_dot(psi, nu, tau, V, M, M_inv, D_l, d) - design
            val = c[0] * th[0] + c[1] * th[1] + c[2] * th[2]
            best = min(best, val)
    return best


def _random_states(rng: np.random.Generator, n: int) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """psi, nu with |u|, |v| <= 2.5 m/s and |r| <= 0.3 rad/s, and rows c: half c = k J with
    |J| = 1 (the barrier's), half arbitrary."""
    out = []
    for i in range(n):
        psi = float(rng.uniform(-math.pi, math.pi))
        nu = np.array([rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5), rng.uniform(-0.3, 0.3)])
        if i % 2 == 0:
            th = rng.uniform(0.0, 2.0 * math.pi)
            c = K_GAIN * np.array([math.cos(th), math.sin(th), 0.0])
        else:
            c = rng.normal(size=3) * np.array([5.0, 5.0, 20.0])
        out.append((psi, nu, c))
    return out


@pytest.mark.parametrize("preset", ["A", "A-cubic", "B"])
def test_vartheta_full_is_plant_minus_design_model(preset: str) -> None:
    """(V1): vartheta_full = nu_dot of (13b) minus nu_dot of (17b), for any tau (it cancels)."""
    vessel = PRESETS[preset]
    M, M_inv, D_l, d = vessel.arrays()
    fb = FullMismatchBound(vessel=vessel)
    rng = np.random.default_rng(1)
    for _ in range(200):
        psi, nu, _ = _random_states(rng, 1)[0]
        V = np.zeros(3)
        V[:2] = rng.uniform(-1.1, 1.1, 2)
        tau = rng.uniform(-800.0, 800.0, 3)
        design = M_inv @ (tau - C_matrix(M, nu) @ nu - D_l @ nu)
        expected = nu_dot(psi, nu, tau, V, M, M_inv, D_l, d) - design
        np.testing.assert_allclose(fb.vartheta(psi, nu, V), expected, rtol=1e-12, atol=1e-12)
    # with V_c = 0 only the neglected nonlinear damping remains: -M^-1 D_n(nu) nu
    nu = np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(
        fb.vartheta(0.0, nu, np.zeros(2)),
        M_inv @ np.array([vessel.X_uu + vessel.X_uuu, 0.0, 0.0]),
        rtol=1e-12,
    )


@pytest.mark.parametrize("preset", ["A", "A-cubic", "B"])
def test_condition_28_holds_for_every_current_in_the_disc(preset: str) -> None:
    """(28) for the full bound: margin <= c vartheta_full for 360 directions beta_c and
    U_c in [0, U_c_hat] (the boundary included), over random states and rows c."""
    vessel = PRESETS[preset]
    M, M_inv, D_l, d = vessel.arrays()
    U_hat = 1.1
    fb = FullMismatchBound(vessel=vessel, U_c_hat=U_hat, sample_margin=False,
                           linearisation_margin=False, deadband_margin=False)  # fmt: skip
    speeds = np.array([0.0, 0.137, 0.3, 0.55, 0.71, 0.9, 1.0, 1.05, U_hat])
    rng = np.random.default_rng(28)
    slack = []
    for psi, nu, c in _random_states(rng, 1000):
        m, idx = fb.margin(psi, nu, c)
        assert 0 <= idx < fb.n_points
        true_min = _mismatch_min(psi, nu, c, speeds, 360, M, M_inv, D_l, d)
        slack.append(true_min - m)
    slack = np.array(slack)
    assert slack.min() >= -1e-9, f"(28) violated by {-slack.min():.3e} m/s"
    # and the bound is not vacuous: median conservatism a few cm/s
    assert np.median(slack) < 0.05


def test_condition_28_with_all_margins_enabled_is_lower_still() -> None:
    """The sampled-data, linearisation and deadband terms only lower the bound."""
    full = FullMismatchBound()
    bare = FullMismatchBound(sample_margin=False, linearisation_margin=False,
                             deadband_margin=False)  # fmt: skip
    rng = np.random.default_rng(3)
    for psi, nu, c in _random_states(rng, 100):
        t = full.terms(psi, nu, c, radius=R_OBS)
        assert t.value == pytest.approx(full.margin(psi, nu, c, R_OBS)[0], abs=1e-12)
        assert t.value <= bare.margin(psi, nu, c)[0]
        assert t.sample > 0.0 and t.linearisation > 0.0 and t.deadband > 0.0


def test_paper_maps_27_violate_condition_28_for_milliampere() -> None:
    """Regression of the paper's gap: with P = 12 estimates (32) of U_c_hat = 1.1 m/s from
    beta_c_hat = 15 deg, the maps (27) overestimate c vartheta_full of the true current
    (U_c = 1 m/s, beta_c = -60 deg) in states of the obstacle approach, by up to ~0.5 m/s;
    the full bound does not."""
    vessel = VesselParams()
    paper = PaperEstimates(vessel, RobustParams(P=12, U_c_hat=1.1, beta_c_hat=math.radians(15)))
    fb = FullMismatchBound(vessel=vessel)
    V = np.array([math.cos(math.radians(-60.0)), math.sin(math.radians(-60.0)), 0.0])
    rng = np.random.default_rng(0)
    violations, worst = 0, 0.0
    n = 2000
    for _ in range(n):
        psi = math.radians(-60.0) + rng.uniform(-0.5, 0.5)  # heading along the path
        nu = np.array([rng.uniform(0.0, 2.0), rng.uniform(-0.5, 0.5), rng.uniform(-0.1, 0.1)])
        th = rng.uniform(0.0, 2.0 * math.pi)
        c = K_GAIN * np.array([math.cos(th), math.sin(th), 0.0])
        true = c @ fb.vartheta(psi, nu, V)
        m_paper, _ = paper.margin(psi, nu, c)
        if m_paper > true:
            violations += 1
            worst = max(worst, m_paper - true)
        assert fb.margin(psi, nu, c, R_OBS)[0] <= true
    assert violations > 0.1 * n
    assert worst > 0.3  # m/s: sigma = 0.1 h turns this into metres of h
    # a documented state: braking to 0.5 m/s towards an obstacle dead ahead in the 1 m/s
    # following current; the current drags the ferry on (u_r = -0.5 m/s) with quadratic
    # damping that (27) leaves out: (27) gives -0.082 m/s, the truth is -0.154 m/s
    psi = math.radians(-60.0)
    nu = np.array([0.5, 0.0, 0.0])
    c = np.array([-K_GAIN, 0.0, 0.0])  # J = (-1, 0, 0): d_dot = -u
    true = c @ fb.vartheta(psi, nu, V)
    assert paper.margin(psi, nu, c)[0] > true + 0.05
    assert fb.margin(psi, nu, c, R_OBS)[0] <= true


def test_linearisation_remainder_bound_of_18() -> None:
    """|c M^-1 (B(alpha) mu - [B(alpha0) mu + d/dalpha(B mu)|_0 Delta_alpha])| <= (E2) for
    random steps within the rate limits |Delta_alpha| <= T 30 deg/s, |Delta_mu| <= T 160 N/s."""
    vessel = VesselParams()
    thr_p = ThrusterParams()
    thr = thr_p.array()
    M_inv = vessel.M_inv
    T = 0.01
    rng = np.random.default_rng(18)
    ratio = 0.0
    for _ in range(5000):
        c = rng.normal(size=3) * np.array([5.0, 5.0, 10.0])
        a0 = rng.uniform(-math.pi, math.pi, 2)
        mu0 = rng.uniform(thr_p.mu_min, thr_p.mu_max, 2)
        da = rng.choice([-1.0, 1.0], 2) * T * thr_p.alpha_rate * rng.uniform(0.5, 1.0, 2)
        dmu = rng.choice([-1.0, 1.0], 2) * T * thr_p.mu_rate * rng.uniform(0.5, 1.0, 2)
        mu = np.clip(mu0 + dmu, thr_p.mu_min, thr_p.mu_max)
        exact = B_matrix(thr, a0 + da) @ mu
        dB = np.zeros((3, 2))
        for i in range(2):  # d/dalpha_i of B_i(alpha_i) mu_i at (alpha0, mu0), (16)
            s, co = math.sin(a0[i]), math.cos(a0[i])
            dB[:, i] = mu0[i] * np.array([-s, co, thr[2 + i] * s + thr[i] * co])
        first_order = B_matrix(thr, a0) @ mu + dB @ da  # (18)
        err = abs(c @ M_inv @ (exact - first_order))
        bound = linearisation_bound(c, M_inv, thr, T)
        assert err <= bound * (1.0 + 1e-9)
        ratio = max(ratio, err / bound)
    assert ratio > 0.3  # the bound is not grossly loose
    # the deadband term bounds |c M^-1 B (f(mu) - mu)| with |f(mu) - mu| <= deadband
    c = np.array([K_GAIN, 0.0, 0.0])
    a = np.zeros(2)
    err = abs(c @ M_inv @ (B_matrix(thr, a) @ np.full(2, thr_p.deadband)))
    assert err <= deadband_bound(c, M_inv, thr) * (1.0 + 1e-12)


@njit(cache=True)
def _hdot_along_sample(
    x: np.ndarray, tau: np.ndarray, V: np.ndarray, obs: np.ndarray, k: float, n_sub: int,
    T: float, M: np.ndarray, M_inv: np.ndarray, D_l: np.ndarray, d: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """h_dot = d_dot + k d_ddot at n_sub + 1 instants of one sample under constant tau."""
    out = np.empty(n_sub + 1)
    h = T / n_sub
    for i in range(n_sub + 1):
        psi, u, v, r = x[2], x[3], x[4], x[5]
        nd = nu_dot(psi, x[3:6], tau, V, M, M_inv, D_l, d)
        cp, sp = math.cos(psi), math.sin(psi)
        pd = np.array([cp * u - sp * v, sp * u + cp * v])
        ab = np.array([nd[0] - r * v, nd[1] + r * u])
        pdd = np.array([cp * ab[0] - sp * ab[1], sp * ab[0] + cp * ab[1]])
        e = np.array([x[0] - obs[0], x[1] - obs[1]])
        rho = math.sqrt(e[0] ** 2 + e[1] ** 2)
        e /= rho
        ev = e[0] * pd[0] + e[1] * pd[1]
        d_dot = ev
        d_ddot = e[0] * pdd[0] + e[1] * pdd[1] + (pd[0] ** 2 + pd[1] ** 2 - ev * ev) / rho
        out[i] = d_dot + k * d_ddot
        if i < n_sub:
            x = rk4_step(x, tau, V, h, M, M_inv, D_l, d)
    return out


def _sample_data_ratios(preset: str, radius: float, rho_bound: float, n: int = 300) -> np.ndarray:
    """max over one sample of |h_dot(t) - h_dot(t_k)| / ((t - t_k) H) for n random samples:
    states, tau in the thruster box, |V_c| <= U_c_hat, an obstacle of this radius (m) at a
    centre distance rho = radius + Exp(3 m); H from the bound with rho_min = rho_bound (m)."""
    vessel = PRESETS[preset]
    M, M_inv, D_l, d = vessel.arrays()
    fb = FullMismatchBound(vessel=vessel)
    T, n_sub = fb.dt, 20
    rng = np.random.default_rng(5)
    out = np.empty(n)
    for i in range(n):
        nu = np.array([rng.uniform(-2.5, 2.5), rng.uniform(-1.5, 1.5), rng.uniform(-0.3, 0.3)])
        x = np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi), *nu])
        ang = rng.uniform(0.0, 2.0 * math.pi)
        rho = radius + rng.exponential(3.0)
        obs = np.array([rho * math.cos(ang), rho * math.sin(ang), radius])
        mu = rng.choice([-293.0, 500.0], 2) * rng.uniform(0.5, 1.0, 2)
        tau = B_matrix(ThrusterParams().array(), rng.uniform(-math.pi, math.pi, 2)) @ mu
        bc, Uc = rng.uniform(0, 2 * math.pi), fb.U_c_hat * math.sqrt(rng.uniform())
        V = np.array([Uc * math.cos(bc), Uc * math.sin(bc), 0.0])
        hd = _hdot_along_sample(x, tau, V, obs, K_GAIN, n_sub, T, M, M_inv, D_l, d)
        bound = sample_data_bound(nu, K_GAIN, rho_bound, fb.U_c_hat, T, fb._p, M_inv, fb._tb)
        H = 2.0 * bound / T
        out[i] = float((np.abs(hd[1:] - hd[0]) / (H * T * np.arange(1, n_sub + 1) / n_sub)).max())
    return out


@pytest.mark.parametrize(("preset", "radius"), [("A", 13.0), ("B", 13.0), ("A", 1.0)])
def test_sample_data_margin_bounds_the_one_step_change_of_h_dot(preset: str, radius: float) -> None:
    """Lemma 3: over one zero-order-hold sample, |h_dot(t) - h_dot(t_k)| <= (t - t_k) H with
    H = sup |h_ddot|; the margin is T H / 2. Random states, tau in the thruster box,
    |V_c| <= U_c_hat, obstacles at rho >= rho_min = the obstacle's radius (S6)."""
    rho = FullMismatchBound().sample_rho(radius)
    assert rho == radius
    ratios = _sample_data_ratios(preset, radius, rho)
    assert ratios.max() <= 1.0 + 1e-9
    assert ratios.max() > 0.01  # not vacuous by orders of magnitude


def test_rho_min_from_the_obstacle_radii() -> None:
    """(S6) bounds |d_ddot| by a_n + V^2 / rho with rho the distance to the obstacle's centre,
    which is >= its radius while the ferry is outside it: rho_min is min(radius, RHO_FLOOR)
    per row, the radius alone with ``rho_min=None``. A fixed rho_min = 13 m does not bound a
    1 m obstacle's samples; the 13 m floor keeps a large obstacle's margin at a 13 m one's."""
    fb = FullMismatchBound()
    assert RHO_FLOOR == 13.0
    assert [fb.sample_rho(r) for r in (1.0, 13.0, 30.0)] == [1.0, 13.0, 13.0]
    bare = FullMismatchBound(rho_min=None)  # the radius alone
    assert [bare.sample_rho(r) for r in (1.0, 13.0, 30.0)] == [1.0, 13.0, 30.0]
    floor = FullMismatchBound(rho_min=5.0)  # a smaller floor: min(radius, rho_min)
    assert [floor.sample_rho(r) for r in (1.0, 13.0)] == [1.0, 5.0]
    # the regression: rho_min = 13 m for a 1 m obstacle is exceeded (up to ~7 times)
    stale = _sample_data_ratios("A", 1.0, 13.0)
    assert (stale > 1.0).sum() > 10 and stale.max() > 5.0
    # the margin follows the radius up to the floor: smaller obstacles, larger sampled term
    psi, nu, c = 0.3, np.array([1.5, 0.2, 0.1]), np.array([K_GAIN, 0.0, 0.0])
    terms = [bare.terms(psi, nu, c, radius=r) for r in (1.0, 13.0, 30.0)]
    assert terms[0].sample > terms[1].sample > terms[2].sample > 0.0
    assert terms[0].current == terms[1].current == terms[2].current
    assert [t.value for t in terms] == [bare.margin(psi, nu, c, r)[0] for r in (1.0, 13.0, 30.0)]
    floored = [fb.terms(psi, nu, c, radius=r).sample for r in (1.0, 13.0, 30.0)]
    assert floored[0] == terms[0].sample and floored[1] == floored[2] == terms[1].sample
    # the paper's 13 m obstacle: the same margin with and without the floor
    assert fb.margin(psi, nu, c, 13.0) == bare.margin(psi, nu, c, 13.0)
    # the compiled filter rows take each obstacle's radius (the Python twin: test_full_fused)
    s = np.zeros(13)
    s[0:6] = [-20.0, 0.0, 0.0, *nu]
    obs = np.array([[0.0, 0.0, 13.0], [-20.0, 15.0, 1.0], [40.0, 0.0, 30.0]])
    dm = DesignModel(VesselParams(), ThrusterParams())
    arr, _ = filter_arrays(s, np.zeros(4), dm, CBFParams(), fb, np.ones(4), 0.01, obs, False)
    for j, r in enumerate(obs[:, 2]):
        m, _ = fb.margin(float(s[2]), s[3:6], arr.c[j], float(r))
        at_13, _ = fb.margin(float(s[2]), s[3:6], arr.c[j], 13.0)
        assert (m == at_13) == (r >= 13.0)
    with pytest.raises(ParameterError, match="radius"):
        fb.margin(psi, nu, c)  # the sampled-data term needs the obstacle
    with pytest.raises(ParameterError, match="radius"):
        floor.margin(psi, nu, c)  # a floor alone is no lower bound for a smaller obstacle
    with pytest.raises(ParameterError, match="radius"):
        fb.margin(psi, nu, c, radius=0.0)


def test_polar_cells_cover_the_disc() -> None:
    """(L2): every point of the disc lies within delta_k of its cell's grid point."""
    U, nd, ns = 1.1, 36, 4
    ring, _ = polar_cells(U, nd, ns)
    rng = np.random.default_rng(2)
    rho = U * np.sqrt(rng.uniform(size=20000))
    th = rng.uniform(0.0, 2.0 * math.pi, 20000)
    ds = U / ns
    k = np.rint(rho / ds).astype(int)
    j = np.rint(th / (2.0 * math.pi / nd)) % nd
    beta = 2.0 * math.pi * j / nd
    q = np.where(
        k[:, None] == 0, 0.0, (ds * k)[:, None] * np.column_stack([np.cos(beta), np.sin(beta)])
    )
    x = rho[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    assert np.all(np.hypot(*(x - q).T) <= ring[k, 3] + 1e-12)


def _cover_one_loop(co, psi, nu, cos_b, sin_b, ring, half) -> tuple[float, int]:
    """(L4)-(L6) as one plain loop over the cells (origin, then direction by ring), in
    Python floats: the reference for the vectorised :func:`cover_bound`."""
    u, v = float(nu[0]), float(nu[1])
    K0, A, B, kap, q_u, k_u, rho_v, q_v, s_v, k_v = (float(x) for x in co)
    akap, aqu, aku, aqv, akv = abs(kap), abs(q_u), abs(k_u), abs(q_v), abs(k_v)
    cos_h, sin_h = float(half[0]), float(half[1])
    cp, sp = math.cos(psi), math.sin(psi)
    K = ring.shape[0] - 1
    best, best_i = math.inf, 0
    for j in range(-1, cos_b.shape[0]):
        if j < 0:
            ea, eb, ks = 1.0, 0.0, range(0, 1)
        else:
            ea = cp * float(cos_b[j]) + sp * float(sin_b[j])
            eb = -sp * float(cos_b[j]) + cp * float(sin_b[j])
            ks = range(1, K + 1)
        for k in ks:
            s, rlo, rhi, dl = (float(x) for x in ring[k])
            a, b = s * ea, s * eb
            ur, vr = u - a, v - b
            aur, avr = abs(ur), abs(vr)
            gq = K0 + A * a + B * b + kap * a * b + (q_u * aur + k_u * ur * ur) * ur
            gq += rho_v * vr + (q_v * avr + k_v * vr * vr) * vr
            ga = A + kap * b - 2.0 * q_u * aur - 3.0 * k_u * ur * ur
            gb = B + kap * a - rho_v - 2.0 * q_v * avr - 3.0 * k_v * vr * vr
            if avr > dl:
                gq += s_v * avr
                gb -= s_v * (1.0 if vr > 0.0 else -1.0)
            elif s_v < 0.0:
                gq += s_v * (avr + dl)
            if k == 0:
                lin = -math.sqrt(ga * ga + gb * gb) * dl
            else:
                gr = ga * ea + gb * eb
                gt = -ga * eb + gb * ea
                dr_lo = min(rlo * cos_h, rhi * cos_h) - s
                lin = min(gr * dr_lo, gr * (rhi - s)) - abs(gt) * rhi * sin_h
            lg = max(2.0 * aqu + 6.0 * aku * (aur + dl), 2.0 * aqv + 6.0 * akv * (avr + dl))
            lb = gq + lin - 0.5 * (lg + akap) * dl * dl
            if lb < best:
                best, best_i = lb, (0 if j < 0 else 1 + j * K + (k - 1))
    return best, best_i


def test_vectorised_cover_equals_the_one_loop_cover() -> None:
    """The cover (L4)-(L6) evaluated ring by ring (vectorised) gives exactly, to the last
    bit, the bound and binding cell of the plain loop over the cells, also with the kink of
    s_v |v_r| inside cells, signs of s_v both ways and a NaN state."""
    strat = make_robust(RobustParams(name="full", U_c_hat=1.1), VesselParams(), None, 0.01)
    p, M_inv = strat._p, strat._M_inv
    rng = np.random.default_rng(7)
    ring, half = polar_cells(1.1, 72, 4)
    beta = 2.0 * math.pi * np.arange(72) / 72
    cos_b, sin_b = np.cos(beta), np.sin(beta)
    full = strat._term._replace(cos_b=cos_b, sin_b=sin_b, ring=ring, half=half)
    kinks = 0
    for psi, nu, c in _random_states(rng, 300):
        nu = nu.copy()
        if rng.uniform() < 0.3:
            nu[1] = rng.uniform(-1.1, 1.1)  # |v_r| small in some cells: the kink case (L6)
            kinks += 1
        co = c_vartheta_coefficients(nu, c, p, M_inv)
        got = cover_bound(co, psi, nu, full)
        assert got == _cover_one_loop(co, psi, nu, cos_b, sin_b, ring, half)
        co[8] = -co[8]  # s_v of the other sign
        got = cover_bound(co, psi, nu, full)
        assert got == _cover_one_loop(co, psi, nu, cos_b, sin_b, ring, half)
    assert kinks > 50
    nan = np.array([math.nan, 0.1, 0.0])
    co = c_vartheta_coefficients(nan, np.array([K_GAIN, 0.0, 0.0]), p, M_inv)
    got = cover_bound(co, 0.3, nan, full)
    ref = _cover_one_loop(co, 0.3, nan, cos_b, sin_b, ring, half)
    assert (math.isnan(got[0]) or got[0] == ref[0]) and str(got) == str(ref)


def test_registry_and_protocol() -> None:
    """Registered as "full" and conforms to the RobustTerm protocol."""
    strat = make_robust(RobustParams(name="full", U_c_hat=0.8), VesselParams(), None, 0.02)
    assert isinstance(strat, RobustTerm) and isinstance(strat, FullMismatchBound)
    assert strat.name == "full" and strat.kernel_estimates is None
    assert strat.U_c_hat == 0.8 and strat.dt == 0.02
    val, idx = strat.margin(0.0, np.zeros(3), np.array([K_GAIN, 0.0, 0.0]), R_OBS)
    assert math.isfinite(val) and isinstance(idx, int)
    # U_c_hat = 0: without current only the nonlinear damping (exact) and the margins remain
    z = FullMismatchBound(U_c_hat=0.0, sample_margin=False, linearisation_margin=False,
                          deadband_margin=False)  # fmt: skip
    nu, c = np.array([1.2, -0.3, 0.05]), np.array([1.0, 2.0, 3.0])
    assert z.margin(0.3, nu, c)[0] == pytest.approx(c @ z.vartheta(0.3, nu, np.zeros(2)))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"U_c_hat": -0.1}, {"U_c_hat": math.nan}, {"n_directions": 0}, {"n_speeds": 0},
        {"n_directions": 2.5}, {"dt": 0.0}, {"phi": -1.0}, {"rho_min": 0.0},
        {"sample_margin": 1}, {"vessel": "A"}, {"thrusters": None},
    ],
)  # fmt: skip
def test_invalid_parameters_raise(kwargs: dict) -> None:
    with pytest.raises(ParameterError):
        FullMismatchBound(**kwargs)


def test_stopping_curve_vs_barrier_set() -> None:
    """Section 5 of the note: with the thrusters at rest {d >= k V0} is stoppable; with full
    thrust ahead (mu0 = 500 N) the force reversal under 160 N/s makes some h >= 0 states
    unstoppable (V0 = 1 m/s in a 1 m/s following current needs 9.1 m > k V0 = 6.7 m)."""
    from benchmarks.sweep_currents import stopping_distance

    vessel, thr = VesselParams(), ThrusterParams()

    def best(V0: float, U_c: float, mu0: float) -> float:
        return min(stopping_distance(V0, U_c, mu0, s, vessel, thr)
                   for s in ("reverse", "rotate", "greedy"))  # fmt: skip

    for V0 in (0.5, 1.0, 2.0, 2.5):
        assert best(V0, 1.0, 0.0) < K_GAIN * V0
    assert best(1.0, 1.0, 500.0) == pytest.approx(9.1, abs=0.1)
    assert best(1.0, 1.0, 500.0) > K_GAIN * 1.0


def test_crude_bound_is_a_lower_bound_over_the_disc() -> None:
    """The shield's cheap certification bound (crude_lower_bound, docs Section 4) never
    exceeds min g over the disc |nu_c| <= U_c_hat (dense polar sample), and it is not
    vacuous: usually within a fraction of a m/s of the cell cover."""
    fb = FullMismatchBound()
    M_inv = fb.vessel.M_inv
    th = np.linspace(0.0, 2.0 * math.pi, 181)
    rr = np.sqrt(np.linspace(0.0, 1.0, 21)) * fb.U_c_hat
    A, R = np.meshgrid(th, rr)
    aa, bb = (R * np.cos(A)).ravel(), (R * np.sin(A)).ravel()
    rng = np.random.default_rng(11)
    gaps = []
    for _ in range(1000):
        nu = np.array([rng.uniform(-1, 3), rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)])
        c = rng.normal(size=3) * np.array([6.0, 6.0, 0.5])
        crude = crude_lower_bound(nu, c, fb._p, M_inv, fb.U_c_hat)
        co = c_vartheta_coefficients(nu, c, fb._p, M_inv)
        true = min(g_value(co, nu[0], nu[1], a, b) for a, b in zip(aa, bb, strict=True))
        assert crude <= true + 1e-12
        gaps.append(true - crude)
    assert np.median(gaps) < 0.5
