"""The detour geometry: a reference that goes round an obstacle blocking the path.

A CBF shield around a nominal that drives straight at its reference can stop the ferry for
good in front of an obstacle that blocks the path: the nominal force points through the
obstacle, the shield removes its component into the obstacle, and what is left (with the
current and the tracking law's pull back towards the path) cancels. The reference point
then runs away behind the obstacle. No change to the shield's barrier removes this; it is
the nominal's goal that must go around. :func:`detour_reference` changes only the reference
eta_d a tracking law follows, never a command (a shield stays the only safety layer):

- **blocked**: the straight segment from the ferry p to the preview point
  p_d + :attr:`DetourParams.preview` (cos psi_d, sin psi_d) (the reference point moved on
  along the path tangent, so that a detour starts before the shield has to brake) passes
  within r_j + :attr:`DetourParams.margin` of an obstacle centre c_j that lies ahead along
  the segment ((c_j - p) . (p_d - p) > 0: an obstacle abeam or behind has been passed) and
  within :attr:`DetourParams.lookahead` of the ferry; of several, the first along the
  segment.
  Once blocked by obstacle j the detour holds until the segment clears r_j + margin +
  :attr:`DetourParams.release` (hysteresis, no chattering at the boundary). The margin
  must exceed the stand-off the shield's robust barrier keeps (the "full+lag" shield held
  a DP law pushing at an obstacle at d = 9-10 m), or the shield fights the detour.
- **side**: chosen once when the detour starts and kept: the side of the line through c_j
  along the segment on which the ferry already is (the shorter way round); a ferry exactly
  behind the centre turns to port. The side the current pushes to would be better still, but
  no controller here knows the current (only the shield's bound U_c_hat).
- **detour point**: w = c_j + R rot(q / |q|, sigma (beta + lead)) on the circle of radius
  R = r_j + margin, q = p - c_j, beta = acos(min(R / |q|, 1)) the angle of the tangent
  point seen from c_j, lead = :attr:`DetourParams.lead` beyond it, sigma = +-1 the side. The
  reference passed on is the carrot p + min(|w - p|, carrot) (w - p) / |w - p| with the
  velocity k u_d (w - p) / |w - p| (u_d the path speed of (38), k =
  :attr:`DetourParams.speed`) and zero acceleration; the heading rows of eta_d are unchanged
  (milliAmpere is fully actuated). A tracking law adds its own pull towards the carrot to
  that velocity (a PD law of natural frequency omega about omega carrot / (2 zeta) in steady
  state), so k < 1 keeps the ferry from running ahead of p_d along the detour.

**The level reference** (:attr:`DetourParams.mode` ``"level"``; the carrot above is
``"carrot"``, the default) moves the path's own reference point sideways instead, so that
it stays level with p_d along the path and a ferry that tracks it does not fall behind p_d
after the detour. :func:`level_reference`: with the path tangent t = (cos psi_d, sin psi_d)
and normal n = (-sin psi_d, cos psi_d) (starboard) at p_d, obstacle j lies a_j = (c_j -
p_d) . t ahead of p_d and e_j = (c_j - p_d) . n to starboard of the path. The reference
point p_d + o n must keep |p - c_j| >= R = r_j + margin, which on the circle's side away
from the obstacle needs the offset o_j(a) = Y(|a|) - |e_j| (Y(a) = sqrt(R^2 - a^2), the
circle's height above its centre line). Its flanks are steep near the circle's ends, so Y
goes on from the point of slope k = :attr:`DetourParams.slope` (a_k = k R / sqrt(1 + k^2))
along that tangent line, and the foot where the offset meets the path is rounded with
l = :attr:`DetourParams.smooth`:

    o_j = l ln(1 + exp((Y(|a_j|) - |e_j|) / l)),   Y(a) = sqrt(R^2 - a^2)  (a <= a_k),
                                                  Y(a) = Y(a_k) - k (a - a_k)  (a > a_k),

never below the exact requirement (ln(1 + e^x) >= max(x, 0)), smooth, flat at a_j = 0 and
at most k steep. The side is sigma_j = -sign(e_j), the side of the path away from the
centre (|e_j| < 1 mm: port, sigma = -1), fixed by the geometry on a straight path. With
several obstacles o = max over the starboard ones - max over the port ones (continuous).
The passed-on reference is p_d + o n with the velocity v_d + o_dot n and acceleration
a_d + o_ddot n (a_j_dot = -v_d . t, a_j_ddot = -a_d . t; the rotation of t at a bend of
the path is left out); the heading rows are unchanged. An offset below 8 l in its
exponent (o_j < 3.4e-4 l) is taken as 0.

The shield keeps a larger stand-off where the current pushes the ferry onto the obstacle.
No controller here knows the current, but a tracking law's integral action K_i z (z the
integral of eta - eta_d) points the way the current pushes: given that force ``push`` (N,
NED; :class:`asv_gym.residual.ResidualActions` passes its base law's), obstacle j's
margin grows by :attr:`DetourParams.upstream` min(max(push . (-sigma_j n) / F, 0), 1), F =
:data:`PUSH_REF` (the drag of a 1 m/s beam current; upstream 0, the default: off).

The level point ignores the ferry. A ferry held back (by the shield, in a strong current)
can fall behind it until the straight way to it passes through the obstacle, the deadlock
above once more. :class:`Detour` therefore applies the blocking test of the carrot to the
segment from the ferry to the level point (no preview) with the clearance r_j +
:attr:`DetourParams.guard` (+ release for the obstacle of the offset and a running cut-off),
and while it is blocked passes on the carrot round the circle r_j +
:attr:`DetourParams.cut_margin` (default: the margin) instead, on the
level offset's side: the **cut-off** (``Detour.cut_off``, counted in ``cut_off_steps``).

:class:`Detour` keeps the state (active obstacle, side; level mode: side +1 starboard, -1
port of the path, and the cut-off's) from one call to the next. It is
used by ``baselines.detour.DetourPolicy`` (around any plant policy) and by
:class:`asv_gym.residual.ResidualActions` with ``detour=True`` (the residual's base law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from asv_gym.errors import ConfigError
from asv_gym.state import POS, U_D

__all__ = [
    "DETOUR_MODES",
    "PUSH_REF",
    "Detour",
    "DetourParams",
    "detour_reference",
    "level_reference",
]

#: The detour references (DetourParams.mode): the carrot round the circle, the level offset.
DETOUR_MODES = ("carrot", "level")


def _finite_number(v: object) -> bool:
    """A finite int or float (no bool; no int beyond the float range)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


