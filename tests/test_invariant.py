"""The invariant shield (docs/invariance.md): exact-plant twin, safe set S, regression starts.

The plant is eq. (13) with the thruster model of the paper's Table I (force and azimuth rate
limits, force box, deadband) at T = 0.01 s, i.e. :func:`asv_gym.state.step_plant`.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import asv_gym  # noqa: F401  (registers ASVFerry-v0)
from asv_gym.core import Plant, Reference, new_plant_core
from asv_gym.params import PRESETS, ThrusterParams
from asv_gym.scenario import benchmark_scenario
from asv_gym.state import step_plant_core
from safety_filter.errors import CommandError, ParameterError, StateError
from safety_filter.invariant import InvariantFilter, InvariantParams
from safety_filter.invariant.backup import backup_command
from safety_filter.invariant.check import is_terminal
from safety_filter.invariant.farfield import FAR_TABLE_A, measure_closing
from safety_filter.invariant.plant import plant_step
from safety_filter.invariant.records import new_core, plant_of
from safety_filter.invariant.wrapper import InvariantShield

OBS = np.array([[0.0, 0.0, 13.0]])
# the boundary start of full+lag (h_tau = 1e-13) that collides under full+lag
S0 = np.array(
    [-17.754396, -15.260412, 1.7385, 1.79237, -0.047509, -0.219, 500.0, 500.0, -2.5992, 0.5424]
)
V0 = np.array([0.99543, 0.308032])


@pytest.fixture(scope="module")
def filt() -> InvariantFilter:
    return InvariantFilter(PRESETS["A"], ThrusterParams(), OBS)


def at_obstacle(z: np.ndarray) -> np.ndarray:
    """Nominal "full thrust at the obstacle": both azimuths towards the centre, 500 N."""
    a = math.atan2(-z[1], -z[0]) - z[2]
    return np.array([500.0, 500.0, a, a])


def run(f: InvariantFilter, z0, V, nominal, n: int, check_every: int = 100):
    """Shielded closed loop on the exact plant; (min hull clearance, min S_V margin, max |r|)."""
    z = np.array(z0, dtype=float)
    f.reset()
    min_clr, min_m, max_r = math.inf, math.inf, 0.0
    for k in range(n):
        if k % check_every == 0:
            min_m = min(min_m, f.margin(z, V))
        u = f.command(z, nominal(z, k * f.dt))
        plant_step(z, u, V, f.dt, f.plant)
        min_clr = min(min_clr, f.clearance(z))
        max_r = max(max_r, abs(z[5]))
    return min_clr, min_m, max_r


def test_plant_twin_is_the_env_physics_bit_for_bit():
    """plant_step (the rollouts' plant) is the env's step_plant ((13), Table I thrusters,
    deadband) to the last bit."""
    ves, th = PRESETS["A-cubic"], ThrusterParams()
    M, M_inv, D_l, d = ves.arrays()
    thr = th.array()
    plant = plant_of(ves, th)
    rng = np.random.default_rng(3)
    s = np.zeros(13)
    s[3:6] = (1.0, -0.3, 0.2)
    z = s[:10].copy()
    eta_d, tau = np.zeros((3, 3)), np.zeros(3)
    sc = benchmark_scenario()
    core = new_plant_core(Plant(M, M_inv, D_l, d, thr),
                          Reference(sc.path.breaks, sc.path.coef, sc.speed.array()))  # fmt: skip
    for k in range(3000):
        if k % 50 == 0:
            cmd = np.concatenate([rng.uniform(-400, 600, 2), rng.uniform(-4, 4, 2)])
            V = rng.uniform(-0.8, 0.8, 2)
        step_plant_core(core, V, 0.01, s, cmd, eta_d, tau)
        plant_step(z, cmd, V, 0.01, plant)
    np.testing.assert_array_equal(z, s[:10])


@pytest.mark.slow
def test_boundary_start_of_full_lag_is_kept_safe(filt):
    """Regression: the h_tau = 0 start that full+lag lets collide (d = -0.14 m at 18.5 s)."""
    assert filt.margin(S0, V0) >= 0.0
    assert filt.contains(S0)
    clr, m, _ = run(filt, S0, V0, lambda z, t: at_obstacle(z), 2500, check_every=250)
    assert clr > 0.0  # the hull, not only the reference point
    assert m >= 0.0  # S_{V_c} never left (sampled every second)


@pytest.mark.slow
def test_spin_up_then_thrust_at_the_obstacle_is_kept_safe(filt):
    """Regression: the nominal spins the hull (|r| > 0.5 rad/s), then pushes at the obstacle."""
    z0 = np.array([-25.0, -20.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    V = 1.1 * np.array([math.cos(0.7), math.sin(0.7)])  # towards the obstacle

    def spin(z, t):
        if t < 12.0:
            return np.array([500.0, 500.0, math.pi / 2, -math.pi / 2])
        return at_obstacle(z)

    assert filt.contains(z0)
    clr, m, max_r = run(filt, z0, V, spin, 2000, check_every=400)
    assert max_r > 0.5  # the mechanism was exercised
    assert clr > 0.0
    assert m >= 0.0


def test_chosen_input_keeps_sampled_states_in_S():
    """Invariance check: from sampled states in S, random nominal commands and currents
    anywhere in the disc (not only cover points), the state after one decision period is in
    S_{V_c} for the true V_c."""
    f = InvariantFilter(PRESETS["A"], ThrusterParams(), np.array([[0.0, 0.0, 8.0]]))
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(60):
        rho = rng.uniform(12.0, 30.0)
        b = rng.uniform(-math.pi, math.pi)
        z = np.array(
            [rho * math.cos(b), rho * math.sin(b), rng.uniform(-math.pi, math.pi),
             *rng.uniform(-1.5, 1.5, 2), rng.uniform(-0.6, 0.6),
             *rng.uniform(-293, 500, 2), *rng.uniform(-math.pi, math.pi, 2)]
        )  # fmt: skip
        if not f.contains(z):
            continue
        uc = 1.1 * math.sqrt(rng.uniform())
        bc = rng.uniform(-math.pi, math.pi)
        V = np.array([uc * math.cos(bc), uc * math.sin(bc)])
        f.reset()
        nominal = np.concatenate([rng.uniform(-293, 500, 2), rng.uniform(-math.pi, math.pi, 2)])
        for _ in range(f.params.hold):
            u = f.command(z, nominal)
            plant_step(z, u, V, f.dt, f.plant)
        assert f.margin(z, V) >= 0.0
        checked += 1
    assert checked >= 20


def test_backup_terminal_set_keeps_moving_away():
    """(A-T), checked: from states where the backup's terminal condition holds, the distance
    to the obstacle does not decrease over 60 s and T is re-entered within the rollout
    horizon, for currents on the rim of the disc pushing towards the obstacle."""
    f = InvariantFilter(PRESETS["A"], ThrusterParams(), OBS)
    rng = np.random.default_rng(5)
    cmd = np.empty(4)
    for trial in range(6):
        b = rng.uniform(-math.pi, math.pi)
        z = np.array([20 * math.cos(b), 20 * math.sin(b), rng.uniform(-3, 3), 0, 0, 0.3,
                      0, 0, 0, 0])  # fmt: skip
        bc = b + math.pi + rng.uniform(-1.0, 1.0)  # the current pushes towards the obstacle
        V = 1.1 * np.array([math.cos(bc), math.sin(bc)])
        for _ in range(4000):
            if is_terminal(z, f.rollout):
                break
            backup_command(z, f.obstacles, f.thr, f.params.k_r, f.params.yaw_share, cmd)
            plant_step(z, cmd, V, f.dt, f.plant)
        assert is_terminal(z, f.rollout), trial
        rho = math.hypot(z[0], z[1])
        outside = 0
        for _ in range(6000):
            backup_command(z, f.obstacles, f.thr, f.params.k_r, f.params.yaw_share, cmd)
            plant_step(z, cmd, V, f.dt, f.plant)
            rho_new = math.hypot(z[0], z[1])
            assert rho_new >= rho - 1e-9
            rho = rho_new
            # a rollout started here must reach T again within the horizon
            outside = 0 if is_terminal(z, f.rollout) else outside + 1
            assert outside < f.rollout.n_max


def test_far_field_table_bounds_fresh_samples():
    """(A-F), re-sampled with a new seed: the measured closing stays below the table."""
    worst, misses = measure_closing(PRESETS["A"], ThrusterParams(), n_per_bin=3, seed=777)
    finite = np.isfinite(FAR_TABLE_A)
    assert finite.sum() >= 48  # the table covers most bins
    assert misses[finite].sum() == 0
    assert (worst[finite] <= FAR_TABLE_A[finite]).all()


def test_shield_through_the_env_api():
    """InvariantShield(gym.make("ASVFerry-v0")) from the regression start: no collision."""
    env = gym.make("ASVFerry-v0")
    sh = InvariantShield(env)
    start = {"eta": tuple(S0[:3]), "nu": tuple(S0[3:6]), "mu": tuple(S0[6:8]),
             "alpha": tuple(S0[8:10])}  # fmt: skip
    opts = {
        "obstacles": [(0.0, 0.0, 13.0)],
        "start": start,
        "U_c": float(np.hypot(*V0)),
        "beta_c": float(math.atan2(V0[1], V0[0])),
        "waypoints": np.array([[-40.0, -40.0], [40.0, 40.0], [80.0, 80.0]]),
    }
    _, info = sh.reset(options=opts)
    assert info["shield"]["start_margin"] >= 0.0
    u = env.unwrapped
    a = np.array([1.0, 1.0, 0.0, 0.0])
    min_clr = math.inf
    backup = 0
    for _ in range(600):
        z = u.s
        ang = math.atan2(-z[1], -z[0]) - z[2]
        a[2] = a[3] = math.remainder(ang, 2 * math.pi) / math.pi
        _, _, term, trunc, info = sh.step(a)
        assert not info["collision"]
        backup += info["shield"]["backup"]
        min_clr = min(min_clr, sh.filter.clearance(u.s))
        if term or trunc:
            break
    assert min_clr > 0.0
    assert backup > 0


def test_far_field_applies_each_samples_nominal_unheld(filt):
    """Where the far certificate (I2) holds for one sample, the shield applies the nominal of
    that very sample (no 5-sample hold); near the obstacle it decides every ``hold`` samples."""
    f = InvariantFilter(PRESETS["A"], ThrusterParams(), OBS)
    z = np.array([-90.0, 0.0, 0.0, 1.0, 0.0, 0.0, 100.0, 100.0, 0.0, 0.0])
    assert f.far_certificate(z, 1) >= f.params.far_exit + f.params.delta_gap
    rng = np.random.default_rng(3)
    for _ in range(12):
        u = np.array([*rng.uniform(-290.0, 500.0, 2), *rng.uniform(-math.pi, math.pi, 2)])
        np.testing.assert_array_equal(f.command(z, u), u)
    assert f.far_samples == 12 and f.decisions == 0
    near = S0.copy()  # 10 m from the obstacle: no far certificate, decisions every hold
    assert f.far_certificate(near, 1) < f.params.far_exit + f.params.delta_gap
    f.reset()
    held = [f.command(near, np.array([0.0, 0.0, k * 0.1, k * 0.1])) for k in range(5)]
    assert f.decisions == 1
    assert all(np.array_equal(h, held[0]) for h in held)


def test_refined_nominal_is_the_first_candidate_and_is_verified(filt):
    """A refine map (the smooth barrier's QP in InvariantShield) sets the first candidate; its
    output is still verified (a refined command that drives at the obstacle is rejected)."""
    f = InvariantFilter(PRESETS["A"], ThrusterParams(), OBS)
    z = S0.copy()
    away = math.atan2(z[1], z[0]) - z[2]  # both thrusters pushing straight away
    safe = np.array([500.0, 500.0, away, away])
    out = f.command(z, at_obstacle(z), refine=lambda u: safe)
    np.testing.assert_allclose(out, safe)
    assert f.refined and not f.in_backup
    f.reset()
    fast = np.array([-26.0, 0.0, 0.0, 1.5, 0.0, 0.0, 300.0, 300.0, 0.0, 0.0])  # 1.5 m/s at it
    ahead = np.array([500.0, 500.0, 0.0, 0.0])
    assert f.verify(fast, ahead, f.params.hold) < 0.0
    out = f.command(fast, safe, refine=lambda u: ahead)
    assert f.rejections == 1 and not np.allclose(out, ahead)
    f.reset()
    with pytest.raises(CommandError, match="refine"):
        f.command(z, safe, refine=lambda u: np.full(4, np.nan))
    with pytest.raises(ParameterError, match="unknown barrier"):
        InvariantParams(refine="fulll+lag")


def test_bad_input_is_rejected(filt):
    with pytest.raises(ParameterError, match="hold"):
        InvariantParams(hold=0)
    with pytest.raises(ParameterError, match="obstacles"):
        InvariantFilter(PRESETS["A"], ThrusterParams(), np.zeros((0, 3)))
    with pytest.raises(CommandError, match="nominal"):
        filt.command(S0, np.array([np.nan, 0.0, 0.0, 0.0]))
    with pytest.raises(StateError, match="state"):
        filt.margin(np.zeros(3))
    with pytest.raises(StateError, match="finite"):  # fails closed: nothing is applied
        filt.command(np.full(10, np.nan), np.zeros(4))


def test_cover_gap_is_below_delta_gap(filt):
    """(A-L), checked: at states near the boundary of S the smallest rollout value over a
    dense set of currents (144 directions x 3 radii) is within delta_gap of the cover's."""
    rng = np.random.default_rng(2)
    dense = [
        (s * math.cos(b), s * math.sin(b))
        for s in (0.55, 0.9, 1.1)
        for b in np.linspace(-math.pi, math.pi, 144, endpoint=False)
    ]
    tested = 0
    worst_gap = -math.inf
    for _ in range(40):
        rho = rng.uniform(22.0, 32.0)
        b = rng.uniform(-math.pi, math.pi)
        z = np.array(
            [rho * math.cos(b), rho * math.sin(b), rng.uniform(-math.pi, math.pi),
             *rng.uniform(-1.0, 1.0, 2), rng.uniform(-0.5, 0.5), 500.0, 500.0,
             *rng.uniform(-math.pi, math.pi, 2)]
        )  # fmt: skip
        m_cover = filt.margin(z) + filt.params.delta_gap
        if not 0.0 <= m_cover <= 3.0:
            continue
        m_dense = min(filt.margin(z, np.array(v)) for v in dense)
        worst_gap = max(worst_gap, m_cover - m_dense)
        tested += 1
        if tested == 4:
            break
    assert tested >= 2
    assert worst_gap <= filt.params.delta_gap


def test_hold_acceleration_bounds_of_the_far_certificate():
    """(I2), checked by sampling: over ground speed <= 4 m/s, |r| <= 1.75 rad/s, |V_c| <= 1.1
    m/s and any thruster state, |p_ddot| < A_BAR and |r_dot| < R_DOT_BAR for plant (13)."""
    from asv_gym.model import nu_dot, tau_thrusters
    from safety_filter.invariant.filter import A_BAR, R_DOT_BAR

    ves, th = PRESETS["A"], ThrusterParams()
    M, M_inv, D_l, d = ves.arrays()
    thr = th.array()
    rng = np.random.default_rng(4)
    a_max = rdot_max = 0.0
    for _ in range(20000):
        psi = rng.uniform(-math.pi, math.pi)
        sp, dirv = 4.0 * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        c, s = math.cos(psi), math.sin(psi)
        vx, vy = sp * math.cos(dirv), sp * math.sin(dirv)
        r = rng.uniform(-1.75, 1.75)
        nu = np.array([c * vx + s * vy, -s * vx + c * vy, r])
        uc, bc = 1.1 * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        V = np.array([uc * math.cos(bc), uc * math.sin(bc)])
        mu = rng.choice([th.mu_min, th.mu_max], 2)
        tau = tau_thrusters(thr, mu, rng.uniform(-math.pi, math.pi, 2))
        nd = nu_dot(psi, nu, tau, V, M, M_inv, D_l, d)
        # NED acceleration of the reference point: R(psi) (nu_dot + (-r v, r u))
        ab = np.array([nd[0] - r * nu[1], nd[1] + r * nu[0]])
        a_max = max(a_max, float(np.hypot(*ab)))
        rdot_max = max(rdot_max, abs(float(nd[2])))
    assert a_max < A_BAR, a_max
    assert rdot_max < R_DOT_BAR, rdot_max


@pytest.mark.slow
def test_compiled_decision_matches_its_python_twin():
    """The compiled decision (candidate chain x cover x rollout in one call, the cover in a
    remembered order) chooses the same candidate and command as the readable Python twin
    over the full cover in its natural order (docs/invariance.md, Section 4): at the
    decisions of the boundary start's closed loop, where every branch of the chain occurs,
    and at random states near the obstacle."""
    from safety_filter.invariant.decide import BACKUP, decide

    f = InvariantFilter(PRESETS["A"], ThrusterParams(), OBS)
    seen: dict[int, list] = {}
    z = S0.copy()
    for _ in range(900):  # the shield's own decisions along the closed loop
        u = at_obstacle(z)
        n = f.decisions
        z_before = z.copy()
        cmd = f.command(z, u)
        if f.decisions > n:
            seen.setdefault(f.code, []).append((z_before, u, cmd))
        plant_step(z, cmd, V0, f.dt, f.plant)
    assert {0, BACKUP} <= set(seen), sorted(seen)
    assert len(seen) >= 4, sorted(seen)
    for code, cases in seen.items():
        for z_k, u_k, cmd_k in cases[:3]:
            ref_code, ref_cmd = f.decide_reference(z_k, u_k)
            assert ref_code == code
            np.testing.assert_array_equal(cmd_k, ref_cmd)
    rng = np.random.default_rng(21)
    order = np.arange(f.covers.shape[0], dtype=np.int64)
    core = new_core(f.rollout, f.decision, np.zeros(2, dtype=np.int64), np.zeros(4), order)
    out = np.empty(4)
    for k in range(10):
        rho = 13.0 + f.r_hull + rng.uniform(0.5, 12.0)
        b = rng.uniform(-math.pi, math.pi)
        z = np.array(
            [rho * math.cos(b), rho * math.sin(b), rng.uniform(-math.pi, math.pi),
             *rng.uniform(-1.5, 1.5, 2), rng.uniform(-0.5, 0.5),
             *rng.uniform(-293, 500, 2), *rng.uniform(-math.pi, math.pi, 2)]
        )  # fmt: skip
        u = at_obstacle(z)
        code = decide(z, u, core, out)
        ref_code, ref_cmd = f.decide_reference(z, u)
        assert code == ref_code, k
        np.testing.assert_array_equal(out, ref_cmd)
        assert sorted(order.tolist()) == list(range(f.covers.shape[0]))  # a permutation


def test_barrier_name_builds_the_invariant_shield():
    """``Shield(env, barrier="invariant")`` and ``ShieldedPolicy(..., barrier="invariant")``
    build the invariant shield; the default barrier is unchanged; bad input is refused."""
    import pickle

    from asv_gym.wrappers import ActionRepeat
    from safety_filter.invariant.adapter import InvariantCommandFilter
    from safety_filter.named import DEFAULT_BARRIER, barrier_config
    from safety_filter.params import CBFParams, ShieldParams
    from safety_filter.shield import Shield
    from safety_filter.shielded_policy import ShieldedPolicy

    env = gym.make("ASVFerry-v0")
    sh = Shield(env, barrier="invariant", params=InvariantParams(delta_gap=0.4), info_key="inv")
    assert isinstance(sh, InvariantShield) and sh.params.delta_gap == 0.4
    _, info = sh.reset(seed=0)
    assert info["inv"]["start_margin"] >= 0.0
    _, _, _, _, info = sh.step(np.zeros(4))
    assert {"backup", "intervened", "decisions"} <= set(info["inv"])
    default = Shield(gym.make("ASVFerry-v0"))  # the default barrier is still the CBF-QP's
    assert type(default) is Shield and DEFAULT_BARRIER == "full+lag"
    assert type(pickle.loads(pickle.dumps(default))) is Shield

    class Zero:
        def predict(self, obs, state=None, episode_start=None, deterministic=False):
            return np.zeros(4), state

    env2 = gym.make("ASVFerry-v0")
    obs, _ = env2.reset(seed=0)
    sp = ShieldedPolicy(Zero(), env2, barrier="invariant")
    assert isinstance(sp.filter, InvariantCommandFilter)
    a, _ = sp.predict(obs, episode_start=np.array([True]))
    np.testing.assert_array_equal(sp.predict(obs)[0], a)  # the same sample: the same action
    assert sp.last_info["qp_status"] in ("far", "verified", "backup")
    env2.step(a)
    env2.step(a)  # a sample the shield did not filter
    with pytest.raises(StateError, match="every sample"):
        sp.predict(obs)
    with pytest.raises(ParameterError, match="repeats each action 2 samples"):
        ShieldedPolicy(Zero(), ActionRepeat(gym.make("ASVFerry-v0"), 2), barrier="invariant")
    with pytest.raises(ParameterError, match="takes no"):
        Shield(gym.make("ASVFerry-v0"), barrier="invariant", cbf=CBFParams())
    with pytest.raises(ParameterError, match="takes no"):
        ShieldedPolicy(Zero(), gym.make("ASVFerry-v0"), barrier="invariant", robust="full")
    with pytest.raises(ParameterError, match="InvariantParams"):
        Shield(gym.make("ASVFerry-v0"), barrier="invariant", params=ShieldParams())
    with pytest.raises(ParameterError, match="ASVFerry env"):
        Shield(object(), barrier="invariant")
    with pytest.raises(ParameterError, match="invariant shield"):
        barrier_config("invariant")
    with pytest.raises(ParameterError, match="invariant shield"):
        InvariantParams(refine="invariant")


@pytest.mark.slow
def test_deciding_every_sample_keeps_the_committed_plan_safe():
    """decide_every = 1: a decision at every sample, a rejected one continuing the plan
    committed before (the rest of its held command, then the backup). Along the boundary
    start's closed loop the hull stays clear, every state whose plan is the backup alone is
    in S_{V_c} (docs/invariance.md, Section 5), and accepted commands are this sample's
    nominal (no hold) more often than with a decision every ``hold`` samples."""
    fresh = {}
    for every in (1, None):
        f = InvariantFilter(
            PRESETS["A"], ThrusterParams(), OBS, InvariantParams(decide_every=every)
        )
        z = S0.copy()
        unheld = checked = 0
        for k in range(250):
            u = at_obstacle(z)
            cmd = f.command(z, u)
            unheld += bool(np.array_equal(cmd, u))
            if every == 1 and k % 5 == 0 and f.in_backup:  # the plan at z: the backup alone
                assert f.margin(z, V0) >= 0.0
                checked += 1
            plant_step(z, cmd, V0, f.dt, f.plant)
            assert f.clearance(z) > 0.0
        fresh[every] = unheld
        assert every is None or checked >= 3
    assert fresh[1] > fresh[None]
    for bad in (0, 6, 2.0, True):
        with pytest.raises(ParameterError, match="decide_every"):
            InvariantParams(decide_every=bad)
