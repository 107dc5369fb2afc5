"""The mapping between the env's normalised actions and thruster commands.

An action a in [-1, 1]^4 is (a_mu1, a_mu2, a_alpha1, a_alpha2). Force commands map
piecewise-linearly so that a = 0 is zero thrust: mu = a mu_max for a >= 0 and
mu = -a mu_min for a < 0 (N). Azimuth commands map linearly: alpha = pi a (rad).
Finite out-of-range actions are clipped to [-1, 1]; non-finite, non-real (strings, bools,
complex numbers) or wrongly shaped actions raise :class:`~asv_gym.errors.ActionError`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from asv_gym.errors import ActionError
from asv_gym.model import wrap_angle
from asv_gym.params import MU_MAX, MU_MIN
from asv_gym.validate import real_array

__all__ = [
    "action_to_command",
    "action_to_command_into",
    "check_action",
    "command_to_action",
    "command_to_action_into",
]


def check_action(action: object) -> np.ndarray:
    """The action as a float64 (4,) array, clipped to [-1, 1]; raises on bad input.

    Only real numbers are actions: strings, bools and complex numbers raise
    :class:`~asv_gym.errors.ActionError` (NumPy would convert them).
    """
    a = real_array(action)
    if a is None:
        raise ActionError(
            f"action must be a real (int or float) array of shape (4,), got {action!r}"
        )
    if a.shape != (4,):
        raise ActionError(f"action must have shape (4,), got shape {a.shape}: {action!r}")
    if not np.isfinite(a).all():
        raise ActionError(f"action must be finite with shape (4,), got {a.tolist()}")
    return np.clip(a, -1.0, 1.0)


@njit(cache=True)
def action_to_command_into(a: np.ndarray, thr: np.ndarray, cmd: np.ndarray) -> None:
    """:func:`action_to_command` written into cmd (4,) = (mu1, mu2, alpha1, alpha2)."""
    for i in range(2):
        cmd[i] = a[i] * thr[MU_MAX] if a[i] >= 0.0 else -a[i] * thr[MU_MIN]
        cmd[2 + i] = math.pi * a[2 + i]


@njit(cache=True)
def _thruster_action(mu: float, alpha: float, thr: np.ndarray) -> tuple[float, float]:
    """One thruster's (force, azimuth) action of the command (mu (N), alpha (rad)): mu
    clipped to the force limits and scaled by the limit of its sign, alpha wrapped to
    (-pi, pi] over pi (the one rule of :func:`command_to_action` and its ``_into`` twin)."""
    m = min(max(mu, thr[MU_MIN]), thr[MU_MAX])
    return (m / thr[MU_MAX] if m >= 0.0 else -m / thr[MU_MIN]), wrap_angle(alpha) / math.pi


@njit(cache=True)
def command_to_action_into(cmd: np.ndarray, thr: np.ndarray, a: np.ndarray) -> None:
    """:func:`command_to_action` of cmd (4,) = (mu1, mu2, alpha1, alpha2) written into a."""
    for i in range(2):
        a[i], a[2 + i] = _thruster_action(cmd[i], cmd[2 + i], thr)


@njit(cache=True)
def action_to_command(a: np.ndarray, thr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mu_cmd (N), alpha_cmd (rad)) from an action already in [-1, 1]^4."""
    mu = np.empty(2)
    alpha = np.empty(2)
    for i in range(2):
        mu[i] = a[i] * thr[MU_MAX] if a[i] >= 0.0 else -a[i] * thr[MU_MIN]
        alpha[i] = math.pi * a[2 + i]
    return mu, alpha


@njit(cache=True)
def command_to_action(mu: np.ndarray, alpha: np.ndarray, thr: np.ndarray) -> np.ndarray:
    """Inverse of :func:`action_to_command` (alpha wrapped to (-pi, pi], mu clipped)."""
    a = np.empty(4)
    for i in range(2):
        a[i], a[2 + i] = _thruster_action(mu[i], alpha[i], thr)
    return a
