"""The compiled vector env (asv_gym.vector) against N single envs stepped one by one.

Each comparison drives an :class:`~asv_gym.vector.ASVFerryVectorEnv` and N single stacks
``ActionRepeat(Shield(gymnasium.make("ASVFerry-v0"), barrier=...), k)`` (or without the
Shield) reset with seeds ``seed + i`` and stepped with the same actions, with Gymnasium's
autoreset done by hand for the singles, and requires the same observations, rewards,
terminations, truncations and infos, the singles' infos merged by Gymnasium's own
``VectorEnv._add_info``: trajectories (``info["state"]``), costs, the shield's reports
(``info["shield"]``: the filtered commands, h of eq. (58), counters) bit for bit, except the
QP's wall-clock solve time (only "a solve or none" is compared).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import asv_gym  # noqa: F401  (registers ASVFerry-v0)
from asv_gym.allocation import ForceActions
from asv_gym.errors import ActionError, ConfigError, EpisodeOverError
from asv_gym.obstacles import Circle
from asv_gym.residual import ResidualActions
from asv_gym.scenario import Randomization, StartState, benchmark_scenario
from asv_gym.vector import ASVFerryVectorEnv
from asv_gym.vector_actions import VectorForceActions, VectorResidualActions
from asv_gym.wrappers import ActionRepeat
from safety_filter.params import ShieldParams
from safety_filter.shield import Shield
from train.errors import ConfigError as TrainConfigError

#: the ferry at 1.5 m/s heading for an obstacle 9 m ahead: the shield must act (2 s)
COURSE = benchmark_scenario(
    obstacles=(Circle(7.5, -12.99, 4.0),), start=StartState(nu=(1.5, 0.0, 0.0)), duration=2.0
)
#: a different current and obstacle offset per env
RANDOM = Randomization(U_c=(0.2, 1.0), obstacle_offset=(-1.5, 1.5))


def _same(x: Any, y: Any, where: str = "") -> None:
    """Exact equality (dicts, arrays incl. object arrays, numbers), NaN equal to NaN."""
    if isinstance(x, dict):
        assert isinstance(y, dict) and sorted(x) == sorted(y), (
            f"{where}: {sorted(x)} != {sorted(y)}"
        )
        for k in x:
            _same(x[k], y[k], f"{where}.{k}")
    elif isinstance(x, np.ndarray) and x.dtype == object:
        assert isinstance(y, np.ndarray) and y.dtype == object and x.shape == y.shape, where
        for i, (a, b) in enumerate(zip(x, y, strict=True)):
            _same(a, b, f"{where}[{i}]")
    elif isinstance(x, np.ndarray):
        assert isinstance(y, np.ndarray), f"{where}: {type(y)}"
        assert x.dtype == y.dtype and x.shape == y.shape, (
            f"{where}: {x.dtype}{x.shape} vs {y.dtype}{y.shape}"
        )
        if where.endswith("solve_time"):  # wall-clock time: "a solve or none" only
            assert np.array_equal(x > 0.0, y > 0.0), f"{where}: {x} vs {y}"
        else:
            assert np.array_equal(x, y, equal_nan=True), f"{where}: {x} != {y}"
    elif isinstance(x, float) and where.endswith("solve_time"):
        assert (x > 0.0) == (y > 0.0), f"{where}: {x!r} vs {y!r}"
    elif isinstance(x, float) and isinstance(y, float) and math.isnan(x):
        assert math.isnan(y), where
    else:
        assert x == y, f"{where}: {x!r} != {y!r}"


def _singles(n: int, k: int, barrier: str | None, layer: Any = None, **kw: Any) -> list[gym.Env]:
    shield_kw = kw.pop("shield_kwargs", {})
    out = []
    for _ in range(n):
        e: gym.Env = gym.make("ASVFerry-v0", **kw)
        if barrier is not None or shield_kw:
            e = Shield(e, barrier=barrier, **shield_kw)
        e = ActionRepeat(e, k)
        out.append(layer(e) if layer is not None else e)
    return out


def _drive(vec: Any, singles: list[gym.Env], steps: int, seed: int, act: Any) -> dict[str, int]:
    """Step both sides ``steps`` times (NEXT_STEP autoreset); every result identical."""
    n = len(singles)
    ref = [e.reset(seed=seed + i) for i, e in enumerate(singles)]
    obs, info = vec.reset(seed=seed)
    exp: dict[str, Any] = {}
    for i, (_, inf) in enumerate(ref):
        exp = vec.unwrapped._add_info(exp, inf, i)
    _same(obs, np.stack([o for o, _ in ref]), "reset obs")
    _same(info, exp, "reset info")
    done = np.zeros(n, dtype=bool)
    seen = {"episodes": 0, "intervened": 0, "early": 0, "autoresets": 0}
    for t in range(steps):
        a = act(t)
        o_v, r_v, te_v, tr_v, info_v = vec.step(a)
        rows, exp = [], {}
        for i, e in enumerate(singles):
            if done[i]:
                o, inf = e.reset()
                r, te, tr = 0.0, False, False
                seen["autoresets"] += 1
            else:
                o, r, te, tr, inf = e.step(a[i])
                seen["intervened"] += bool(inf.get("shield", {}).get("intervened", False))
                seen["early"] += inf["substeps"] < getattr(vec.unwrapped, "action_repeat", 1)
            rows.append((o, r, te, tr))
            exp = vec.unwrapped._add_info(exp, inf, i)
        _same(o_v, np.stack([x[0] for x in rows]), f"obs {t}")
        _same(r_v, np.array([x[1] for x in rows]), f"reward {t}")
        _same(te_v, np.array([x[2] for x in rows]), f"terminated {t}")
        _same(tr_v, np.array([x[3] for x in rows]), f"truncated {t}")
        _same(info_v, exp, f"info {t}")
        done = te_v | tr_v
        seen["episodes"] += int(done.sum())
    return seen


def _uniform(seed: int, n: int, lo: float = -1.2, hi: float = 1.2, dim: int = 4) -> Any:
    rng = np.random.default_rng(seed)
    return lambda t: rng.uniform(lo, hi, (n, dim)).astype(np.float32)


def test_shielded_matches_single_envs_over_autoresets() -> None:
    """Shield "full+lag", k = 7, randomised currents and obstacles: interventions, the 2 s
    end inside a decision (early) and NEXT_STEP autoresets, all as N single envs."""
    n, k = 3, 7
    kw = {"scenario": COURSE, "randomization": RANDOM}
    vec = ASVFerryVectorEnv(n, barrier="full+lag", action_repeat=k, **kw)
    seen = _drive(vec, _singles(n, k, "full+lag", **kw), 70, 3, _uniform(1, n))
    assert seen["episodes"] >= 2 * n and seen["autoresets"] >= n and seen["early"] >= n
    assert seen["intervened"] > 0


def test_fallbacks_full_ahead_match() -> None:
    """Full ahead at the obstacle (robust "paper", k = 10): infeasible rows and the
    max-effort fallback in the compiled loop."""
    n, k = 2, 10
    vec = ASVFerryVectorEnv(n, barrier="paper", action_repeat=k, scenario=COURSE)
    full = np.tile([1.0, 1.0, 0.0, 0.0], (n, 1))
    _drive(vec, _singles(n, k, "paper", scenario=COURSE), 25, 0, lambda t: full)
    assert all(sh.filter.n_fallback > 0 for sh in vec.shields)


def test_substeps_handed_to_python_match() -> None:
    """always_solve: every safe substep's QP is solved, which the compiled loop hands back
    to the Shield's Python path; the decision then resumes in the loop."""
    n, k = 2, 4
    sk = {"shield_kwargs": {"params": ShieldParams(always_solve=True)}}
    vec = ASVFerryVectorEnv(n, barrier="full", action_repeat=k, scenario=COURSE, **sk)
    single = _singles(n, k, "full", scenario=COURSE, **sk)
    seen = _drive(vec, single, 55, 5, _uniform(2, n))
    assert seen["episodes"] >= n and seen["intervened"] > 0


