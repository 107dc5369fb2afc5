"""The named records the env's compiled step reads, and the one object that carries them.

The compiled kernels of the env take records, not packed vectors:

- :class:`Plant`: the vessel's M, M^-1, D_l (3, 3) and the damping coefficients d (11,) of
  eq. (13)-(14), and the thruster array ``thr`` (:meth:`asv_gym.params.ThrusterParams.array`);
- :class:`Reference`: the path spline (breaks, coef) and the speed profile (U_r, zeta,
  omega_n) of (37)-(38);
- :class:`EnvConfig`: the current V_c, the sample time, the episode's limits, the obstacles
  and the reward weights;
- :class:`EnvBuffers`: the mutable arrays the step writes (state, reference rows, force,
  distances, observation and the scalar results ``aux``, indexed by :data:`THETA_P`,
  :data:`REWARD`, :data:`D_MIN`, :data:`CROSS`, :data:`HULL_MIN`, :data:`COLLIDED`).

:class:`EnvCore` holds the four; it crosses the Python-numba boundary as one argument (a
numba structref: one pointer to unbox, where the same fields as separate arguments cost about
60 % more per call, and NamedTuples at the boundary twice as much). The records inside are
NamedTuples, free to pass between kernels. :func:`new_core` builds one (compiled and
cached, so a new process does not recompile the structref's constructor).

:class:`PlantCore` holds a Plant and a Reference alone, for Python loops that step the plant
without an env (:func:`asv_gym.state.step_plant_core`); :func:`new_plant_core` builds one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.experimental import structref

from asv_gym.reward import RewardTerms

__all__ = [
    "AUX_SIZE",
    "COLLIDED",
    "CROSS",
    "D_MIN",
    "HULL_MIN",
    "REWARD",
    "THETA_P",
    "EnvBuffers",
    "EnvConfig",
    "EnvCore",
    "Plant",
    "PlantCore",
    "Reference",
    "new_core",
    "new_plant_core",
]

#: indices of EnvBuffers.aux: theta_p (m), reward, d_min (m), cross-track distance (m),
#: the hull's least clearance (m, asv_gym.hull) and the step's collision flag (0/1, by
#: EnvConfig.collision_hull)
THETA_P, REWARD, D_MIN, CROSS, HULL_MIN, COLLIDED = 0, 1, 2, 3, 4, 5
AUX_SIZE = 6


class Plant(NamedTuple):
    """The plant of eq. (13)-(16): vessel matrices and the thruster array (SI units)."""

    M: np.ndarray  # (3, 3) inertia incl. added mass (kg, kg m, kg m^2)
    M_inv: np.ndarray  # (3, 3) its inverse
    D_l: np.ndarray  # (3, 3) linear damping (kg/s, kg m/s, kg m^2/s)
    d: np.ndarray  # (11,) nonlinear damping coefficients of (14) and the cubic terms
    thr: np.ndarray  # (9,) ThrusterParams.array(): l_x (m), l_y (m), limits (N, N/s, rad/s)


class Reference(NamedTuple):
    """The manoeuvring reference (37)-(38): path spline and speed profile."""

    breaks: np.ndarray  # (K,) spline breaks, theta (m)
    coef: np.ndarray  # (4, 2, K - 1) cubic coefficients
    spd: np.ndarray  # (3,) SpeedProfile.array(): U_r (m/s), zeta (1), omega_n (rad/s)


class EnvConfig(NamedTuple):
    """What one episode's steps read and never write."""

    V_c: np.ndarray  # (2,) current in NED (m/s)
    dt: float  # s, physics sample
    U_r: float  # m/s, reference speed of the progress reward
    max_cross_track: float  # m, termination distance from the path
    terminate_on_collision: bool
    path_length: float  # m, theta at the last waypoint
    obstacles: np.ndarray  # (n, 3) x_N (m), y_E (m), radius (m)
    weights: RewardTerms  # RewardWeights.terms()
    footprint: np.ndarray  # (2,) asv_gym.hull.Footprint.array(): half length, half beam (m)
    collision_hull: bool  # a collision is a hull clearance < 0 (else a point distance < 0)


class EnvBuffers(NamedTuple):
    """The arrays one step writes in place (the env's public ``s``, ``eta_d``, ``tau``)."""

    s: np.ndarray  # (13,) state, layout in asv_gym.state
    eta_d: np.ndarray  # (3, 3) rows eta_d, eta_d_dot, eta_d_ddot
    tau: np.ndarray  # (3,) force of the last sample (N, N, N m)
    aux: np.ndarray  # (AUX_SIZE,) scalar results, see THETA_P ...
    dist: np.ndarray  # (n,) d_j of eq. (57) (m)
    obs: np.ndarray  # float32 observation


@structref.register
class EnvCoreType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class EnvCore(structref.StructRefProxy):
    """plant, ref, cfg, buf: the records of one env episode (see the module docstring)."""


structref.define_proxy(EnvCore, EnvCoreType, ["plant", "ref", "cfg", "buf"])


@njit(cache=True)
def _new_core(plant, ref, cfg, buf):
    return EnvCore(plant, ref, cfg, buf)


def new_core(plant: Plant, ref: Reference, cfg: EnvConfig, buf: EnvBuffers) -> EnvCore:
    """The EnvCore of these records (the arrays are shared, not copied)."""
    return _new_core(plant, ref, cfg, buf)


@structref.register
class PlantCoreType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class PlantCore(structref.StructRefProxy):
    """plant, ref: the records of the physics step alone (see the module docstring)."""


structref.define_proxy(PlantCore, PlantCoreType, ["plant", "ref"])


@njit(cache=True)
def _new_plant_core(plant, ref):
    return PlantCore(plant, ref)


def new_plant_core(plant: Plant, ref: Reference) -> PlantCore:
    """The PlantCore of these records (the arrays are shared, not copied)."""
    return _new_plant_core(plant, ref)
