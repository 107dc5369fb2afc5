"""Residual learning on the unified CLF-CBF-QP (``EnvSettings.residual_base = "qp"``,
:class:`train.qp_residual.QPResidual`): a = 0 is the benchmark row ``clf-cbf-qp/full+lag``
(the paper's QP (61)) bit for bit under the shield; the offset moves the point the QP tracks;
the detour options; short training runs train, save, load and predict, deterministic under a
seed."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from asv_gym.detour import DetourParams
from asv_gym.errors import ActionError
from asv_gym.obstacles import Circle
from asv_gym.scenario import Scenario, benchmark_scenario
from asv_gym.state import X_N, Y_E
from benchmarks.agent import ppo_rig, qp_residual_rig
from benchmarks.controllers import build_rig, select_controllers
from benchmarks.runner import record_episode
from train.agent import load_agent, make_agent_env
from train.cli import main
from train.envs import EnvSettings, make_env, parse_qp_residual
from train.errors import ConfigError
from train.qp_residual import (
    QPResidual,
    QPResidualParams,
    dead_zone,
    offset_reference,
    stuck,
)

ROOT = Path(__file__).resolve().parents[1]
QP_YML = ROOT / "train" / "hyperparams" / "ppo_qp_residual.yml"

#: A tiny but complete run: 2 envs x 64 steps a rollout, 20 s episodes.
TINY = [
    "n_envs=2", "n_steps=64", "batch_size=64", "n_epochs=2",
    "policy_kwargs.net_arch=[16,16]", "env_wrapper.episode_seconds=20",
]  # fmt: skip

QP = EnvSettings(robust="full+lag", actions="residual", residual_base="qp")
LEVEL = {"mode": "level", "margin": 20.0, "slope": 0.7, "smooth": 4.0, "guard": 12.0}


class Zero:
    """a = 0 through SB3's predict seam."""

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return np.zeros(2, dtype=np.float32), state


def _qp_of(env) -> QPResidual:
    e = env
    while not isinstance(e, QPResidual):
        e = e.env
    return e


def test_zero_offset_is_the_benchmark_qp_row(obstacle_ahead: Callable[[float], Scenario]) -> None:
    """a = 0 under the "full+lag" shield: every physics step's state, reference, distances
    and reward equal those of the benchmark row clf-cbf-qp/full+lag (the unified QP (61)
    alone, no shield) bit for bit, with the obstacle 16 m ahead so the QP's barrier acts;
    and the training stack's decisions pass through the same states."""
    sc = obstacle_ahead(20.0)
    (spec,) = select_controllers(["clf-cbf-qp/full+lag"])
    row = record_episode(build_rig(spec, sc, 0), 0).log
    ours = record_episode(qp_residual_rig(QP, sc, "full+lag", Zero()), 0).log
    n = int(row.n[0])
    assert n == int(ours.n[0]) == 2001
    for col in ("t", "state", "eta_d", "dist", "cost", "reward"):
        assert np.array_equal(getattr(row, col)[:n], getattr(ours, col)[:n], equal_nan=True), col
    assert row.dist[:n].min() < 5.0  # the QP's barrier held the ferry off the obstacle
    states, _ = _run(QP, sc)  # the training stack, a = 0 at every decision
    assert np.array_equal(states, row.state[10:n:10])


def test_offset_reference_is_in_the_path_frame() -> None:
    """along-track moves p_d along (cos psi_d, sin psi_d), lateral to starboard (NED)."""
    eta = np.zeros((3, 3))
    eta[0] = (5.0, 7.0, math.pi / 2)  # heading east: starboard is south
    eta[1] = (0.0, 1.0, 0.0)
    out = offset_reference(eta, 3.0, 2.0)
    np.testing.assert_allclose(out[0], (5.0 - 2.0, 7.0 + 3.0, math.pi / 2), atol=1e-12)
    assert np.array_equal(out[1:], eta[1:])
    assert np.array_equal(offset_reference(eta, 0.0, 0.0), eta)


def test_lateral_offset_moves_the_ferry_sideways() -> None:
    """A held lateral action a_1 = 0.5 (10 m at the default 20 m) in still water without an
    obstacle: the QP brings the ferry to 10 m starboard of p_d (within 1 m after 120 s)."""
    sc = benchmark_scenario().replace(obstacles=(), U_c=0.0, duration=120.0)
    env = make_env(QP, scenario=sc, training=False)
    env.reset(seed=0)
    while True:
        _, _, term, trunc, _ = env.step(np.array([0.0, 0.5], dtype=np.float32))
        if term or trunc:
            break
    b = env.unwrapped
    psi_d = b.eta_d[0, 2]
    rel = b.s[[X_N, Y_E]] - b.eta_d[0, 0:2]
    lateral = -rel[0] * math.sin(psi_d) + rel[1] * math.cos(psi_d)
    along = rel[0] * math.cos(psi_d) + rel[1] * math.sin(psi_d)
    assert abs(lateral - 10.0) < 1.0 and abs(along) < 1.0, (lateral, along)


