"""The paper's robust CLF-CBF-QP controller (61), and its non-robust variant (phi_i = 0).

Each sample: Delta_u from :class:`safety_filter.unified_qp.UnifiedQP` at u0 = the actual
thruster state (equal to the previous command while commands respect the rates), the
command u = u0 + Delta_u (azimuths wrapped), then the integral states z_i (43) advance by
T y_i (forward Euler). As in the paper there is no anti-windup by default;
``CLFParams(integrate_below=(e_p, e_psi))`` enables conditional integration. The command
and the integration are one compiled function, :func:`advance_command` (of an
:class:`IntegralLaw`), which the Python sample and the compiled closed loop
(:mod:`baselines.closed_loop`) both call.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.state import ALPHA, MU1, MU2
from baselines.plant_policy import PlantPolicy
from safety_filter.params import CBFParams, CLFParams, QPWeights, RobustParams
from safety_filter.robust import RobustTerm
from safety_filter.solvers import DEFAULT_SOLVER, QPBackend
from safety_filter.unified_qp import UnifiedQP

__all__ = ["CLFCBFQP", "IntegralLaw", "NonRobustCLFCBFQP", "advance_command"]

_TWO_PI = 2.0 * math.pi


class IntegralLaw(NamedTuple):
    """The integral states' update (43) of one sample: the period and the conditional
    integration (``CLFParams.integrate_below``; off: always integrate)."""

    T: float  # control period (s)
    conditional: bool  # integrate only while the errors are below e_p and e_psi
    e_p: float  # |(y_1, y_2)| bound of the position integral (m)
    e_psi: float  # |y_3| bound of the heading integral (rad)


@njit(cache=True)
def advance_command(
    law: IntegralLaw, s: np.ndarray, du: np.ndarray, y: np.ndarray, z: np.ndarray,
    cmd: np.ndarray,
) -> None:  # fmt: skip
    """The command u = u0 + Delta_u of the sample into ``cmd`` (4,) (mu1 N, mu2 N, alpha1
    rad, alpha2 rad; u0 the thruster state of s, the azimuths wrapped to (-pi, pi]), then the
    integral states z (3,) advanced in place by T y (z_dot = y, (43); forward Euler), y the
    sample's configuration error (41) (m, m, rad)."""
    cmd[0] = s[MU1] + du[0]
    cmd[1] = s[MU2] + du[1]
    for i in range(2):
        a = s[ALPHA.start + i] + du[2 + i]
        cmd[2 + i] = a - _TWO_PI * math.ceil((a - math.pi) / _TWO_PI)
    if not law.conditional or math.hypot(y[0], y[1]) <= law.e_p:
        z[0] += law.T * y[0]  # z_dot = y (43)
        z[1] += law.T * y[1]
    if not law.conditional or abs(y[2]) <= law.e_psi:
        z[2] += law.T * y[2]


class CLFCBFQP(PlantPolicy):
    """The unified robust CLF-CBF-QP (61a)-(61f) as a policy (see :class:`PlantPolicy`).

    ``robust``: "paper" (the P estimates of (27), default), "none", a
    :class:`~safety_filter.params.RobustParams` or a strategy object.
    """

    use_barrier = True

    def __init__(
        self,
        env: object | None = None,
        *,
        vessel: VesselParams | None = None,
        thrusters: ThrusterParams | None = None,
        obstacles: object = None,
        T: float | None = None,
        clf: CLFParams | None = None,
        cbf: CBFParams | None = None,
        robust: RobustParams | RobustTerm | str = "paper",
        weights: QPWeights | None = None,
        solver: str | QPBackend = DEFAULT_SOLVER,
    ) -> None:
        super().__init__(env, vessel=vessel, thrusters=thrusters, obstacles=obstacles, T=T)
        self.qp = UnifiedQP(
            self.vessel, self.thrusters, self.obstacles, T=self.T, clf=clf, cbf=cbf,
            robust=robust, weights=weights, solver=solver, use_barrier=self.use_barrier,
        )  # fmt: skip
        aw = self.qp.clf_params.integrate_below
        self.law = IntegralLaw(float(self.T), aw is not None, *(
            (0.0, 0.0) if aw is None else (float(aw[0]), float(aw[1]))))  # fmt: skip
        self.z = np.zeros(3)  # integral states (z_1 m s, z_1 m s, z_2 rad s) of (43)

    def _reset(self) -> None:
        self.z[:] = 0.0
        self.qp.set_obstacles(self.obstacles)

    def _command(self, s: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
        return self.finish_command(s, self.qp.step(s, eta_d, self.z))

    def finish_command(self, s: np.ndarray, du: np.ndarray) -> np.ndarray:
        """The command (4,) of the sample at s whose QP gave Delta_u ``du``; the integral
        states advanced (:func:`advance_command`)."""
        cmd = np.empty(4)
        advance_command(self.law, s, du, self.qp.y, self.z, cmd)
        return cmd

    @property
    def counters(self) -> dict[str, int]:
        """Samples, fallbacks, infeasible samples and solver failures so far."""
        q = self.qp
        return {"steps": q.n_steps, "fallback": q.n_fallback, "infeasible": q.n_infeasible,
                "failed": q.n_failed}  # fmt: skip


class NonRobustCLFCBFQP(CLFCBFQP):
    """The same controller without the robust term (phi_i = 0 in (61d))."""

    def __init__(self, env: object | None = None, **kwargs: object) -> None:
        kwargs.setdefault("robust", "none")
        super().__init__(env, **kwargs)
