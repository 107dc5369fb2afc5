"""The paper's robust CLF-CBF-QP controller (61), and its non-robust variant (phi_i = 0).

Each sample: Delta_u from :class:`safety_filter.unified_qp.UnifiedQP` at u0 = the actual
thruster state (equal to the previous command while commands respect the rates), the
command u = u0 + Delta_u (azimuths wrapped), then the integral states z_i (43) advance by
T y_i (forward Euler). As in the paper there is no anti-windup by default;
``CLFParams(integrate_below=(e_p, e_psi))`` enables conditional integration.
"""

from __future__ import annotations

import math

import numpy as np

from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.state import MU1, MU2
from baselines.plant_policy import PlantPolicy
from safety_filter.params import CBFParams, CLFParams, QPWeights, RobustParams
from safety_filter.robust import RobustTerm
from safety_filter.solvers import DEFAULT_SOLVER, QPBackend
from safety_filter.unified_qp import UnifiedQP

__all__ = ["CLFCBFQP", "NonRobustCLFCBFQP"]

_TWO_PI = 2.0 * math.pi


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
        self._aw_p, self._aw_psi = (None, None) if aw is None else (float(aw[0]), float(aw[1]))
        self.z = np.zeros(3)  # integral states (z_1 m s, z_1 m s, z_2 rad s) of (43)
        self._cmd = np.zeros(4)

    def _reset(self) -> None:
        self.z[:] = 0.0
        self.qp.set_obstacles(self.obstacles)

    def _command(self, s: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
        du = self.qp.step(s, eta_d, self.z)
        cmd = np.empty(4)
        cmd[0] = s[MU1] + du[0]
        cmd[1] = s[MU2] + du[1]
        for i in (2, 3):
            a = s[6 + i] + du[i]
            cmd[i] = a - _TWO_PI * math.ceil((a - math.pi) / _TWO_PI)
        y = self.qp.y
        if self._aw_p is None or math.hypot(y[0], y[1]) <= self._aw_p:
            self.z[0] += self.T * y[0]  # z_dot = y (43)
            self.z[1] += self.T * y[1]
        if self._aw_psi is None or abs(y[2]) <= self._aw_psi:
            self.z[2] += self.T * y[2]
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
