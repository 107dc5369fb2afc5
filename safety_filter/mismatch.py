"""The "full" robust term of (61d): a sound lower bound of c . vartheta_full over every current.

The paper's maps (27) keep only the linear damping and P sampled directions, so condition
(28) fails for milliAmpere (see ``docs/robust_barrier.md``). :class:`FullMismatchBound`
bounds from below, for the row c = dh/dnu = k J,

    c . vartheta_full(psi, nu, V_c)  for every |V_c| <= U_c_hat,

where vartheta_full = nu_dot_plant (13b) - nu_dot_design (17b) includes the quadratic (and
cubic) damping and the Coriolis terms (eq. (V1) of the docs). The disc is covered by a polar
grid plus a local Lipschitz margin (L1)-(L4); optional terms cover what the continuous-time
proof ignores: the zero-order hold over one sample (S1)-(S5), the remainder of the
linearisation (18) (E2) and the force deadband (E3). Heavy lifting is in
:mod:`safety_filter.mismatch_kernels` (numba).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import numpy as np

from asv_gym.params import ThrusterParams, VesselParams
from safety_filter.errors import ParameterError
from safety_filter.mismatch_kernels import (
    FullTerm,
    current_lower_bound,
    deadband_bound,
    linearisation_bound,
    margin_kernel,
    pack_full_params,
    pack_vessel,
    sample_data_bound,
    sample_rho,
    vartheta_full,
)
from safety_filter.params import RobustParams
from safety_filter.robust import register_robust

__all__ = ["RHO_FLOOR", "FullMismatchBound", "MarginTerms", "pack_full_params", "polar_cells"]

#: m, default floor of rho_min in the sampled-data term (S6): the bound takes
#: min(radius, RHO_FLOOR). The radius alone is sound (the ferry is outside the obstacle), but
#: for obstacles larger than the benchmark's 13 m it gave a margin small enough for the
#: falsifier to break "full+lag" (a 20.8 m obstacle, min d -1.08 m); the floor keeps the
#: margin of a 13 m obstacle for every larger one.
RHO_FLOOR = 13.0


def polar_cells(U_c_hat: float, n_directions: int, n_speeds: int) -> tuple[np.ndarray, np.ndarray]:
    """(ring, half): the polar cover of the disc |nu_c| <= U_c_hat, eqs. (L1)-(L2).

    ring rows k = 0..K hold (s_k, rho_lo, rho_hi, delta_k) in m/s: the ring speed
    s_k = k U_c_hat / K, the radial extent [rho_lo, rho_hi] of its cells and a radius delta_k
    of a ball around each grid point that contains its cell,
    delta_k^2 = (Delta_s / 2)^2 + 4 s_k rho_hi sin^2(Delta_beta / 4); row 0 is the
    small disc rho <= Delta_s / 2 around the origin. half = (cos(Delta_beta / 2),
    sin(min(Delta_beta / 2, pi / 2))) with Delta_beta = 2 pi / n_directions.
    """
    K = n_speeds
    ds = U_c_hat / K
    s = ds * np.arange(K + 1, dtype=float)
    rho_lo = np.maximum(s - 0.5 * ds, 0.0)
    rho_hi = np.minimum(s + 0.5 * ds, U_c_hat)
    hb = math.pi / n_directions  # Delta_beta / 2
    sin4 = math.sin(0.5 * hb)  # |Delta_theta| <= Delta_beta / 2 <= pi
    delta = np.sqrt((0.5 * ds) ** 2 + 4.0 * s * rho_hi * sin4 * sin4)
    delta[0] = 0.5 * ds
    rho_lo[0], rho_hi[0] = 0.0, 0.5 * ds
    ring = np.ascontiguousarray(np.column_stack([s, rho_lo, rho_hi, delta]))
    half = np.array([math.cos(hb), math.sin(min(hb, 0.5 * math.pi))])
    return ring, half


class MarginTerms(NamedTuple):
    """The parts of one margin (m/s): value = current - sample - linearisation - deadband."""

    value: float
    current: float  # lower bound of c . vartheta_full over the disc (L4)
    sample: float  # zero-order-hold term (S5), 0 if disabled
    linearisation: float  # remainder of (18), (E2), 0 if disabled
    deadband: float  # force deadband (E3), 0 if disabled
    index: int  # binding grid point (see FullMismatchBound.grid_currents)


def _int_at_least(name: str, value: object, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ParameterError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class FullMismatchBound:
    """Robust term "full": margin(psi, nu, c) <= c . vartheta_full for all |V_c| <= U_c_hat.

    Grid: ``n_directions`` NED directions beta_j = 2 pi j / n_directions and ``n_speeds``
    rings s_k = k U_c_hat / n_speeds, plus the origin. The covering radius of each ring and a
    local Lipschitz bound of V_c -> c . vartheta_full make the minimum over the grid a lower
    bound over the whole disc (docs/robust_barrier.md, Theorem 1).

    Optional terms (docs, Section 4), each subtracted from the bound:
    ``sample_margin``: the zero-order hold over ``dt`` for h = d + k d_dot and sigma(h) = phi h,
    with k = |c| (c = k J, |J| = 1) and the distance to the obstacle centre >= rho_min. rho_min
    comes from the obstacle of the row: its radius (the centre distance while the ferry is
    outside it), or the floor ``rho_min`` if that is smaller (default :data:`RHO_FLOOR`,
    13 m; None: the radius alone);
    ``linearisation_margin``: the remainder of (18) under the rate limits of ``thrusters``;
    ``deadband_margin``: the force deadband of ``thrusters``.
    """

    vessel: VesselParams = field(default_factory=VesselParams)
    thrusters: ThrusterParams = field(default_factory=ThrusterParams)
    U_c_hat: float = 1.1  # m/s, radius of the assumed current disc
    n_directions: int = 72  # directions of the grid over [0, 2 pi)
    n_speeds: int = 4  # rings of the grid in (0, U_c_hat]
    dt: float = 0.01  # s, sampling time T of the zero-order hold
    sample_margin: bool = True
    linearisation_margin: bool = True
    deadband_margin: bool = True
    phi: float = 0.1  # 1/s, sigma(h) = phi h (Table I); Lemma 3 needs phi dt < 1
    #: m, floor of the distance to an obstacle's centre in (S6); the bound uses
    #: min(radius, rho_min) per obstacle; None: the obstacle's radius alone
    rho_min: float | None = RHO_FLOOR
    #: registry name and the compiled fast path's estimates (none: the paper's maps are not
    #: used; the compiled path evaluates :attr:`kernel_full_params` instead)
    name: ClassVar[str] = "full"
    kernel_estimates: ClassVar[None] = None
    #: :meth:`margin` takes the obstacle's radius (see :mod:`safety_filter.robust`)
    margin_needs_radius: ClassVar[bool] = True
    _p: np.ndarray = field(init=False, repr=False, compare=False)
    _M_inv: np.ndarray = field(init=False, repr=False, compare=False)
    _cos_b: np.ndarray = field(init=False, repr=False, compare=False)
    _sin_b: np.ndarray = field(init=False, repr=False, compare=False)
    _ring: np.ndarray = field(init=False, repr=False, compare=False)
    _half: np.ndarray = field(init=False, repr=False, compare=False)
    _thr: np.ndarray = field(init=False, repr=False, compare=False)
    _tb: np.ndarray = field(init=False, repr=False, compare=False)
    _term: FullTerm = field(init=False, repr=False, compare=False)
    _packed: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.vessel, VesselParams):
            raise ParameterError(f"vessel must be a VesselParams, got {self.vessel!r}")
        if not isinstance(self.thrusters, ThrusterParams):
            raise ParameterError(f"thrusters must be a ThrusterParams, got {self.thrusters!r}")
        U = _finite("U_c_hat", self.U_c_hat)
        if U < 0.0:
            raise ParameterError(f"U_c_hat must be >= 0 m/s, got {self.U_c_hat!r}")
        nd = _int_at_least("n_directions", self.n_directions, 1)
        ns = _int_at_least("n_speeds", self.n_speeds, 1)
        for name in ("dt", "phi") + (("rho_min",) if self.rho_min is not None else ()):
            if _finite(name, getattr(self, name)) <= 0.0:
                raise ParameterError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.phi * self.dt >= 1.0:  # Lemma 3 needs 1 - phi T > 0
            raise ParameterError(f"need phi dt < 1, got phi={self.phi!r}, dt={self.dt!r}")
        for name in ("sample_margin", "linearisation_margin", "deadband_margin"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be a bool, got {getattr(self, name)!r}")
        beta = 2.0 * np.pi * np.arange(nd) / nd
        ring, half = polar_cells(U, nd, ns)
        thr = np.ascontiguousarray(self.thrusters.array(), dtype=float)
        mu_bar = max(-self.thrusters.mu_min, self.thrusters.mu_max)
        arm = sum(
            math.hypot(x, y) for x, y in zip(self.thrusters.l_x, self.thrusters.l_y, strict=True)
        )
        tb = np.array([2.0 * mu_bar, 2.0 * mu_bar, mu_bar * arm])  # |tau_j| bounds, (15)-(16)
        rho_floor = math.inf if self.rho_min is None else float(self.rho_min)
        p = pack_vessel(self.vessel)
        M_inv = np.ascontiguousarray(self.vessel.M_inv, dtype=float)
        cos_b, sin_b = np.cos(beta), np.sin(beta)
        term = FullTerm(
            p, M_inv, cos_b, sin_b, ring, half, thr, tb, self.sample_margin,
            self.linearisation_margin, self.deadband_margin, float(self.dt), float(self.phi),
            rho_floor, U,
        )  # fmt: skip
        for name, val in (
            ("_p", p),
            ("_M_inv", M_inv),
            ("_cos_b", cos_b),
            ("_sin_b", sin_b),
            ("_ring", ring),
            ("_half", half),
            ("_thr", thr),
            ("_tb", tb),
            ("_term", term),
            ("_packed", pack_full_params(term)),
        ):
            object.__setattr__(self, name, val)

    @property
    def kernel_full_params(self) -> np.ndarray:
        """The arrays of :meth:`margin` packed into one float64 vector (a copy of each, same
        values) for the compiled QP kernels, which call the same ``margin_kernel`` on them
        (see :func:`safety_filter.qp_arrays.packed_full_margin`)."""
        return self._packed

    # --- the Protocol of safety_filter.robust -------------------------------------------
    def margin(
        self, psi: float, nu: np.ndarray, c: np.ndarray, radius: float | None = None
    ) -> tuple[float, int]:
        """(lower bound of c . vartheta_full over |V_c| <= U_c_hat minus the enabled sampled-data
        terms, index of the binding grid point). nu (3,) float64, c (3,) float64 = k J;
        ``radius`` (m) of the row's obstacle (may be omitted only when ``sample_margin`` is
        off)."""
        return margin_kernel(psi, nu, c, self._term, self._radius(radius))

    def sample_rho(self, radius: float | None = None) -> float:
        """rho_min (m) of the sampled-data term (S6) for an obstacle of this radius (m):
        min(radius, rho_min) (:func:`~safety_filter.mismatch_kernels.sample_rho`)."""
        return sample_rho(self._term.rho_floor, self._radius(radius))

    def _radius(self, radius: float | None) -> float:
        """The obstacle radius (m) for the kernels: checked; inf when omitted (allowed with a
        the sampled-data term off, which alone uses it)."""
        if radius is None:
            if self.sample_margin:
                raise ParameterError(
                    "the full term's sampled-data margin needs the obstacle radius (m): "
                    "pass radius= (or set sample_margin=False)"
                )
            return math.inf
        r = _finite("radius", radius)
        if r <= 0.0:
            raise ParameterError(f"radius must be > 0 m, got {radius!r}")
        return r

    # --- diagnostics (not on the hot path) ------------------------------------------------
    def terms(
        self, psi: float, nu: np.ndarray, c: np.ndarray, radius: float | None = None
    ) -> MarginTerms:
        """The margin split into its parts (m/s); ``radius`` as in :meth:`margin`."""
        rho = self.sample_rho(radius)
        nu = np.ascontiguousarray(nu, dtype=float)
        c = np.ascontiguousarray(c, dtype=float)
        cur, idx = current_lower_bound(psi, nu, c, self._term)
        k = float(np.linalg.norm(c))
        smp = (
            sample_data_bound(
                nu, k, rho, self.U_c_hat, self.dt, self._p, self._M_inv, self._tb
            )
            if self.sample_margin
            else 0.0
        )  # fmt: skip
        lin = (
            linearisation_bound(c, self._M_inv, self._thr, self.dt)
            if self.linearisation_margin
            else 0.0
        )
        dbd = deadband_bound(c, self._M_inv, self._thr) if self.deadband_margin else 0.0
        return MarginTerms(cur - smp - lin - dbd, cur, smp, lin, dbd, idx)

    def vartheta(self, psi: float, nu: np.ndarray, V_c: np.ndarray) -> np.ndarray:
        """vartheta_full(psi, nu, V_c) = nu_dot_plant - nu_dot_design, eq. (V1)."""
        V = np.zeros(3)
        V[: len(V_c)] = V_c
        return vartheta_full(psi, np.ascontiguousarray(nu, dtype=float), V, self._p, self._M_inv)

    def grid_currents(self) -> np.ndarray:
        """(N, 2) NED currents V_c of the grid points; row i belongs to binding index i."""
        K = self.n_speeds
        out = np.zeros((1 + self.n_directions * K, 2))
        for j in range(self.n_directions):
            for k in range(1, K + 1):
                s = self._ring[k, 0]
                out[1 + j * K + k - 1] = (s * self._cos_b[j], s * self._sin_b[j])
        return out

    @property
    def n_points(self) -> int:
        """Number of grid points (1 + n_directions n_speeds)."""
        return 1 + self.n_directions * self.n_speeds


def _factory(
    vessel: VesselParams, params: RobustParams, thrusters: ThrusterParams | None, T: float
) -> FullMismatchBound:
    """Registry factory: U_c_hat from ``params``, the sample time T (s) and the thrusters."""
    return FullMismatchBound(
        vessel=vessel,
        thrusters=thrusters if thrusters is not None else ThrusterParams(),
        U_c_hat=params.U_c_hat,
        dt=T,
    )


register_robust("full", _factory)
