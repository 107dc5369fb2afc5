"""One falsifier episode through the public API, and the candidate evaluation.

The shield under test wraps ``gym.make("ASVFerry-v0")`` by barrier name
(:func:`make_shield`); an episode (:func:`run_case`) resets it with the case's obstacles,
start state and current (``reset(options=...)``), calls the case's nominal policy every
decision period, steps the shield every physics sample and records min d (57) from
``info["d_min"]``, min h from ``info["shield"]["h"]``, the time of min d, and the search's
objective :attr:`~benchmarks.falsify.case.Outcome.objective`.

The invariant shield (barrier :data:`INVARIANT`, :class:`safety_filter.invariant.wrapper.
InvariantShield`) is measured by its own safe set (:data:`MEASURES`): the distance is the
clearance of its hull disc (a collision is the hull touching an obstacle; the point distance
(57) is kept as ``min_point_d``), the start set is S (``margin(z) >= 0``, the margin at the
start is h0) and the run's margin is that of S_{V_c} for the true current at every decision
state (``InvariantFilter.margin(z, V_c)``, what its invariance theorem keeps >= 0,
docs/invariance.md), as min h.

A degradation (:mod:`benchmarks.falsify.degrade`) changes the plant, the state the shield
reads or the current during the episode; the start is put in the safe set of the exact
setting. Distances and the invariant shield's margins are of the true state; the robust
shield's h is its own report (of the state it read).

:func:`evaluate` is the search's objective: a pure, module-level function of a unit-cube
vector and a seed (:class:`Task`), so any process-pool or cluster backend can call it. It
decodes the vector (:func:`benchmarks.falsify.space.decode_scenario`), finds the barrier's
boundary along the start bearing (:func:`boundary_distance`), starts the margin beyond it
and runs the episode.
"""

from __future__ import annotations

import inspect
import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache, partial

import gymnasium as gym
import numpy as np

import asv_gym  # noqa: F401  (registers ASVFerry-v0)
from asv_gym.scenario import Scenario, StartState, benchmark_scenario
from benchmarks.falsify.case import Case, Outcome
from benchmarks.falsify.degrade import (
    ModelInvariantShield,
    ModelShield,
    check_degradation,
    degraded_env,
    model_vessel,
    plant_vessel,
)
from benchmarks.falsify.errors import FalsifyError
from benchmarks.falsify.policies import family
from benchmarks.falsify.space import SCENARIO_DIM, ScenarioDraw, StartBox, decode_scenario
from safety_filter import Shield
from safety_filter.invariant.params import InvariantParams
from safety_filter.invariant.wrapper import InvariantShield
from safety_filter.named import barrier_config
from safety_filter.params import RobustParams

__all__ = [
    "INVARIANT",
    "MAX_HORIZON",
    "MEASURES",
    "UNSHIELDED",
    "Evaluation",
    "Task",
    "boundary_distance",
    "evaluate",
    "make_shield",
    "run_case",
]

#: s, longest episode (the registration's TimeLimit is 420 s at 0.01 s)
MAX_HORIZON = 420.0
D_START_MIN = 0.01  # m, smallest start distance d (57): starts have d > 0
BOUNDARY_SEARCH = 300.0  # m, farthest start distance the boundary search tries
H_TOL = 1e-6  # m, the boundary search stops at a start with 0 <= h <= H_TOL
#: s, the objective's min d skips the episode's first T_SKIP s (unless d < 0 there): else
#: the search settles on starts at the edge of the obstacle moving away, whose min d is the
#: start distance whatever the nominal policy does
T_SKIP = 5.0
_FAR = 1e6  # m, cross-track limit: the falsifier's ferry never "leaves the operating area"
#: barrier name of the bare env (no shield; its "barrier" is h = d, the distance (57))
UNSHIELDED = "unshielded"
#: barrier name of the invariant shield, ``InvariantShield(gym.make("ASVFerry-v0"))``
INVARIANT = "invariant"

