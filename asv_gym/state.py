"""The simulation state vector and its typed, read-only view.

The environment keeps one float64 vector ``s`` of length :data:`STATE_SIZE`:

===========  =======  ===============================================
slice        name     content (units)
===========  =======  ===============================================
s[0:3]       eta      x_N (m), y_E (m), psi (rad, wrapped)
s[3:6]       nu       u (m/s), v (m/s), r (rad/s), body frame
s[6:8]       mu       actual thruster forces (N)
s[8:10]      alpha    actual azimuth angles (rad, wrapped)
s[10:13]     ref      theta (m), u_d (m/s), u_d_dot (m/s^2)
===========  =======  ===============================================

:func:`step_plant` advances it by one sample T in place: thrusters (rate and magnitude
limits), plant RK4 with the produced tau held, then the reference (37)-(38). A Python loop
that steps the plant without an env calls :func:`step_plant_core` on a
:class:`asv_gym.core.PlantCore` built once (one pointer to unbox; the Plant and Reference
NamedTuples cost more at the Python-numba boundary than the step itself).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.core import Plant, PlantCore, Reference
from asv_gym.integrator import rk4_step
from asv_gym.model import tau_thrusters
from asv_gym.path import reference, reference_step
from asv_gym.thrusters import thruster_step

__all__ = [
    "ALPHA", "ALPHA1", "ALPHA2", "ETA", "ETA_NU", "MU", "MU1", "MU2", "NU", "PLANT", "POS",
    "PSI", "REF", "STATE_SIZE", "SURGE", "SWAY", "THETA", "U_D", "U_D_DOT", "X_N", "YAW_RATE",
    "Y_E", "PlantState", "step_plant", "step_plant_core",
]  # fmt: skip

ETA, NU, MU, ALPHA, REF = slice(0, 3), slice(3, 6), slice(6, 8), slice(8, 10), slice(10, 13)
#: eta and nu together (the rigid-body state of (13)); the plant's part (eta, nu, mu, alpha)
ETA_NU, PLANT = slice(0, 6), slice(0, 10)
#: the position (x_N, y_E) of eta (m)
POS = slice(0, 2)
#: single entries: x_N, y_E (m) and the heading psi (rad) of eta; u, v (m/s) and r (rad/s)
#: of nu; mu_1, mu_2 (N); alpha_1, alpha_2 (rad); theta (m), u_d (m/s), u_d_dot (m/s^2)
X_N, Y_E, PSI, SURGE, SWAY, YAW_RATE = 0, 1, 2, 3, 4, 5
MU1, MU2, ALPHA1, ALPHA2 = 6, 7, 8, 9
THETA, U_D, U_D_DOT = 10, 11, 12
STATE_SIZE = 13


class PlantState(NamedTuple):
    """A snapshot of everything a controller or filter may read (copies, SI units).

    ``eta_d`` is the (3, 3) reference: rows eta_d (36), eta_d_dot (39), eta_d_ddot (40).
    ``tau`` is the generalised force the thrusters produced over the last sample.
    """

    t: float
    eta: np.ndarray
    nu: np.ndarray
    mu: np.ndarray
    alpha: np.ndarray
    theta: float
    u_d: float
    u_d_dot: float
    eta_d: np.ndarray
    tau: np.ndarray

    @classmethod
    def from_vector(cls, t: float, s: np.ndarray, eta_d: np.ndarray, tau: np.ndarray) -> PlantState:
        """The snapshot at time t (s) of the state vector s with the reference rows eta_d
        and the produced force tau (copies)."""
        return cls(
            t, s[ETA].copy(), s[NU].copy(), s[MU].copy(), s[ALPHA].copy(),
            float(s[THETA]), float(s[U_D]), float(s[U_D_DOT]), eta_d.copy(), tau.copy(),
        )  # fmt: skip


@njit(cache=True)
def step_plant(
    plant: Plant,
    ref: Reference,
    V_c: np.ndarray,
    dt: float,
    s: np.ndarray,
    cmd: np.ndarray,
    eta_d: np.ndarray,
    tau: np.ndarray,
) -> None:
    """Advance ``s`` by dt in place under the command cmd = (mu1, mu2, alpha1, alpha2).

    Writes the new reference rows into ``eta_d`` and the produced force into ``tau``.
    """
    thr = plant.thr
    mu, alpha = thruster_step(s[MU], s[ALPHA], cmd[0:2], cmd[2:4], thr, dt)
    s[MU] = mu
    s[ALPHA] = alpha
    tau[:] = tau_thrusters(thr, mu, alpha)
    s[ETA_NU] = rk4_step(s[ETA_NU], tau, V_c, dt, plant.M, plant.M_inv, plant.D_l, plant.d)
    s[REF] = reference_step(ref.breaks, ref.coef, s[REF], ref.spd, dt)
    eta_d[:, :] = reference(ref.breaks, ref.coef, s[REF])


@njit(cache=True)
def step_plant_core(
    core: PlantCore,
    V_c: np.ndarray,
    dt: float,
    s: np.ndarray,
    cmd: np.ndarray,
    eta_d: np.ndarray,
    tau: np.ndarray,
) -> None:
    """:func:`step_plant` on the records of ``core`` (for Python loops without an env)."""
    step_plant(core.plant, core.ref, V_c, dt, s, cmd, eta_d, tau)
