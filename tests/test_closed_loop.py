"""The model-based rows' compiled closed loop records what the step-by-step Recorder records.

A model-based rig with a compiled closed loop (:attr:`benchmarks.controllers.Rig.loop`,
:mod:`baselines.closed_loop`) runs the controller's sample (the unified QP (61), the command
and the integral states (43); or the DP PID and allocation), the shield and the env's step
in one numba loop that writes the per-physics-step record; the same controller under
:class:`benchmarks.runner.Recorder` (``fused=False``) is stepped from Python. Both must give
the same record bit for bit (time, plant state, reference, distances (57), cost, reward; the
QP solve time is measured wall-clock time, so only the steps with a solve must be the same),
the same counters of the controller and the shield, the same integral states and the same
metrics.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from asv_gym.env import ASVFerryEnv
from asv_gym.scenario import Scenario
from asv_gym.state import SURGE
from baselines.clf_cbf_qp import CLFCBFQP
from baselines.clf_qp import CLFQP
from baselines.closed_loop import ClosedLoop
from baselines.dp_allocation import DPAllocation
from benchmarks.controllers import CONTROLLERS, Rig, build_rig
from benchmarks.runner import record_episode, run_episode
from safety_filter.errors import ParameterError, StateError
from safety_filter.params import ShieldParams
from safety_filter.shield import Shield
from safety_filter.solvers.daqp_backend import DaqpBackend

#: the benchmark's rows run in the compiled closed loop
ROWS = [n for n, s in CONTROLLERS.items() if s.nominal in ("clf-cbf-qp", "clf-qp",
        "dp-allocation") and s.shield != "invariant"]  # fmt: skip
#: metrics of measured wall-clock time (not comparable between two runs)


def _qp_record(rig: Rig) -> tuple:
    """The controller's state after the episode: counters, z, the last sample's record
    (the CLF-QP's; DPAllocation's last force)."""
    pol = rig.policy
    if isinstance(pol, DPAllocation):
        return pol.z.tolist(), pol.tau.tolist()
    q = pol.qp
    return (pol.counters, pol.z.tolist(), q.Delta_u.tolist(), q.slack.tolist(),
            q.status, q.found, q.fallback, q.violation)  # fmt: skip


def test_every_clf_row_of_the_benchmark_has_a_closed_loop(
    obstacle_ahead: Callable[[float], Scenario],
) -> None:
    assert len(ROWS) == 11
    sc = obstacle_ahead(2.0)
    for name in ROWS:
        rig = build_rig(CONTROLLERS[name], sc, 0)
        assert rig.loop is not None and rig.qp is None, name
        step = build_rig(CONTROLLERS[name], sc, 0, fused=False)
        assert step.loop is None and step.qp is getattr(step.policy, "qp", None)
    for name in ("shield(full)+random", "shield(invariant)+clf-qp"):
        assert build_rig(CONTROLLERS[name], sc, 0).loop is None, name


@pytest.mark.parametrize("name", ROWS)
def test_closed_loop_record_is_the_recorders(
    same_step_log: Callable, obstacle_ahead: Callable[[float], Scenario], name: str
) -> None:
    """Each row at an obstacle 16 m ahead (d = 3 m at the start): the barrier rows (61d)
    and the shield act within the 4 s."""
    sc = obstacle_ahead(4.0)
    eps, qps = [], []
    for fused in (False, True):
        rig = build_rig(CONTROLLERS[name], sc, 0, fused=fused)
        assert (rig.loop is not None) is fused
        eps.append(record_episode(rig, 0))
        qps.append(_qp_record(rig))
    step, loop = eps
    assert same_step_log(step.log, loop.log) == 401
    assert step.counters == loop.counters and step.termination == loop.termination
    assert qps[0] == qps[1]
    assert CONTROLLERS[name].nominal == "dp-allocation" or qps[1][0]["steps"] == 400
    if CONTROLLERS[name].shield is not None:
        assert loop.counters["interventions"] > 0  # the shield acted inside the loop


@pytest.mark.parametrize("name", ["clf-cbf-qp/full+aw", "shield(full+lag)+clf-qp",
                                  "shield(full+lag)+dp-allocation"])  # fmt: skip
def test_closed_loop_metrics_are_the_stepwise_ones(
    obstacle_ahead: Callable[[float], Scenario], name: str, same_metrics: Callable
) -> None:
    sc = obstacle_ahead(5.0)
    ms = [run_episode(build_rig(CONTROLLERS[name], sc, 0, fused=f), name, 0)
          for f in (False, True)]  # fmt: skip
    (m_step, st_step, _), (m_loop, st_loop, _) = ms
    same_metrics(m_step, m_loop)
    assert len(st_step) == len(st_loop) == m_loop.qp_solves > 0  # the steps with a solve


def _always_solve_rig(sc: Scenario, fused: bool) -> Rig:
    """CLF-QP under a "full" shield that solves its QP every physics step: every step whose
    nominal was safe is handed back to Python by the loop (a QP solved for a safe nominal),
    the others intervene inside it."""
    base = ASVFerryEnv(scenario=sc)
    shield = Shield(base, barrier="full", params=ShieldParams(always_solve=True))
    pol = CLFQP(shield)
    loop = ClosedLoop(pol, base, shield) if fused else None
    return Rig(shield, pol, 1, None if fused else pol.qp, True, lambda: pol.counters,
               loop=loop)  # fmt: skip


def test_steps_handed_back_to_python_are_recorded_as_the_loops(
    same_step_log: Callable,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The obstacle 25 m ahead: the nominal is safe at some steps (handed back) and not at
    others (the kernel intervenes)."""
    from asv_gym.obstacles import Circle
    from benchmarks.suite import paper_case

    sc = paper_case(8.0).scenario
    p = sc.path.point(25.0)
    sc = sc.replace(obstacles=(Circle(float(p[0]), float(p[1]), sc.obstacles[0].radius),))
    step_rig = _always_solve_rig(sc, False)
    step = record_episode(step_rig, 0)
    handed: list[int] = []
    finish = Shield.finish_substep

    def counted(self: Shield, *args: Any) -> Any:
        handed.append(1)
        return finish(self, *args)

    monkeypatch.setattr(Shield, "finish_substep", counted)
    loop_rig = _always_solve_rig(sc, True)
    loop = record_episode(loop_rig, 0)
    same_step_log(step.log, loop.log)
    assert step.counters == loop.counters and _qp_record(step_rig) == _qp_record(loop_rig)
    n_int = loop.counters["interventions"]
    assert 0 < n_int < 800 and len(handed) == 800 - n_int


