"""Thrust allocation, and generalised-force actions for learning agents.

The ferry's actions are thruster commands (mu_1, mu_2, alpha_1, alpha_2). A policy that
thinks in body-frame forces tau = (X, Y, N) (N, N, N m) can use the extended-thrust
allocation: with f = (f_1x, f_1y, f_2x, f_2y) the thrusters' force vectors,

    tau = B_e f,   B_e = [[1, 0, 1, 0], [0, 1, 0, 1], [-l_y1, l_x1, -l_y2, l_x2]],

the minimum-norm solution f = B_e^+ tau, then mu_i = |f_i|, alpha_i = atan2(f_iy, f_ix),
reversing the force (mu_i < 0, alpha_i + pi) when that is the shorter azimuth turn from the
thruster's present angle, and the magnitude limits. Rate limits are the thruster model's.
The allocation is one compiled scalar kernel, :func:`allocate_into` (f summed as numpy sums
``B_e^+ @ tau``, :mod:`asv_gym.float_order`); :func:`allocate` and :func:`tau_to_action`
wrap it for arrays.

:class:`ForceActions` wraps an ``ASVFerry-v0`` stack (with or without a shield, which still
filters the resulting thruster commands) so that its action is a normalised tau in [-1, 1]^3;
:class:`asv_gym.residual.ResidualActions` adds that tau to a tracking law's force instead.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from asv_gym.actions import command_to_action_into
from asv_gym.errors import ActionError, ConfigError
from asv_gym.float_order import hypot, row_dot3
from asv_gym.model import wrap_angle
from asv_gym.params import MU_MAX, MU_MIN, ThrusterParams
from asv_gym.state import ALPHA

__all__ = [
    "ForceActions",
    "ForcePolicy",
    "allocate",
    "allocate_into",
    "check_force_action",
    "extended_thrust_matrix",
    "force_limits",
    "normalised_force",
    "normalised_force_of",
    "tau_to_action",
    "tau_to_action_into",
]


def extended_thrust_matrix(thrusters: ThrusterParams) -> np.ndarray:
    """B_e (3x4) of tau = B_e f for the thruster positions (l_x, l_y) (m)."""
    lx, ly = thrusters.l_x, thrusters.l_y
    return np.array(
        [[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0], [-ly[0], lx[0], -ly[1], lx[1]]]
    )  # fmt: skip


def force_limits(thrusters: ThrusterParams) -> np.ndarray:
    """(X_max N, Y_max N, N_max N m): each axis alone at both thrusters' mu_max."""
    lever = abs(thrusters.l_x[0]) + abs(thrusters.l_x[1])
    return np.array([2.0 * thrusters.mu_max, 2.0 * thrusters.mu_max, thrusters.mu_max * lever])


@njit(cache=True, inline="always")
def allocate_into(
    tau: tuple[float, float, float], alpha0: tuple[float, float], B_e_pinv: np.ndarray,
    thr: np.ndarray, cmd: np.ndarray,
) -> None:  # fmt: skip
    """Thruster command (mu1 N, mu2 N, alpha1 rad, alpha2 rad) into cmd (4,) for tau = (X, Y,
    N) (N, N, N m) by f = B_e^+ tau (module docstring), from the present azimuths alpha0 =
    (alpha1, alpha2) (rad), with the magnitude limits of ``thr``
    (:meth:`~asv_gym.params.ThrusterParams.array`); no rate limits. Scalars only: the one
    implementation of the allocation (f summed as numpy's ``B_e_pinv @ tau``,
    :mod:`asv_gym.float_order`)."""
    t0, t1, t2 = tau
    for i in range(2):
        j = 2 * i
        P = B_e_pinv
        fx = row_dot3(P[j, 0], P[j, 1], P[j, 2], t0, t1, t2)
        fy = row_dot3(P[j + 1, 0], P[j + 1, 1], P[j + 1, 2], t0, t1, t2)
        a0 = alpha0[i]
        mag = hypot(fx, fy)
        if mag < 1e-9:
            mu, alpha = 0.0, a0
        else:
            alpha, mu = math.atan2(fy, fx), mag
            if abs(wrap_angle(alpha - a0)) > 0.5 * math.pi:  # reverse: shorter turn
                alpha, mu = wrap_angle(alpha + math.pi), -mag
        cmd[i] = min(max(mu, thr[MU_MIN]), thr[MU_MAX])
        cmd[2 + i] = alpha


@njit(cache=True)
def _allocate(tau: np.ndarray, alpha0: np.ndarray, B_e_pinv: np.ndarray, thr: np.ndarray,
              cmd: np.ndarray) -> None:  # fmt: skip
    allocate_into((tau[0], tau[1], tau[2]), (alpha0[0], alpha0[1]), B_e_pinv, thr, cmd)


def allocate(
    tau: np.ndarray, alpha0: np.ndarray, B_e_pinv: np.ndarray, thrusters: ThrusterParams
) -> np.ndarray:
    """Thruster command (mu1 N, mu2 N, alpha1 rad, alpha2 rad) for tau (3,) by f = B_e^+ tau
    (module docstring), from the present azimuths alpha0 (2,) (rad); no rate limits
    (:func:`allocate_into`)."""
    cmd = np.empty(4)
    _allocate(np.asarray(tau, dtype=float), np.asarray(alpha0, dtype=float),
              B_e_pinv, thrusters.array(), cmd)  # fmt: skip
    return cmd