def test_stuck_is_the_benchmark_rule() -> None:
    s = np.zeros(13)
    eta = np.zeros((3, 3))
    eta[0] = (3.0, 0.0, 0.0)  # 3 m ahead along the path
    assert stuck(s, eta)
    s[3] = 0.2  # moving at 0.2 m/s
    assert not stuck(s, eta)
    s[3] = 0.0
    eta[0] = (1.0, 5.0, 0.0)  # 1 m ahead only (and abeam)
    assert not stuck(s, eta)


def _run(
    settings: EnvSettings, sc: Scenario, action: tuple[float, float] = (0.0, 0.0)
) -> tuple[np.ndarray, QPResidual]:
    env = make_env(settings, scenario=sc, training=False)
    env.reset(seed=0)
    states = []
    while True:
        _, _, term, trunc, _ = env.step(np.array(action, dtype=np.float32))
        states.append(env.unwrapped.s.copy())
        if term or trunc:
            break
    return np.array(states), _qp_of(env)


def test_detour_options() -> None:
    """The QP on the level detour reference: always (every step on the detour while the
    obstacle 40 m ahead is near, a trajectory other than the QP's); after a stuck time the
    ferry never reaches (the QP's trajectory, bit for bit, no detour step)."""
    base = benchmark_scenario()
    c = base.path.point(40.0)
    sc = base.replace(obstacles=(Circle(float(c[0]), float(c[1]), 13.0),), U_c=0.3,
                      duration=30.0)  # fmt: skip
    plain, q0 = _run(QP, sc)
    always, q1 = _run(QP.replace(qp_residual={"detour": LEVEL}), sc)
    late, q2 = _run(QP.replace(qp_residual={"detour": LEVEL, "detour_after_stuck": 1e6}), sc)
    assert q0.detour_steps == 0 and q2.detour_steps == 0
    assert q1.detour_steps == 3000
    assert np.array_equal(plain, late)
    assert not np.array_equal(plain, always)
    assert q1.params.detour == DetourParams(**LEVEL)


def test_offset_lag_smooths_the_reference_and_keeps_a_zero_the_base() -> None:
    """offset_tau: the offset the reference has follows the agent's a L through the lag
    o += (T / tau) (a L - o) per physics step (after 1 s of a held action with tau = 1 s,
    1 - (1 - 0.01)^100 = 63.4 % of the way); a = 0 stays the base bit for bit."""
    base = benchmark_scenario()
    c = base.path.point(40.0)
    sc = base.replace(obstacles=(Circle(float(c[0]), float(c[1]), 13.0),), U_c=0.3,
                      duration=10.0)  # fmt: skip
    plain, _ = _run(QP, sc)
    lagged, q = _run(QP.replace(qp_residual={"offset_tau": 1.0}), sc)
    assert np.array_equal(plain, lagged) and q.offset == (0.0, 0.0)
    env = make_env(QP.replace(qp_residual={"offset_tau": 1.0}), scenario=sc, training=False)
    env.reset(seed=0)
    q = _qp_of(env)
    for _ in range(10):  # 10 decisions of 10 physics steps: 1 s
        env.step(np.array([0.5, -0.25], dtype=np.float32))
    frac = 1.0 - (1.0 - 0.01) ** 100
    np.testing.assert_allclose(q.offset, (5.0 * frac, -5.0 * frac), rtol=1e-12)
    env.reset(seed=0)
    assert q.offset == (0.0, 0.0)
    with pytest.raises(ConfigError, match="offset_tau must be a finite number > 0"):
        QP.replace(qp_residual={"offset_tau": 0.0})


def test_deadband_gives_the_base_inside_and_the_whole_authority_at_one() -> None:
    """deadband w: |a_i| <= w is a = 0 exactly (the base's trajectory bit for bit), beyond it
    the offset is sign(a) (|a| - w) / (1 - w) L, so |a| = 1 is still the full L."""
    base = benchmark_scenario()
    c = base.path.point(40.0)
    sc = base.replace(obstacles=(Circle(float(c[0]), float(c[1]), 13.0),), U_c=0.3,
                      duration=5.0)  # fmt: skip
    banded = QP.replace(qp_residual={"deadband": 0.1})
    plain, _ = _run(QP, sc)
    inside, q = _run(banded, sc, (0.095, -0.07))
    assert np.array_equal(plain, inside) and q.offset == (0.0, 0.0)
    moved, _ = _run(QP, sc, (0.05, 0.0))
    assert not np.array_equal(plain, moved)  # without the band the same action moves it
    env = make_env(banded, scenario=sc, training=False)
    env.reset(seed=0)
    q = _qp_of(env)
    env.step(np.array([0.55, -1.0], dtype=np.float32))
    np.testing.assert_allclose(q.offset, (5.0, -20.0), rtol=1e-6)  # (0.55 - 0.1) / 0.9 L_s
    assert dead_zone(1.0, 0.3) == 1.0 and dead_zone(-0.3, 0.3) == 0.0
    assert dead_zone(0.65, 0.3) == pytest.approx(0.5) and dead_zone(0.2, 0.0) == 0.2
    for bad in (1.0, -0.1, "0.1", True, float("nan")):
        with pytest.raises(ConfigError, match="deadband must be a number in"):
            QP.replace(qp_residual={"deadband": bad})