_NUMBERS = ("margin", "preview", "release", "lead", "carrot", "lookahead", "speed", "slope",
            "smooth", "guard", "upstream")  # fmt: skip


@dataclass(frozen=True)
class DetourParams:
    """Settings of :class:`DetourPolicy` (lengths in m, angles in rad)."""

    margin: float = 15.0  # m, clearance of the detour circle beyond r_obs
    preview: float = 30.0  # m, the blocking test looks this far beyond p_d along the path
    release: float = 3.0  # m, extra clearance of the segment that ends a detour
    lead: float = math.radians(20.0)  # rad, detour point beyond the tangent point
    carrot: float = 8.0  # m, largest distance of the passed-on reference point from the ferry
    lookahead: float = 80.0  # m, obstacles with centres farther from the ferry are ignored
    speed: float = 1.0  # (1), reference speed along the detour as a multiple of u_d of (38)
    mode: str = "carrot"  # the reference: "carrot" (round the circle) or "level" (offset p_d)
    slope: float = 1.0  # (1), level: steepest offset, m sideways per m along the path
    smooth: float = 2.0  # m, level: rounding length of the offset's foot
    guard: float = 8.0  # m, level: clearance beyond r_obs of the ferry's cut-off test
    cut_margin: float | None = None  # m, level: the cut-off's circle beyond r_obs (None: margin)
    upstream: float = 0.0  # m, level: extra margin where the current pushes onto the obstacle

    def __post_init__(self) -> None:
        if self.mode not in DETOUR_MODES:
            raise ConfigError(f"detour mode must be one of {list(DETOUR_MODES)}, got {self.mode!r}")
        for name in _NUMBERS:
            v = getattr(self, name)
            if not _finite_number(v):
                raise ConfigError(f"detour {name} must be a finite number, got {v!r}")
        if self.cut_margin is not None and not (
            _finite_number(self.cut_margin) and self.cut_margin >= 0.0
        ):
            raise ConfigError(
                f"detour cut_margin must be a finite number >= 0 m or None, got {self.cut_margin!r}"
            )
        if min(self.margin, self.preview, self.release, self.guard, self.upstream) < 0.0:
            raise ConfigError(
                f"detour margin, preview, release, guard and upstream must be >= 0 m, got "
                f"{self.margin!r}, {self.preview!r}, {self.release!r}, {self.guard!r}, "
                f"{self.upstream!r}"
            )
        if not 0.0 <= self.lead < math.pi / 2:
            raise ConfigError(f"detour lead must be in [0, pi/2) rad, got {self.lead!r}")
        if self.speed < 0.0:
            raise ConfigError(f"detour speed must be >= 0 (times u_d), got {self.speed!r}")
        if self.slope <= 0.0 or self.smooth <= 0.0:
            raise ConfigError(
                f"detour slope and smooth must be > 0 (1, m), got {self.slope!r}, {self.smooth!r}"
            )
        if self.carrot <= 0.0 or self.lookahead <= 0.0:
            raise ConfigError(
                f"detour carrot and lookahead must be > 0 m, got {self.carrot!r}, "
                f"{self.lookahead!r}"
            )


