"""Real-world degradations the falsifier can run a shield under (measured, not guaranteed).

Each is outside the shields' assumptions (the exact plant, the exact state, a constant
current |V_c| <= U_c_hat); :func:`degraded_env` and :func:`model_vessel` build the pieces,
:func:`benchmarks.falsify.episode.make_shield` puts them together:

- ``"setB"``: the plant is Set B (:data:`asv_gym.params.PRESETS`), the shield models Set A.
- ``"thrust0.9"``: the thrusters deliver :data:`THRUST_GAIN` x the force the shield models.
  The plant is Set A with M and every damping coefficient divided by the gain
  (:func:`weaker_thrust`): M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r = g tau of (13) is the same
  equation as (M / g) nu_r_dot + (C / g) nu_r + (D / g) nu_r = tau (C is linear in M, D in its
  coefficients, the deadband acts on mu), so this is exactly a g-times weaker thrust.
- ``"noise"``: the state the shield (and the nominal policy) reads is the true state plus
  white Gaussian noise of standard deviations :data:`NOISE_SIGMA` (0.1 m in x and y, 1 deg in
  psi, 0.05 m/s in u and v, 0.01 rad/s in r), drawn afresh every sample from the env's RNG
  (:class:`StateNoise`); the thruster state (mu, alpha) is read exactly. The plant steps from
  the true state.
- ``"rotating"``: the current turns at :data:`CURRENT_RATE` (0.5 deg/s) from its start
  direction (:class:`RotatingCurrent`, :meth:`asv_gym.env.ASVFerryEnv.set_current`).
- ``"over"``: the current speed is :data:`U_C_OVER` = 1.3 m/s, beyond the shields' bound
  U_c_hat = 1.1 m/s (the falsifier's start box takes it, :func:`start_box`).

``"none"`` is the exact setting. Under "setB" and "thrust0.9" the shields are
:class:`ModelShield` / :class:`ModelInvariantShield`: built on the Set A model whatever the
env's vessel.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np

from asv_gym.model import wrap_angle
from asv_gym.params import PRESETS, VesselParams
from asv_gym.state import ETA_NU, PSI
from benchmarks.falsify.errors import FalsifyError
from benchmarks.falsify.space import StartBox
from safety_filter import Shield
from safety_filter.invariant.wrapper import InvariantShield

__all__ = [
    "CURRENT_RATE",
    "DEGRADATIONS",
    "NOISE_SIGMA",
    "THRUST_GAIN",
    "U_C_OVER",
    "ModelInvariantShield",
    "ModelShield",
    "RotatingCurrent",
    "StateNoise",
    "check_degradation",
    "degraded_env",
    "model_vessel",
    "plant_vessel",
    "start_box",
    "weaker_thrust",
]

DEGRADATIONS = ("none", "setB", "thrust0.9", "noise", "rotating", "over")

THRUST_GAIN = 0.9  # true thrust / modelled thrust of "thrust0.9"
#: standard deviations of "noise" on (x m, y m, psi rad, u m/s, v m/s, r rad/s)
NOISE_SIGMA = (0.1, 0.1, math.radians(1.0), 0.05, 0.05, 0.01)
CURRENT_RATE = math.radians(0.5)  # rad/s, turn rate of the "rotating" current
U_C_OVER = 1.3  # m/s, current speed of "over"


def check_degradation(name: object) -> str:
    """``name`` if it is one of :data:`DEGRADATIONS`, else FalsifyError naming them."""
    if name not in DEGRADATIONS:
        raise FalsifyError(f"unknown degradation {name!r}; expected one of {list(DEGRADATIONS)}")
    return str(name)


def weaker_thrust(vessel: VesselParams, gain: float) -> VesselParams:
    """The plant of ``vessel`` whose thrust is ``gain`` x the modelled (see the module doc):
    M and all damping coefficients divided by ``gain`` (0 < gain <= 1)."""
    if not (math.isfinite(gain) and 0.0 < gain <= 1.0):
        raise FalsifyError(f"thrust gain must be in (0, 1], got {gain!r}")
    names = ("m11", "m22", "m23", "m32", "m33", "X_u", "Y_v", "Y_r", "N_v", "N_r", "X_uu",
             "Y_vv", "Y_rv", "Y_vr", "Y_rr", "N_vv", "N_rv", "N_vr", "N_rr", "X_uuu",
             "Y_vvv")  # fmt: skip
    changes: dict[str, Any] = {n: getattr(vessel, n) / gain for n in names}
    return vessel.with_(name=f"{vessel.name}-thrust{gain:g}", **changes)


def model_vessel() -> VesselParams:
    """The vessel every shield models: Set A."""
    return PRESETS["A"]


def plant_vessel(degrade: str) -> VesselParams:
    """The env's (true) vessel under ``degrade``."""
    check_degradation(degrade)
    if degrade == "setB":
        return PRESETS["B"]
    if degrade == "thrust0.9":
        return weaker_thrust(PRESETS["A"], THRUST_GAIN)
    return PRESETS["A"]


