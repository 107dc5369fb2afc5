"""Residual force actions: a learned correction on top of a model-based tracking law.

A learning agent with :class:`ResidualActions` does not command the ferry from scratch; its
normalised force a in [-1, 1]^3 is added to the force of a fixed tracking law,

    tau = clip(clip(tau_0, -tau_max, tau_max) + a tau_max, -tau_max, tau_max)   (N, N, N m)

and tau is allocated to thruster commands by :func:`asv_gym.allocation.allocate` at the
present azimuths, once per agent decision, as :class:`asv_gym.allocation.ForceActions` does.
The law's force is saturated first, so the residual always has full authority: a = -1 or +1
reaches either end of every axis whatever the law asks for (far from the reference the law
asks for many times tau_max). With a = 0 the ferry runs the tracking law alone (residual
reinforcement learning: the agent learns what the law lacks, such as the way round an
obstacle, rather than how to steer). A shield below the wrapper still filters every thruster
command.

The tracking law is Fossen's nonlinear PID law for DP and tracking on the design model (no
current), with y = eta - eta_d (heading wrapped) and y_dot = R nu - eta_d_dot, the errors of
eq. (41):

    tau_0 = M R^T (eta_d_ddot - R_dot nu) + C(nu) nu + D_l nu
            - R^T (K_p y + clip(K_i z, -tau_i_max, tau_i_max) + K_d y_dot),   z_dot = y,

K_p = M_d omega^2, K_d = 2 zeta omega M_d, K_i = K_p omega / 10 (M_d = diag(M)); z
integrates (forward Euler, period T) only while K_i z stays inside its clamp (anti-windup).
:func:`tracking_force` is the law without its state; :class:`TrackingLaw` keeps z.
``baselines.dp_allocation.DPAllocation`` is the same law at the physics rate with its own
allocation rate limits.

With ``detour=True`` the base law tracks the detoured reference of
:class:`asv_gym.detour.Detour` instead of eta_d: when an obstacle blocks the path ahead it
follows a carrot round it (the reference ``baselines.detour.DetourPolicy`` passes on; with
``detour=DetourParams(mode="level")`` the path reference point offset sideways round it), so
that a = 0 already goes round a blocking obstacle instead of stopping in front of it under
the shield; the agent learns what this law lacks. The detour reads the obstacles of the
env's present episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from asv_gym.allocation import ForceActions, ForcePolicy
from asv_gym.detour import Detour, DetourParams
from asv_gym.errors import ConfigError
from asv_gym.model import wrap_angle
from asv_gym.params import VesselParams
from asv_gym.state import ETA, NU, PSI
from asv_gym.wrappers import ActionRepeat

__all__ = [
    "ResidualActions",
    "ResidualPolicy",
    "TrackingGains",
    "TrackingLaw",
    "tracking_force",
]


@dataclass(frozen=True)
class TrackingGains:
    """Bandwidth, damping and integral clamp of the tracking law."""

    omega: float = 0.15  # rad/s, closed-loop natural frequency
    zeta: float = 1.0  # (1), damping ratio
    tau_i_max: tuple[float, float, float] = (300.0, 300.0, 500.0)  # N, N, N m, integral clamp

    def __post_init__(self) -> None:
        for name in ("omega", "zeta"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"tracking gain {name} must be a finite number, got {v!r}")
            if v <= 0.0:
                raise ConfigError(f"tracking gain {name} must be > 0, got {v!r}")
        tim = np.asarray(self.tau_i_max, dtype=float)
        if tim.shape != (3,) or not np.all(np.isfinite(tim)) or np.any(tim < 0.0):
            raise ConfigError(
                f"tau_i_max must be 3 finite values >= 0 (N, N, N m), got {self.tau_i_max!r}"
            )

    def matrices(self, vessel: VesselParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K_p, K_i, K_d) as diagonals (3,) for the vessel's M."""
        Md = np.diag(vessel.M).copy()
        K_p = Md * self.omega**2
        return K_p, K_p * self.omega / 10.0, 2.0 * self.zeta * self.omega * Md