def _clearance(p: np.ndarray, p_d: np.ndarray, c: np.ndarray) -> tuple[float, float]:
    """(distance of c from the segment p -> p_d, distance along it to the closest point)."""
    seg = p_d - p
    L2 = float(seg @ seg)
    tau = 0.0 if L2 < 1e-12 else min(max(float((c - p) @ seg) / L2, 0.0), 1.0)
    closest = p + tau * seg
    return float(np.hypot(*(closest - c))), tau * math.sqrt(L2)


def detour_reference(
    s: np.ndarray,
    eta_d: np.ndarray,
    obstacles: np.ndarray,
    params: DetourParams,
    active: int = -1,
    side: float = 0.0,
    clearance: float | None = None,
) -> tuple[np.ndarray, int, float]:
    """(eta_d passed on, blocking obstacle index or -1, side sigma) at plant state ``s``
    (13,) with reference ``eta_d`` (3, 3) and obstacle rows (n, 3) (x, y, r_obs m); ``active``
    and ``side`` are the previous call's (see the module docstring). ``clearance`` (m, default
    :attr:`DetourParams.margin`) replaces the margin in the blocking test only."""
    blocking = params.margin if clearance is None else clearance
    p = s[POS]
    psi_d = eta_d[0, 2]
    p_d = eta_d[0, 0:2] + params.preview * np.array([math.cos(psi_d), math.sin(psi_d)])
    hit, first = -1, math.inf
    for j in range(obstacles.shape[0]):
        c, r = obstacles[j, 0:2], obstacles[j, 2]
        if math.hypot(*(c - p)) > params.lookahead + r:
            continue
        if float((c - p) @ (p_d - p)) <= 0.0:
            continue  # abeam or behind: passed, or not in the way
        gap, along = _clearance(p, p_d, c)
        limit = r + blocking + (params.release if j == active else 0.0)
        if gap < limit and along < first:
            hit, first = j, along
    if hit < 0:
        return eta_d, -1, 0.0
    c, r = obstacles[hit, 0:2], obstacles[hit, 2]
    q = p - c
    rho = max(math.hypot(*q), 1e-9)
    if hit != active or side == 0.0:  # a new detour: the side the ferry is on
        d = p_d - p
        cross = d[0] * q[1] - d[1] * q[0]
        side = -1.0 if cross > 0.0 else 1.0  # rotate q towards d; a tie turns to port
    R = r + params.margin
    angle = side * (math.acos(min(R / rho, 1.0)) + params.lead)
    ca, sa = math.cos(angle), math.sin(angle)
    w = c + (R / rho) * np.array([ca * q[0] - sa * q[1], sa * q[0] + ca * q[1]])
    to_w = w - p
    dist = max(math.hypot(*to_w), 1e-9)
    e = to_w / dist
    out = eta_d.copy()
    out[0, 0:2] = p + min(dist, params.carrot) * e
    out[1, 0:2] = params.speed * max(float(s[U_D]), 0.0) * e  # k u_d of (38) along the detour
    out[2, 0:2] = 0.0
    return out, hit, side


#: Exponent below which the level offset of an obstacle is 0 (o < 3.4e-4 smooth).
_LEVEL_CUT = -8.0


def _level_offset(a: float, e: float, R: float, k: float, ell: float) -> tuple[float, float, float]:
    """(o, do/da, d2o/da2) of the level offset of the module docstring for an obstacle a (m)
    ahead of p_d, |e| (m) off the path, circle radius R (m), slope k (1), rounding ell (m);
    (0, 0, 0) when it is cut."""
    x_abs = abs(a)
    a_k = k * R / math.sqrt(1.0 + k * k)
    if x_abs <= a_k:
        Y = math.sqrt(R * R - x_abs * x_abs)
        dY, ddY = -x_abs / Y, -(R * R) / Y**3
    else:
        Y = R / math.sqrt(1.0 + k * k) - k * (x_abs - a_k)
        dY, ddY = -k, 0.0
    x = (Y - abs(e)) / ell
    if x <= _LEVEL_CUT:
        return 0.0, 0.0, 0.0
    o = ell * (x + math.log1p(math.exp(-x))) if x > 0.0 else ell * math.log1p(math.exp(x))
    sig = 1.0 / (1.0 + math.exp(-x))
    do = sig * dY * (1.0 if a >= 0.0 else -1.0)
    ddo = sig * (1.0 - sig) * dY * dY / ell + sig * ddY
    return o, do, ddo


#: Current force (N) that widens the level margin by all of DetourParams.upstream: the
#: drag of a 1 m/s beam current on milliAmpere (about 150 N, docs/model.md).
PUSH_REF = 150.0