def test_qp_settings_parse_and_bad_input_is_refused() -> None:
    assert parse_qp_residual(None) == QPResidualParams()
    p = parse_qp_residual(
        {"offset_max": [5, 8.0], "detour": {"mode": "level"}, "detour_after_stuck": 3}
    )
    assert p.offset_max == (5.0, 8.0) and p.detour == DetourParams(mode="level")
    assert QP.qp_params == QPResidualParams() and EnvSettings().qp_params is None
    bad = [
        ({"offset_max": [0.0, 1.0]}, "offset_max must be a finite number > 0"),
        ({"offset_max": [1.0]}, "offset_max must be 2 lengths"),
        ({"barrier": "fuzzy"}, "unknown barrier 'fuzzy'"),
        ({"detour_after_stuck": 5.0}, "detour_after_stuck needs a detour"),
        ({"detour": {"mode": "level"}, "detour_after_stuck": -1.0}, ">= 0 s"),
        ({"detour": {"margin": -1.0}}, "must be >= 0 m"),
        ({"offsets": [1.0, 1.0]}, "unknown qp_residual"),
        ("level", "qp_residual must be a mapping"),
    ]
    for spec, match in bad:
        with pytest.raises(ConfigError, match=match):
            QP.replace(qp_residual=spec)
    with pytest.raises(ConfigError, match="needs residual_base 'qp'"):
        EnvSettings(actions="residual", qp_residual={"offset_max": [1.0, 1.0]})
    env = make_env(QP, training=False)
    env.reset(seed=0)
    with pytest.raises(ActionError, match="2 finite numbers"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))


def test_qp_base_is_refused_by_the_vector_env() -> None:
    from train.vec_env import make_training_vec_env

    with pytest.raises(ConfigError, match="residual_base"):
        make_training_vec_env(QP, 2)


def test_qp_run_trains_saves_loads_predicts(tmp_path: Path) -> None:
    """ppo_qp_residual.yml trains; the agent's record rebuilds the QP base in the training
    stack and in the benchmark's rig, and its action is an offset in range."""
    save = tmp_path / "agent.zip"
    argv = [
        "--hyperparams-file", str(QP_YML), "--hyperparams", *TINY,
        "env_wrapper.qp_residual.offset_max=[8.0, 12.0]", "--n-timesteps", "128",
        "--log-dir", str(tmp_path / "log"), "--save-path", str(save), "--eval-freq", "0",
        "--checkpoint-freq", "0", "--no-progress-bar", "--seed", "3",
    ]  # fmt: skip
    assert main(argv) == 0
    model, meta = load_agent(save)
    assert meta["env_settings"]["residual_base"] == "qp"
    assert meta["env_settings"]["qp_residual"]["offset_max"] == [8.0, 12.0]
    env = make_agent_env(meta)
    assert _qp_of(env).params.offset_max == (8.0, 12.0)
    rig = ppo_rig(save, benchmark_scenario(), "full+lag")
    assert isinstance(rig.env, QPResidual) and rig.env.params.offset_max == (8.0, 12.0)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
    env.step(action)


def test_band_config_trains_saves_loads_predicts(tmp_path: Path) -> None:
    """ppo_qp_band.yml (warm-up, action penalty, dead zone) trains through the CLI; its record
    keeps all three and rebuilds the dead zone; the same seed, the same weights."""
    band = ROOT / "train" / "hyperparams" / "ppo_qp_band.yml"

    def run(name: str, seed: str) -> tuple[object, dict]:
        save = tmp_path / f"{name}.zip"
        argv = [
            "--hyperparams-file", str(band), "--hyperparams", *TINY, "critic_warmup=64",
            "--n-timesteps", "128", "--log-dir", str(tmp_path / name), "--save-path",
            str(save), "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress-bar",
            "--seed", seed,
        ]  # fmt: skip
        assert main(argv) == 0
        return load_agent(save)

    model, meta = run("a", "3")
    assert meta["critic_warmup"] == 64
    assert meta["env_settings"]["action_penalty"] == 5.0
    assert meta["env_settings"]["qp_residual"]["deadband"] == 0.1
    env = make_agent_env(meta)
    assert _qp_of(env).params.deadband == 0.1
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
    env.step(action)
    same, _ = run("b", "3")
    other, _ = run("c", "4")
    w = [p.detach().numpy() for p in model.policy.parameters()]
    w_same = [p.detach().numpy() for p in same.policy.parameters()]
    w_other = [p.detach().numpy() for p in other.policy.parameters()]
    assert all(np.array_equal(x, y) for x, y in zip(w, w_same, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(w, w_other, strict=True))


def test_qp_run_is_deterministic_under_a_seed(tiny_training_weights: Callable) -> None:
    def run(seed: int) -> list[np.ndarray]:
        return tiny_training_weights(QP_YML, TINY, seed)

    a, b, c = run(5), run(5), run(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))