def tracking_force(
    s: np.ndarray,
    eta_d: np.ndarray,
    M: np.ndarray,
    D_l: np.ndarray,
    K_p: np.ndarray,
    K_d: np.ndarray,
    i_term: np.ndarray,
) -> np.ndarray:
    """tau_0 (N, N, N m) of the module docstring for the plant state ``s`` (13,), the
    reference ``eta_d`` (3, 3) (rows: eta_d, eta_d_dot, eta_d_ddot) and the clamped integral
    action ``i_term`` (3,) (NED frame; zeros for the PD law)."""
    psi, nu = s[PSI], s[NU]
    c, sn = math.cos(psi), math.sin(psi)
    R = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    y = s[ETA] - eta_d[0]
    y[2] = wrap_angle(y[2])
    y_dot = R @ nu - eta_d[1]
    r = nu[2]
    R_dot_nu = r * np.array([-(sn * nu[0] + c * nu[1]), c * nu[0] - sn * nu[1], 0.0])
    u, v = nu[0], nu[1]
    c13 = -M[1, 1] * v - M[1, 2] * r
    c23 = M[0, 0] * u
    C_nu = np.array([-c13 * r, -c23 * r, c13 * u + c23 * v])
    return (
        M @ (R.T @ (eta_d[2] - R_dot_nu)) + C_nu + D_l @ nu - R.T @ (K_p * y + i_term + K_d * y_dot)
    )


class TrackingLaw:
    """The PID tracking law of the module docstring with its integral state ``z`` (m s,
    m s, rad s), sampled with period ``T`` (s)."""

    def __init__(self, vessel: VesselParams, gains: TrackingGains | None, T: float) -> None:
        gains = TrackingGains() if gains is None else gains
        if not isinstance(gains, TrackingGains):
            raise ConfigError(f"gains must be a TrackingGains, got {gains!r}")
        if not isinstance(T, (int, float)) or not math.isfinite(T) or T <= 0.0:
            raise ConfigError(f"the tracking law's period T must be > 0 s, got {T!r}")
        self.gains = gains
        self.T = float(T)
        self.M, self.D_l = vessel.M, vessel.D_l
        self.K_p, self.K_i, self.K_d = gains.matrices(vessel)
        self.tau_i_max = np.asarray(gains.tau_i_max, dtype=float)
        self.z = np.zeros(3)

    def reset(self) -> None:
        """z = 0 (a new episode)."""
        self.z[:] = 0.0

    def __call__(self, s: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
        """tau_0 (N, N, N m) at (s, eta_d); then one integration step of z."""
        i_term = np.clip(self.K_i * self.z, -self.tau_i_max, self.tau_i_max)
        tau = tracking_force(s, eta_d, self.M, self.D_l, self.K_p, self.K_d, i_term)
        y = s[ETA] - eta_d[0]
        y[2] = wrap_angle(y[2])
        z_new = self.z + self.T * y
        inside = np.abs(self.K_i * z_new) <= self.tau_i_max
        self.z = np.where(inside, z_new, self.z)
        return tau


def _detour(detour: bool | DetourParams) -> Detour | None:
    """The base law's detour: None (``False``), the default geometry (``True``) or ``detour``
    given as :class:`~asv_gym.detour.DetourParams`."""
    if isinstance(detour, DetourParams):
        return Detour(detour)
    if isinstance(detour, (bool, np.bool_)):
        return Detour() if detour else None
    raise ConfigError(f"detour must be true, false or DetourParams, got {detour!r}")


class _Residual:
    """The law bound to an env's plant, its decision period ``T`` and the time of its last
    call (a reset of the env, time going back, resets z and the detour)."""

    def __init__(
        self, env: gym.Env, gains: TrackingGains | None, T: float, detour: bool | DetourParams
    ) -> None:
        self.base = env.unwrapped
        self.law = TrackingLaw(self.base.vessel, gains, T)
        self.detour = _detour(detour)
        self._t = math.inf

    def reset(self) -> None:
        self.law.reset()
        if self.detour is not None:
            self.detour.reset()
        self._t = math.inf

    def base_force(self, tau_max: np.ndarray) -> np.ndarray:
        """The base law's saturated force clip(tau_0, -tau_max, tau_max) at the env's present
        state (one step of its integral state and detour)."""
        b = self.base
        t = float(b.t)
        if t < self._t:
            self.reset()
        self._t = t
        eta_d = b.eta_d
        if self.detour is not None:
            law = self.law  # its integral action: the current's force as the law sees it
            push = np.clip(law.K_i * law.z, -law.tau_i_max, law.tau_i_max)[0:2]
            eta_d = self.detour(b.s, eta_d, b.obstacles, push)
        return np.clip(self.law(b.s, eta_d), -tau_max, tau_max)

    def __call__(self, residual: np.ndarray, tau_max: np.ndarray) -> np.ndarray:
        return np.clip(self.base_force(tau_max) + residual, -tau_max, tau_max)


def _decision_period(env: gym.Env, T: float | None) -> float:
    """``T``, or the env's dt times the action repeats in its wrapper chain (s)."""
    if T is not None:
        return T
    repeat, e = 1, env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, ActionRepeat):
            repeat *= e.repeat
        e = e.env
    return float(env.unwrapped.dt) * repeat


