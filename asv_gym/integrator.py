"""Fixed-step integration of the plant, separate from the model.

One call advances x = (eta, nu) by one sample T with classical RK4 and the thrust held
constant over the sample (zero-order hold), then wraps psi to (-pi, pi]: in place on scalars
(:func:`rk4_sample`, the plant's step) or as a new array (:func:`rk4_step`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from asv_gym.core import Plant
from asv_gym.model import rates, wrap_angle

__all__ = ["rk4_sample", "rk4_step"]


@njit(cache=True, inline="always")
def rk4_sample(z: np.ndarray, tau: tuple, V_c: tuple, dt: float, plant: Plant) -> None:
    """Advance (eta, nu) = z[0:6] in place by one sample dt (s) with classical RK4 of eq.
    (13) (:func:`asv_gym.model.rates`) under the force tau = (X, Y, N) held and the current
    V_c = (V_N, V_E) (m/s); psi wrapped to (-pi, pi]. Scalars only (no temporaries)."""
    x0, x1, x2, x3, x4, x5 = z[0], z[1], z[2], z[3], z[4], z[5]
    h = 0.5 * dt
    a = rates(x2, (x3, x4, x5), tau, V_c, plant)  # the stages k1 ... k4
    b = rates(x2 + h * a.psi_dot, (x3 + h * a.u_dot, x4 + h * a.v_dot, x5 + h * a.r_dot),
              tau, V_c, plant)  # fmt: skip
    c = rates(x2 + h * b.psi_dot, (x3 + h * b.u_dot, x4 + h * b.v_dot, x5 + h * b.r_dot),
              tau, V_c, plant)  # fmt: skip
    g = rates(x2 + dt * c.psi_dot, (x3 + dt * c.u_dot, x4 + dt * c.v_dot, x5 + dt * c.r_dot),
              tau, V_c, plant)  # fmt: skip
    w = dt / 6.0
    z[0] = x0 + w * (a.x_dot + 2.0 * b.x_dot + 2.0 * c.x_dot + g.x_dot)
    z[1] = x1 + w * (a.y_dot + 2.0 * b.y_dot + 2.0 * c.y_dot + g.y_dot)
    z[2] = wrap_angle(x2 + w * (a.psi_dot + 2.0 * b.psi_dot + 2.0 * c.psi_dot + g.psi_dot))
    z[3] = x3 + w * (a.u_dot + 2.0 * b.u_dot + 2.0 * c.u_dot + g.u_dot)
    z[4] = x4 + w * (a.v_dot + 2.0 * b.v_dot + 2.0 * c.v_dot + g.v_dot)
    z[5] = x5 + w * (a.r_dot + 2.0 * b.r_dot + 2.0 * c.r_dot + g.r_dot)


@njit(cache=True)
def rk4_step(
    x: np.ndarray,
    tau: np.ndarray,
    V_c: np.ndarray,
    dt: float,
    M: np.ndarray,
    M_inv: np.ndarray,
    D_l: np.ndarray,
    d: np.ndarray,
) -> np.ndarray:
    """x(t + dt) from x(t) = (eta, nu) by RK4 of eq. (13) under constant tau (returns a new
    array; :func:`rk4_sample`)."""
    out = x.copy()
    rk4_sample(out, (tau[0], tau[1], tau[2]), (V_c[0], V_c[1]), dt, Plant(M, M_inv, D_l, d, d))
    return out
