"""Fixed-step integration of the plant, separate from the model.

One call advances x = (eta, nu) by one sample T with classical RK4 and the thrust held
constant over the sample (zero-order hold), then wraps psi to (-pi, pi].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from asv_gym.model import plant_derivative, wrap_angle

__all__ = ["rk4_step"]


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
    """x(t + dt) from x(t) by RK4 of eq. (13) under constant tau (returns a new array)."""
    k1 = plant_derivative(x, tau, V_c, M, M_inv, D_l, d)
    k2 = plant_derivative(x + 0.5 * dt * k1, tau, V_c, M, M_inv, D_l, d)
    k3 = plant_derivative(x + 0.5 * dt * k2, tau, V_c, M, M_inv, D_l, d)
    k4 = plant_derivative(x + dt * k3, tau, V_c, M, M_inv, D_l, d)
    out = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    out[2] = wrap_angle(out[2])
    return out
