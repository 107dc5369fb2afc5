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
limits), plant RK4 with the produced tau held (:func:`advance_plant`, on scalars, no
temporaries), then the reference (37)-(38). A Python loop
that steps the plant without an env calls :func:`step_plant_core` on a
:class:`asv_gym.core.PlantCore` built once (one pointer to unbox; the Plant and Reference
NamedTuples cost more at the Python-numba boundary than the step itself).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.core import Plant, PlantCore, Reference
from asv_gym.integrator import rk4_sample
from asv_gym.model import thrust_forces
from asv_gym.path import reference_into, reference_step_into
from asv_gym.thrusters import thruster_step_into

__all__ = [
    "ALPHA", "ALPHA1", "ALPHA2", "ETA", "ETA_NU", "MU", "MU1", "MU2", "NU", "PLANT", "POS",
    "PSI", "REF", "STATE_SIZE", "SURGE", "SWAY", "THETA", "U_D", "U_D_DOT", "X_N", "YAW_RATE",
    "Y_E", "PlantState", "advance_plant", "step_plant", "step_plant_core",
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


@njit(cache=True, inline="always")
def advance_plant(
    s: np.ndarray, cmd: np.ndarray, V_c: np.ndarray, dt: float, plant: Plant
) -> tuple[float, float, float]:
    """Advance the plant part s[PLANT] = (eta, nu, mu, alpha) in place by one sample dt (s)
    under cmd = (mu1, mu2, alpha1, alpha2) and the current V_c (2,) (m/s, NED): thrusters
    (rate and magnitude limits), the produced force (15) with the deadband, held over the
    sample, then RK4 of (13). Returns that force tau = (X, Y, N) (N, N, N m). Scalars only:
    the one plant step of the env, the vector env and the shields' rollouts."""
    thr = plant.thr
    mu, alpha = s[MU], s[ALPHA]
    thruster_step_into(mu, alpha, cmd, thr, dt)
    t = thrust_forces(thr, mu, alpha)  # (15)
    rk4_sample(s, t, (V_c[0], V_c[1]), dt, plant)  # (13) on eta, nu
    return t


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
    tau[0], tau[1], tau[2] = advance_plant(s, cmd, V_c, dt, plant)
    r = s[REF]
    reference_step_into(ref.breaks, ref.coef, r, ref.spd, dt)  # (37)-(38)
    reference_into(ref.breaks, ref.coef, r, eta_d)  # (36), (39), (40)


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
