"""Anti-windup of the integral ES-CLFs (43) by conditional integration (beyond the paper).

Section V of the paper notes that its integral action winds up during the avoidance and
suggests anti-windup. These tests check that ``CLFParams(integrate_below=...)`` fixes what
windup breaks on the benchmark scenario, and that the default is the paper's behaviour.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_gym import ThrusterParams, benchmark_scenario, vessel_preset
from asv_gym.obstacles import obstacle_array
from baselines import CLFCBFQP
from baselines.rollout import rollout
from safety_filter.errors import ParameterError
from safety_filter.params import CLFParams

AW = CLFParams(integrate_below=(1.0, math.radians(5.0)))


def _run(robust: str, beta_c_deg: float, clf: CLFParams | None) -> dict[str, float]:
    scenario = benchmark_scenario(beta_c=math.radians(beta_c_deg))
    vessel, thrusters = vessel_preset("A"), ThrusterParams()
    policy = CLFCBFQP(
        vessel=vessel, thrusters=thrusters, obstacles=obstacle_array(scenario.obstacles),
        robust=robust, clf=clf,
    )  # fmt: skip
    tr = rollout(policy, scenario, vessel, thrusters)
    e_psi = np.angle(np.exp(1j * (tr.s[:, 2] - tr.eta_d[:, 2])))
    e_p = np.hypot(*(tr.s[:, :2] - tr.eta_d[:, :2]).T)
    return {
        "heading_rmse_deg": math.degrees(float(np.sqrt(np.mean(e_psi**2)))),
        "end_error": float(e_p[-3000:].mean()),
        "infeasible": policy.counters["infeasible"],
        "z_max": float(np.abs(policy.z[:2]).max()),
    }


def test_default_integrates_always_as_the_paper() -> None:
    """(43): z_dot = y at every sample when no anti-windup is configured."""
    scenario = benchmark_scenario()
    vessel, thrusters = vessel_preset("A"), ThrusterParams()
    policy = CLFCBFQP(vessel=vessel, thrusters=thrusters, obstacles=np.zeros((0, 3)))
    tr = rollout(policy, scenario, vessel, thrusters, steps=500)
    assert tr.s.shape[0] == 500
    y = tr.s[:, :2] - tr.eta_d[:, :2]
    # the integral of y over the run, forward Euler at T, equals the controller's z_1
    np.testing.assert_allclose(policy.z[:2], 0.01 * y.sum(axis=0), atol=1e-9)


def test_anti_windup_removes_the_heading_loss_after_the_avoidance() -> None:
    """Fig. 3 analogue for robust term "full": without anti-windup the wound-up integrals
    make the heading swing by tens of degrees after the avoidance and the barrier row
    becomes infeasible; conditional integration keeps the heading within a few degrees."""
    plain = _run("full", -60.0, None)
    aw = _run("full", -60.0, AW)
    assert plain["heading_rmse_deg"] > 20.0
    assert aw["heading_rmse_deg"] < 10.0
    assert aw["infeasible"] < plain["infeasible"]
    assert aw["z_max"] < plain["z_max"]


def test_anti_windup_restores_tracking_in_a_head_current() -> None:
    """A head current (beta_c = 120 deg against the -60 deg leg): the paper's controller
    ends far off the path after the avoidance; with anti-windup it returns to it."""
    plain = _run("full", 120.0, None)
    aw = _run("full", 120.0, AW)
    assert plain["end_error"] > 5.0
    assert aw["end_error"] < 0.5


@pytest.mark.parametrize("value", [(1.0,), (0.0, 0.1), (1.0, -0.1), (math.nan, 0.1)])
def test_invalid_anti_windup_thresholds_raise(value: tuple) -> None:
    with pytest.raises(ParameterError):
        CLFParams(integrate_below=value)
