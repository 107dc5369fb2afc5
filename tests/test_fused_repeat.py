"""The fused action repeat (safety_filter.repeat) against the substep-by-substep path.

Each test drives two copies of the same env stack with the same seeds and actions, one with
``SafetyInfo.fused`` on (ActionRepeat delegates the decision to the compiled loop) and one
with it off (ActionRepeat's own loop over the Python substeps), and requires identical
results: observations, rewards, terminations and truncations, the returned infos (shield
report and safety statistics included), the plant state and the filter's counters.
"""

from __future__ import annotations

import copy
import math
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import asv_gym  # noqa: F401  (registers ASVFerry-v0)
from asv_gym.env import ASVFerryEnv
from asv_gym.errors import ActionError
from asv_gym.obstacles import Circle
from asv_gym.scenario import StartState, benchmark_scenario
from asv_gym.wrappers import ActionRepeat
from safety_filter.errors import CommandError, ParameterError
from safety_filter.repeat import FusedChain
from safety_filter.shield import Shield
from train.decision import make_decision_env
from train.envs import make_env
from train.wrappers import SafetyInfo


def _safety_info(env: gym.Env) -> SafetyInfo:
    e: Any = env
    while not isinstance(e, SafetyInfo):
        e = e.env
    return e


def _pair(build: Any) -> tuple[gym.Env, gym.Env]:
    """The stack ``build(fused)`` with and without the fused loop; the fused one's chain
    counts its runs (``chain.runs``)."""
    fused, plain = build(True), build(False)
    assert _safety_info(fused).fused and not _safety_info(plain).fused
    chain = _safety_info(fused).chain
    run = chain.run
    chain.runs = 0

    def counted(*args: Any) -> Any:
        chain.runs += 1
        return run(*args)

    chain.run = counted
    return fused, plain


def _same(x: Any, y: Any, where: str = "") -> None:
    """Exact equality of two step results (dicts, arrays, numbers), NaN equal to NaN."""
    assert type(x) is type(y), f"{where}: {type(x)} != {type(y)}"
    if isinstance(x, dict):
        assert list(x) == list(y), f"{where}: keys {list(x)} != {list(y)}"
        for k in x:
            _same(x[k], y[k], f"{where}.{k}")
    elif isinstance(x, np.ndarray):
        assert x.dtype == y.dtype and x.shape == y.shape, where
        assert np.array_equal(x, y, equal_nan=True), f"{where}: {x} != {y}"
    elif isinstance(x, float) and where.endswith("solve_time"):
        # the QP solve time is measured wall-clock time: only "a solve or none" is the same
        assert (x > 0.0) == (y > 0.0), f"{where}: {x!r} vs {y!r}"
    elif isinstance(x, float):
        assert x == y or (math.isnan(x) and math.isnan(y)), f"{where}: {x!r} != {y!r}"
    elif isinstance(x, (tuple, list)):
        assert len(x) == len(y), where
        for i, (a, b) in enumerate(zip(x, y, strict=True)):
            _same(a, b, f"{where}[{i}]")
    else:
        assert x == y, f"{where}: {x!r} != {y!r}"


def _counters(env: gym.Env) -> tuple:
    base = env.unwrapped
    out: tuple = (base.step_count, base.t, base.s.tolist(), base.eta_d.tolist())
    try:
        f = env.get_wrapper_attr("filter")
    except AttributeError:
        return out
    return (*out, f.n_steps, f.n_interventions, f.n_fallback, f.n_infeasible, f.n_failed,
            f.status, f.intervened, f.fallback, f.solve_time > 0.0, f.violation)  # fmt: skip


