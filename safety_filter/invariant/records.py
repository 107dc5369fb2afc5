"""The named records the invariant shield's compiled kernels read, and their carrier.

- :class:`asv_gym.core.Plant` (the env's own record): M, M^-1, D_l, d of (13)-(14) and the
  thruster array, the plant every rollout simulates;
- :class:`Rollout`: what every backup rollout reads and never writes: the plant, the
  obstacles, the far-field table (A-F) with its bins, and the backup's and terminal set's
  settings (:class:`~safety_filter.invariant.params.InvariantParams`, in SI units);
- :class:`Decision`: what a decision adds: the hold, the cover of the current disc, the
  blends, the slide force, the clearance gap delta_gap and the decision period;
- :class:`Scratch`: the two work arrays one rollout writes;
- :class:`InvariantCore` (a numba structref, one pointer across the Python-numba boundary,
  as :class:`asv_gym.core.EnvCore`): the two records and the shield's mutable plan
  (``plan`` int64 (2,): samples the held command has left, samples to the next decision;
  ``held`` (4,); ``order`` (K,), the cover's remembered order). The kernels called every
  sample take it: a NamedTuple of arrays costs several times more to pass from Python than
  its fields as separate arguments, the structref about as much as a few arrays.

:class:`~safety_filter.invariant.filter.InvariantFilter` builds them once, at construction.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.experimental import structref

from asv_gym.core import Plant
from asv_gym.params import ThrusterParams, VesselParams
from safety_filter.invariant.params import InvariantParams

__all__ = [
    "PLAN_HOLD",
    "PLAN_NEXT",
    "R_BIN",
    "V_BIN",
    "Decision",
    "InvariantCore",
    "Rollout",
    "Scratch",
    "new_core",
    "plant_of",
    "rollout_of",
]

#: entries of ``InvariantCore.plan`` (int64 (2,)): samples the held command has left, and
#: samples until the next decision
PLAN_HOLD, PLAN_NEXT = 0, 1

V_BIN = 0.5  # m/s, ground-speed bin width of the far-field table (A-F)
R_BIN = 0.25  # rad/s, yaw-rate bin width of the far-field table


class Rollout(NamedTuple):
    """What every backup rollout reads (docs/invariance.md; SI units)."""

    plant: Plant  # the exact plant of the env (13)-(16)
    obstacles: np.ndarray  # (n, 3) x_N (m), y_E (m), radius (m)
    far: np.ndarray  # (N_V, N_R) far-field closing bound Delta (m); (0, 0): none (A-F)
    v_bin: float  # m/s, ground-speed bin of far
    r_bin: float  # rad/s, yaw-rate bin of far
    dt: float  # s, sample time
    r_hull: float  # m, hull footprint radius R_hull
    n_max: int  # backup samples before a rollout fails (ceil(horizon / dt))
    k_r: float  # N m s/rad, backup yaw damping gain
    yaw_share: float  # cap of |N_d|, fraction of the largest yaw moment
    r_T: float  # rad/s, terminal |r|
    mu_T: float  # terminal force along e_b, fraction of min(mu_max, -mu_min)
    cos_T: float  # cosine of the terminal azimuth error
    v_T: float  # m/s, terminal ground speed away from the obstacle
    far_exit: float  # m, a rollout may end once clearance - Delta >= this (T_far)


class Decision(NamedTuple):
    """What a decision reads besides the rollout's record."""

    n_hold: int  # samples a verified command is held
    covers: np.ndarray  # (K, 2) NED currents (m/s) of the cover
    blends: np.ndarray  # (B,) nominal weights of the blended candidates
    slide_force: float  # N, least force of the tangential candidate
    delta_gap: float  # m, clearance kept for currents between cover points
    decide_every: int  # samples between two decisions (InvariantParams.decide_period)


class Scratch(NamedTuple):
    """The work arrays of one rollout."""

    z: np.ndarray  # (10,) the simulated state
    cmd: np.ndarray  # (4,) the backup's command


def plant_of(vessel: VesselParams, thrusters: ThrusterParams) -> Plant:
    """The plant record of a vessel and its thrusters (contiguous float64 arrays)."""
    M, M_inv, D_l, d = (np.ascontiguousarray(a, dtype=np.float64) for a in vessel.arrays())
    return Plant(M, M_inv, D_l, d, np.ascontiguousarray(thrusters.array(), dtype=np.float64))


def rollout_of(
    plant: Plant,
    obstacles: np.ndarray,
    far: np.ndarray,
    params: InvariantParams,
    r_hull: float,
    dt: float,
) -> Rollout:
    """The rollout record for these settings (r_hull m, dt s)."""
    p = params
    return Rollout(
        plant=plant,
        obstacles=obstacles,
        far=far,
        v_bin=V_BIN,
        r_bin=R_BIN,
        dt=float(dt),
        r_hull=float(r_hull),
        n_max=math.ceil(p.horizon / dt),
        k_r=float(p.k_r),
        yaw_share=float(p.yaw_share),
        r_T=float(p.r_T),
        mu_T=float(p.mu_T),
        cos_T=math.cos(p.angle_T),
        v_T=float(p.v_T),
        far_exit=float(p.far_exit),
    )


@structref.register
class InvariantCoreType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class InvariantCore(structref.StructRefProxy):
    """roll, dec, plan, held, order (see the module docstring)."""


structref.define_proxy(InvariantCore, InvariantCoreType, ["roll", "dec", "plan", "held", "order"])


@njit(cache=True)
def _new_core(roll, dec, plan, held, order):
    return InvariantCore(roll, dec, plan, held, order)


def new_core(
    roll: Rollout, dec: Decision, plan: np.ndarray, held: np.ndarray, order: np.ndarray
) -> InvariantCore:
    """The InvariantCore of these records and arrays (shared, not copied)."""
    return _new_core(roll, dec, plan, held, order)