class ResidualActions(ForceActions):
    """Actions as a normalised residual force on the tracking law (module docstring):
    tau = clip(clip(tau_0, -tau_max, tau_max) + a tau_max, -tau_max, tau_max), a in [-1, 1]^3.

    ``tau_max`` (N, N, N m) defaults to :func:`asv_gym.allocation.force_limits`; ``gains``
    are the tracking law's (:class:`TrackingGains`); ``T`` (s) is its sample period, by
    default the wrapped env's decision period (dt times its action repeat). ``detour``
    (True, or :class:`~asv_gym.detour.DetourParams`) makes the law track the detoured
    reference round a blocking obstacle (module docstring).
    """

    def __init__(
        self,
        env: gym.Env,
        tau_max: tuple[float, float, float] | None = None,
        gains: TrackingGains | None = None,
        T: float | None = None,
        detour: bool | DetourParams = False,
    ) -> None:
        super().__init__(env, tau_max=tau_max)
        gym.utils.RecordConstructorArgs.__init__(
            self, tau_max=tau_max, gains=gains, T=T, detour=detour
        )
        self._residual = _Residual(env, gains, _decision_period(env, T), detour)

    @property
    def law(self) -> TrackingLaw:
        return self._residual.law

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self._residual.reset()
        return super().reset(**kwargs)

    def tau(self, action: Any) -> np.ndarray:
        return self._residual(super().tau(action), self.tau_max)


class ResidualPolicy(ForcePolicy):
    """A residual-action policy seen as a thruster-action policy (SB3's ``predict`` seam),
    mapped as :class:`ResidualActions` maps it, at the state of ``env.unwrapped`` when
    ``predict`` is called; call it once per decision of period ``T`` (s). The law's integral
    state (and ``detour``'s state) resets on ``episode_start`` and when the env's time goes
    back."""

    def __init__(
        self,
        policy: Any,
        env: gym.Env,
        T: float,
        tau_max: tuple[float, float, float] | None = None,
        gains: TrackingGains | None = None,
        detour: bool | DetourParams = False,
    ) -> None:
        super().__init__(policy, env, tau_max=tau_max)
        self._residual = _Residual(env, gains, T, detour)

    @property
    def law(self) -> TrackingLaw:
        return self._residual.law

    def tau(self, action: Any) -> np.ndarray:
        return self._residual(super().tau(action), self.tau_max)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:  # fmt: skip
        if episode_start is not None and bool(np.any(episode_start)):
            self._residual.reset()
        return super().predict(observation, state, episode_start, deterministic)
