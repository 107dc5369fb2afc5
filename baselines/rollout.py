"""Closed-loop runs of a controller on a scenario, directly on the plant core (fast).

:func:`rollout` advances :func:`asv_gym.state.step_plant_core` with the command of
``policy.command(s, eta_d, t)`` each sample and records the trajectory; it is the
reference loop of the reproduction and the tests (no Gymnasium overhead). The true
current goes to the plant only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from asv_gym.core import Plant, Reference, new_plant_core
from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.path import reference
from asv_gym.scenario import Scenario
from asv_gym.state import ALPHA, ETA, MU, NU, REF, STATE_SIZE, step_plant_core

__all__ = ["Trajectory", "barrier_values", "initial_state", "rollout"]


@dataclass(frozen=True)
class Trajectory:
    """Recorded closed loop: t (N,), s (N, 13) before each command, cmd (N, 4), eta_d (N, 3),
    tau (N, 3) produced over each sample, fallback (N,) flags; wall time (s)."""

    t: np.ndarray
    s: np.ndarray
    cmd: np.ndarray
    eta_d: np.ndarray
    tau: np.ndarray
    fallback: np.ndarray
    wall_time: float


def initial_state(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(s (13,), eta_d (3, 3)) at t = 0: start state, reference at rest at theta = 0."""
    path = scenario.path
    s = np.zeros(STATE_SIZE)
    s[ETA] = scenario.initial_eta()
    s[NU] = scenario.start.nu
    s[MU] = scenario.start.mu
    s[ALPHA] = scenario.start.alpha
    eta_d = reference(path.breaks, path.coef, s[REF])
    return s, eta_d


def barrier_values(s: np.ndarray, obstacle: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
    """(h, d) (m) along states s (N, 13) for one obstacle row (x, y, r): (57)-(58)."""
    dx, dy = s[:, 0] - obstacle[0], s[:, 1] - obstacle[1]
    rho = np.hypot(dx, dy)
    d = rho - obstacle[2]
    c, sn = np.cos(s[:, 2]), np.sin(s[:, 2])
    pdx = c * s[:, 3] - sn * s[:, 4]
    pdy = sn * s[:, 3] + c * s[:, 4]
    d_dot = (dx * pdx + dy * pdy) / rho
    return d + k * d_dot, d


def rollout(
    policy: object,
    scenario: Scenario,
    vessel: VesselParams,
    thrusters: ThrusterParams,
    *,
    dt: float = 0.01,
    steps: int | None = None,
) -> Trajectory:
    """Run ``policy`` (anything with ``command(s, eta_d, t)``) for ``steps`` samples
    (default: the scenario's duration)."""
    n = round(scenario.duration / dt) if steps is None else int(steps)
    path = scenario.path
    core = new_plant_core(Plant(*vessel.arrays(), thrusters.array()),
                          Reference(path.breaks, path.coef, scenario.speed.array()))  # fmt: skip
    V_c = np.ascontiguousarray(scenario.V_c)
    s, eta_d = initial_state(scenario)
    tau = np.zeros(3)
    S = np.empty((n, STATE_SIZE))
    C = np.empty((n, 4))
    E = np.empty((n, 3))
    TAU = np.empty((n, 3))
    FB = np.zeros(n, dtype=bool)
    qp = getattr(policy, "qp", None)
    t0 = time.perf_counter()
    for i in range(n):
        t = i * dt
        S[i] = s
        E[i] = eta_d[0]
        cmd = policy.command(s, eta_d, t)
        C[i] = cmd
        if qp is not None:
            FB[i] = qp.fallback
        step_plant_core(core, V_c, dt, s, cmd, eta_d, tau)
        TAU[i] = tau
    wall = time.perf_counter() - t0
    return Trajectory(np.arange(n) * dt, S, C, E, TAU, FB, wall)