class _PythonDaqp(DaqpBackend):
    """DAQP solved from Python (not the compiled core): the loop cannot run."""


def test_a_controller_without_the_compiled_core_runs_every_step_in_python(
    same_step_log: Callable,
    obstacle_ahead: Callable[[float], Scenario],
) -> None:
    sc = obstacle_ahead(2.0)
    recs = []
    for fused in (False, True):
        base = ASVFerryEnv(scenario=sc)
        pol = CLFCBFQP(base, robust="full", solver=_PythonDaqp())
        loop = ClosedLoop(pol, base) if fused else None
        assert loop is None or not loop.ready()
        rig = Rig(base, pol, 1, None if fused else pol.qp, False, lambda p=pol: p.counters,
                  loop=loop)  # fmt: skip
        recs.append((record_episode(rig, 0), _qp_record(rig)))
    (step, q_step), (loop, q_loop) = recs
    assert same_step_log(step.log, loop.log) == 201 and q_step == q_loop


def test_a_non_finite_state_raises_the_controllers_error(
    obstacle_ahead: Callable[[float], Scenario],
) -> None:
    base = ASVFerryEnv(scenario=obstacle_ahead(2.0))
    loop = ClosedLoop(CLFQP(base), base)
    base.reset(seed=0)
    base.s[SURGE] = math.nan
    with pytest.raises(StateError, match="plant state"):
        loop.run_episode()


def test_the_loop_refuses_what_it_cannot_run(obstacle_ahead: Callable[[float], Scenario]) -> None:
    sc = obstacle_ahead(2.0)
    base = ASVFerryEnv(scenario=sc)

    class Other(CLFQP):
        def _command(self, s: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
            return super()._command(s, eta_d)

    with pytest.raises(ParameterError, match="overrides the sample"):
        ClosedLoop(Other(base), base)
    with pytest.raises(ParameterError, match="bound to"):
        ClosedLoop(CLFQP(ASVFerryEnv(scenario=sc)), base)
    with pytest.raises(ParameterError, match="period T"):
        ClosedLoop(CLFQP(base, T=0.02), base)
    with pytest.raises(ParameterError, match="must be a CLFCBFQP or a DPAllocation"):
        ClosedLoop(object(), base)  # type: ignore[arg-type]
    shield = Shield(base, barrier="full")
    with pytest.raises(ParameterError, match="bound to"):
        ClosedLoop(CLFQP(base), base, shield)
