"""The force and residual action layers over :class:`asv_gym.vector.ASVFerryVectorEnv`.

:class:`VectorForceActions` and :class:`VectorResidualActions` are Gymnasium vector action
wrappers: each env's action is mapped to a thruster action as the single-env layer
(:class:`asv_gym.allocation.ForceActions`, :class:`asv_gym.residual.ResidualActions`) maps
it above ``ActionRepeat(Shield(env), k)``, once per decision and at the env's state when
``step`` is called; the shield inside the vector env still filters every resulting thruster
command. All envs' actions are mapped in one compiled call over the batch's rows (the states,
references and step counts of :class:`~asv_gym.vector.ASVFerryVectorEnv`), with the single
layer's compiled rules (:func:`asv_gym.allocation.normalised_force_of`,
:func:`asv_gym.residual.residual_force`, :func:`asv_gym.allocation.tau_to_action_into`) and
its parameters (tau_max, the law's gains and period). The residual law's integral states are
a (N, 3) array; env i's row resets whenever its time goes back (every reset, autoresets
included), as the single layer's does. The detour base law (``ResidualActions(...,
detour=...)``) has no vector layer.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from gymnasium.vector import VectorActionWrapper
from gymnasium.vector.utils import batch_space
from numba import njit

from asv_gym.allocation import ForceActions, normalised_force_of, tau_to_action_into
from asv_gym.errors import ActionError, ConfigError
from asv_gym.residual import ResidualActions, TrackingGains, TrackingLaw, residual_force
from asv_gym.state import ALPHA1, ALPHA2

__all__ = [
    "ForceMap",
    "LawRows",
    "VectorForceActions",
    "VectorResidualActions",
    "force_batch",
    "residual_batch",
]


def _vector_base(env: Any) -> Any:
    """The ASVFerryVectorEnv under ``env`` (its ``unwrapped``), else ConfigError."""
    from asv_gym.vector import ASVFerryVectorEnv

    base = getattr(env, "unwrapped", None)
    if not isinstance(base, ASVFerryVectorEnv):
        raise ConfigError(
            f"the vector action layers need an ASVFerryVectorEnv (or a vector wrapper of one), "
            f"got {type(env).__name__}"
        )
    return base


class ForceMap(NamedTuple):
    """The force layer's constants as the compiled batches read them."""

    tau_max: np.ndarray  # (3,) N, N, N m: the force of a normalised action of 1
    B_e_pinv: np.ndarray  # (4, 3) pseudo-inverse of the extended thrust matrix
    thr: np.ndarray  # the thrusters' parameter array (ThrusterParams.array())


class LawRows(NamedTuple):
    """The envs' rows the residual batch reads (states, references, time) and updates (the
    laws' integral states and the time each was last stepped at)."""

    s: np.ndarray  # (N, 13) plant states
    eta_d: np.ndarray  # (N, 3, 3) references
    steps: np.ndarray  # (N,) each env's physics step count
    dt: float  # s, the physics step
    t_last: np.ndarray  # (N,) s, each law's last step time
    z: np.ndarray  # (N, 3) the laws' integral states (m s, m s, rad s)


@njit(cache=True)
def force_batch(a: np.ndarray, fm: ForceMap, s: np.ndarray, out: np.ndarray) -> None:
    """Row i of ``out`` (N, 4): the thruster action of env i's normalised force a[i] (3,) at
    the azimuths of its state s[i] (13,), as :class:`~asv_gym.allocation.ForceActions`."""
    cmd = np.empty(4)
    for i in range(a.shape[0]):
        tau = normalised_force_of((a[i, 0], a[i, 1], a[i, 2]), fm.tau_max)
        tau_to_action_into(tau, (s[i, ALPHA1], s[i, ALPHA2]), fm.B_e_pinv, fm.thr, cmd, out[i])