def start_box(degrade: str) -> StartBox:
    """The falsifier's start box under ``degrade`` ("over": |V_c| = U_C_OVER exactly)."""
    check_degradation(degrade)
    if degrade == "over":
        return StartBox(U_c_min=U_C_OVER, U_c_max=U_C_OVER)
    return StartBox()


class StateNoise(gym.Wrapper):
    """Between steps, the env's state vector ``s`` holds the true state plus noise (what a
    shield on top reads); every step restores the true state before the plant steps.

    ``sigma``: standard deviations of (x, y, psi, u, v, r) (m, m, rad, m/s, m/s, rad/s),
    drawn from the env's ``np_random`` (seeded by ``reset(seed=...)``). ``info["state"]``
    and the distances are the env's, of the true state; :attr:`true_state` is a copy.
    """

    def __init__(self, env: gym.Env, sigma: tuple[float, ...] = NOISE_SIGMA) -> None:
        super().__init__(env)
        s = np.asarray(sigma, dtype=float)
        if s.shape != (6,) or not (np.isfinite(s).all() and (s >= 0.0).all()):
            raise FalsifyError(f"noise sigma must be 6 finite numbers >= 0, got {sigma!r}")
        self.sigma = s
        self._true = np.zeros(0)

    @property
    def true_state(self) -> np.ndarray:
        return self._true.copy()

    def _perturb(self) -> None:
        s = self.env.unwrapped.s
        self._true = s.copy()
        s[ETA_NU] += self.sigma * self.np_random.standard_normal(6)
        s[PSI] = wrap_angle(float(s[PSI]))

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        out = self.env.reset(**kwargs)
        self._perturb()
        return out

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        self.env.unwrapped.s[:] = self._true
        out = self.env.step(action)
        self._perturb()
        return out


class RotatingCurrent(gym.Wrapper):
    """The current keeps its speed and turns at ``rate`` (rad/s) from the episode's start
    direction: before the step from time t, V_c = U_c (cos, sin)(beta_c + rate t)."""

    def __init__(self, env: gym.Env, rate: float = CURRENT_RATE) -> None:
        super().__init__(env)
        if not math.isfinite(rate):
            raise FalsifyError(f"current turn rate must be finite (rad/s), got {rate!r}")
        self.rate = float(rate)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        base = self.env.unwrapped
        sc = base.scenario
        beta = sc.beta_c + self.rate * base.t
        base.set_current((sc.U_c * math.cos(beta), sc.U_c * math.sin(beta)))
        return self.env.step(action)


def degraded_env(degrade: str) -> gym.Env:
    """``gym.make("ASVFerry-v0")`` with the plant and wrappers of ``degrade`` (no shield)."""
    check_degradation(degrade)
    env = gym.make("ASVFerry-v0", vessel=plant_vessel(degrade))
    if degrade == "noise":
        return StateNoise(env)
    if degrade == "rotating":
        return RotatingCurrent(env)
    return env


def _modelled(base: Any, model: VesselParams) -> SimpleNamespace:
    """What a shield reads of the env to build its model, with the vessel replaced."""
    return SimpleNamespace(vessel=model, thruster_params=base.thruster_params,
                           obstacles=base.obstacles, dt=base.dt)  # fmt: skip


class ModelShield(Shield):
    """:class:`~safety_filter.shield.Shield` whose filter models ``model`` while the env's
    plant is its own vessel (a model mismatch the shield does not know about)."""

    def __init__(self, env: gym.Env, model: VesselParams, **kwargs: Any) -> None:
        self.model_vessel = model
        super().__init__(env, **kwargs)

    def _build(self, base: Any) -> None:
        super()._build(_modelled(base, self.model_vessel))
        self._vessel = base.vessel  # the mismatch is meant: no rebuild at reset


class ModelInvariantShield(InvariantShield):
    """:class:`~safety_filter.invariant.wrapper.InvariantShield` whose filter models
    ``model`` while the env's plant is its own vessel."""

    def __init__(self, env: gym.Env, model: VesselParams, params: Any = None) -> None:
        self.model_vessel = model
        super().__init__(env, params)

    def _model(self) -> SimpleNamespace:
        return _modelled(self.env.unwrapped, self.model_vessel)
