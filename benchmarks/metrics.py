"""Benchmark metrics of one episode and their aggregation over a suite of episodes.

Definitions (SI units; the report converts angles to degrees):

- ``collision``: some obstacle distance d_j = |p - p_obs,j| - r_j of eq. (57) was < 0;
  ``collision_rate`` is the fraction of episodes with a collision.
- ``min_d`` (m): min over time and obstacles of d_j; ``min_h`` (m): the same of the
  barrier h_j = d_j + k d_dot_j of eq. (58), k = 20/3 s.
- ``min_hull`` (m): min over time and obstacles of the hull footprint's clearance
  (:mod:`asv_gym.hull`, the vessel's length x beam rectangle; at most d_j);
  ``hull_collision``: it was < 0 (the env's default collision rule), ``hull_collisions``
  the episodes with one. ``collision`` stays the paper's point rule d_j < 0.
- ``pos_rmse`` (m): root mean square of |p - p_d| over the recorded samples (uniform in
  time); ``heading_rmse`` (rad): the same of the wrapped psi - psi_d; ``max_pos_error`` (m)
  (the measures of :mod:`asv_gym.tracking`).
- ``t_finish`` (s): first time the ferry is within :data:`FINISH_RADIUS` of the last
  waypoint; NaN (reported "n/a") when it never is.
- ``thrust_impulse`` (N s): the integral of |mu_1| + |mu_2| dt over the episode, mu_i the
  actual thruster forces (each sample's force held until the next sample). It is the thrust
  effort, a proxy for energy (propeller power is not modelled).
- ``t_stuck`` (s): time stuck, the time before ``t_finish`` (the whole episode when it
  never finishes) with the speed over ground |(u, v)| below :data:`STUCK_SPEED` while the
  reference is ahead: its along-path lead e_s = (p_d - p) . (cos psi_d, sin psi_d), the
  offset of the reference point p_d from the ferry p along the path tangent at p_d (psi_d
  of (36)), exceeds :data:`AHEAD_TOLERANCE`. On a straight leg e_s is theta_d minus the path
  parameter of the ferry's projection onto the path. Each sample's state is held until the
  next sample (as for the impulse). ``t_stuck_max`` (s): the longest unbroken stretch of it;
  a ferry deadlocked in front of an obstacle for good has t_stuck_max up to the episode's
  end. Station keeping at the goal (after ``t_finish``) and waiting for a reference behind
  the ferry (e_s <= tolerance) are not stuck.
- ``intervention_rate``: shield interventions / shield-filtered physics steps (NaN without
  a shield); ``fallbacks`` / ``infeasible``: physics steps where a max-effort fallback was
  applied / a barrier row could not be met inside the actuator box (controller QP and
  shield together).
- ``qp_time_median`` / ``qp_time_p99`` (s): over the physics steps in which at least one QP
  was solved, the summed solver wall time of that step (a CLF-CBF-QP solves every step;
  a shield only when the nominal command violates the barrier).
- ``steps_per_s``: physics steps (of dt = 0.01 s) per second of wall time of the whole
  closed loop (env, controller, shield and recording).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from asv_gym.hull import Footprint, hull_clearance_path
from asv_gym.params import VesselParams
from asv_gym.plotting import K_BARRIER, History
from asv_gym.tracking import heading_error, position_error, rms

__all__ = [
    "AHEAD_TOLERANCE",
    "FINISH_RADIUS",
    "STUCK_SPEED",
    "ControlLog",
    "EpisodeMetrics",
    "SuiteSummary",
    "episode_metrics",
    "is_stuck",
    "stuck_mask",
    "summarize",
]

#: Distance to the last waypoint (m) that counts as having finished the path.
FINISH_RADIUS = 10.0
#: Speed over ground (m/s) below which a ferry whose reference is ahead counts as stuck.
STUCK_SPEED = 0.1
#: Along-path lead of the reference over the ferry (m) beyond which the reference is ahead.
AHEAD_TOLERANCE = 2.0


@dataclass(frozen=True)
class ControlLog:
    """What the controller stack reported over one episode.

    ``solve_times`` (s): one entry per physics step with at least one QP solved (the sum of
    that step's solves); the counts are over physics steps; ``shield_steps`` is 0 without a
    shield; ``wall_time`` (s) is the wall time of the closed loop.
    """

    solve_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    shield_steps: int = 0
    interventions: int = 0
    fallbacks: int = 0
    infeasible: int = 0
    physics_steps: int = 0
    wall_time: float = 0.0


@dataclass(frozen=True)
class EpisodeMetrics:
    """The metrics of one episode (see the module docstring; NaN where not applicable)."""

    collision: bool
    min_d: float
    min_h: float
    min_hull: float
    hull_collision: bool
    t_min_d: float
    pos_rmse: float
    heading_rmse: float
    max_pos_error: float
    t_finish: float
    thrust_impulse: float
    t_stuck: float
    t_stuck_max: float
    intervention_rate: float
    shield_steps: int
    interventions: int
    fallbacks: int
    infeasible: int
    qp_time_median: float
    qp_time_p99: float
    qp_solves: int
    physics_steps: int
    wall_time: float
    steps_per_s: float
    termination: str

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def _percentile(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else math.nan


def is_stuck(u: Any, v: Any, lead_n: Any, lead_e: Any, psi_d: Any) -> Any:
    """The stuck rule (see the module docstring) on arrays or scalars: speed over ground
    hypot(u, v) (m/s; nu is over ground, body frame) < :data:`STUCK_SPEED` and the lead of
    the reference point (lead_n, lead_e) = p_d - p (m) along the path tangent at p_d
    (heading psi_d, rad), e_s, > :data:`AHEAD_TOLERANCE`."""
    e_s = lead_n * np.cos(psi_d) + lead_e * np.sin(psi_d)
    return (np.hypot(u, v) < STUCK_SPEED) & (e_s > AHEAD_TOLERANCE)


def stuck_mask(history: History) -> np.ndarray:
    """Per sample: :func:`is_stuck`, (N,) bool."""
    lead = history.eta_d[:, 0, 0:2] - history.eta[:, 0:2]
    return is_stuck(history.nu[:, 0], history.nu[:, 1], lead[:, 0], lead[:, 1],
                    history.eta_d[:, 0, 2])  # fmt: skip


def _stuck_times(t: np.ndarray, stuck: np.ndarray) -> tuple[float, float]:
    """(total, longest unbroken) time (s) of the samples flagged ``stuck``, each held until
    the next sample."""
    held = np.diff(t) * stuck[:-1]
    if not held.size:
        return 0.0, 0.0
    total = float(held.sum())
    # the longest run: the running sum minus its value at the last sample not stuck
    c = np.cumsum(held)
    run = c - np.maximum.accumulate(np.where(stuck[:-1], 0.0, c))
    return total, float(run.max())


def episode_metrics(
    history: History,
    log: ControlLog,
    goal: Sequence[float] | np.ndarray,
    *,
    termination: str = "",
    d_min: np.ndarray | None = None,
    k: float = K_BARRIER,
    footprint: Footprint | None = None,
) -> EpisodeMetrics:
    """The metrics of one recorded episode.

    ``goal`` is the last waypoint (x_N, y_E) (m). ``d_min`` optionally gives, per recorded
    sample, the minimum distance over the physics steps since the previous sample (when the
    record is at a decision rate slower than the physics, e.g. under ``ActionRepeat``).
    ``footprint`` is the hull's (default: :class:`~asv_gym.params.VesselParams`' 5 m x 2.8 m).
    """
    if history.t.size == 0:
        raise ValueError("episode_metrics needs a history with at least one sample")
    t = history.t
    dist = history.distances.min(axis=1) if history.distances.shape[1] else np.full(t.size, np.inf)
    if d_min is not None:
        dist = np.minimum(dist, np.asarray(d_min, dtype=float))
    i_min = int(np.argmin(dist))
    min_d = float(dist[i_min])
    min_h = float(history.h(k).min()) if history.distances.shape[1] else math.inf
    fp = (footprint if footprint is not None else Footprint.of(VesselParams())).array()
    obs = np.ascontiguousarray(history.obstacles, dtype=float).reshape(-1, 3)
    eta = np.ascontiguousarray(history.eta, dtype=float)
    min_hull = float(hull_clearance_path(obs, eta, fp).min())
    e_p = position_error(history.eta[:, 0:2], history.eta_d[:, 0, 0:2])
    e_psi = heading_error(history.eta[:, 2], history.eta_d[:, 0, 2])
    to_goal = position_error(history.eta[:, 0:2], goal)
    done = np.flatnonzero(to_goal <= FINISH_RADIUS)
    dt = np.diff(t)
    impulse = float((np.abs(history.mu[:-1]).sum(axis=1) * dt).sum())
    rate = log.interventions / log.shield_steps if log.shield_steps else math.nan
    stuck = stuck_mask(history)
    if done.size:
        stuck[done[0] :] = False  # station keeping at the goal is not stuck
    t_stuck, t_stuck_max = _stuck_times(t, stuck)
    st = np.asarray(log.solve_times, dtype=float)
    return EpisodeMetrics(
        collision=bool(min_d < 0.0),
        min_d=min_d,
        min_h=min_h,
        min_hull=min_hull,
        hull_collision=bool(min_hull < 0.0),
        t_min_d=float(t[i_min]),
        pos_rmse=rms(e_p),
        heading_rmse=rms(e_psi),
        max_pos_error=float(e_p.max()),
        t_finish=float(t[done[0]]) if done.size else math.nan,
        thrust_impulse=impulse,
        t_stuck=t_stuck,
        t_stuck_max=t_stuck_max,
        intervention_rate=rate,
        shield_steps=int(log.shield_steps),
        interventions=int(log.interventions),
        fallbacks=int(log.fallbacks),
        infeasible=int(log.infeasible),
        qp_time_median=_percentile(st, 50.0),
        qp_time_p99=_percentile(st, 99.0),
        qp_solves=int(st.size),
        physics_steps=int(log.physics_steps),
        wall_time=float(log.wall_time),
        steps_per_s=log.physics_steps / log.wall_time if log.wall_time > 0 else math.nan,
        termination=termination,
    )


@dataclass(frozen=True)
class SuiteSummary:
    """One controller over several episodes (see the module docstring for the metrics).

    Worst and median are over episodes; ``finished`` is the fraction of episodes that
    finished and ``t_finish_median`` the median over those; ``stuck_episodes`` counts the
    episodes with t_stuck > 0; the intervention rate, the QP
    time percentiles and the step rate pool all physics steps of all episodes.
    """

    controller: str
    episodes: int
    collisions: int
    collision_rate: float
    hull_collisions: int
    min_d_worst: float
    min_d_median: float
    min_hull_worst: float
    min_h_worst: float
    min_h_median: float
    pos_rmse_median: float
    pos_rmse_worst: float
    heading_rmse_median: float
    finished: float
    t_finish_median: float
    thrust_impulse_median: float
    t_stuck_median: float
    t_stuck_worst: float
    stuck_episodes: int
    intervention_rate: float
    fallbacks: int
    infeasible: int
    qp_time_median: float
    qp_time_p99: float
    steps_per_s: float

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def summarize(
    controller: str,
    episodes: Sequence[EpisodeMetrics],
    solve_times: Sequence[np.ndarray] = (),
) -> SuiteSummary:
    """Aggregate ``episodes`` of one controller; ``solve_times`` are the episodes' per-step
    QP times (pooled for the percentiles)."""
    if not episodes:
        raise ValueError(f"no episodes to summarise for {controller!r}")

    def col(name: str) -> np.ndarray:
        return np.array([getattr(m, name) for m in episodes], dtype=float)

    fin = col("t_finish")
    fin = fin[np.isfinite(fin)]
    st = np.concatenate([np.asarray(x, dtype=float) for x in solve_times]) if solve_times else None
    if st is None or st.size == 0:
        st = np.zeros(0)
    steps = int(col("physics_steps").sum())
    wall = float(col("wall_time").sum())
    n_coll = int(sum(m.collision for m in episodes))
    shield_steps = int(col("shield_steps").sum())
    return SuiteSummary(
        controller=controller,
        episodes=len(episodes),
        collisions=n_coll,
        collision_rate=n_coll / len(episodes),
        hull_collisions=int(sum(m.hull_collision for m in episodes)),
        min_d_worst=float(col("min_d").min()),
        min_d_median=float(np.median(col("min_d"))),
        min_hull_worst=float(col("min_hull").min()),
        min_h_worst=float(col("min_h").min()),
        min_h_median=float(np.median(col("min_h"))),
        pos_rmse_median=float(np.median(col("pos_rmse"))),
        pos_rmse_worst=float(col("pos_rmse").max()),
        heading_rmse_median=float(np.median(col("heading_rmse"))),
        finished=fin.size / len(episodes),
        t_finish_median=float(np.median(fin)) if fin.size else math.nan,
        thrust_impulse_median=float(np.median(col("thrust_impulse"))),
        t_stuck_median=float(np.median(col("t_stuck"))),
        t_stuck_worst=float(col("t_stuck").max()),
        stuck_episodes=int((col("t_stuck") > 0.0).sum()),
        intervention_rate=(
            float(col("interventions").sum()) / shield_steps if shield_steps else math.nan
        ),
        fallbacks=int(col("fallbacks").sum()),
        infeasible=int(col("infeasible").sum()),
        qp_time_median=_percentile(st, 50.0),
        qp_time_p99=_percentile(st, 99.0),
        steps_per_s=steps / wall if wall > 0 else math.nan,
    )
