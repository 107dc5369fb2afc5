"""Residual learning on the unified CLF-CBF-QP: the agent offsets the QP's reference.

:class:`QPResidual` sits directly inside the :class:`~asv_gym.wrappers.ActionRepeat` of the
training stack (below it, the stack of :func:`train.decision.make_safety_env`: SafetyInfo,
the shield, the env). Every physics step (0.01 s) it runs the paper's unified robust
CLF-CBF-QP (61) (:class:`baselines.clf_cbf_qp.CLFCBFQP`, barrier ``"full+lag"`` by default)
on the plant state and hands the QP's thruster command, as a normalised action, to the layer
below; the shield still filters it. The agent decides every k physics steps (the
ActionRepeat repeats its action) and its action a in [-1, 1]^2 moves the reference point the
QP tracks, in the path frame at p_d:

    p_r = p_d + a_0 L_s t + a_1 L_n n,   t = (cos psi_d, sin psi_d),  n = (-sin psi_d, cos psi_d)

(L_s, L_n = :attr:`QPResidualParams.offset_max`, m; t the path tangent, n to starboard;
psi_d the path reference's heading). The heading and the velocity and acceleration rows of
eta_d are left as they are. With a = 0 the ferry runs exactly the QP of the benchmark row
``clf-cbf-qp/full+lag``; a reference offset keeps the QP's own barrier rows (61d) in every
step, so what the agent adds is where to go (lead or lag along the path, which side and how
far round an obstacle), never a force the QP's barrier has not seen.

Optionally the QP tracks the level detour reference of :class:`asv_gym.detour.Detour`
(``detour``), always, or only after the ferry has been stuck for ``detour_after_stuck`` s
(speed over ground below :data:`benchmarks.metrics.STUCK_SPEED` with the reference more
than :data:`benchmarks.metrics.AHEAD_TOLERANCE` ahead along the path, the benchmark's rule),
until the detour lets go of the obstacle it went round. The agent's offset is then added to
the detoured reference.

With ``offset_tau`` (s) the offset the reference has, o, follows the agent's a L through a
first-order lag, o += (T / offset_tau) (a L - o) every physics step (T = 0.01 s), so an
action that changes at every decision moves the reference smoothly instead of in steps of
up to 10-20 m every 0.1 s, to which the high-gain QP answers with thrust. o starts at 0 in
every episode, so a = 0 is still the base exactly. o is not in the observation.

The QP runs in Python every physics step, so a decision's substeps cannot run in the fused
loop of :mod:`safety_filter.repeat` (which holds one action for the whole decision): they
run through SafetyInfo and the shield substep by substep (the substep protocol of
ActionRepeat), with the same results as the fused loop would give.

With ``deadband`` w each component of a passes a dead zone first (:func:`dead_zone`): |a_i|
<= w gives no offset, beyond it the offset grows from 0 to the full L at |a_i| = 1. Small
outputs of a network, which vary with the observation, are then exactly the base, not a
reference that moves by a few millimetres every decision: the QP answers even those with
thrust (3 mm of white noise on the offset of a = 0, every 0.1 s, raises the thrust impulse of
validation case ``heldout-001`` from 154 to 242 kN s; ``train/README.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from asv_gym.actions import command_to_action
from asv_gym.detour import Detour, DetourParams
from asv_gym.errors import ActionError
from asv_gym.state import SURGE, SWAY, X_N, Y_E
from baselines.clf_cbf_qp import CLFCBFQP
from benchmarks.metrics import is_stuck
from safety_filter.errors import ParameterError
from safety_filter.named import barrier_config
from train.errors import ConfigError, show

__all__ = ["QPResidual", "QPResidualParams", "dead_zone", "offset_reference", "stuck"]


def _positive(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ConfigError(f"{name} must be a finite number > 0, got {show(v)}")
    return float(v)


@dataclass(frozen=True)
class QPResidualParams:
    """Settings of :class:`QPResidual` (lengths in m, times in s)."""

    barrier: str = "full+lag"  # the QP's barrier (safety_filter.named.barrier_config name)
    offset_max: tuple[float, float] = (10.0, 20.0)  # m, (along-track L_s, lateral L_n) at |a| = 1
    detour: DetourParams | None = None  # the QP tracks this detour's reference (None: p_d)
    detour_after_stuck: float | None = None  # s stuck before the detour is used (None: always)
    offset_tau: float | None = None  # s, time constant of the offset's lag (None: no lag)
    deadband: float = 0.0  # (1) |a_i| up to this fraction of the authority gives no offset

    def __post_init__(self) -> None:
        if not isinstance(self.barrier, str):
            raise ConfigError(f"barrier must be a barrier name, got {show(self.barrier)}")
        try:
            barrier_config(self.barrier)
        except ParameterError as exc:
            raise ConfigError(str(exc)) from None
        om = self.offset_max
        if not isinstance(om, (tuple, list)) or len(om) != 2:
            raise ConfigError(f"offset_max must be 2 lengths (m), got {show(om)}")
        object.__setattr__(self, "offset_max", tuple(_positive("offset_max", v) for v in om))
        if self.detour is not None and not isinstance(self.detour, DetourParams):
            raise ConfigError(f"detour must be DetourParams or None, got {show(self.detour)}")
        if self.detour_after_stuck is not None:
            if self.detour is None:
                raise ConfigError("detour_after_stuck needs a detour")
            ds = self.detour_after_stuck
            if isinstance(ds, bool) or not isinstance(ds, (int, float)) or not math.isfinite(ds):
                raise ConfigError(f"detour_after_stuck must be a number >= 0 s, got {show(ds)}")
            if ds < 0.0:
                raise ConfigError(f"detour_after_stuck must be >= 0 s, got {show(ds)}")
        if self.offset_tau is not None:
            object.__setattr__(self, "offset_tau", _positive("offset_tau", self.offset_tau))
        db = self.deadband
        if isinstance(db, bool) or not isinstance(db, (int, float)) or not 0.0 <= db < 1.0:
            raise ConfigError(f"deadband must be a number in [0, 1), got {show(db)}")
        object.__setattr__(self, "deadband", float(db))


def dead_zone(a: float, width: float) -> float:
    """a in [-1, 1] through a dead zone of half-width ``width`` in [0, 1), rescaled so that
    +-1 stays +-1: sign(a) max(|a| - width, 0) / (1 - width); the identity for width 0."""
    if width == 0.0:
        return a
    m = abs(a) - width
    return 0.0 if m <= 0.0 else math.copysign(m / (1.0 - width), a)


def offset_reference(eta_d: np.ndarray, along: float, lateral: float) -> np.ndarray:
    """eta_d (3, 3) with its position moved ``along`` m along the path tangent at p_d and
    ``lateral`` m to starboard of it (module docstring); the other rows unchanged."""
    out = np.array(eta_d, dtype=float)
    psi_d = out[0, 2]
    c, s = math.cos(psi_d), math.sin(psi_d)
    out[0, 0] += along * c - lateral * s
    out[0, 1] += along * s + lateral * c
    return out


def stuck(s: np.ndarray, eta_d: np.ndarray) -> bool:
    """The benchmark's stuck rule at one sample (:func:`benchmarks.metrics.stuck_mask`): speed
    over ground below STUCK_SPEED and the reference more than AHEAD_TOLERANCE ahead of the
    ferry along the path tangent at p_d."""
    lead_n, lead_e = eta_d[0, 0] - s[X_N], eta_d[0, 1] - s[Y_E]
    return bool(is_stuck(s[SURGE], s[SWAY], lead_n, lead_e, eta_d[0, 2]))


class QPResidual(gym.Wrapper):
    """The QP with the agent's reference offset (module docstring), one physics step a step.

    ``env`` is the stack below the action repeat (its steps are physics steps). The action
    space is [-1, 1]^2 (along-track, lateral); observations, rewards and infos are the env's.
    ``qp`` is the :class:`~baselines.clf_cbf_qp.CLFCBFQP`; ``detour_steps`` counts the
    physics steps of the episode on the detoured reference.
    """

    def __init__(self, env: gym.Env, params: QPResidualParams | None = None) -> None:
        params = QPResidualParams() if params is None else params
        if not isinstance(params, QPResidualParams):
            raise ConfigError(f"params must be QPResidualParams, got {show(params)}")
        super().__init__(env)
        self.params = params
        self._base = env.unwrapped
        robust, cbf = barrier_config(params.barrier)
        self.qp = CLFCBFQP(env, robust=robust, cbf=cbf)
        self._L = tuple(float(v) for v in params.offset_max)  # m
        self._detour = None if params.detour is None else Detour(params.detour)
        self._after = params.detour_after_stuck
        # the offset's lag per physics step: o += (dt / tau) (a L - o); 1: no lag
        tau = params.offset_tau
        self._gain = 1.0 if tau is None else min(1.0, float(self._base.dt) / tau)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._clear()

    def _clear(self) -> None:
        self._stuck_time = 0.0  # s, the present unbroken stretch stuck
        self._on = self._detour is not None and self._after is None
        self.detour_steps = 0
        self.offset = (0.0, 0.0)  # m, (along, lateral): the offset the QP's reference has
        if self._detour is not None:
            self._detour.reset()

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.qp.reset()  # z = 0, the episode's obstacles
        self._clear()
        return obs, info

    def reference(self) -> np.ndarray:
        """The reference (3, 3) the QP tracks before the agent's offset: eta_d, or the
        detour's (one step of the detour and of the stuck trigger)."""
        b = self._base
        eta_d = b.eta_d
        d = self._detour
        if d is None:
            return eta_d
        if not self._on:
            self._stuck_time = self._stuck_time + b.dt if stuck(b.s, eta_d) else 0.0
            if self._stuck_time < self._after:
                return eta_d
            self._on = True
            d.reset()
        eta = d(b.s, eta_d, b.obstacles)
        self.detour_steps += 1
        if self._after is not None and d.active < 0 and d.cut_off < 0:
            self._on, self._stuck_time = False, 0.0  # let go: back to the path reference
        return eta

    def command(self, action: Any) -> np.ndarray:
        """The normalised thruster action (4,) of the QP at the env's present state for the
        agent's ``action`` (one step of the QP's integral states)."""
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (2,) or not (math.isfinite(a[0]) and math.isfinite(a[1])):
            raise ActionError(f"a reference offset action must be 2 finite numbers, got {action!r}")
        db = self.params.deadband
        along = dead_zone(min(max(float(a[0]), -1.0), 1.0), db) * self._L[0]
        lateral = dead_zone(min(max(float(a[1]), -1.0), 1.0), db) * self._L[1]
        k = self._gain
        if k < 1.0:  # the first-order lag towards the agent's offset (offset_tau)
            o_s, o_n = self.offset
            along, lateral = o_s + k * (along - o_s), o_n + k * (lateral - o_n)
        self.offset = (along, lateral)
        eta = self.reference()
        if along != 0.0 or lateral != 0.0:
            eta = offset_reference(eta, along, lateral)
        b = self._base
        cmd = self.qp.command(b.s, eta, float(b.t))
        return command_to_action(cmd[0:2], cmd[2:4], self.qp.thr)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        return self.substep(action, True)

    def substep(
        self, action: Any, last: bool
    ) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """``step`` under ActionRepeat's substep protocol, passed on to the env below."""
        u = self.command(action)
        env = self.env
        sub = getattr(type(env), "substep", None)
        if sub is None:
            return env.step(u)
        return sub(env, u, last)