def _drive(
    fused: gym.Env, plain: gym.Env, actions: Any, seed: int, max_steps: int, episodes: int = 1
) -> dict[str, int]:
    """Step both envs with the same actions until ``episodes`` episodes ended (or max_steps
    agent steps); every result must be identical. Returns counts of what was exercised."""
    seen = {"steps": 0, "episodes": 0, "interventions": 0, "fallbacks": 0, "early": 0,
            "last_intervened": 0}  # fmt: skip
    _same(fused.reset(seed=seed), plain.reset(seed=seed), "reset")
    for i in range(max_steps):
        a = actions(i)
        rf = fused.step(a)
        rp = plain.step(a)
        _same(rf, rp, f"step {i}")
        _same(_counters(fused), _counters(plain), f"state {i}")
        seen["steps"] += 1
        info = rf[4]
        seen["last_intervened"] += bool(info.get("shield", {}).get("intervened", False))
        if info.get("substeps", 0) < getattr(_action_repeat(fused), "repeat", 1):
            seen["early"] += 1
        if rf[2] or rf[3]:
            seen["episodes"] += 1
            st = info["safety"]
            seen["interventions"] += st["interventions"]
            seen["fallbacks"] += st["fallbacks"]
            if seen["episodes"] >= episodes:
                break
            _same(fused.reset(), plain.reset(), "reset")
    # the fused env really ran the compiled loop, the other one its Python substeps
    assert _safety_info(fused).chain.runs > 0 and _safety_info(plain).chain is None
    return seen


def _action_repeat(env: gym.Env) -> Any:
    e: Any = env
    while not isinstance(e, ActionRepeat):
        e = e.env
    return e


def _collision_course(**settings: Any) -> gym.Env:
    """The ferry at 1.5 m/s heading for an obstacle 9 m ahead (5 s): the shield must act."""
    sc = benchmark_scenario(
        obstacles=(Circle(7.5, -12.99, 4.0),), start=StartState(nu=(1.5, 0.0, 0.0)), duration=5.0
    )
    return make_env(scenario=sc, **settings)


def _random(seed: int, lo: float = -1.2, hi: float = 1.2) -> Any:
    rng = np.random.default_rng(seed)
    return lambda i: rng.uniform(lo, hi, 4).astype(np.float32)


@pytest.mark.parametrize("penalty", [0.0, 0.5])
def test_shielded_collision_course_identical(penalty: float) -> None:
    """Interventions and fallbacks inside decisions, the 5 s end inside a decision (k = 7)."""
    fused, plain = _pair(
        lambda f: _collision_course(action_repeat=7, intervention_penalty=penalty, fused=f)
    )
    chain = _safety_info(fused).chain
    assert chain.top is _safety_info(fused).env and chain.base is fused.unwrapped
    seen = _drive(fused, plain, _random(1), seed=0, max_steps=1000, episodes=3)
    assert seen["episodes"] == 3 and seen["early"] >= 3
    assert seen["interventions"] > 0 and seen["last_intervened"] > 0


def test_shielded_full_ahead_fallbacks_identical() -> None:
    """Full ahead at the obstacle: infeasible rows and the max-effort fallback."""
    fused, plain = _pair(lambda f: _collision_course(action_repeat=10, fused=f))
    seen = _drive(fused, plain, lambda i: np.array([1.0, 1.0, 0.0, 0.0]), seed=0, max_steps=60)
    assert seen["episodes"] == 1 and seen["interventions"] > 0 and seen["fallbacks"] > 0


def test_fallbacks_with_several_obstacles_stay_in_the_fused_loop(monkeypatch) -> None:
    """Three obstacles, full ahead: the max-effort fallback over several barrier rows is
    applied inside the compiled loop (no substep handed back to Python) and the result is
    the substep-by-substep path's."""
    obstacles = (Circle(7.5, -12.99, 4.0), Circle(10.0, -9.0, 3.0), Circle(4.0, -16.0, 3.0))

    def build(fused: bool) -> gym.Env:
        sc = benchmark_scenario(
            obstacles=obstacles, start=StartState(nu=(1.5, 0.0, 0.0)), duration=5.0
        )
        return make_env(scenario=sc, action_repeat=10, robust="full", fused=fused)

    handed_back = []
    finish = FusedChain.finish_shield
    monkeypatch.setattr(
        FusedChain, "finish_shield", lambda self, *a: handed_back.append(1) or finish(self, *a)
    )
    fused, plain = _pair(build)
    seen = _drive(fused, plain, lambda i: np.array([1.0, 1.0, 0.0, 0.0]), seed=0, max_steps=60)
    assert seen["episodes"] == 1 and seen["fallbacks"] > 0
    assert fused.unwrapped.obstacles.shape[0] == 3 and not handed_back