#: (distance, margin) the outcome of a barrier's episode measures, by barrier kind: the
#: distance min d is "point" (d (57) of the reference point) or "hull" (clearance of the
#: invariant shield's hull disc, R_hull = 2.87 m); the margin min h is "h" (the shield's
#: smallest barrier value per sample, h0 at the first sample) or "S_V" (the invariant
#: shield's margin of S_{V_c} at every decision state, h0 the margin of S at the start).
MEASURES: dict[str, tuple[str, str]] = {"h": ("point", "h"), INVARIANT: ("hull", "S_V")}


def measures(barrier: str) -> tuple[str, str]:
    """(distance, margin) of :data:`MEASURES` for a barrier name."""
    return MEASURES[INVARIANT if barrier == INVARIANT else "h"]


def make_shield(barrier: str, degrade: str = "none", U_c_hat: float | None = None) -> gym.Env:
    """The shield of a barrier name over ``gym.make("ASVFerry-v0")`` under ``degrade``.

    ``"full+lag"`` etc.: ``Shield(env, barrier=name)`` when the shield takes a barrier
    name, else :func:`safety_filter.named.barrier_config`; :data:`INVARIANT`:
    ``InvariantShield(env)``; :data:`UNSHIELDED`: the bare env. Under a plant mismatch
    ("setB", "thrust0.9") the shield models Set A (:mod:`benchmarks.falsify.degrade`).
    ``U_c_hat`` (m/s), if given, is the shield's bound on the current speed (the user's
    margin: ``RobustParams.U_c_hat`` of the robust term, ``InvariantParams.U_c_hat``).
    Raises the shield's ParameterError for an unknown name, FalsifyError for an unknown
    degradation.
    """
    env = degraded_env(check_degradation(degrade))
    if barrier == UNSHIELDED:
        return env
    model = model_vessel()
    mismatch = plant_vessel(degrade) != model
    if barrier == INVARIANT:
        p = InvariantParams() if U_c_hat is None else InvariantParams(U_c_hat=U_c_hat)
        return ModelInvariantShield(env, model, p) if mismatch else InvariantShield(env, p)
    kind = partial(ModelShield, model=model) if mismatch else Shield
    if U_c_hat is None and "barrier" in inspect.signature(Shield).parameters:
        return kind(env, barrier=barrier)
    robust, cbf = barrier_config(barrier)
    if U_c_hat is not None:
        robust = RobustParams(name=robust, U_c_hat=U_c_hat)
    return kind(env, robust=robust, cbf=cbf)


@lru_cache(maxsize=16)
def _shield(barrier: str, degrade: str = "none", U_c_hat: float | None = None) -> gym.Env:
    """One shielded env per barrier, degradation, current bound and process (every reset
    rebuilds its episode state)."""
    return make_shield(barrier, degrade, U_c_hat)


@lru_cache(maxsize=8)
def _scenario(horizon: float) -> Scenario:
    """The episode frame: benchmark path (the nominal policies ignore it), no area limit."""
    if not 0.0 < horizon <= MAX_HORIZON:
        raise FalsifyError(f"horizon must be in (0, {MAX_HORIZON}] s, got {horizon}")
    return benchmark_scenario().replace(duration=horizon, max_cross_track=_FAR)


def _options(case: Case) -> dict[str, object]:
    return {
        "scenario": _scenario(case.horizon),
        "obstacles": [list(o) for o in case.obstacles],
        "start": StartState(eta=case.eta, nu=case.nu, mu=case.mu, alpha=case.alpha),
        "U_c": case.U_c,
        "beta_c": case.beta_c,
    }


def _margin(info: dict, d_before: float) -> float:
    """The shield's smallest barrier value h (m) at the state a step started from, from the
    step's report; unshielded, d (57) of that state, ``d_before`` (m)."""
    report = info.get("shield")
    return float(np.min(report["h"])) if report is not None else d_before


