"""A conventional decoupled controller: a DP-style PID law for tau, then thrust allocation.

The approach the paper argues against (it separates motion control from the actuators and
has no barrier). Motion control in the body frame (Fossen's nonlinear PID for DP/tracking,
design model only, no current):

    tau = M R^T (eta_d_ddot - R_dot nu) + C(nu) nu + D_l nu
          - R^T (K_p y + K_i z + K_d y_dot),            z_dot = y  (y, y_dot as in (41)),

with K_p = M_d omega^2, K_d = 2 zeta omega M_d, K_i = K_p omega / 10 (M_d = diag(M)) and an
anti-windup clamp |K_i z| <= tau_i_max per axis. Allocation: the extended-thrust
least-squares solution f = B_e^+ tau of tau = B_e f, f = (f_1x, f_1y, f_2x, f_2y),
B_e = [[1, 0, 1, 0], [0, 1, 0, 1], [-l_y1, l_x1, -l_y2, l_x2]] (minimum-norm pseudo-inverse),
then mu_i = |f_i|, alpha_i = atan2(f_iy, f_ix), reversing the force when that is the shorter
turn; finally the force magnitude limits and the per-sample rate limits are applied. The
law itself is :class:`asv_gym.residual.TrackingLaw`, which residual-action agents build on;
each step runs its compiled kernel (:func:`asv_gym.residual.law_step`), the compiled
allocation (:func:`asv_gym.allocation.allocate_into`) and the rate limits in one call.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from asv_gym.allocation import allocate_into, extended_thrust_matrix
from asv_gym.model import wrap_angle
from asv_gym.params import ALPHA_RATE, MU_RATE, ThrusterParams, VesselParams
from asv_gym.residual import TrackingGains, TrackingLaw, TrackingRecord, law_step
from asv_gym.state import ALPHA1, ALPHA2, MU1, MU2
from baselines.plant_policy import PlantPolicy
from safety_filter.errors import ParameterError

__all__ = ["DPAllocation", "dp_command"]


@njit(cache=True, inline="always")
def _rate_limits(cmd: np.ndarray, mu0: tuple, alpha0: tuple, thr: np.ndarray, T: float) -> None:
    """The per-sample rate limits on cmd (4,) in place, from the present (mu0 N, alpha0 rad)
    over the period T (s)."""
    dmu, dal = T * thr[MU_RATE], T * thr[ALPHA_RATE]
    for i in range(2):
        cmd[i] = mu0[i] + min(max(cmd[i] - mu0[i], -dmu), dmu)
        cmd[2 + i] = wrap_angle(alpha0[i] + min(max(wrap_angle(cmd[2 + i] - alpha0[i]), -dal),
                                                dal))  # fmt: skip


@njit(cache=True)
def _allocate_limited(tau: np.ndarray, mu0: np.ndarray, alpha0: np.ndarray,
                      B_e_pinv: np.ndarray, thr: np.ndarray, T: float, cmd: np.ndarray
                      ) -> None:  # fmt: skip
    a0 = (alpha0[0], alpha0[1])
    allocate_into((tau[0], tau[1], tau[2]), a0, B_e_pinv, thr, cmd)
    _rate_limits(cmd, (mu0[0], mu0[1]), a0, thr, T)


@njit(cache=True)
def dp_command(law: TrackingRecord, z: np.ndarray, B_e_pinv: np.ndarray, thr: np.ndarray,
                s: np.ndarray, eta_d: np.ndarray, tau: np.ndarray, cmd: np.ndarray
                ) -> None:  # fmt: skip
    """One step of the law (z in place; its force into tau), the allocation and the rate
    limits over the law's period (the command into cmd)."""
    t = law_step(law, z, s, eta_d)
    tau[0], tau[1], tau[2] = t
    a0 = (s[ALPHA1], s[ALPHA2])
    allocate_into(t, a0, B_e_pinv, thr, cmd)
    _rate_limits(cmd, (s[MU1], s[MU2]), a0, thr, law.T)


class DPAllocation(PlantPolicy):
    """PID motion control to tau and pseudo-inverse allocation to (mu, alpha).

    ``omega`` (rad/s) and ``zeta`` set the closed-loop bandwidth and damping of the
    position/heading loops; ``tau_i_max`` (N, N, N m) bounds the integral action.
    """

    def __init__(
        self,
        env: object | None = None,
        *,
        vessel: VesselParams | None = None,
        thrusters: ThrusterParams | None = None,
        obstacles: object = None,
        T: float | None = None,
        omega: float = 0.15,  # rad/s, closed-loop natural frequency
        zeta: float = 1.0,  # damping ratio
        tau_i_max: tuple[float, float, float] = (300.0, 300.0, 500.0),  # N, N, N m
    ) -> None:
        super().__init__(env, vessel=vessel, thrusters=thrusters, obstacles=obstacles, T=T)
        for name, val in (("omega", omega), ("zeta", zeta)):
            if not math.isfinite(val) or val <= 0.0:
                raise ParameterError(f"{name} must be finite and > 0, got {val!r}")
        tim = np.asarray(tau_i_max, dtype=float)
        if tim.shape != (3,) or not np.all(np.isfinite(tim)) or np.any(tim < 0.0):
            raise ParameterError(f"tau_i_max must be 3 finite values >= 0, got {tau_i_max!r}")
        gains = TrackingGains(omega=omega, zeta=zeta, tau_i_max=tuple(tim))
        self.law = TrackingLaw(self.vessel, gains, self.T)
        self.B_e = extended_thrust_matrix(self.thrusters)
        self.B_e_pinv = np.linalg.pinv(self.B_e)
        self.tau = np.zeros(3)  # last demanded generalised force (N, N, N m)

    @property
    def z(self) -> np.ndarray:
        """The law's integral of y (m s, m s, rad s)."""
        return self.law.z

    def _reset(self) -> None:
        self.law.reset()

    def _command(self, s: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
        self.tau, cmd = np.empty(3), np.empty(4)
        dp_command(self.law.record, self.law.z, self.B_e_pinv, self.thr, s, eta_d, self.tau,
                    cmd)  # fmt: skip
        return cmd

    def _allocate(self, tau: np.ndarray, mu0: np.ndarray, alpha0: np.ndarray) -> np.ndarray:
        """(mu1, mu2, alpha1, alpha2) for tau by the extended-thrust pseudo-inverse
        (:func:`asv_gym.allocation.allocate_into`), then the per-sample rate limits."""
        cmd = np.empty(4)
        f = np.asarray
        _allocate_limited(f(tau, dtype=float), f(mu0, dtype=float), f(alpha0, dtype=float),
                          self.B_e_pinv, self.thr, self.T, cmd)  # fmt: skip
        return cmd