@pytest.mark.parametrize("robust", ["full", None])
def test_training_stack_identical_over_episodes(robust: str | None) -> None:
    """The training stack (randomised scenarios, the 40 m cross-track end, reward scale and
    tracking bonus) over several episodes, ended by leaving the operating area."""
    fused, plain = _pair(lambda f: make_env(robust=robust, episode_seconds=60.0, fused=f))
    # a hard turn to one side: the ferry leaves the path and the episode ends early
    seen = _drive(fused, plain, _random(3, -0.3, 1.0), seed=5, max_steps=3000, episodes=3)
    assert seen["episodes"] == 3


def test_training_infos_without_the_shield_report() -> None:
    """shield_report=False (ppo.yml's training setting): fused and substep paths agree, the
    infos carry no per-step report, and the same episode's info["safety"] (interventions,
    fallbacks, min h, ...) and trajectory equal those of the reporting stack."""

    def build(report: bool, fused: bool = True) -> gym.Env:
        return _collision_course(action_repeat=7, shield_report=report, fused=fused)

    fused, plain = _pair(lambda f: build(False, f))
    seen = _drive(fused, plain, _random(1), seed=0, max_steps=1000, episodes=3)
    assert seen["episodes"] == 3 and seen["interventions"] > 0
    lean, full = build(False), build(True)
    _same(lean.reset(seed=0), full.reset(seed=0))
    act = _random(1)
    for i in range(60):
        a = act(i)
        rl, rf = lean.step(a), full.step(a)
        assert "shield" not in rl[4] and "shield" in rf[4]
        info_f = {k: v for k, v in rf[4].items() if k != "shield"}
        _same(rl[:4], rf[:4], f"step {i}")
        _same(rl[4], info_f, f"step {i} info")
        if rl[2] or rl[3]:
            break
    assert rl[4]["safety"]["interventions"] > 0
    # evaluation stacks always report
    ev = make_env(robust="full", shield_report=False, training=False)
    ev.reset(seed=0)
    assert "shield" in ev.step(np.zeros(4, dtype=np.float32))[4]


def test_unshielded_collisions_and_termination_on_collision_identical() -> None:
    """An unshielded stack whose env ends on collision: the decision ends at that substep."""

    def build(fused: bool) -> gym.Env:
        sc = benchmark_scenario(
            obstacles=(Circle(7.5, -12.99, 4.0),), start=StartState(nu=(1.5, 0.0, 0.0)),
            duration=20.0,
        )  # fmt: skip
        return make_decision_env(
            10, barrier=None, fused=fused, scenario=sc, terminate_on_collision=True
        )

    fused, plain = _pair(build)
    a = np.array([1.0, 1.0, 0.0, 0.0], dtype=np.float32)
    seen = _drive(fused, plain, lambda i: a, seed=0, max_steps=200, episodes=2)
    assert seen["episodes"] == 2 and seen["early"] == 2


def test_fused_env_pickles_mid_episode() -> None:
    """A pickled fused env continues exactly like the original (SubprocVecEnv)."""
    env = make_env(robust="full")
    env.reset(seed=2)
    act = _random(4)
    for i in range(30):
        env.step(act(i))
    twin = pickle.loads(pickle.dumps(env))
    actions = [act(i) for i in range(30, 80)]
    for a in actions:
        _same(env.step(a), twin.step(a))
    chain = _safety_info(twin).chain  # the twin's own parts, not the original's
    assert chain.base is twin.unwrapped and chain.top is _safety_info(twin).env


def test_infos_deepcopy_and_agree_with_the_step_path() -> None:
    fused, plain = _pair(lambda f: _collision_course(action_repeat=5, fused=f))
    fused.reset(seed=0)
    plain.reset(seed=0)
    a = np.array([0.5, 0.5, 0.1, -0.1], dtype=np.float32)
    for _ in range(10):
        rf, rp = fused.step(a), plain.step(a)
    _same(copy.deepcopy(rf[4]), rp[4])


def test_bad_actions_raise_as_before() -> None:
    shielded = make_env(robust="full")
    shielded.reset(seed=0)
    with pytest.raises(CommandError):
        shielded.step(np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32))
    plain = make_env(robust=None)
    plain.reset(seed=0)
    with pytest.raises(ActionError):
        plain.step(np.array([0.0, np.inf, 0.0, 0.0]))
    assert plain.unwrapped.step_count == 0