#: the invariant shield's logger: it warns at a reset outside S
_INVARIANT_LOG = logging.getLogger("safety_filter.invariant.wrapper")


@contextmanager
def _quiet(log: logging.Logger) -> Iterator[None]:
    """Warnings of ``log`` suppressed inside the block (errors still pass)."""
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


def start_margin(case: Case) -> float:
    """The margin of the barrier's start set (m) at the case's start state, in the exact
    setting (no degradation): the shield's smallest h at one filtered sample, or for
    :data:`INVARIANT` the margin of S."""
    env = _shield(case.barrier, "none", case.U_c_hat)
    if isinstance(env, InvariantShield):
        with _quiet(_INVARIANT_LOG):  # the boundary search probes starts outside S
            _, info = env.reset(seed=case.seed, options=_options(case))
        return float(info["shield"]["start_margin"])
    _, info = env.reset(seed=case.seed, options=_options(case))
    return _margin(env.step(np.zeros(4))[4], float(info["d_min"]))


def run_case(case: Case) -> Outcome:
    """Run one episode of ``case`` (deterministic: a replay reproduces it exactly)."""
    env = _shield(case.barrier, case.degrade, case.U_c_hat)
    base = env.unwrapped
    _, info = env.reset(seed=case.seed, options=_options(case))
    inv = env.filter if isinstance(env, InvariantShield) else None
    policy = family(case.family).policy(case.params, case.horizon)
    obstacle = np.array(case.obstacles[0])
    every = max(1, round(case.decision_period / base.dt))
    hold = inv.params.hold if inv is not None else 1
    n = max(1, math.ceil(case.horizon / base.dt - 1e-9))
    z = info["state"]  # the true state (a degradation may perturb what the shield reads)
    point = float(info["d_min"])

    def dist() -> float:  # the collision distance of the true state z (m)
        return point if inv is None else inv.clearance(z)

    d_min, t_min, h_min, h0 = dist(), 0.0, math.inf, math.nan
    d0, p_min = d_min, point
    d_late = math.inf
    t_skip = min(T_SKIP, 0.5 * case.horizon)
    a = np.zeros(4)
    termination = None
    if inv is not None:
        h0 = inv.margin(z)
    k = 0
    for k in range(n):
        if k % every == 0:
            a = np.asarray(policy(base.t, base.plant_state(), obstacle), dtype=np.float64)
        if inv is not None and k % hold == 0:  # a decision state: S_{V_c} for the true V_c
            h_min = min(h_min, inv.margin(z, base.V_c))
        _, _, terminated, truncated, info = env.step(a)
        if inv is None:
            h = _margin(info, point)
            if k == 0:
                h0 = h
            h_min = min(h_min, h)
        z, point = info["state"], float(info["d_min"])
        p_min = min(p_min, point)
        d = dist()
        if d < d_min:
            d_min, t_min = d, float(info["t"])
        if d < d_late and info["t"] >= t_skip:
            d_late = d
        if terminated or truncated:
            termination = info["termination"] if terminated else None
            break
    distance, margin = measures(case.barrier)
    return Outcome(min_d=d_min, t_min_d=t_min, min_h=h_min, d0=d0, h0=h0, steps=k + 1,
                   termination=termination, min_d_late=d_late, distance=distance,
                   margin=margin, min_point_d=p_min)  # fmt: skip


def _draw_case(draw: ScenarioDraw, rho: float, task: Task, params: tuple[float, ...]) -> Case:
    """The case of a draw with the ferry at distance rho (m) from the obstacle centre."""
    return Case(
        barrier=task.barrier, family=task.family, params=params,
        eta=(rho * math.cos(draw.bearing), rho * math.sin(draw.bearing), draw.psi),
        nu=draw.nu, mu=draw.mu, alpha=draw.alpha, U_c=draw.U_c, beta_c=draw.beta_c,
        obstacles=((0.0, 0.0, draw.radius),), horizon=task.horizon,
        decision_period=task.decision_period, seed=task.seed, kind=task.kind,
        degrade=task.degrade, U_c_hat=task.U_c_hat,
    )  # fmt: skip


