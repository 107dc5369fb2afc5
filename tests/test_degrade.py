"""The falsifier's real-world degradations (benchmarks.falsify.degrade) change what they
should and nothing else: a Set B plant or a 10 % weaker thrust under a Set A shield, noise
in the state the shield reads (not in the plant's), a current that turns at 0.5 deg/s, and
a current beyond the shields' bound U_c_hat."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from asv_gym.errors import ConfigError
from asv_gym.model import nu_dot, wrap_angle
from asv_gym.params import PRESETS
from asv_gym.scenario import StartState
from benchmarks.falsify.cli import main
from benchmarks.falsify.degrade import (
    CURRENT_RATE,
    NOISE_SIGMA,
    THRUST_GAIN,
    U_C_OVER,
    degraded_env,
    plant_vessel,
    start_box,
    weaker_thrust,
)
from benchmarks.falsify.episode import make_shield
from benchmarks.falsify.errors import FalsifyError
from benchmarks.falsify.report import load_cases
from benchmarks.falsify.search import SearchConfig
from benchmarks.falsify.space import SCENARIO_DIM, decode_scenario
from safety_filter.invariant.wrapper import InvariantShield

SET_A = PRESETS["A"]
START = {"start": StartState(eta=(-40.0, 0.0, 0.3), nu=(1.0, 0.2, 0.05)),
         "obstacles": [(0.0, 0.0, 13.0)], "U_c": 0.8, "beta_c": 0.4}  # fmt: skip


def test_weaker_thrust_plant_is_set_a_under_0_9_times_the_force() -> None:
    """(13): M nu_r_dot + C nu_r + D nu_r = tau; the "thrust0.9" plant under tau moves as
    Set A under 0.9 tau, at any state, force and current."""
    plant = weaker_thrust(SET_A, THRUST_GAIN)
    assert plant_vessel("thrust0.9") == plant
    rng = np.random.default_rng(0)
    Mw, Mw_inv, Dw, dw = (np.ascontiguousarray(a) for a in plant.arrays())
    M, M_inv, D, d = (np.ascontiguousarray(a) for a in SET_A.arrays())
    for _ in range(200):
        psi = rng.uniform(-math.pi, math.pi)
        nu = rng.uniform(-2.0, 2.0, 3) * (1.0, 1.0, 0.5)
        tau = rng.uniform(-1000.0, 1000.0, 3) * (1.0, 1.0, 1.8)
        V = rng.uniform(-1.1, 1.1, 2)
        weak = nu_dot(psi, nu, tau, V, Mw, Mw_inv, Dw, dw)
        ref = nu_dot(psi, nu, THRUST_GAIN * tau, V, M, M_inv, D, d)
        np.testing.assert_allclose(weak, ref, rtol=1e-9, atol=1e-12)
        # and it is weaker: at rest in still water the acceleration is 0.9 x Set A's
        rest = nu_dot(psi, np.zeros(3), tau, np.zeros(2), Mw, Mw_inv, Dw, dw)
        np.testing.assert_allclose(rest, THRUST_GAIN * (M_inv @ tau), rtol=1e-9)
    with pytest.raises(FalsifyError, match="thrust gain"):
        weaker_thrust(SET_A, 1.5)


@pytest.mark.parametrize("degrade", ["setB", "thrust0.9"])
def test_mismatched_plant_runs_under_a_set_a_shield(degrade: str) -> None:
    env = make_shield("full+lag", degrade)
    env.reset(options=START)
    assert env.unwrapped.vessel == plant_vessel(degrade) != SET_A
    model = env.filter.model
    assert model.vessel == SET_A
    np.testing.assert_array_equal(model.M, SET_A.M)
    filt = env.filter
    env.reset(options=START)  # no rebuild on the (deliberate) mismatch
    assert env.filter is filt and env.filter.model.vessel == SET_A
    env.step(np.zeros(4))

    inv = make_shield("invariant", degrade)
    inv.reset(options=START)
    assert isinstance(inv, InvariantShield)
    assert inv.unwrapped.vessel == plant_vessel(degrade)
    np.testing.assert_array_equal(inv.filter.M, SET_A.M)
    assert inv.filter.far.size > 0  # the Set A far-field table: the shield believes Set A
    # the refine barrier's CBF-QP (the first candidate of every decision) is there, as in
    # the exact setting, and it models Set A too
    exact = make_shield("invariant", "none")
    exact.reset(options=START)
    assert exact._qp is not None and inv._qp is not None
    assert inv._qp.model.vessel == SET_A


def _run(env, n: int) -> list[np.ndarray]:
    env.reset(seed=3, options=START)
    out = []
    for k in range(n):
        a = np.array([0.8, 0.6, 0.3 * math.sin(0.01 * k), -0.2])
        out.append(env.step(a)[4]["state"])
    return out


def test_noise_perturbs_what_the_shield_reads_not_the_plant() -> None:
    clean = degraded_env("none")
    noisy = degraded_env("noise")
    n = 600
    assert all(np.array_equal(a, b) for a, b in zip(_run(clean, n), _run(noisy, n), strict=True))
    # between steps the env's state vector (what a shield reads) is the true state + noise
    base = noisy.unwrapped
    err = []
    for _ in range(2000):
        info = noisy.step(np.zeros(4))[4]
        e = base.s[0:6] - info["state"][0:6]
        e[2] = wrap_angle(e[2])
        err.append(e)
        assert np.array_equal(base.s[6:], info["state"][6:])  # thrusters read exactly
    std = np.std(err, axis=0)
    np.testing.assert_allclose(std, NOISE_SIGMA, rtol=0.1)
    assert np.abs(np.mean(err, axis=0)).max() < 0.1 * max(NOISE_SIGMA)
    # seeded by reset(seed=...): a replay sees the same noise
    noisy.reset(seed=5, options=START)
    s1 = base.s.copy()
    noisy.reset(seed=5, options=START)
    assert np.array_equal(base.s, s1) and not np.array_equal(s1[0:6], noisy.true_state[0:6])


def test_rotating_current_turns_at_half_a_degree_per_second() -> None:
    env = degraded_env("rotating")
    env.reset(options={**START, "U_c": 1.0, "beta_c": 0.2})
    base = env.unwrapped
    for _ in range(3000):  # 30 s
        env.step(np.zeros(4))
    V = base.V_c
    assert math.hypot(*V) == pytest.approx(1.0)
    # set before the last step, at t = 29.99 s
    assert math.atan2(V[1], V[0]) == pytest.approx(0.2 + CURRENT_RATE * 29.99, abs=1e-12)
    assert CURRENT_RATE == pytest.approx(math.radians(0.5))
    assert base.scenario.beta_c == 0.2  # the episode's record keeps its start current


def test_set_current_moves_the_drifting_ferry_with_the_new_current() -> None:
    """At rest, no thrust: the ferry drifts with the current (13); after set_current it
    follows the new one from the next step on, and reset restores the episode's current."""
    env = degraded_env("none")
    opts = {"start": StartState(eta=(-60.0, 0.0, 0.0)), "obstacles": [(0.0, 0.0, 5.0)],
            "U_c": 1.0, "beta_c": 0.0}  # fmt: skip
    env.reset(options=opts)
    base = env.unwrapped
    base.set_current((0.0, 1.0))
    for _ in range(6000):  # 60 s: the drift speed settles at the current's
        info = env.step(np.zeros(4))[4]
    x, y = info["state"][0:2]
    assert y > 35.0 and abs(x + 60.0) < 0.1 * y
    for bad in ((1.0,), "1,2", (math.nan, 0.0), (True, 0.0)):
        with pytest.raises(ConfigError, match="V_c must be 2 finite real numbers"):
            base.set_current(bad)
    env.reset(options=opts)
    np.testing.assert_array_equal(base.V_c, (1.0, 0.0))


