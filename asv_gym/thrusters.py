"""Azimuth thruster actuator dynamics: magnitude and rate limits, azimuth slewing.

The thruster state (mu, alpha) is part of the plant state; each sample it moves towards the
command (mu_cmd, alpha_cmd): mu is clipped to [mu_min, mu_max] and rate-limited to
+-mu_rate; alpha slews the short way round (wrapped difference) at most alpha_rate and is
wrapped to (-pi, pi]. The produced force (deadband) is applied in
:func:`asv_gym.model.tau_thrusters`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from asv_gym.model import wrap_angle
from asv_gym.params import ALPHA_RATE, MU_MAX, MU_MIN, MU_RATE

__all__ = ["thruster_step", "thruster_step_into"]


@njit(cache=True, inline="always")
def _slew(mu: float, alpha: float, mu_cmd: float, alpha_cmd: float, thr: np.ndarray,
          dt: float) -> tuple[float, float]:  # fmt: skip
    """One thruster's new (mu (N), alpha (rad)) after one sample dt (s) towards its command."""
    mu_min, mu_max = thr[MU_MIN], thr[MU_MAX]
    dmu_max, dal_max = thr[MU_RATE] * dt, thr[ALPHA_RATE] * dt
    target = min(max(mu_cmd, mu_min), mu_max)
    step = min(max(target - mu, -dmu_max), dmu_max)
    da = wrap_angle(alpha_cmd - alpha)
    da = min(max(da, -dal_max), dal_max)
    return min(max(mu + step, mu_min), mu_max), wrap_angle(alpha + da)


@njit(cache=True)
def thruster_step(
    mu: np.ndarray,
    alpha: np.ndarray,
    mu_cmd: np.ndarray,
    alpha_cmd: np.ndarray,
    thr: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """New (mu, alpha) after one sample dt towards the command (returns new arrays)."""
    mu_new = np.empty(2)
    alpha_new = np.empty(2)
    for i in range(2):
        mu_new[i], alpha_new[i] = _slew(mu[i], alpha[i], mu_cmd[i], alpha_cmd[i], thr, dt)
    return mu_new, alpha_new


@njit(cache=True, inline="always")
def thruster_step_into(mu: np.ndarray, alpha: np.ndarray, cmd: np.ndarray, thr: np.ndarray,
                       dt: float) -> None:  # fmt: skip
    """Move mu (2,) and alpha (2,) in place one sample dt towards cmd = (mu1, mu2, alpha1,
    alpha2) (the arithmetic of :func:`thruster_step`, no temporaries)."""
    for i in range(2):
        mu[i], alpha[i] = _slew(mu[i], alpha[i], cmd[i], cmd[2 + i], thr, dt)