def test_undeclared_stacks_step_substep_by_substep() -> None:
    """A stack built by hand without a chain (here with another wrapper between the shield
    and the env, which the chain refuses) steps substep by substep."""
    env = gym.make("ASVFerry-v0", disable_env_checker=True)
    shield = Shield(gym.wrappers.ClipAction(env), robust="full")
    with pytest.raises(ParameterError, match=r"Shield directly around .*got Shield .*ClipAction"):
        FusedChain(env.unwrapped, shield, order=env)
    extra = SafetyInfo(shield)
    assert not extra.fused
    wrapped = ActionRepeat(extra, 5)
    wrapped.reset(seed=0)
    *_, info = wrapped.step(np.zeros(4, dtype=np.float32))
    assert info["substeps"] == 5 and info["safety"]["steps"] == 5
    assert extra.repeat_step(np.zeros(4, dtype=np.float32), 5) is None
    with pytest.raises(Exception, match=r"chain must be a safety_filter\.repeat\.FusedChain"):
        SafetyInfo(gym.make("ASVFerry-v0"), chain="yes")  # type: ignore[arg-type]


def test_env_settings_fused_switch() -> None:
    """``env_wrapper.fused`` reaches SafetyInfo; a non-bool is a ConfigError."""
    from train.envs import EnvSettings
    from train.errors import ConfigError

    assert make_env(robust=None).get_wrapper_attr("fused") is True
    assert make_env(EnvSettings(fused=False)).get_wrapper_attr("fused") is False
    with pytest.raises(ConfigError, match="fused must be true or false"):
        EnvSettings(fused="no")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="shield_report must be true or false"):
        EnvSettings(shield_report=1)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="shield_report must be a bool"):
        SafetyInfo(gym.make("ASVFerry-v0"), shield_report="no")  # type: ignore[arg-type]


# ------------------------------------------------------------------ the public composition
def test_make_decision_env_declares_the_fused_stack() -> None:
    """make_decision_env builds ActionRepeat(SafetyInfo(Shield(OrderEnforcing(ASVFerryEnv))))
    with its parts declared to the loop, and is the substep-by-substep stack bit for bit
    (here the thrust-lag barrier, a penalty and the 5 s end inside a decision of 7)."""
    sc = benchmark_scenario(
        obstacles=(Circle(7.5, -12.99, 4.0),), start=StartState(nu=(1.5, 0.0, 0.0)), duration=5.0
    )

    def build(fused: bool) -> gym.Env:
        return make_decision_env(
            7, barrier="full+lag", intervention_penalty=0.5, fused=fused, scenario=sc
        )

    fused, plain = _pair(build)
    layers = [type(e).__name__ for e in _layers(fused)]
    assert layers == ["ActionRepeat", "SafetyInfo", "Shield", "OrderEnforcing", "ASVFerryEnv"]
    assert layers == [type(e).__name__ for e in _layers(plain)]
    info, chain = _safety_info(fused), _safety_info(fused).chain
    assert chain.top is info.env and chain.shield is info.env
    assert chain.order is info.env.env and chain.base is fused.unwrapped
    assert fused.get_wrapper_attr("fused") and not plain.get_wrapper_attr("fused")
    assert fused.spec.max_episode_steps is None  # no TimeLimit: the env's own 5 s end
    seen = _drive(fused, plain, _random(1), seed=0, max_steps=1000, episodes=2)
    assert seen["episodes"] == 2 and seen["early"] >= 2 and seen["interventions"] > 0
    assert fused.unwrapped.step_count == fused.unwrapped.episode_steps == 500


def _layers(env: gym.Env) -> list[Any]:
    out = [env]
    while isinstance(out[-1], gym.Wrapper):
        out.append(out[-1].env)
    return out