@pytest.mark.parametrize("k", [1, 3])
def test_unshielded_matches_single_envs(k: int) -> None:
    """No shield, collisions counted as costs (info["cost"]) and the end of the episode."""
    n = 3
    kw = {"scenario": COURSE.replace(duration=0.5), "randomization": RANDOM}
    vec = ASVFerryVectorEnv(n, action_repeat=k, **kw)
    seen = _drive(vec, _singles(n, k, None, **kw), 120 // k, 11, _uniform(4, n, 0.5, 1.0))
    assert seen["episodes"] >= n and "shield" not in vec.step(np.zeros((n, 4)))[4]


def test_terminate_on_collision_matches() -> None:
    """Full ahead into the obstacle without a shield: terminated (code 1) mid-decision."""
    n, k = 2, 10
    kw = {"scenario": COURSE, "terminate_on_collision": True}
    vec = ASVFerryVectorEnv(n, action_repeat=k, **kw)
    full = np.tile([1.0, 1.0, 0.0, 0.0], (n, 1))
    _drive(vec, _singles(n, k, None, **kw), 25, 0, lambda t: full)


@pytest.mark.parametrize("layer", ["force", "residual"])
def test_action_layers_match(layer: str) -> None:
    """The vector force / residual layers map each env's action as the single layer above
    ActionRepeat(Shield(env), k) does."""
    n, k = 2, 5
    vec = ASVFerryVectorEnv(n, barrier="full+lag", action_repeat=k, scenario=COURSE)
    if layer == "force":
        wrapped, single = VectorForceActions(vec), ForceActions
    else:
        wrapped, single = VectorResidualActions(vec), ResidualActions
    assert wrapped.single_action_space.shape == (3,)
    singles = _singles(n, k, "full+lag", layer=single, scenario=COURSE)
    _drive(wrapped, singles, 45, 2, _uniform(3, n, dim=3))


def test_same_step_autoreset_final_obs_and_info() -> None:
    """SAME_STEP: the ended env is reset in the same step; final_obs / final_info are its
    last step's, the returned observation and info its reset's."""
    n, k = 2, 10
    kw = {"scenario": COURSE.replace(duration=0.3)}
    vec = ASVFerryVectorEnv(n, barrier="full+lag", action_repeat=k,
                            autoreset_mode="SameStep", **kw)  # fmt: skip
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    singles = _singles(n, k, "full+lag", **kw)
    vec.reset(seed=0)
    for i, e in enumerate(singles):
        e.reset(seed=i)
    a = np.zeros((n, 4))
    for t in range(3):
        obs, rew, _, tr, info = vec.step(a)
        ref = [e.step(a[i]) for i, e in enumerate(singles)]
        _same(rew, np.array([x[1] for x in ref]), f"reward {t}")
        if t < 2:
            assert not (tr.any() or "final_obs" in info)
            continue
        assert tr.all()
        final: dict[str, Any] = {}
        for i, x in enumerate(ref):
            _same(info["final_obs"][i], x[0], "final_obs")
            final = vec._add_info(final, x[4], i)
        _same(info["final_info"], final, "final_info")
        resets = [e.reset() for e in singles]
        _same(obs, np.stack([o for o, _ in resets]), "reset obs")
        assert (info["t"] == 0.0).all() and "shield" not in info
    assert vec.step(a)[4]["t"].tolist() == [0.1, 0.1]


def test_make_vec_vector_entry_point() -> None:
    vec = gym.make_vec("ASVFerry-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       barrier="full+lag", action_repeat=10, duration=1.0)  # fmt: skip
    assert isinstance(vec.unwrapped, ASVFerryVectorEnv) and vec.num_envs == 2
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vec.unwrapped.base_envs[0].scenario.duration == 1.0 and vec.unwrapped.shields
    obs, _ = vec.reset(seed=0)
    assert vec.observation_space.contains(obs)
    obs, _, _, _, info = vec.step(vec.action_space.sample())
    assert obs.shape == (2, *vec.single_observation_space.shape)
    assert info["substeps"].tolist() == [10, 10]
    vec.close()


def test_bad_input_is_a_typed_error() -> None:
    with pytest.raises(ConfigError, match="num_envs"):
        ASVFerryVectorEnv(0)
    with pytest.raises(ConfigError, match="num_envs"):
        ASVFerryVectorEnv(True)
    with pytest.raises(ConfigError, match="action_repeat"):
        ASVFerryVectorEnv(2, action_repeat=0)
    with pytest.raises(ConfigError, match="autoreset_mode"):
        ASVFerryVectorEnv(2, autoreset_mode="sometimes")
    with pytest.raises(ConfigError, match="render_mode"):
        ASVFerryVectorEnv(2, render_mode="human")
    vec = ASVFerryVectorEnv(2, duration=0.02, autoreset_mode=AutoresetMode.DISABLED)
    vec.reset(seed=0)
    with pytest.raises(ActionError, match=r"shape \(2, 4\)"):
        vec.step(np.zeros((3, 4)))
    with pytest.raises(ActionError, match=r"shape \(2, 4\)"):
        vec.step(np.zeros(4))
    with pytest.raises(ActionError, match="env 1"):
        vec.step(np.array([[0.0] * 4, [0.0, math.nan, 0.0, 0.0]]))
    with pytest.raises(ActionError):
        vec.step([["a"] * 4] * 2)
    with pytest.raises(ConfigError, match="seed"):
        vec.reset(seed=[1, 2, 3])
    with pytest.raises(ConfigError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    _, _, _, tr, _ = vec.step(np.zeros((2, 4)))
    _, _, _, tr, _ = vec.step(np.zeros((2, 4)))
    assert tr.all()
    with pytest.raises(EpisodeOverError, match="env 0"):
        vec.step(np.zeros((2, 4)))
    _, info = vec.reset(options={"reset_mask": np.array([True, False])})
    assert info["_t"].tolist() == [True, False]
    with pytest.raises(EpisodeOverError, match="env 1"):
        vec.step(np.zeros((2, 4)))


def test_partial_reset_with_other_obstacle_counts() -> None:
    """reset_mask with other obstacles for env 0: ragged obstacle counts give object arrays
    of the per-obstacle quantities, still equal to the single envs'."""
    n, k = 2, 5
    vec = ASVFerryVectorEnv(n, barrier="full", action_repeat=k, scenario=COURSE)
    singles = _singles(n, k, "full", scenario=COURSE)
    vec.reset(seed=0)
    for i, e in enumerate(singles):
        e.reset(seed=i)
    two = [(7.5, -12.99, 4.0), (12.0, -25.0, 2.0)]
    vec.reset(options={"reset_mask": np.array([True, False]), "obstacles": two})
    singles[0].reset(options={"obstacles": two})
    a = np.tile([1.0, 1.0, 0.0, 0.0], (n, 1))
    for t in range(5):
        _, r, _, _, info = vec.step(a)
        ref = [e.step(a[i]) for i, e in enumerate(singles)]
        # ragged: compare env by env (SyncVectorEnv cannot batch arrays of two shapes)
        for i, x in enumerate(ref):
            assert r[i] == x[1]
            _same(info["distances"][i], x[4]["distances"], f"distances {t}")
            _same(info["shield"]["h"][i], x[4]["shield"]["h"], f"h {t}")
            _same(info["state"][i], x[4]["state"], f"state {t}")
    assert info["distances"].dtype == object and len(info["distances"][0]) == 2


@pytest.mark.slow
def test_sb3_adapter_learns_and_autoresets() -> None:
    """SB3's VecEnv conventions (terminal_observation, TimeLimit.truncated, reset_infos) and
    a short PPO run on the adapter with residual actions under the shield."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

    from train.vec_env import make_sb3_vec_env

    venv = make_sb3_vec_env(
        2, barrier="full+lag", action_repeat=10, scenario=COURSE.replace(duration=0.5)
    )
    venv.seed(3)
    obs = venv.reset()
    assert obs.shape == (2, *venv.observation_space.shape)
    ends = 0
    for _ in range(6):
        venv.step_async(np.zeros((2, 4), dtype=np.float32))
        obs, _, dones, infos = venv.step_wait()
        for i, d in enumerate(dones):
            if d:
                ends += 1
                assert infos[i]["TimeLimit.truncated"] and infos[i]["t"] == 0.5
                assert infos[i]["terminal_observation"].shape == obs[i].shape
                assert venv.reset_infos[i]["t"] == 0.0
            assert isinstance(infos[i]["shield"]["intervened"], bool)
    assert ends == 2
    with pytest.raises(TrainConfigError, match="actions"):
        make_sb3_vec_env(2, actions="rudder")
    venv = make_sb3_vec_env(2, actions="residual", barrier="full+lag", action_repeat=10,
                            scenario=COURSE.replace(duration=0.5))  # fmt: skip
    assert venv.action_space.shape == (3,)
    model = PPO("MlpPolicy", VecCheckNan(VecMonitor(venv), raise_exception=True), n_steps=64,
                batch_size=64, n_epochs=1, seed=0, device="cpu")  # fmt: skip
    model.learn(256)
    assert model.num_timesteps >= 256


def test_sb3_adapter_matches_dummy_vec_env() -> None:
    """The adapter's observations, rewards, dones and per-env infos (terminal observations
    included) are SB3 DummyVecEnv's of the single stacks, with the same seeds."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from train.vec_env import make_sb3_vec_env

    n, k = 2, 5
    kw = {"scenario": COURSE.replace(duration=0.4), "randomization": RANDOM}
    venv = make_sb3_vec_env(n, barrier="full+lag", action_repeat=k, **kw)
    dummy = DummyVecEnv([lambda e=e: e for e in _singles(n, k, "full+lag", **kw)])
    venv.seed(5)
    dummy.seed(5)
    _same(venv.reset(), dummy.reset(), "reset")
    act = _uniform(6, n)
    ends = 0
    for t in range(20):
        a = act(t)
        venv.step_async(a)
        dummy.step_async(a)
        mine, ref = venv.step_wait(), dummy.step_wait()
        _same(mine[0], ref[0], f"obs {t}")
        _same(mine[1], ref[1], f"rewards {t}")
        _same(mine[2], ref[2], f"dones {t}")
        for i in range(n):
            _same(mine[3][i], ref[3][i], f"info {t} env {i}")
        ends += int(mine[2].sum())
    assert ends >= 2 * n


def test_monte_carlo_worker_counts_finished_episodes() -> None:
    """benchmarks.mc_vector: a worker's share of finished episodes, the same for the same
    job (a pure function of it), min d from every physics step; a bad barrier exits 2."""
    from benchmarks.mc_vector import Job, jobs, main, run_job

    job = Job(episodes=5, n_envs=2, seed=3, seconds=0.3, barrier="full+lag", policy="random",
              action_repeat=10, obstacle_s=(25.0, 50.0))  # fmt: skip
    a, b = run_job(job), run_job(job)
    assert a.min_d.shape == a.cost.shape == (5,) and np.array_equal(a.min_d, b.min_d)
    assert a.physics_steps == 6 * 30  # three rounds of two 0.3 s episodes
    assert np.all(np.isfinite(a.min_d)) and np.all(a.cost >= 0.0)
    shares = jobs(7, 3, 64, 0, seconds=1.0, barrier=None, policy="ahead", action_repeat=10,
                  obstacle_s=(25.0, 50.0))  # fmt: skip
    assert [j.episodes for j in shares] == [3, 2, 2] and [j.seed for j in shares] == [0, 64, 128]
    with pytest.raises(SystemExit) as exc:
        main(["--barrier", "fuller"])
    assert exc.value.code == 2
