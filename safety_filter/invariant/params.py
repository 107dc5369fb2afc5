"""Parameters of the invariant shield (frozen, SI units) and the cover of the current disc."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safety_filter.errors import ParameterError

__all__ = ["InvariantParams", "current_cover"]


@dataclass(frozen=True)
class InvariantParams:
    """Safe set S, backup manoeuvre and shield settings (docs/invariance.md).

    ``r_hull`` is the circumscribed radius of the hull about the reference point; None takes
    half the diagonal of the vessel's length x beam box (2.87 m for milliAmpere).
    """

    U_c_hat: float = 1.1  # m/s, bound on the current speed (disc radius)
    r_hull: float | None = None  # m, hull footprint radius (None: from VesselParams)
    n_outer: int = 36  # current directions on the rim |V_c| = U_c_hat
    n_inner: int = 8  # current directions on the ring |V_c| = U_c_hat / 2 (plus V_c = 0)
    delta_gap: float = 0.3  # m, clearance kept for currents between cover points (A-L)
    hold: int = 5  # samples a verified command is held, then the backup (the candidate)
    #: samples between decisions, 1..hold (None: hold). Below hold, an accepted command is
    #: applied until the next decision, and a rejected decision continues the plan committed
    #: before (the rest of its held command, then the backup)
    decide_every: int | None = None
    slide_force: float = 0.0  # N, least force of the tangential candidate (0: nominal's)
    blends: tuple[float, ...] = (0.6, 0.3)  # nominal weights tried when the nominal fails
    horizon: float = 40.0  # s, longest backup rollout before the check fails
    k_r: float = 1.0e3  # N m s/rad, backup yaw damping gain, N_d = -k_r r
    yaw_share: float = 1.0  # cap of |N_d|, fraction of the largest yaw moment (1800 N m)
    r_T: float = 0.1  # rad/s, terminal |r|
    mu_T: float = 0.8  # terminal force along e_b, fraction of min(mu_max, -mu_min)
    angle_T: float = math.radians(10.0)  # rad, terminal azimuth error
    v_T: float = 0.3  # m/s, terminal ground speed away from the obstacle
    far_exit: float = 1.0  # m, a rollout may end once clearance - Delta(z) >= this (T_far)
    far_field: bool = True  # use the measured far-field table (A-F) where one exists
    #: barrier name (safety_filter.named) whose CBF-QP filters the nominal into the first
    #: candidate at each decision (still verified by the rollouts); None: the raw nominal
    refine: str | None = "full+lag"

    def __post_init__(self) -> None:
        names = ("U_c_hat", "delta_gap", "horizon", "k_r", "r_T", "v_T", "far_exit", "slide_force")
        for name in names:
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ParameterError(f"{name} must be finite and >= 0, got {v!r}")
        if self.r_hull is not None and not (math.isfinite(self.r_hull) and self.r_hull >= 0.0):
            raise ParameterError(f"r_hull must be None or finite >= 0 m, got {self.r_hull!r}")
        if self.n_outer < 3 or self.n_inner < 0:
            raise ParameterError(
                f"need n_outer >= 3 and n_inner >= 0, got {self.n_outer}, {self.n_inner}"
            )
        if not all(0.0 < b < 1.0 for b in self.blends):
            raise ParameterError(f"blends must lie in (0, 1), got {self.blends}")
        if self.refine is not None:
            from safety_filter.named import barrier_config

            barrier_config(self.refine)  # a ParameterError naming the valid forms
        if self.hold < 1:
            raise ParameterError(f"hold must be >= 1 sample, got {self.hold}")
        de = self.decide_every
        if de is not None and (
            isinstance(de, bool) or not isinstance(de, int) or not 1 <= de <= self.hold
        ):
            raise ParameterError(
                f"decide_every must be None or in [1, hold = {self.hold}] samples, got "
                f"{self.decide_every!r}"
            )
        if not 0.0 < self.yaw_share <= 1.0:
            raise ParameterError(f"yaw_share must be in (0, 1], got {self.yaw_share}")
        if not 0.0 < self.mu_T <= 1.0:
            raise ParameterError(f"mu_T must be in (0, 1], got {self.mu_T}")
        if not 0.0 <= self.angle_T < math.pi / 2:
            raise ParameterError(f"angle_T must be in [0, pi/2) rad, got {self.angle_T}")

    def decide_period(self) -> int:
        """Samples between two decisions: ``decide_every``, or ``hold`` if None."""
        return self.hold if self.decide_every is None else int(self.decide_every)

    def hull_radius(self, length: float, beam: float) -> float:
        """R_hull (m): the given value or half the diagonal of the length x beam box."""
        return self.r_hull if self.r_hull is not None else 0.5 * math.hypot(length, beam)


def current_cover(p: InvariantParams) -> np.ndarray:
    """(K, 2) NED currents (m/s): n_outer on the rim, n_inner at half radius, and 0."""
    rows = []
    for j in range(p.n_outer):
        b = 2.0 * math.pi * j / p.n_outer
        rows.append((p.U_c_hat * math.cos(b), p.U_c_hat * math.sin(b)))
    for j in range(p.n_inner):
        b = 2.0 * math.pi * (j + 0.5) / p.n_inner
        rows.append((0.5 * p.U_c_hat * math.cos(b), 0.5 * p.U_c_hat * math.sin(b)))
    rows.append((0.0, 0.0))
    return np.ascontiguousarray(np.array(rows, dtype=np.float64))
