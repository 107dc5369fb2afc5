"""The benchmark runner's fast paths give the records of the plain ones: the recorder with the
shield's short reports, the PPO agent's deterministic action, and the longest-first order of
the jobs (results in job order)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from asv_gym.scenario import Scenario
from benchmarks import runner
from benchmarks.controllers import CONTROLLERS, build_rig
from benchmarks.runner import EpisodeResult, Job, Recorder, job_cost, run_jobs
from benchmarks.suite import make_cases


def _record(name: str, scenario: Scenario, full_reports: bool) -> Recorder:
    rig = build_rig(CONTROLLERS[name], scenario, 0, fused=False)
    rec = Recorder(rig.env, full_reports=full_reports)
    obs, _ = rec.reset(seed=0)
    start: np.ndarray | None = np.ones(1, dtype=bool)
    while True:
        action, _ = rig.policy.predict(obs, None, start, True)
        start = None
        if rig.qp is not None:
            rec.pending_qp_time = rig.qp.solve_time
        obs, _, terminated, truncated, info = rec.step(action)
        if terminated or truncated:
            assert "counters" in info["shield"]  # the last step's report is always full
            return rec


@pytest.mark.parametrize("name", ["shield(full)+clf-qp", "shield(paper)+random"])
def test_short_shield_reports_record_the_same_episode(
    obstacle_ahead: Callable[[float], Scenario], name: str
) -> None:
    sc = obstacle_ahead(12.0)
    full, short = _record(name, sc, True), _record(name, sc, False)
    assert short.n == full.n == 1201
    for key in ("t", "state", "eta_d", "dist", "cost", "reward"):
        assert np.array_equal(getattr(short, key)[: short.n], getattr(full, key)[: full.n],
                              equal_nan=True), key  # fmt: skip
    # the steps with a QP solved (the table's qp_solves) are the same steps
    assert np.array_equal(short.qp_time[: short.n] > 0.0, full.qp_time[: full.n] > 0.0)
    c = short.last_shield["counters"]
    assert c == full.last_shield["counters"] and c["steps"] == 1200
    assert c["interventions"] > 0  # the shield acted: the short reports were mixed with full


def test_jobs_run_longest_first_and_return_in_job_order(monkeypatch: pytest.MonkeyPatch) -> None:
    cases = make_cases(1, 0, 2.0)
    names = ["shield(paper)+random", "clf-qp", "shield(full+lag)+dp-allocation", "ppo"]
    jobs = [Job(n, c, 0) for c in cases for n in names]
    ran: list[Job] = []

    def fake(job: Job) -> EpisodeResult:
        ran.append(job)
        return EpisodeResult(job.controller, job.case.name, job.case.index, None,
                             np.zeros(0, np.float32))  # fmt: skip

    monkeypatch.setattr(runner, "run_job", fake)
    out = run_jobs(jobs, 1, progress=False)
    assert [(r.controller, r.case) for r in out] == [(j.controller, j.case.name) for j in jobs]
    costs = [job_cost(j) for j in ran]
    assert costs == sorted(costs, reverse=True) and sorted(map(id, ran)) == sorted(map(id, jobs))
    assert ran[0].controller == "shield(full+lag)+dp-allocation"
    assert ran[-1].controller == "clf-qp"  # its compiled closed loop


def test_mean_action_is_sb3s_deterministic_action(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from benchmarks.agent import MeanAction
    from train.envs import EnvSettings, make_env

    settings = EnvSettings(robust="full", action_repeat=10, actions="residual")
    env = make_env(settings)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, device="cpu",
                policy_kwargs={"net_arch": [16, 16]}, seed=0)  # fmt: skip
    actor = MeanAction(model)
    rng = np.random.default_rng(0)
    shape = env.observation_space.shape
    for _ in range(200):
        obs = rng.uniform(-3.0, 3.0, shape).astype(np.float32)  # some actions clipped
        want, _ = model.predict(obs, deterministic=True)
        got, state = actor.predict(obs, None, None, True)
        assert got.dtype == want.dtype and got.shape == want.shape and state is None
        assert np.array_equal(got, want)
    batch = obs[None, :]  # a batch goes to SB3's predict, as does a stochastic call
    assert np.array_equal(actor.predict(batch, None, None, True)[0],
                          model.predict(batch, deterministic=True)[0])  # fmt: skip
    assert actor.predict(obs, None, None, False)[0].shape == want.shape
