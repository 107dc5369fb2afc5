"""The invariant shield as a pure filter object: safe set S, its margin, and the decision.

``InvariantFilter(vessel, thrusters, obstacles, params, dt)``:

- :meth:`margin` (m): the robust margin of S at a state z (10,) = (x, y, psi, u, v, r, mu1,
  mu2, alpha1, alpha2): min over the cover's currents of the backup rollout's smallest
  clearance, minus ``delta_gap``. ``-inf`` if a rollout misses the terminal set.
  :meth:`contains` is ``margin >= 0``. With ``V_c`` given, the margin for that current only
  (the set S_{V_c} that the shield keeps invariant, docs/invariance.md).
- :meth:`command`: one sample of the shield. It follows a committed plan ("the accepted
  command for its remaining samples, then the backup pi_b"); every ``decide_every`` samples
  (default ``hold``) it decides: the first candidate of the chain (the nominal, refined, and
  its modifications, :mod:`safety_filter.invariant.decide`) that, held for ``hold`` samples
  and followed by the backup, is verified for every current of the cover with clearance >=
  ``delta_gap`` becomes the plan; if none is, the plan committed before continues. Where
  the one-sample far certificate holds, the nominal is applied as it is.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from asv_gym.core import Plant
from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.state import POS, X_N, Y_E
from safety_filter.errors import CommandError, ParameterError, StateError
from safety_filter.invariant.backup import backup_command
from safety_filter.invariant.check import (
    A_BAR,
    R_DOT_BAR,
    candidate_margin,
    far_certificate,
    hull_clearance,
)
from safety_filter.invariant.decide import (
    BACKUP,
    FAR,
    S_BACKUP,
    S_BAD,
    S_DECIDE,
    S_FAR,
    blend,
    decide_sample,
    sample,
    tangential,
)
from safety_filter.invariant.farfield import far_table_for
from safety_filter.invariant.params import InvariantParams, current_cover
from safety_filter.invariant.records import Decision, new_core, plant_of, rollout_of

__all__ = ["A_BAR", "R_DOT_BAR", "InvariantFilter"]


class InvariantFilter:
    """Backup-rollout shield over the exact plant; see the module docstring."""

    def __init__(
        self,
        vessel: VesselParams,
        thrusters: ThrusterParams,
        obstacles: np.ndarray,
        params: InvariantParams | None = None,
        dt: float = 0.01,
    ) -> None:
        self.params = params if params is not None else InvariantParams()
        obs = np.ascontiguousarray(np.asarray(obstacles, dtype=np.float64))
        if obs.ndim != 2 or obs.shape[1] != 3 or obs.shape[0] < 1 or not np.isfinite(obs).all():
            raise ParameterError(f"obstacles must be a finite (n >= 1, 3) array, got {obstacles!r}")
        if (obs[:, 2] <= 0.0).any():
            raise ParameterError(f"obstacle radii must be > 0 m, got {obs[:, 2].tolist()}")
        if not (math.isfinite(dt) and dt > 0.0):
            raise ParameterError(f"dt must be finite and > 0 s, got {dt!r}")
        p = self.params
        r_hull = p.hull_radius(vessel.length, vessel.beam)
        far = far_table_for(vessel, thrusters, p, float(dt))
        #: what every rollout reads (the plant, obstacles, far-field table, backup settings)
        self.rollout = rollout_of(plant_of(vessel, thrusters), obs, far, p, r_hull, float(dt))
        #: what a decision adds (hold, cover of the current disc, blends, gap)
        self.decision = Decision(
            n_hold=p.hold,
            covers=current_cover(p),
            blends=np.array(p.blends, dtype=np.float64),
            slide_force=float(p.slide_force),
            delta_gap=float(p.delta_gap),
            decide_every=p.decide_period(),
        )
        self._cmd = np.empty(4)
        self._out = np.empty(4)
        # the committed plan: _held for _st[0] more samples, then pi_b; _st[1]: samples
        # until the next decision; _order: the cover's order for the compiled check
        self._st = np.zeros(2, dtype=np.int64)
        self._held = np.zeros(4)
        self._order = np.arange(self.covers.shape[0], dtype=np.int64)
        self._core = new_core(self.rollout, self.decision, self._st, self._held, self._order)
        self.reset()

    @property
    def plant(self) -> Plant:
        """The plant record (M, M_inv, D_l, d, thruster array) the rollouts simulate."""
        return self.rollout.plant

    @property
    def M(self) -> np.ndarray:
        """(3, 3) inertia matrix of the plant the rollouts simulate (the shield's model)."""
        return self.rollout.plant.M

    @property
    def far(self) -> np.ndarray:
        """The far-field table Delta (m) in use, (0, 0) for none (A-F)."""
        return self.rollout.far

    @property
    def thr(self) -> np.ndarray:
        """The thruster array (:meth:`asv_gym.params.ThrusterParams.array`)."""
        return self.rollout.plant.thr

    @property
    def obstacles(self) -> np.ndarray:
        """(n, 3) obstacle rows: x_N (m), y_E (m), radius (m)."""
        return self.rollout.obstacles

    @property
    def dt(self) -> float:
        """Sample time (s)."""
        return self.rollout.dt

    @property
    def r_hull(self) -> float:
        """Hull footprint radius R_hull (m)."""
        return self.rollout.r_hull

    @property
    def decide_every(self) -> int:
        """Samples between two decisions (<= hold: a rejected decision continues the plan)."""
        return self.decision.decide_every

    @property
    def covers(self) -> np.ndarray:
        """(K, 2) NED currents (m/s) of the cover of the current disc."""
        return self.decision.covers

    # ----------------------------------------------------------------- the safe set S
    def _covers_for(self, V_c: np.ndarray | None) -> np.ndarray:
        if V_c is None:
            return self.covers
        V = np.asarray(V_c, dtype=np.float64).reshape(1, 2)
        return np.ascontiguousarray(V)

    def margin(self, z: np.ndarray, V_c: np.ndarray | None = None) -> float:
        """Robust margin of S at z (m); for one current V_c if given (no delta_gap then)."""
        z = self._state(z)
        gap = self.params.delta_gap if V_c is None else 0.0
        m = candidate_margin(z, self._cmd, 0, self._covers_for(V_c), self.rollout, -math.inf)
        return m - gap

    def contains(self, z: np.ndarray, V_c: np.ndarray | None = None) -> bool:
        """True if z is in S (robust over the cover) or in S_{V_c} when V_c is given."""
        return self.margin(z, V_c) >= 0.0

    def clearance(self, z: np.ndarray) -> float:
        """Hull clearance (m) at z: min_j |p - c_j| - r_j - R_hull."""
        roll = self.rollout
        return float(hull_clearance(self._state(z), roll.obstacles, roll.r_hull))

    # ----------------------------------------------------------------- the shield
    def reset(self) -> None:
        """Start a new run: the next call of :meth:`command` decides."""
        self._st[:] = 0  # the plan: pi_b, and the next sample decides
        self._held[:] = 0.0
        self.blend = 0.0
        self.refined = False
        self.modified = False  # the command held is not the decision sample's raw nominal
        self.far_samples = 0
        self.decisions = 0
        self.rejections = 0
        self.code = BACKUP  # the last decision's outcome (safety_filter.invariant.decide)
        self.sample_code = S_BACKUP  # the last sample's: S_FAR, S_HELD or S_BACKUP
        self._ordered = False  # the cover's order is set at the first decision

    @property
    def in_backup(self) -> bool:
        """True while the backup manoeuvre runs (the nominal was rejected)."""
        return self.sample_code == S_BACKUP

    def far_certificate(self, z: np.ndarray, n_hold: int) -> float:
        """Lower bound (m) of every candidate's value at z from the far field alone (I2),
        or -inf (:func:`safety_filter.invariant.check.far_certificate`)."""
        return far_certificate(z, n_hold, self.rollout)

    def verify(self, z: np.ndarray, cmd: np.ndarray, n_hold: int) -> float:
        """Clearance margin (m) of "hold cmd for n_hold samples, then backup" over the cover."""
        gap = self.params.delta_gap
        g = self.far_certificate(z, n_hold)
        if g >= self.params.far_exit + gap:
            return g - gap
        m = candidate_margin(z, cmd, n_hold, self.covers, self.rollout, gap)
        return m - gap

    def command(
        self,
        z: np.ndarray,
        nominal: np.ndarray,
        refine: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> np.ndarray:
        """The thruster command (mu1, mu2, alpha1, alpha2) (N, N, rad, rad) for this sample.

        ``refine`` (optional), called at each decision, maps the nominal to the first
        candidate: the nominal filtered by a smooth barrier's CBF-QP (``InvariantShield``
        passes the ``refine`` barrier of :class:`InvariantParams`). Its output is verified
        like any other candidate, so it shapes tracking, never the guarantee.
        """
        zz = np.asarray(z, dtype=np.float64)
        u = np.asarray(nominal, dtype=np.float64)
        if zz.ndim != 1 or zz.shape[0] < 10:
            raise StateError(f"state must be a finite array of >= 10 entries, got {z!r}")
        if u.shape != (4,):
            raise CommandError(f"nominal command must be a finite (4,) array, got {nominal!r}")
        zz = np.ascontiguousarray(zz[:10])
        u = np.ascontiguousarray(u)
        out = np.empty(4)
        code = sample(zz, u, self._core, out)
        if code == S_FAR:
            # far field: any command for one sample ends in T_far (I2), so this sample's
            # nominal is applied as it is and the next sample decides afresh
            self.far_samples += 1
            self.blend, self.refined, self.modified = 1.0, False, False
        elif code == S_DECIDE:
            self.decisions += 1
            code = self._decide(zz, u, refine, out)
        elif code == S_BAD:
            if not np.isfinite(zz).all():
                raise StateError(f"state must be a finite array of >= 10 entries, got {z!r}")
            raise CommandError(f"nominal command must be a finite (4,) array, got {nominal!r}")
        self.sample_code = code
        return out

    def _decide(
        self,
        z: np.ndarray,
        u: np.ndarray,
        refine: Callable[[np.ndarray], np.ndarray] | None,
        out: np.ndarray,
    ) -> int:
        """Refine the nominal (if ``refine`` is given), then decide, commit the plan and write
        its command into out (:func:`safety_filter.invariant.decide.decide_sample`, one
        compiled call); the sample's code (S_HELD or S_BACKUP)."""
        self.refined = False
        if refine is not None:
            q = np.asarray(refine(u), dtype=np.float64)
            if q.shape != (4,) or not np.isfinite(q).all():
                raise CommandError(f"refine must return a finite (4,) command, got {q!r}")
            self.refined = bool(np.abs(q - u).max() > 1e-9)
            u = np.ascontiguousarray(q)
        if not self._ordered:
            self._order[:] = self._initial_order(z)
            self._ordered = True
        code, sample_code = decide_sample(z, u, self._core, self._out, out)
        self._note(code)
        return sample_code

    def _note(self, code: int) -> None:
        """The bookkeeping of one decision's outcome (one place for the compiled decision
        and its Python twin)."""
        self.code = code
        accepted_first = code in (0, FAR)
        self.rejections += not accepted_first
        self.modified = self.refined or not accepted_first
        self.blend = 0.0 if code == BACKUP else (
            self.params.blends[code - 3] if code >= 3 else 1.0
        )  # fmt: skip

    def decide_reference(self, z: np.ndarray, u: np.ndarray) -> tuple[int, np.ndarray]:
        """The decision in plain Python over the full cover in its natural order (the twin of
        the compiled :func:`~safety_filter.invariant.decide.decide`, for tests): (code,
        command) for the state z and the (already refined) nominal u."""
        z = self._state(z)
        u = np.ascontiguousarray(np.asarray(u, dtype=np.float64))
        p, n = self.params, self.params.hold
        if self.far_certificate(z, n) >= p.far_exit + p.delta_gap:
            return FAR, u.copy()
        if self.verify(z, u, n) >= 0.0:
            return 0, u.copy()
        t = np.empty(4)
        for code, keep in ((1, True), (2, False)):
            tangential(z, u, keep, p.slide_force, self.obstacles, t)
            if self.verify(z, t, n) >= 0.0:
                return code, t
        b = np.empty(4)
        roll = self.rollout
        backup_command(z, roll.obstacles, roll.plant.thr, roll.k_r, roll.yaw_share, b)
        c = np.empty(4)
        for i, lam in enumerate(p.blends):
            blend(t, b, lam, c)
            if self.verify(z, c, n) >= 0.0:
                return 3 + i, c
        return BACKUP, b

    def _initial_order(self, z: np.ndarray) -> np.ndarray:
        """The cover's first order: currents pushing towards the nearest obstacle first."""
        ob = self.obstacles
        g = np.hypot(ob[:, 0] - z[X_N], ob[:, 1] - z[Y_E]) - ob[:, 2]
        e = ob[int(np.argmin(g)), :2] - z[POS]
        return np.ascontiguousarray(np.argsort(-(self.covers @ e)).astype(np.int64))

    @staticmethod
    def _state(z: np.ndarray) -> np.ndarray:
        a = np.ascontiguousarray(np.asarray(z, dtype=np.float64)[:10])
        if a.shape != (10,) or not np.isfinite(a).all():
            raise StateError(f"state must be a finite array of >= 10 entries, got {z!r}")
        return a
