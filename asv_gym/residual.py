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
allocation rate limits. The law's arithmetic lives in one place, the compiled scalar kernels
:func:`tracking_force_of`, :func:`law_step` and :func:`residual_force` (on a
:class:`TrackingRecord` of its constants); the functions and classes here, the vector layer
(:mod:`asv_gym.vector_actions`) and ``DPAllocation`` call them.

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
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from numba import njit

from asv_gym.allocation import ForceActions, ForcePolicy
from asv_gym.detour import Detour, DetourParams
from asv_gym.errors import ConfigError
from asv_gym.float_order import col_dot3, row_dot3
from asv_gym.model import wrap_angle
from asv_gym.params import VesselParams
from asv_gym.state import PSI, SURGE, SWAY, X_N, Y_E, YAW_RATE
from asv_gym.wrappers import ActionRepeat

__all__ = [
    "ResidualActions",
    "ResidualPolicy",
    "TrackingGains",
    "TrackingLaw",
    "TrackingRecord",
    "integral_action",
    "law_step",
    "residual_force",
    "tracking_force",
    "tracking_force_of",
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


class TrackingRecord(NamedTuple):
    """The tracking law's constants as the compiled law reads them (SI units)."""

    M: np.ndarray  # (3, 3) inertia incl. added mass (kg, kg m, kg m^2)
    D_l: np.ndarray  # (3, 3) linear damping (kg/s, kg m/s, kg m^2/s)
    K_p: np.ndarray  # (3,) diagonal of K_p (N/m, N/m, N m/rad)
    K_i: np.ndarray  # (3,) diagonal of K_i (N/(m s), N/(m s), N m/(rad s))
    K_d: np.ndarray  # (3,) diagonal of K_d (N s/m, N s/m, N m s/rad)
    tau_i_max: np.ndarray  # (3,) the integral clamp (N, N, N m)
    T: float  # s, the law's sample period


@njit(cache=True, inline="always")
def _error(s: np.ndarray, eta_d: np.ndarray) -> tuple[float, float, float]:
    """y = eta - eta_d (m, m, rad; heading wrapped), the error of eq. (41)."""
    return (
        s[X_N] - eta_d[0, 0], s[Y_E] - eta_d[0, 1], wrap_angle(s[PSI] - eta_d[0, 2])
    )  # fmt: skip


@njit(cache=True, inline="always")
def tracking_force_of(
    s: np.ndarray, eta_d: np.ndarray, M: np.ndarray, D_l: np.ndarray, K_p: np.ndarray,
    K_d: np.ndarray, i_term: tuple[float, float, float],
) -> tuple[float, float, float]:  # fmt: skip
    """tau_0 (N, N, N m) of the module docstring for the plant state ``s`` (13,), the
    reference ``eta_d`` (3, 3) (rows: eta_d, eta_d_dot, eta_d_ddot) and the clamped integral
    action ``i_term`` (NED frame; zeros for the PD law). Scalars only: the one implementation
    of the law's arithmetic, each product summed as numpy sums ``A @ x`` and ``A.T @ x``
    (:mod:`asv_gym.float_order`), so that it equals the law's matrix form bit for bit."""
    psi = s[PSI]
    u, v, r = s[SURGE], s[SWAY], s[YAW_RATE]
    c, sn = math.cos(psi), math.sin(psi)
    y0, y1, y2 = _error(s, eta_d)
    # y_dot = R nu - eta_d_dot, R = [[c, -sn, 0], [sn, c, 0], [0, 0, 1]]
    yd0 = row_dot3(c, -sn, 0.0, u, v, r) - eta_d[1, 0]
    yd1 = row_dot3(sn, c, 0.0, u, v, r) - eta_d[1, 1]
    yd2 = row_dot3(0.0, 0.0, 1.0, u, v, r) - eta_d[1, 2]
    # w = eta_d_ddot - R_dot nu and R^T w
    w0 = eta_d[2, 0] - r * -(sn * u + c * v)
    w1 = eta_d[2, 1] - r * (c * u - sn * v)
    w2 = eta_d[2, 2] - r * 0.0
    q0 = col_dot3(c, sn, 0.0, w0, w1, w2)
    q1 = col_dot3(-sn, c, 0.0, w0, w1, w2)
    q2 = col_dot3(0.0, 0.0, 1.0, w0, w1, w2)
    # C(nu) nu
    c13 = -M[1, 1] * v - M[1, 2] * r
    c23 = M[0, 0] * u
    cn0, cn1, cn2 = -c13 * r, -c23 * r, c13 * u + c23 * v
    # K_p y + i_term + K_d y_dot and R^T of it
    p0 = K_p[0] * y0 + i_term[0] + K_d[0] * yd0
    p1 = K_p[1] * y1 + i_term[1] + K_d[1] * yd1
    p2 = K_p[2] * y2 + i_term[2] + K_d[2] * yd2
    g0 = col_dot3(c, sn, 0.0, p0, p1, p2)
    g1 = col_dot3(-sn, c, 0.0, p0, p1, p2)
    g2 = col_dot3(0.0, 0.0, 1.0, p0, p1, p2)
    t0 = (row_dot3(M[0, 0], M[0, 1], M[0, 2], q0, q1, q2) + cn0
          + row_dot3(D_l[0, 0], D_l[0, 1], D_l[0, 2], u, v, r) - g0)  # fmt: skip
    t1 = (row_dot3(M[1, 0], M[1, 1], M[1, 2], q0, q1, q2) + cn1
          + row_dot3(D_l[1, 0], D_l[1, 1], D_l[1, 2], u, v, r) - g1)  # fmt: skip
    t2 = (row_dot3(M[2, 0], M[2, 1], M[2, 2], q0, q1, q2) + cn2
          + row_dot3(D_l[2, 0], D_l[2, 1], D_l[2, 2], u, v, r) - g2)  # fmt: skip
    return t0, t1, t2


@njit(cache=True, inline="always")
def integral_action(law: TrackingRecord, z: np.ndarray) -> tuple[float, float, float]:
    """clip(K_i z, -tau_i_max, tau_i_max) (N, N, N m): the law's integral action (NED) at
    the integral state z (3,)."""
    K_i, lim = law.K_i, law.tau_i_max
    return (
        min(max(K_i[0] * z[0], -lim[0]), lim[0]),
        min(max(K_i[1] * z[1], -lim[1]), lim[1]),
        min(max(K_i[2] * z[2], -lim[2]), lim[2]),
    )


@njit(cache=True, inline="always")
def law_step(
    law: TrackingRecord, z: np.ndarray, s: np.ndarray, eta_d: np.ndarray
) -> tuple[float, float, float]:
    """tau_0 (N, N, N m) of the PID law at (s, eta_d) with the integral state z (3,) (m s,
    m s, rad s), then one step of z in place: z += T y where |K_i (z + T y)| stays within
    tau_i_max (anti-windup), per axis."""
    K_i, lim = law.K_i, law.tau_i_max
    tau = tracking_force_of(s, eta_d, law.M, law.D_l, law.K_p, law.K_d, integral_action(law, z))
    y = _error(s, eta_d)
    for j in range(3):
        z_new = z[j] + law.T * y[j]
        if abs(K_i[j] * z_new) <= lim[j]:
            z[j] = z_new
    return tau


@njit(cache=True, inline="always")
def residual_force(
    law: TrackingRecord, z: np.ndarray, s: np.ndarray, eta_d: np.ndarray,
    residual: tuple[float, float, float], tau_max: np.ndarray,
) -> tuple[float, float, float]:  # fmt: skip
    """tau = clip(clip(tau_0, -tau_max, tau_max) + residual, -tau_max, tau_max) (N, N, N m)
    of the module docstring, one :func:`law_step` (z in place); ``residual`` = a tau_max."""
    t0, t1, t2 = law_step(law, z, s, eta_d)
    m0, m1, m2 = tau_max[0], tau_max[1], tau_max[2]
    b0 = min(max(t0, -m0), m0)
    b1 = min(max(t1, -m1), m1)
    b2 = min(max(t2, -m2), m2)
    return (
        min(max(b0 + residual[0], -m0), m0),
        min(max(b1 + residual[1], -m1), m1),
        min(max(b2 + residual[2], -m2), m2),
    )


@njit(cache=True)
def _tracking_force(s, eta_d, M, D_l, K_p, K_d, i_term, out):
    out[0], out[1], out[2] = tracking_force_of(
        s, eta_d, M, D_l, K_p, K_d, (i_term[0], i_term[1], i_term[2])
    )


@njit(cache=True)
def _integral_action(law, z, out):
    out[0], out[1], out[2] = integral_action(law, z)


@njit(cache=True)
def _law_step(law, z, s, eta_d, out):
    out[0], out[1], out[2] = law_step(law, z, s, eta_d)


@njit(cache=True)
def _residual_force(law, z, s, eta_d, residual, tau_max, out):
    r = (residual[0], residual[1], residual[2])
    out[0], out[1], out[2] = residual_force(law, z, s, eta_d, r, tau_max)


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
    action ``i_term`` (3,) (NED frame; zeros for the PD law): :func:`tracking_force_of`."""
    out = np.empty(3)
    f = np.asarray
    _tracking_force(f(s, dtype=float), f(eta_d, dtype=float), f(M, dtype=float),
                    f(D_l, dtype=float), f(K_p, dtype=float), f(K_d, dtype=float),
                    f(i_term, dtype=float), out)  # fmt: skip
    return out


class TrackingLaw:
    """The PID tracking law of the module docstring with its integral state ``z`` (m s,
    m s, rad s), sampled with period ``T`` (s); ``record`` is its
    :class:`TrackingRecord` (the compiled :func:`law_step` steps it)."""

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
        M, D_l = (np.ascontiguousarray(x, dtype=float) for x in (self.M, self.D_l))
        self.record = TrackingRecord(M, D_l, self.K_p, self.K_i, self.K_d, self.tau_i_max, self.T)
        self.z = np.zeros(3)

    def reset(self) -> None:
        """z = 0 (a new episode)."""
        self.z[:] = 0.0

    def integral_action(self) -> np.ndarray:
        """clip(K_i z, -tau_i_max, tau_i_max) (N, N, N m): the law's integral action (NED)."""
        out = np.empty(3)
        _integral_action(self.record, self.z, out)
        return out

    def __call__(self, s: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
        """tau_0 (N, N, N m) at (s, eta_d); then one integration step of z
        (:func:`law_step`)."""
        out = np.empty(3)
        _law_step(self.record, self.z, s, eta_d, out)
        return out

    def residual(self, s: np.ndarray, eta_d: np.ndarray, residual: np.ndarray,
                 tau_max: np.ndarray) -> np.ndarray:  # fmt: skip
        """The residual force of the module docstring (:func:`residual_force`): one step."""
        out = np.empty(3)
        _residual_force(self.record, self.z, s, eta_d, residual, tau_max, out)
        return out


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

    def reference(self) -> np.ndarray:
        """The reference (3, 3) the law tracks at the env's present state: its eta_d, or the
        detour's (one step of the detour); resets first when the env's time went back."""
        b = self.base
        t = float(b.t)
        if t < self._t:
            self.reset()
        self._t = t
        eta_d = b.eta_d
        if self.detour is not None:
            # its integral action: the current's force as the law sees it
            push = self.law.integral_action()[0:2]
            eta_d = self.detour(b.s, eta_d, b.obstacles, push)
        return eta_d

    def __call__(self, residual: np.ndarray, tau_max: np.ndarray) -> np.ndarray:
        """tau of the module docstring for the residual force ``residual`` (N, N, N m) at
        the env's present state: one step of the law's integral state (and detour)."""
        return self.law.residual(self.base.s, self.reference(), residual, tau_max)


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
