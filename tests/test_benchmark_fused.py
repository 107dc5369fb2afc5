"""The benchmark's fused PPO rows record what the step-by-step Recorder records.

A rig with a fused decision loop (:attr:`benchmarks.controllers.Rig.chain`) has its per-physics-
step record written by the loop (:mod:`safety_filter.step_log`) and, for a substep the loop
hands back to Python, by :meth:`safety_filter.repeat.FusedChain.finish_shield`; the same
closed loop under :class:`benchmarks.runner.Recorder` (``fused=False``) reads every step's
info. Both must give the same record bit for bit (time, plant state, reference, distances
(57), cost, reward; the QP solve time is measured wall-clock time, so the steps with a solve
must be the same steps) and so the same metrics.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from asv_gym.scenario import Scenario
from asv_gym.state import SURGE
from benchmarks.agent import BENCHMARK_ENV_ID, DEFAULT_AGENT, agent_unavailable
from benchmarks.controllers import CONTROLLERS, RandomPolicy, Rig, build_rig
from benchmarks.runner import RecordError, record_episode, run_episode
from safety_filter.params import ShieldParams
from safety_filter.repeat import FusedChain
from safety_filter.shield import Shield
from safety_filter.step_log import log_step, new_step_log
from train.wrappers import SafetyInfo

DETOUR_AGENT = DEFAULT_AGENT.parent / "ppo_residual_detour_full_lag.zip"
#: metrics of measured wall-clock time (not comparable between two runs)


def _need(agent: Any = DEFAULT_AGENT) -> str:
    why = agent_unavailable(agent)
    if why is not None:
        pytest.skip(why)
    return str(agent)


class _LoseFix:
    """A policy whose plant state loses its surge speed (NaN) right after decision ``at``:
    the shield sees a non-finite state at the next substep, which the fused loop hands back
    to Python (the fail-closed command), and the env ends the episode there."""

    def __init__(self, policy: Any, env: gym.Env, at: int) -> None:
        self.policy, self.base, self.at, self.calls = policy, env.unwrapped, at, 0

    def predict(self, obs: Any, state: Any = None, start: Any = None, det: bool = False) -> Any:
        out = self.policy.predict(obs, state, start, det)
        self.calls += 1
        if self.calls == self.at:
            self.base.s[SURGE] = math.nan
        return out


def _handbacks(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the substeps the fused loop hands back to Python."""
    seen: list[int] = []
    finish = FusedChain.finish_shield

    def counted(self: FusedChain, *args: Any) -> Any:
        seen.append(out := finish(self, *args)) and None
        return out

    monkeypatch.setattr(FusedChain, "finish_shield", counted)
    return seen


@pytest.mark.slow
@pytest.mark.parametrize("lose_fix", [None, 70])
def test_fused_ppo_record_is_the_recorders(
    same_step_log: Callable,
    obstacle_ahead: Callable[[float], Scenario],
    lose_fix: int | None,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """shield(full+lag)+ppo (the agent as trained) at an obstacle: interventions inside the
    loop's decisions; with ``lose_fix`` a substep handed back to Python that ends the
    episode (a non-finite state: reward 0, the env's termination)."""
    agent = _need()
    sc = obstacle_ahead(12.0)
    spec = CONTROLLERS["shield(full+lag)+ppo"]
    handed = _handbacks(monkeypatch)
    eps = []
    for fused in (False, True):
        rig = build_rig(spec, sc, 0, agent, fused=fused)
        assert (rig.chain is not None) is fused
        if lose_fix is not None:
            rig.policy = _LoseFix(rig.policy, rig.env, lose_fix)
        eps.append(record_episode(rig, 0))
    step, fused = eps
    same_step_log(step.log, fused.log)
    assert step.counters == fused.counters and step.termination == fused.termination
    assert fused.counters["interventions"] > 0  # the shield acted inside the loop
    if lose_fix is None:
        assert int(fused.log.n[0]) == 1201 and not handed
        assert fused.termination == "time_limit"
    else:
        assert len(handed) == 1 and fused.termination == "non_finite_state"
        n = int(fused.log.n[0])
        # the first substep of decision lose_fix, after the reset row
        assert n == 10 * (lose_fix - 1) + 2 and fused.log.reward[n - 1] == 0.0  # the env's rule
        assert np.isnan(fused.log.state[n - 1, SURGE])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ppo", "shield(full)+ppo", "shield(full+lag)+ppo",
                                  "shield(paper)+ppo"])  # fmt: skip
def test_ppo_rows_metrics_are_the_same_both_ways(
    obstacle_ahead: Callable[[float], Scenario], name: str, same_metrics: Callable
) -> None:
    agent = _need()
    sc = obstacle_ahead(15.0)
    ms = [run_episode(build_rig(CONTROLLERS[name], sc, 0, agent, fused=f), name, 0, True)
          for f in (False, True)]  # fmt: skip
    (m_step, st_step, h_step), (m_fused, st_fused, h_fused) = ms
    same_metrics(m_step, m_fused)
    assert len(st_step) == len(st_fused) == m_fused.qp_solves
    assert np.array_equal(h_step.state, h_fused.state) and np.array_equal(h_step.t, h_fused.t)
    if name != "ppo":
        assert m_fused.interventions > 0 and m_fused.qp_solves > 0


@pytest.mark.slow
def test_detour_agent_runs_fused_with_thesame_metrics(
    obstacle_ahead: Callable[[float], Scenario], same_metrics: Callable
) -> None:
    """The agent trained on the detour reference (``residual_base: detour``)."""
    agent = _need(DETOUR_AGENT)
    sc = obstacle_ahead(10.0)
    spec = CONTROLLERS["shield(full+lag)+ppo"]
    rigs = [build_rig(spec, sc, 0, agent, fused=f) for f in (False, True)]
    assert rigs[1].chain is not None
    m_step, m_fused = (run_episode(r, spec.name, 0)[0] for r in rigs)
    same_metrics(m_step, m_fused)
    assert m_fused.physics_steps == 1000


