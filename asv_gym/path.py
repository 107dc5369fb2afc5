"""The manoeuvring reference of Section IV-A: a cubic-spline path and its speed assignment.

The path p_d(theta) = (x_d, y_d) passes through the waypoints; theta is the spline parameter,
chosen as the cumulative chord length between waypoints (metres): |p_d'(theta)| = 1 on a
straight leg and stays of order 1 on gentle curves (0.7-2.4 measured on a zig-zag path), and
(37) divides it out, so u_d is the reference's ground speed either way. psi_d is the
tangent angle (36). The path speed follows (37) and the speed reference u_d comes from the
second-order filter (38). The reference state is
``ref = (theta, u_d, u_d_dot)``; :func:`reference` turns it into eta_d, eta_d_dot and
eta_d_ddot (36), (39), (40). The spline is built once with scipy; evaluation runs in numba.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.interpolate import CubicSpline

from asv_gym.errors import ConfigError

__all__ = [
    "Path", "PathPoint", "SpeedProfile", "path_eval", "path_point", "reference", "reference_into",
    "reference_step", "reference_step_into",
]  # fmt: skip


@dataclass(frozen=True)
class SpeedProfile:
    """Speed assignment: reference U_r (m/s) filtered by (38) with zeta and omega_n."""

    U_r: float = 1.0  # m/s, reference speed (piecewise constant; constant here)
    zeta: float = 1.0  # damping ratio of (38)
    omega_n: float = 0.3  # rad/s, natural frequency of (38)

    def __post_init__(self) -> None:
        for name in ("U_r", "zeta", "omega_n"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ConfigError(f"{name} must be finite, got {v!r}")
        if self.U_r < 0.0:
            raise ConfigError(f"U_r must be >= 0 m/s, got {self.U_r}")
        if self.zeta <= 0.0 or self.omega_n <= 0.0:
            raise ConfigError(
                f"zeta and omega_n must be positive, got zeta={self.zeta}, omega_n={self.omega_n}"
            )

    def array(self) -> np.ndarray:
        return np.array([self.U_r, self.zeta, self.omega_n])


@dataclass(frozen=True)
class Path:
    """Cubic-spline path through ``waypoints`` ((K, 2) array of (x_N, y_E) in m, K >= 2)."""

    waypoints: np.ndarray
    bc_type: str = "not-a-knot"
    breaks: np.ndarray = field(init=False, repr=False, compare=False)
    coef: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        wp = np.array(self.waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 2:
            raise ConfigError(f"waypoints must have shape (K, 2), got {wp.shape}")
        if wp.shape[0] < 2:
            raise ConfigError(f"need at least two waypoints, got {wp.shape[0]}")
        if not np.all(np.isfinite(wp)):
            raise ConfigError(f"waypoints must be finite, got {wp.tolist()}")
        seg = np.hypot(*np.diff(wp, axis=0).T)
        if np.any(seg <= 1e-6):
            raise ConfigError("consecutive waypoints must be distinct")
        theta = np.concatenate([[0.0], np.cumsum(seg)])
        bc = self.bc_type if wp.shape[0] > 2 else "natural"
        cs = CubicSpline(theta, wp, bc_type=bc)
        # coef[k, j, seg]: coefficient of (theta - breaks[seg])**(3 - k) for coordinate j
        coef = np.ascontiguousarray(np.transpose(cs.c, (0, 2, 1)))
        wp.setflags(write=False)
        object.__setattr__(self, "waypoints", wp)
        object.__setattr__(self, "breaks", np.ascontiguousarray(theta))
        object.__setattr__(self, "coef", coef)

    @property
    def length(self) -> float:
        """theta at the last waypoint (m of chord length)."""
        return float(self.breaks[-1])

    def eval(self, theta: float) -> np.ndarray:
        """(4, 2) array of p_d and its first three theta-derivatives at theta."""
        return path_eval(self.breaks, self.coef, float(theta))

    def point(self, theta: float) -> np.ndarray:
        return self.eval(theta)[0].copy()

    def heading(self, theta: float) -> float:
        """psi_d(theta), the tangent angle (36) (rad)."""
        p1 = self.eval(theta)[1]
        return math.atan2(p1[1], p1[0])

    def sample(self, n: int = 400) -> np.ndarray:
        """(n, 2) points along the path for plotting."""
        return np.array([self.point(t) for t in np.linspace(0.0, self.length, n)])

    def project(self, p: np.ndarray, n: int = 2000) -> float:
        """theta of the path point nearest to p (coarse grid, then local refinement)."""
        grid = np.linspace(0.0, self.length, n)
        pts = np.array([self.point(t) for t in grid])
        k = int(np.argmin(np.sum((pts - p) ** 2, axis=1)))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, n - 1)]
        fine = np.linspace(lo, hi, 101)
        pts = np.array([self.point(t) for t in fine])
        return float(fine[int(np.argmin(np.sum((pts - p) ** 2, axis=1)))])


class PathPoint(NamedTuple):
    """p_d(theta) and its first three theta-derivatives (m, -, 1/m, 1/m^2)."""

    x: float
    y: float
    x1: float  # d p_d / d theta
    y1: float
    x2: float  # second derivative
    y2: float
    x3: float  # third derivative
    y3: float


@njit(cache=True, inline="always")
def path_point(breaks: np.ndarray, coef: np.ndarray, theta: float) -> PathPoint:
    """p_d(theta) and its first three derivatives of the cubic spline (theta (m) clamped to
    the path)."""
    n = breaks.shape[0] - 1
    t = min(max(theta, breaks[0]), breaks[n])
    k = np.searchsorted(breaks, t, side="right") - 1
    k = min(max(k, 0), n - 1)
    s = t - breaks[k]
    a3, a2, a1, a0 = coef[0, 0, k], coef[1, 0, k], coef[2, 0, k], coef[3, 0, k]
    b3, b2, b1, b0 = coef[0, 1, k], coef[1, 1, k], coef[2, 1, k], coef[3, 1, k]
    return PathPoint(
        ((a3 * s + a2) * s + a1) * s + a0, ((b3 * s + b2) * s + b1) * s + b0,
        (3.0 * a3 * s + 2.0 * a2) * s + a1, (3.0 * b3 * s + 2.0 * b2) * s + b1,
        6.0 * a3 * s + 2.0 * a2, 6.0 * b3 * s + 2.0 * b2,
        6.0 * a3, 6.0 * b3,
    )  # fmt: skip


@njit(cache=True)
def path_eval(breaks: np.ndarray, coef: np.ndarray, theta: float) -> np.ndarray:
    """p_d(theta) and its first three derivatives as rows of a new (4, 2) array
    (:func:`path_point`)."""
    q = path_point(breaks, coef, theta)
    out = np.empty((4, 2))
    out[0, 0], out[0, 1], out[1, 0], out[1, 1] = q.x, q.y, q.x1, q.y1
    out[2, 0], out[2, 1], out[3, 0], out[3, 1] = q.x2, q.y2, q.x3, q.y3
    return out


@njit(cache=True, inline="always")
def _ref_rates(breaks: np.ndarray, coef: np.ndarray, ref: tuple, spd: np.ndarray) -> tuple:
    """(theta_dot, u_d_dot, u_d_ddot) of (37)-(38) at ref = (theta, u_d, u_d_dot)."""
    theta, u_d, u_d_dot = ref
    p = path_point(breaks, coef, theta)
    sp = math.sqrt(p.x1**2 + p.y1**2)
    theta_dot = u_d / sp if theta < breaks[-1] else 0.0  # (37)
    u_d_ddot = spd[2] ** 2 * (spd[0] - u_d) - 2.0 * spd[1] * spd[2] * u_d_dot  # (38)
    return theta_dot, u_d_dot, u_d_ddot


@njit(cache=True, inline="always")
def reference_step_into(
    breaks: np.ndarray, coef: np.ndarray, ref: np.ndarray, spd: np.ndarray, dt: float
) -> None:
    """Advance ref = (theta, u_d, u_d_dot) (3,) in place by dt with RK4 of (37)-(38)."""
    r0, r1, r2 = ref[0], ref[1], ref[2]
    h = 0.5 * dt
    a = _ref_rates(breaks, coef, (r0, r1, r2), spd)
    b = _ref_rates(breaks, coef, (r0 + h * a[0], r1 + h * a[1], r2 + h * a[2]), spd)
    c = _ref_rates(breaks, coef, (r0 + h * b[0], r1 + h * b[1], r2 + h * b[2]), spd)
    g = _ref_rates(breaks, coef, (r0 + dt * c[0], r1 + dt * c[1], r2 + dt * c[2]), spd)
    w = dt / 6.0
    ref[0] = min(r0 + w * (a[0] + 2.0 * b[0] + 2.0 * c[0] + g[0]), breaks[-1])
    ref[1] = r1 + w * (a[1] + 2.0 * b[1] + 2.0 * c[1] + g[1])
    ref[2] = r2 + w * (a[2] + 2.0 * b[2] + 2.0 * c[2] + g[2])


@njit(cache=True)
def reference_step(
    breaks: np.ndarray, coef: np.ndarray, ref: np.ndarray, spd: np.ndarray, dt: float
) -> np.ndarray:
    """Advance ref = (theta, u_d, u_d_dot) by dt with RK4 of (37)-(38) (new array;
    :func:`reference_step_into`)."""
    out = ref.copy()
    reference_step_into(breaks, coef, out, spd, dt)
    return out


@njit(cache=True, inline="always")
def reference_into(breaks: np.ndarray, coef: np.ndarray, ref: np.ndarray, out: np.ndarray) -> None:
    """Write the (3, 3) reference at ref = (theta, u_d, u_d_dot) into out: rows eta_d (36),
    eta_d_dot (39), eta_d_ddot (40).

    psi_d is the tangent angle; its theta-derivatives are the curvature terms
    psi_d' = (x' y'' - y' x'') / s'^2 and psi_d'' from the third derivative.
    """
    theta, u_d, u_d_dot = ref[0], ref[1], ref[2]
    p = path_point(breaks, coef, theta)
    x1, y1, x2, y2, x3, y3 = p.x1, p.y1, p.x2, p.y2, p.x3, p.y3
    s2 = x1 * x1 + y1 * y1
    sp = math.sqrt(s2)
    num = x1 * y2 - y1 * x2
    psi1 = num / s2
    num1 = x1 * y3 - y1 * x3  # d/dtheta of num
    s2_1 = 2.0 * (x1 * x2 + y1 * y2)
    psi2 = (num1 * s2 - num * s2_1) / (s2 * s2)
    at_end = theta >= breaks[-1]
    v_d = 0.0 if at_end else u_d / sp  # (37)
    dv_dtheta = 0.0 if at_end else -u_d * (0.5 * s2_1 / sp) / s2
    dv_dt = 0.0 if at_end else u_d_dot / sp
    a = dv_dtheta * v_d + dv_dt
    out[0, 0], out[0, 1], out[0, 2] = p.x, p.y, math.atan2(y1, x1)  # (36)
    out[1, 0], out[1, 1], out[1, 2] = x1 * v_d, y1 * v_d, psi1 * v_d  # (39)
    v2 = v_d * v_d
    out[2, 0] = x2 * v2 + x1 * a  # (40)
    out[2, 1] = y2 * v2 + y1 * a
    out[2, 2] = psi2 * v2 + psi1 * a


@njit(cache=True)
def reference(breaks: np.ndarray, coef: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The (3, 3) reference at ref as a new array: rows eta_d (36), eta_d_dot (39),
    eta_d_ddot (40) (:func:`reference_into`)."""
    out = np.empty((3, 3))
    reference_into(breaks, coef, ref, out)
    return out
