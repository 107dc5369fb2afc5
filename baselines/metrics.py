"""Figures of a closed-loop run on a scenario with one or more obstacles (the summary table)."""

from __future__ import annotations

import math

import numpy as np

from asv_gym.params import ThrusterParams
from baselines.rollout import Trajectory, barrier_values

__all__ = ["run_metrics"]


def run_metrics(
    tr: Trajectory, obstacles: np.ndarray, thrusters: ThrusterParams, k: float = 20.0 / 3.0
) -> dict[str, float]:
    """min h, min d (m), time of closest approach (s), collision, RMSE of position (m) and
    heading (deg), both thrusters at a force limit (s, total and within 180-200 s), position
    error before 160 s (max, m) and over 390-420 s (mean, m)."""
    dt = float(tr.t[1] - tr.t[0]) if len(tr.t) > 1 else 0.01
    h_all, d_all = [], []
    for o in np.atleast_2d(obstacles):
        h, d = barrier_values(tr.s, o, k)
        h_all.append(h)
        d_all.append(d)
    h = np.min(h_all, axis=0)
    d = np.min(d_all, axis=0)
    e = np.hypot(tr.s[:, 0] - tr.eta_d[:, 0], tr.s[:, 1] - tr.eta_d[:, 1])
    e_psi = np.remainder(tr.s[:, 2] - tr.eta_d[:, 2] + math.pi, 2 * math.pi) - math.pi
    tol = 1e-6
    mu = tr.s[:, 6:8]
    at_lim = (mu <= thrusters.mu_min + tol) | (mu >= thrusters.mu_max - tol)
    both = at_lim.all(axis=1)
    win = (tr.t >= 180.0) & (tr.t <= 200.0)
    late = tr.t >= 390.0
    return {
        "min_h": float(h.min()),
        "min_d": float(d.min()),
        "t_closest": float(tr.t[int(np.argmin(d))]),
        "collision": bool(d.min() < 0.0),
        "rmse_pos": float(np.sqrt(np.mean(e**2))),
        "rmse_psi_deg": float(np.degrees(np.sqrt(np.mean(e_psi**2)))),
        "sat_s": float(both.sum() * dt),
        "sat_180_200_s": float(both[win].sum() * dt),
        "max_err_before_160": float(e[tr.t < 160.0].max()),
        "mean_err_390_420": float(e[late].mean()) if late.any() else float("nan"),
        "fallback_steps": int(tr.fallback.sum()),
    }