def level_reference(
    eta_d: np.ndarray,
    obstacles: np.ndarray,
    params: DetourParams,
    push: np.ndarray | None = None,
) -> tuple[np.ndarray, int, float]:
    """(eta_d passed on, obstacle of the largest offset or -1, its side sigma) of the level
    reference of the module docstring for the path reference ``eta_d`` (3, 3) and obstacle
    rows (n, 3) (x, y, r_obs m); ``push`` (2,) (N, NED) is an estimate of the force of the
    current (None: none), which widens the margin by :attr:`DetourParams.upstream` times
    its component from the pass side towards the centre over :data:`PUSH_REF` (in [0, 1])."""
    u = np.zeros(2) if push is None else np.asarray(push[0:2], dtype=float) / PUSH_REF
    psi_d = eta_d[0, 2]
    t = np.array([math.cos(psi_d), math.sin(psi_d)])
    n = np.array([-t[1], t[0]])  # starboard
    p_d = eta_d[0, 0:2]
    v_a = -float(eta_d[1, 0:2] @ t)  # da/dt (m/s)
    acc_a = -float(eta_d[2, 0:2] @ t)  # d2a/dt2 (m/s^2)
    best = {1.0: (0.0, 0.0, 0.0, -1), -1.0: (0.0, 0.0, 0.0, -1)}  # side: (o, o', o'', j)
    for j in range(obstacles.shape[0]):
        rel = obstacles[j, 0:2] - p_d
        a, e = float(rel @ t), float(rel @ n)
        sigma = 1.0 if e <= -1e-3 else -1.0  # away from the centre; on the path: port
        margin = params.margin + params.upstream * min(max(-sigma * float(u @ n), 0.0), 1.0)
        o, do, ddo = _level_offset(a, e, obstacles[j, 2] + margin, params.slope,
                                   params.smooth)  # fmt: skip
        if o > best[sigma][0]:
            best[sigma] = (o, do, ddo, j)
    if best[1.0][3] < 0 and best[-1.0][3] < 0:
        return eta_d, -1, 0.0
    o = best[1.0][0] - best[-1.0][0]
    do = best[1.0][1] - best[-1.0][1]
    ddo = best[1.0][2] - best[-1.0][2]
    side = 1.0 if best[1.0][0] >= best[-1.0][0] else -1.0
    out = eta_d.copy()
    out[0, 0:2] = p_d + o * n
    out[1, 0:2] = eta_d[1, 0:2] + do * v_a * n
    out[2, 0:2] = eta_d[2, 0:2] + (ddo * v_a * v_a + do * acc_a) * n
    return out, best[side][3], side


class Detour:
    """:func:`detour_reference` with its state: the blocking obstacle and the side of the
    previous call (reset for a new episode); ``active_steps`` counts the calls with a
    detour."""

    def __init__(self, params: DetourParams | None = None) -> None:
        if params is not None and not isinstance(params, DetourParams):
            raise ConfigError(f"params must be DetourParams or None, got {params!r}")
        self.params = params if params is not None else DetourParams()
        cut = self.params.margin if self.params.cut_margin is None else self.params.cut_margin
        self._cut_params = replace(self.params, preview=0.0, margin=cut)  # level: the cut-off
        self.reset()

    def reset(self) -> None:
        """No detour (a new episode)."""
        self.active, self.side, self.active_steps = -1, 0.0, 0
        self.cut_off, self._cut_side, self.cut_off_steps = -1, 0.0, 0

    def __call__(
        self,
        s: np.ndarray,
        eta_d: np.ndarray,
        obstacles: np.ndarray,
        push: np.ndarray | None = None,
    ) -> np.ndarray:
        """The reference (3, 3) to track at plant state ``s`` (13,) with the path reference
        ``eta_d`` (3, 3) and obstacle rows (n, 3) (x, y, r_obs m); ``push`` (N, NED) the
        current's force as a tracking law's integral action sees it (level mode; None:
        unknown, see :func:`level_reference`)."""
        if self.params.mode == "level":
            eta, self.active, self.side = level_reference(eta_d, obstacles, self.params, push)
            # cut off from it (the segment from the ferry is blocked): the carrot round
            # (a rotation of q = p - c by -sigma goes to the level side sigma from behind c)
            held = (
                (self.cut_off, self._cut_side) if self.cut_off >= 0 else (self.active, -self.side)
            )
            cut, self.cut_off, self._cut_side = detour_reference(
                s, eta, obstacles, self._cut_params, *held, self.params.guard
            )
            if self.cut_off >= 0:
                eta, self.active, self.side = cut, self.cut_off, -self._cut_side
                self.cut_off_steps += 1
        else:
            eta, self.active, self.side = detour_reference(
                s, eta_d, obstacles, self.params, self.active, self.side
            )
        self.active_steps += self.active >= 0
        return eta
