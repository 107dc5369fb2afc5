"""The exact plant the backup rollouts step: the env's own plant step.

The shield's check simulates the plant hundreds of samples ahead, so the per-sample cost
matters. :func:`asv_gym.state.advance_plant` is the plant step of the env on scalars, with
no temporaries: thruster step (rate and magnitude limits, azimuth slew), the produced force
with the deadband (15), RK4 of (13) with the force held. A rollout here *is* the plant of
the env, zero-order hold and deadband included (``tests/test_invariant.py`` checks it over
long random runs).

State layout z (10,): x_N, y_E, psi, u, v, r, mu1, mu2, alpha1, alpha2 (the plant part
``asv_gym.state.PLANT`` of the env's state vector).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from asv_gym.core import Plant
from asv_gym.state import advance_plant

__all__ = ["plant_step"]


@njit(cache=True)
def plant_step(z: np.ndarray, cmd: np.ndarray, V_c: np.ndarray, dt: float, plant: Plant) -> None:
    """Advance z (10,) by one sample dt (s) in place under cmd = (mu1, mu2, alpha1, alpha2)
    and the current V_c (2,) (m/s, NED)."""
    advance_plant(z, cmd, V_c, dt, plant)