def _always_solve_rig(sc: Scenario, fused: bool) -> Rig:
    """Random actions under a "full" shield that solves its QP every physics step: every
    step whose nominal was safe is handed back to Python by the fused loop (a QP solved for
    a safe nominal), the others intervene inside it."""
    made = gym.make(BENCHMARK_ENV_ID, disable_env_checker=True, scenario=sc)
    shield = Shield(made, barrier="full", params=ShieldParams(always_solve=True))
    policy = RandomPolicy(shield, np.random.SeedSequence([3, 0x5EED]), hold=0.5)
    if not fused:
        return Rig(shield, policy, 10, shielded=True)
    chain = FusedChain(made.unwrapped, shield, order=made)
    env = SafetyInfo(shield, 0.0, chain=chain, shield_report=False)
    return Rig(env, policy, 10, shielded=True, chain=chain)


def test_substeps_handed_back_are_recorded_as_the_loops(
    same_step_log: Callable,
    same_metrics: Callable,
    obstacle_ahead: Callable[[float], Scenario],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    sc = obstacle_ahead(4.0)
    handed = _handbacks(monkeypatch)
    step = record_episode(_always_solve_rig(sc, False), 0)
    assert not handed
    fused = record_episode(_always_solve_rig(sc, True), 0)
    same_step_log(step.log, fused.log)
    assert step.counters == fused.counters
    n = int(fused.log.n[0])
    assert n == 401 and 0 < len(handed) < 400 and fused.counters["interventions"] > 0
    assert (fused.log.qp_time[1:n] > 0.0).sum() > 200  # QPs solved in and out of the loop
    ms = [run_episode(_always_solve_rig(sc, f), "always", 0)[0] for f in (False, True)]
    same_metrics(*ms)


def test_a_decision_outside_the_fused_loop_is_an_error(
    obstacle_ahead: Callable[[float], Scenario],
) -> None:
    """A decision the fused loop cannot take (here a list action) runs substep by substep,
    unrecorded: the runner says so instead of returning a short record."""
    rig = _always_solve_rig(obstacle_ahead(1.0), True)
    inner = rig.policy

    class ListActions:
        def predict(self, *args: Any) -> Any:
            a, st = inner.predict(*args)
            return a.tolist(), st

    rig.policy = ListActions()
    with pytest.raises(RecordError, match="outside the fused loop"):
        record_episode(rig, 0)


def test_step_log_rows_and_checks(obstacle_ahead: Callable[[float], Scenario]) -> None:
    env = gym.make(BENCHMARK_ENV_ID, disable_env_checker=True, scenario=obstacle_ahead(1.0))
    env.reset(seed=0)
    base = env.unwrapped
    log = new_step_log(2, 1)
    for reward in (1.5, 2.5, 3.5):  # the third row is past the end: counted, not written
        log_step(log, base.core, base.t, reward, 0.25)
    assert int(log.n[0]) == 3 and log.reward.tolist() == [1.5, 2.5]
    assert np.array_equal(log.state[1], base.s) and np.array_equal(log.dist[0], base._dist)
    chain = FusedChain(base, None, order=env)
    with pytest.raises(ValueError, match=r"field 'dist'.*\(2, 1\) \(1 obstacles\)"):
        chain.log = new_step_log(2, 3)
    with pytest.raises(ValueError, match="must be a StepLog"):
        chain.log = (np.zeros(2),)
    with pytest.raises(ValueError, match="rows must be an int >= 1"):
        new_step_log(0, 1)
    chain.log = log
    assert chain.log is log


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_mean_action_layers_are_sb3s_deterministic_action(activation: str) -> None:
    """The actor's layers called as functions (the default MLP) give SB3's action bit for
    bit; a network with a layer it does not know goes through the modules."""
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO

    from benchmarks.agent import MeanAction
    from train.envs import EnvSettings, make_env

    env = make_env(EnvSettings(robust=None, action_repeat=10, actions="residual"))
    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[activation]
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, device="cpu", seed=1,
                policy_kwargs={"net_arch": [32, 16], "activation_fn": act})  # fmt: skip
    actor = MeanAction(model)
    assert actor._layers is not None and len(actor._layers) == 5
    rng = np.random.default_rng(1)
    for _ in range(100):
        obs = rng.uniform(-3.0, 3.0, env.observation_space.shape).astype(np.float32)
        want, _ = model.predict(obs, deterministic=True)
        got, _ = actor.predict(obs, None, None, True)
        assert got.dtype == want.dtype and np.array_equal(got, want)
    model.policy.mlp_extractor.policy_net.append(torch.nn.Identity())
    assert MeanAction(model)._layers is None


def test_a_filter_without_the_compiled_core_runs_step_by_step(
    obstacle_ahead: Callable[[float], Scenario],
    same_metrics: Callable,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without the compiled filter (no native DAQP) the loop cannot run the decisions: the
    PPO rig is built for the Recorder, with the same metrics."""
    agent = _need()
    from safety_filter.filter import RobustCBFFilter

    sc = obstacle_ahead(3.0)
    spec = CONTROLLERS["shield(full)+ppo"]
    m_fused = run_episode(build_rig(spec, sc, 0, agent), spec.name, 0)[0]
    monkeypatch.setattr(RobustCBFFilter, "core", property(lambda self: None))
    rig = build_rig(spec, sc, 0, agent)
    assert rig.chain is None and isinstance(rig.env, Shield)
    same_metrics(run_episode(rig, spec.name, 0)[0], m_fused)