class ForceActions(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """Actions as normalised body-frame forces: tau = a * tau_max, a in [-1, 1]^3, mapped
    to the thruster action of the wrapped env by :func:`allocate` at the present azimuths.

    ``tau_max`` (N, N, N m) defaults to :func:`force_limits`. The wrapped env's actions stay
    thruster commands, so a shield below this wrapper filters them as always.
    """

    def __init__(self, env: gym.Env, tau_max: tuple[float, float, float] | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, tau_max=tau_max)
        gym.ActionWrapper.__init__(self, env)
        base = env.unwrapped
        self._thrusters: ThrusterParams = base.thruster_params
        limits = force_limits(self._thrusters) if tau_max is None else tau_max
        lim = np.asarray(limits, dtype=float)
        if lim.shape != (3,) or not np.all(np.isfinite(lim)) or np.any(lim <= 0.0):
            raise ConfigError(
                f"tau_max must be 3 finite positive values (N, N, N m), got {limits!r}"
            )
        self.tau_max = lim
        self._pinv = np.linalg.pinv(extended_thrust_matrix(self._thrusters))
        self._base = base
        self.action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)

    def tau(self, action: Any) -> np.ndarray:
        """The body force (N, N, N m) that ``action`` asks for: clip(a, -1, 1) tau_max."""
        return normalised_force(action, self.tau_max)

    def action(self, action: Any) -> np.ndarray:
        return tau_to_action(self.tau(action), self._base.s[ALPHA], self._pinv, self._thrusters)


@njit(cache=True, inline="always")
def normalised_force_of(a: tuple[float, float, float], tau_max: np.ndarray
                        ) -> tuple[float, float, float]:  # fmt: skip
    """tau = clip(a, -1, 1) tau_max (N, N, N m) for the normalised force action a."""
    return (
        min(max(a[0], -1.0), 1.0) * tau_max[0],
        min(max(a[1], -1.0), 1.0) * tau_max[1],
        min(max(a[2], -1.0), 1.0) * tau_max[2],
    )


@njit(cache=True)
def _normalised_force(a: np.ndarray, tau_max: np.ndarray, out: np.ndarray) -> None:
    out[0], out[1], out[2] = normalised_force_of((a[0], a[1], a[2]), tau_max)


def check_force_action(action: Any) -> np.ndarray:
    """The normalised force action as a float64 (3,) array, else ActionError."""
    a = np.asarray(action, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ActionError(f"action must be 3 finite values in [-1, 1], got {action!r}")
    return a


def normalised_force(action: Any, tau_max: np.ndarray) -> np.ndarray:
    """tau = clip(a, -1, 1) tau_max (N, N, N m) for the normalised force action a (3,)
    (:func:`normalised_force_of`)."""
    out = np.empty(3)
    _normalised_force(check_force_action(action), np.asarray(tau_max, dtype=float), out)
    return out


@njit(cache=True, inline="always")
def tau_to_action_into(
    tau: tuple[float, float, float], alpha0: tuple[float, float], B_e_pinv: np.ndarray,
    thr: np.ndarray, cmd: np.ndarray, out: np.ndarray,
) -> None:  # fmt: skip
    """The normalised thruster action (4,) that :func:`allocate_into` gives for the body force
    tau (N, N, N m) at the azimuths alpha0 (rad), rounded to float32, into ``out`` (the
    command into ``cmd``)."""
    allocate_into(tau, alpha0, B_e_pinv, thr, cmd)
    command_to_action_into(cmd, thr, out)
    for j in range(4):
        out[j] = np.float32(out[j])


@njit(cache=True)
def _tau_to_action(tau: np.ndarray, alpha0: np.ndarray, B_e_pinv: np.ndarray, thr: np.ndarray,
                   out: np.ndarray) -> None:  # fmt: skip
    tau_to_action_into((tau[0], tau[1], tau[2]), (alpha0[0], alpha0[1]), B_e_pinv, thr,
                       np.empty(4), out)  # fmt: skip


def tau_to_action(
    tau: np.ndarray, alpha0: np.ndarray, B_e_pinv: np.ndarray, thrusters: ThrusterParams
) -> np.ndarray:
    """The normalised thruster action (4,) float32 that :func:`allocate` gives for the body
    force tau (N, N, N m) at the present azimuths alpha0 (rad) (:func:`tau_to_action_into`)."""
    out = np.empty(4, dtype=np.float32)
    _tau_to_action(np.asarray(tau, dtype=float), np.asarray(alpha0, dtype=float), B_e_pinv,
                   thrusters.array(), out)  # fmt: skip
    return out


class ForcePolicy:
    """A force-action policy seen as a thruster-action policy (SB3's ``predict`` seam): the
    wrapped policy's action is mapped by :func:`tau_to_action` at the azimuths of
    ``env.unwrapped`` when ``predict`` is called, i.e. once per decision, exactly as
    :class:`ForceActions` does above a decision-rate wrapper."""

    def __init__(
        self, policy: Any, env: gym.Env, tau_max: tuple[float, float, float] | None = None
    ) -> None:
        self.policy = policy
        self._base = env.unwrapped
        th = self._base.thruster_params
        self._thrusters = th
        self.tau_max = force_limits(th) if tau_max is None else np.asarray(tau_max, dtype=float)
        self._pinv = np.linalg.pinv(extended_thrust_matrix(th))

    def tau(self, action: Any) -> np.ndarray:
        """The body force (N, N, N m) that the wrapped policy's ``action`` asks for."""
        return normalised_force(action, self.tau_max)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:  # fmt: skip
        a, state = self.policy.predict(observation, state, episode_start, deterministic)
        out = tau_to_action(self.tau(a), self._base.s[ALPHA], self._pinv, self._thrusters)
        return (out[None, :] if np.ndim(a) == 2 else out), state
