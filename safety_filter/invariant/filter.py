"""The invariant shield as a pure filter object: safe set S, its margin, and the decision.

``InvariantFilter(vessel, thrusters, obstacles, params, dt)``:

- :meth:`margin` (m): the robust margin of S at a state z (10,) = (x, y, psi, u, v, r, mu1,
  mu2, alpha1, alpha2): min over the cover's currents of the backup rollout's smallest
  clearance, minus ``delta_gap``. ``-inf`` if a rollout misses the terminal set.
  :meth:`contains` is ``margin >= 0``. With ``V_c`` given, the margin for that current only
  (the set S_{V_c} that the shield keeps invariant, docs/invariance.md).
- :meth:`command`: one sample of the shield. Every ``hold`` samples it decides: the nominal
  command, held for ``hold`` samples and followed by the backup, is verified for every
  current of the cover with clearance >= ``delta_gap``; if so it is held, otherwise the
  backup pi_b runs (re-evaluated every sample) until the next decision.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from asv_gym.params import ThrusterParams, VesselParams
from safety_filter.errors import CommandError, ParameterError, StateError
from safety_filter.invariant.backup import backup_command
from safety_filter.invariant.check import (
    A_BAR,
    R_DOT_BAR,
    candidate_margin,
    far_certificate,
    hull_clearance,
)
from safety_filter.invariant.farfield import far_table_for
from safety_filter.invariant.params import InvariantParams, current_cover

__all__ = ["A_BAR", "R_DOT_BAR", "InvariantFilter", "blend_commands"]


def blend_commands(u: np.ndarray, b: np.ndarray, lam: float) -> np.ndarray:
    """Per thruster, the force vector lam f(u) + (1 - lam) f(b) as (mu, alpha) commands."""
    out = np.empty(4)
    for i in range(2):
        fx = lam * u[i] * math.cos(u[2 + i]) + (1.0 - lam) * b[i] * math.cos(b[2 + i])
        fy = lam * u[i] * math.sin(u[2 + i]) + (1.0 - lam) * b[i] * math.sin(b[2 + i])
        m = math.hypot(fx, fy)
        out[i] = m
        out[2 + i] = math.atan2(fy, fx) if m > 1e-9 else b[2 + i]
    return out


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
        self.obstacles = obs
        self.dt = float(dt)
        self.M, self.M_inv, self.D_l, self.d = (
            np.ascontiguousarray(a, dtype=np.float64) for a in vessel.arrays()
        )
        self.thr = np.ascontiguousarray(thrusters.array(), dtype=np.float64)
        self.r_hull = self.params.hull_radius(vessel.length, vessel.beam)
        self.prm = self.params.array(self.r_hull, self.dt)
        self.covers = current_cover(self.params)
        self.far = far_table_for(vessel, thrusters, self.params, self.dt)
        self._cmd = np.empty(4)
        self.reset()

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
        m = candidate_margin(
            z, self._cmd, 0, self._covers_for(V_c), self.obstacles, self.M, self.M_inv,
            self.D_l, self.d, self.thr, self.prm, self.far, -math.inf,
        )  # fmt: skip
        return m - gap

    def contains(self, z: np.ndarray, V_c: np.ndarray | None = None) -> bool:
        """True if z is in S (robust over the cover) or in S_{V_c} when V_c is given."""
        return self.margin(z, V_c) >= 0.0

    def clearance(self, z: np.ndarray) -> float:
        """Hull clearance (m) at z: min_j |p - c_j| - r_j - R_hull."""
        return float(hull_clearance(self._state(z), self.obstacles, self.r_hull))

    # ----------------------------------------------------------------- the shield
    def reset(self) -> None:
        """Start a new run: the next call of :meth:`command` decides."""
        self._countdown = 0
        self._held = np.zeros(4)
        self._backup = True
        self.blend = 0.0
        self.refined = False
        self.modified = False  # the command held is not the decision sample's raw nominal
        self.far_samples = 0
        self.decisions = 0
        self.rejections = 0

    @property
    def in_backup(self) -> bool:
        """True while the backup manoeuvre runs (the nominal was rejected)."""
        return self._backup

    def far_certificate(self, z: np.ndarray, n_hold: int) -> float:
        """Lower bound (m) of every candidate's value at z from the far field alone (I2),
        or -inf (:func:`safety_filter.invariant.check.far_certificate`)."""
        return far_certificate(z, n_hold, self.obstacles, self.far, self.prm)

    def verify(self, z: np.ndarray, cmd: np.ndarray, n_hold: int) -> float:
        """Clearance margin (m) of "hold cmd for n_hold samples, then backup" over the cover."""
        gap = self.params.delta_gap
        g = self.far_certificate(z, n_hold)
        if g >= self.params.far_exit + gap:
            return g - gap
        order = self._order(z)
        m = candidate_margin(
            z, cmd, n_hold, order, self.obstacles, self.M, self.M_inv, self.D_l, self.d,
            self.thr, self.prm, self.far, self.params.delta_gap,
        )  # fmt: skip
        return m - self.params.delta_gap

    def _order(self, z: np.ndarray) -> np.ndarray:
        # currents pushing towards the nearest obstacle first: a failing check stops early
        ob = self.obstacles
        g = np.hypot(ob[:, 0] - z[0], ob[:, 1] - z[1]) - ob[:, 2]
        j = int(np.argmin(g))
        e = self.obstacles[j, :2] - z[:2]
        return np.ascontiguousarray(self.covers[np.argsort(-(self.covers @ e))])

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
        z = self._state(z)
        u = np.asarray(nominal, dtype=np.float64)
        if u.shape != (4,) or not np.isfinite(u).all():
            raise CommandError(f"nominal command must be a finite (4,) array, got {nominal!r}")
        p = self.params
        if self.far_certificate(z, 1) >= p.far_exit + p.delta_gap:
            # far field: any command for one sample ends in T_far (I2), so this sample's
            # nominal is applied as it is and the next sample decides afresh
            self.far_samples += 1
            self._countdown = 0
            self._backup = False
            self.blend, self.refined, self.modified = 1.0, False, False
            self._held[:] = u
            return u.copy()
        if self._countdown == 0:
            self.decisions += 1
            self._countdown = self.params.hold
            self._decide(z, u, refine)
        self._countdown -= 1
        if self._backup:
            backup_command(z, self.obstacles, self.thr, p.k_r, p.yaw_share, self._cmd)
            return self._cmd.copy()
        return self._held.copy()

    def _decide(
        self, z: np.ndarray, u: np.ndarray, refine: Callable[[np.ndarray], np.ndarray] | None
    ) -> None:
        """Accept the first verified of: the nominal (first refined by ``refine`` if given),
        its force turned tangential (no part towards the nearest obstacle) at full and at
        projected magnitude, blends of that with the backup; else run the backup."""
        n = self.params.hold
        self.blend = 1.0
        self.refined = False
        if refine is not None:
            q = np.asarray(refine(u), dtype=np.float64)
            if q.shape != (4,) or not np.isfinite(q).all():
                raise CommandError(f"refine must return a finite (4,) command, got {q!r}")
            self.refined = bool(np.abs(q - u).max() > 1e-9)
            u = q
        self.modified = self.refined
        if self.verify(z, u, n) >= 0.0:
            self._held = u.copy()
            self._backup = False
            return
        self.rejections += 1
        self.modified = True
        p = self.params
        for keep in (True, False):
            t = self._tangential(z, u, keep)
            if self.verify(z, t, n) >= 0.0:
                self._held = t
                self._backup = False
                return
        backup_command(z, self.obstacles, self.thr, p.k_r, p.yaw_share, self._cmd)
        for lam in p.blends:
            c = blend_commands(t, self._cmd, lam)
            if self.verify(z, c, n) >= 0.0:
                self._held = c
                self._backup = False
                self.blend = lam
                return
        self.blend = 0.0
        self._backup = True

    def _tangential(self, z: np.ndarray, u: np.ndarray, keep: bool) -> np.ndarray:
        """u with each thruster's force component towards the nearest obstacle removed
        (keep: and the rest scaled to max(nominal magnitude, slide_force))."""
        ob = self.obstacles
        g = np.hypot(ob[:, 0] - z[0], ob[:, 1] - z[1]) - ob[:, 2]
        j = int(np.argmin(g))
        ex, ey = z[0] - ob[j, 0], z[1] - ob[j, 1]
        n = math.hypot(ex, ey)
        ex, ey = (ex / n, ey / n) if n > 0.0 else (1.0, 0.0)
        c, s = math.cos(z[2]), math.sin(z[2])
        eb0, eb1 = c * ex + s * ey, -s * ex + c * ey  # e in the body frame
        out = u.copy()
        for i in range(2):
            fx, fy = u[i] * math.cos(u[2 + i]), u[i] * math.sin(u[2 + i])
            along = fx * eb0 + fy * eb1
            if along < 0.0:
                fx, fy = fx - along * eb0, fy - along * eb1
                m = math.hypot(fx, fy)
                out[i] = max(abs(u[i]), self.params.slide_force) if keep else m
                out[2 + i] = math.atan2(fy, fx) if m > 1e-9 else u[2 + i]
        return out

    @staticmethod
    def _state(z: np.ndarray) -> np.ndarray:
        a = np.ascontiguousarray(np.asarray(z, dtype=np.float64)[:10])
        if a.shape != (10,) or not np.isfinite(a).all():
            raise StateError(f"state must be a finite array of >= 10 entries, got {z!r}")
        return a