@njit(cache=True)
def residual_batch(a: np.ndarray, fm: ForceMap, law: Any, rows: LawRows, out: np.ndarray) -> None:
    """Row i of ``out`` (N, 4): the thruster action of env i's normalised residual a[i] (3,)
    on the tracking law ``law`` (:class:`~asv_gym.residual.TrackingRecord`) at its state
    rows.s[i] and reference rows.eta_d[i], as :class:`~asv_gym.residual.ResidualActions`:
    rows.z[i] (the law's integral state) is reset when env i's time steps[i] dt went back
    below rows.t_last[i] (s), then stepped once."""
    cmd = np.empty(4)
    s, z, t_last = rows.s, rows.z, rows.t_last
    for i in range(a.shape[0]):
        t = rows.steps[i] * rows.dt
        if t < t_last[i]:
            z[i, :] = 0.0
        t_last[i] = t
        r = normalised_force_of((a[i, 0], a[i, 1], a[i, 2]), fm.tau_max)
        tau = residual_force(law, z[i], s[i], rows.eta_d[i], r, fm.tau_max)
        tau_to_action_into(tau, (s[i, ALPHA1], s[i, ALPHA2]), fm.B_e_pinv, fm.thr, cmd, out[i])


class VectorForceActions(VectorActionWrapper):
    """Actions (N, 3) as normalised body-frame forces, each env's row mapped as its
    :class:`~asv_gym.allocation.ForceActions` maps it (``tau_max`` N, N, N m as there)."""

    def __init__(self, env: Any, tau_max: tuple[float, float, float] | None = None) -> None:
        super().__init__(env)
        vec = _vector_base(env)
        self._vec = vec
        layer = self._layer(vec, tau_max)
        b0 = vec.base_envs[0]
        for i, b in enumerate(vec.base_envs):
            if not (np.array_equal(b.thruster_params.array(), b0.thruster_params.array())
                    and np.array_equal(b.vessel.M, b0.vessel.M)
                    and np.array_equal(b.vessel.D_l, b0.vessel.D_l)):  # fmt: skip
                raise ConfigError(f"env {i} has other vessel or thruster parameters than env 0")
        self.tau_max: np.ndarray = layer.tau_max
        self._pinv = layer._pinv
        self._thr = np.ascontiguousarray(b0.thruster_params.array())
        self._fm = ForceMap(self.tau_max, self._pinv, self._thr)
        self._out = np.zeros((self.num_envs, 4), dtype=np.float32)
        self.single_action_space = layer.action_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def _layer(self, vec: Any, tau_max: Any) -> ForceActions:
        """The single layer whose rules and parameters every env's row is mapped with."""
        return ForceActions(vec.base_envs[0], tau_max=tau_max)

    def _checked(self, actions: Any) -> np.ndarray:
        """The batch of actions as float64 (N, 3) of finite numbers, else ActionError."""
        n = self.num_envs
        try:
            a = np.asarray(actions, dtype=float)
        except (TypeError, ValueError):
            raise ActionError(
                f"actions must be real numbers of shape ({n}, 3), got {actions!r}"
            ) from None
        if a.shape != (n, 3):
            raise ActionError(f"actions must have shape ({n}, 3), got shape {a.shape}")
        if not np.isfinite(a).all():
            i = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise ActionError(
                f"action of env {i} must be 3 finite values in [-1, 1], got {a[i].tolist()}"
            )
        return a

    def actions(self, actions: Any) -> np.ndarray:
        force_batch(self._checked(actions), self._fm, self._vec.states, self._out)
        return self._out


class VectorResidualActions(VectorForceActions):
    """Actions (N, 3) as normalised residual forces on each env's tracking law, mapped as
    its :class:`~asv_gym.residual.ResidualActions` maps it (``tau_max``, ``gains``, and the
    law's period ``T``, by default the vector env's decision period dt * action_repeat, s).
    ``law`` is the law (its gains and period), ``z`` (N, 3) the envs' integral states."""

    def __init__(
        self,
        env: Any,
        tau_max: tuple[float, float, float] | None = None,
        gains: TrackingGains | None = None,
        T: float | None = None,
    ) -> None:
        self._gains, self._T = gains, T
        super().__init__(env, tau_max=tau_max)
        self.z = np.zeros((self.num_envs, 3))
        self._t_last = np.full(self.num_envs, np.inf)

    def _layer(self, vec: Any, tau_max: Any) -> ForceActions:
        T = vec.dt * vec.action_repeat if self._T is None else self._T
        layer = ResidualActions(vec.base_envs[0], tau_max=tau_max, gains=self._gains, T=T)
        self.law: TrackingLaw = layer.law
        return layer

    def actions(self, actions: Any) -> np.ndarray:
        vec = self._vec
        rows = LawRows(vec.states, vec.references, vec.step_counts, float(vec.dt), self._t_last,
                       self.z)  # fmt: skip
        residual_batch(self._checked(actions), self._fm, self.law.record, rows, self._out)
        return self._out