def test_decisions_the_loop_cannot_run_fall_back_to_substeps() -> None:
    """A declared chain whose filter has no compiled core (another QP solver) runs every
    decision substep by substep (ready() False), with the chain-less stack's results; before
    the first reset and after the episode's end both raise the same errors."""
    from gymnasium.error import ResetNeeded

    from asv_gym.errors import EpisodeOverError

    def build(declare: bool) -> gym.Env:
        made = gym.make("ASVFerry-v0", disable_env_checker=True, duration=0.3)
        shield = Shield(made, barrier="full", solver="clarabel")
        chain = FusedChain(made.unwrapped, shield, order=made) if declare else None
        return ActionRepeat(SafetyInfo(shield, chain=chain), 4)

    declared, plain = build(True), build(False)
    chain = _safety_info(declared).chain
    assert chain is not None and not chain.ready()  # not reset yet
    for env in (declared, plain):
        with pytest.raises(ResetNeeded):
            env.step(np.zeros(4, dtype=np.float32))
    _same(declared.reset(seed=3), plain.reset(seed=3))
    assert not chain.ready()  # reset, but the filter runs in Python
    a = np.array([0.4, 0.4, 0.1, -0.1], dtype=np.float32)
    for i in range(8):
        rd, rp = declared.step(a), plain.step(a)
        _same(rd, rp, f"step {i}")
        if rd[3]:
            break
    assert rd[3] and rd[4]["substeps"] == 2  # 30 steps: 7 decisions of 4 and one of 2
    for env in (declared, plain):
        with pytest.raises(EpisodeOverError):
            env.step(a)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"render_mode": "rgb_array"}, "render_mode 'rgb_array'"),
        ({"max_episode_steps": 100}, r"OrderEnforcing directly around base .*got TimeLimit"),
        ({"disable_env_checker": False}, r"got OrderEnforcing .*PassiveEnvChecker"),
        ({"env_id": "ASVFerryShielded-v0"}, "got Shield"),
    ],
)
def test_stacks_the_loop_cannot_run_are_refused_at_construction(
    kwargs: dict[str, Any], match: str
) -> None:
    """What the fused loop could not honour is a ParameterError naming it when the stack is
    built; fused=False builds the same stack stepped substep by substep."""
    with pytest.raises(ParameterError, match=match):
        make_decision_env(5, **kwargs)
    env = make_decision_env(5, fused=False, **kwargs)
    assert not env.get_wrapper_attr("fused")
    env.reset(seed=0)
    *_, info = env.step(np.zeros(4, dtype=np.float32))
    assert info["substeps"] == 5


def test_fused_chain_checks_its_declared_parts() -> None:
    """FusedChain refuses, naming it, a part that is not what it is declared as."""

    class Ferry(ASVFerryEnv):
        def step(self, action: Any) -> Any:
            return super().step(action)

    with pytest.raises(ParameterError, match="base must be an ASVFerryEnv, got str"):
        FusedChain("env")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"Ferry overrides ASVFerryEnv\.step"):
        FusedChain(Ferry())
    made = gym.make("ASVFerry-v0", disable_env_checker=True)
    base = made.unwrapped
    with pytest.raises(ParameterError, match="Shield directly around"):
        FusedChain(base, Shield(made, barrier="full"))  # the shield wraps the order, undeclared
    with pytest.raises(ParameterError, match="order must be gymnasium's OrderEnforcing"):
        FusedChain(base, order=gym.wrappers.OrderEnforcing(made))
    chain = FusedChain(base, order=made)
    assert chain.top is made and chain.shield is None
    with pytest.raises(Exception, match="chain must be the stack SafetyInfo wraps"):
        SafetyInfo(Shield(made, barrier="full"), chain=chain)
    shield = Shield(made, barrier="full", info_key="cbf")
    with pytest.raises(Exception, match="reports under 'cbf', SafetyInfo reads info_key 'shield'"):
        SafetyInfo(shield, chain=FusedChain(base, shield, order=made))
    assert SafetyInfo(shield, info_key="cbf", chain=FusedChain(base, shield, order=made)).fused


def test_make_decision_env_bad_arguments() -> None:
    """Bad arguments are typed errors naming the value."""
    from asv_gym.errors import ConfigError as EnvConfigError
    from train.errors import ConfigError

    with pytest.raises(EnvConfigError, match="repeat must be an int >= 1, got 0"):
        make_decision_env(0)
    with pytest.raises(ConfigError, match="fused must be a bool, got 'yes'"):
        make_decision_env(fused="yes")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="intervention_penalty must be finite and >= 0, got -1"):
        make_decision_env(intervention_penalty=-1.0)
    with pytest.raises(ConfigError, match="shield_report must be a bool, got 1"):
        make_decision_env(shield_report=1)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"unknown barrier 'full\+fast'"):
        make_decision_env(barrier="full+fast")
    with pytest.raises(ParameterError, match="barrier 'invariant': SafetyInfo's statistics"):
        make_decision_env(barrier="invariant", fused=False)