def boundary_distance(h_at: object, radius: float) -> tuple[float | None, int]:
    """Smallest start distance rho (m, from the obstacle centre) with h >= 0 and d > 0.

    ``h_at(rho)`` is the shield's h at the start rho. Starts at d = D_START_MIN, then
    brackets outwards and closes the bracket by the Illinois (regula falsi) method until
    0 <= h <= H_TOL (h is close to affine in rho along a bearing: the velocities are fixed).
    Returns (rho or None when h < 0 up to BOUNDARY_SEARCH m, number of h evaluations).
    """
    lo = radius + D_START_MIN
    h_lo = h_at(lo)
    n = 1
    if h_lo >= 0.0:
        return lo, n
    step = max(1.0, min(-h_lo, BOUNDARY_SEARCH))  # h may be -inf (a margin of S)
    hi = lo + step
    h_hi = h_at(hi)
    n += 1
    while h_hi < 0.0:
        if hi - radius >= BOUNDARY_SEARCH:
            return None, n
        lo, h_lo, step = hi, h_hi, 2.0 * step
        hi = min(lo + step, radius + BOUNDARY_SEARCH)
        h_hi = h_at(hi)
        n += 1
    side = 0
    for _ in range(40):
        if h_hi <= H_TOL or hi - lo <= 1e-9:
            break
        x = hi - h_hi * (hi - lo) / (h_hi - h_lo)
        if not lo < x < hi:
            x = 0.5 * (lo + hi)
        hx = h_at(x)
        n += 1
        if hx >= 0.0:
            hi, h_hi = x, hx
            if side == 1:
                h_lo *= 0.5
            side = 1
        else:
            lo, h_lo = x, hx
            if side == -1:
                h_hi *= 0.5
            side = -1
    return hi, n


@dataclass(frozen=True)
class Task:
    """A candidate to evaluate: unit-cube vector z (scenario, then the family's share)."""

    barrier: str
    family: str
    z: tuple[float, ...]
    seed: int
    horizon: float  # s
    kind: str  # "adversarial" or "monte_carlo"
    decision_period: float = 0.1  # s
    box: StartBox = field(default_factory=StartBox)
    degrade: str = "none"  # benchmarks.falsify.degrade.DEGRADATIONS
    U_c_hat: float | None = None  # m/s, the shield's current bound (None: its default)


@dataclass(frozen=True)
class Evaluation:
    """The result of :func:`evaluate`. ``status``: "ok"; "no_boundary" (h < 0 at every
    start distance tried); "outside" (h < 0 at the start after the margin)."""

    task: Task
    status: str
    case: Case | None
    outcome: Outcome | None
    probes: int  # h evaluations of the boundary search


def evaluate(task: Task) -> Evaluation:
    """Decode ``task.z``, start on the barrier's boundary plus the margin, run the episode."""
    fam = family(task.family)
    z = np.asarray(task.z, dtype=float)
    if z.shape != (SCENARIO_DIM + fam.n_params(),):
        raise FalsifyError(
            f"family {task.family!r} needs a vector of {SCENARIO_DIM + fam.n_params()} "
            f"unit-cube coordinates, got {z.shape}"
        )
    draw = decode_scenario(z, task.box)
    params = fam.decode(z[SCENARIO_DIM:], task.horizon)

    def h_at(rho: float) -> float:
        return start_margin(_draw_case(draw, rho, task, params))

    rho, probes = boundary_distance(h_at, draw.radius)
    if rho is None:
        return Evaluation(task, "no_boundary", None, None, probes)
    case = _draw_case(draw, rho + draw.margin, task, params)
    out = run_case(case)
    # degraded: the start set is the exact setting's (the shield may read a noisy start)
    h_start = out.h0 if task.degrade == "none" else start_margin(case)
    return Evaluation(task, "ok" if h_start >= 0.0 else "outside", case, out, probes)