def test_over_draws_currents_beyond_the_bound() -> None:
    box = start_box("over")
    cfg = SearchConfig(barrier="full", budget=0, mc=0, degrade="over")
    assert cfg.box == box and box.U_c_min == box.U_c_max == U_C_OVER > 1.1
    rng = np.random.default_rng(1)
    for _ in range(20):
        draw = decode_scenario(rng.uniform(size=SCENARIO_DIM), box)
        assert draw.U_c == pytest.approx(U_C_OVER)
    with pytest.raises(FalsifyError, match="unknown degradation"):
        SearchConfig(barrier="full", budget=0, mc=0, degrade="storm")


def test_tiny_degraded_run_records_and_replays_its_degradation(tmp_path, capsys) -> None:
    pytest.importorskip("cma")
    out = tmp_path / "f.json"
    argv = ["--barrier", "full+lag", "--degrade", "noise", "--budget", "2", "--mc", "1",
            "--horizon", "3", "--mc-horizon", "2", "--workers", "1", "--restarts", "1",
            "--families", "pwc", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    data = json.loads(out.read_text())
    assert data["degrade"] == "noise" and data["config"]["degrade"] == "noise"
    assert data["cases"] and all(c["degrade"] == "noise" for c in data["cases"])
    case, _ = load_cases(out)[0]
    assert case.degrade == "noise"
    assert main(["--replay", str(out), "--case", "0"]) == 0  # the noise replays exactly
    assert "reproduced" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["--barrier", "full", "--degrade", "storm"])
    assert exc.value.code == 2


def test_the_users_current_bound_reaches_the_shield_and_the_case() -> None:
    """--u-c-hat sets the shield's bound U_c_hat (the margin a user can give for "over"):
    the robust term's (61d) and the invariant shield's cover of the current disc."""
    from benchmarks.falsify.case import Case

    robust = make_shield("full+lag", "over", 1.3)
    assert robust.filter.robust.U_c_hat == 1.3
    inv = make_shield("invariant", "none", 1.3)
    inv.reset(options=START)
    assert np.hypot(*inv.filter.covers.T).max() == pytest.approx(1.3)
    case = Case(barrier="full", family="seek", params=(1.0, 1.0, 0.5, 0.5), eta=(-20, 0, 0),
                nu=(0, 0, 0), mu=(0, 0), alpha=(0, 0), U_c=1.3, beta_c=0.0,
                obstacles=((0, 0, 13.0),), horizon=1.0, degrade="over", U_c_hat=1.3)  # fmt: skip
    assert Case.from_dict(case.to_dict()) == case
    with pytest.raises(FalsifyError, match="U_c_hat"):
        Case.from_dict({**case.to_dict(), "U_c_hat": -1.0})
    for bad in ("0", "x"):
        with pytest.raises(SystemExit) as exc:
            main(["--barrier", "full", "--u-c-hat", bad])
        assert exc.value.code == 2
