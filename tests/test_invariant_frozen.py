"""The backup with a frozen escape direction (docs/invariance.md, Section 10).

Plant: eq. (13) with an irrotational constant current, nu_r = nu - R(psi)^T V_c (the
paper's Assumption 1), and the thrusters of Table I at T = 0.01 s. The tests check the two
facts Section 10 rests on: with e frozen, a backup rollout depends on the current only
through the initial water velocity and the drift V t; and a check that bounds those two
separately (the exact worst drift over the disc added to the water-frame paths) cannot
certify a state near the boundary of S that the cover's exact rollouts certify.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from asv_gym.params import PRESETS, ThrusterParams
from safety_filter.invariant import InvariantFilter
from safety_filter.invariant.backup import escape_direction
from safety_filter.invariant.frozen import COLUMNS, EXIT_T, frozen_rollout, path_value

OBS = np.array([[0.0, 0.0, 13.0]])
# the boundary start of full+lag (tests/test_invariant.py): margin of S 3.2 m
S0 = np.array(
    [-17.754396, -15.260412, 1.7385, 1.79237, -0.047509, -0.219, 500.0, 500.0, -2.5992, 0.5424]
)


@pytest.fixture(scope="module")
def filt() -> InvariantFilter:
    return InvariantFilter(PRESETS["A"], ThrusterParams(), OBS)


def _path(f: InvariantFilter) -> np.ndarray:
    return np.zeros((f.rollout.n_max + 1, len(COLUMNS)))


def test_frozen_backup_is_current_free_in_the_water_frame(filt):
    """(13): the water-frame closed loop (the plant with no current, from nu - R^T V) plus
    the drift V t is the rollout on F_V, to the RK4 error, for currents across the disc."""
    e = np.array(escape_direction(S0, OBS))
    for V in (np.array([1.1, 0.0]), np.array([-0.55, 0.9]), np.array([0.3, -1.05])):
        pg, pw = _path(filt), _path(filt)
        n = frozen_rollout(S0, V, e, False, filt.rollout, pg)
        n_w = frozen_rollout(S0, V, e, True, filt.rollout, pw)
        assert n > 100 and abs(n - n_w) <= 1
        k = min(n, n_w) + 1
        assert np.abs(pg[:k, :2] - pw[:k, :2]).max() < 1e-6  # m, the positions
        assert np.abs(pg[:k, 6:8] - pw[:k, 6:8]).max() < 1e-6  # m/s, the water velocity
        # the current changes the ground path by metres: the agreement is not trivial
        p0 = _path(filt)
        n0 = frozen_rollout(S0, np.zeros(2), e, False, filt.rollout, p0)
        k0 = min(n, n0) + 1
        assert np.abs(pg[:k0, :2] - p0[:k0, :2]).max() > 0.5


def test_drift_decomposition_cannot_certify_where_the_cover_does(filt):
    """Every cover current's water-frame path with the exact worst drift of the disc
    (min over |V| <= U of |a + V t| = |a| - U t) bounds the clearance below 0 at the
    boundary start, where the frozen backup's exact rollouts under every cover current
    keep >= delta_gap: the separate bounds lose the cancellation of the two terms."""
    f, U = filt, filt.params.U_c_hat
    e = np.array(escape_direction(S0, OBS))
    exact, decomposed = math.inf, math.inf
    for V in f.covers:
        pg, pw = _path(f), _path(f)
        n = frozen_rollout(S0, V, e, False, f.rollout, pg)
        exact = min(exact, path_value(pg, n))
        n_w = frozen_rollout(S0, V, e, True, f.rollout, pw)
        t = np.arange(n_w + 1) * f.dt
        wx, wy = pw[: n_w + 1, 0] - V[0] * t, pw[: n_w + 1, 1] - V[1] * t
        g = np.hypot(wx, wy) - OBS[0, 2] - f.r_hull - U * t
        decomposed = min(decomposed, float(g.min()))
        assert pg[n, 5] > 0.0 and pw[n_w, 5] > 0.0  # both reached a terminal set
    assert exact >= f.params.delta_gap
    assert decomposed < 0.0


def test_frozen_terminal_value_is_the_half_plane_clearance(filt):
    """At an exit into T the frozen backup's value takes the half-plane clearance
    e . (p - c) - r - R_hull, which is at most the disc clearance there."""
    e = np.array(escape_direction(S0, OBS))
    p = _path(filt)
    n = frozen_rollout(S0, np.array([0.0, 1.1]), e, False, filt.rollout, p)
    assert n > 0 and p[n, 5] == EXIT_T
    disc = math.hypot(p[n, 0], p[n, 1]) - OBS[0, 2] - filt.r_hull
    assert p[n, 12] <= disc + 1e-12
    assert path_value(p, n) == min(float(p[: n + 1, 2].min()), float(p[n, 12]))
    assert path_value(p, n, half_plane=False) == float(p[: n + 1, 2].min())


# a state of the spin-up start's closed loop under the shield (docs/invariance.md, 10.2 (b))
Z_SPIN = np.array(
    [-19.20716954473662, -16.127884606287445, 2.812927739003107, -0.6180526544841991,
     -0.9261694955355553, 1.2651412598775982, 316.0, 316.0, math.pi / 2, -math.pi / 2]
)  # fmt: skip


def test_value_jumps_between_currents_a_hair_apart(filt):
    """The frozen backup's value (S) is discontinuous in V, so no Lipschitz bound can carry
    a cover's values to the currents between its points: bisecting the rim between two
    cover currents 10 deg apart keeps the azimuths of the two rollouts 180 deg apart at one
    sample and their values more than 1 m apart down to currents 1e-9 m/s apart."""
    roll, U = filt.rollout, filt.params.U_c_hat
    e = np.array(escape_direction(Z_SPIN, OBS))

    def rollout(b: float) -> tuple[np.ndarray, int]:
        p = _path(filt)
        n = frozen_rollout(Z_SPIN, U * np.array([math.cos(b), math.sin(b)]), e, False, roll, p)
        assert n > 0
        return p, n

    def azimuth_gap(a: tuple[np.ndarray, int], b: tuple[np.ndarray, int]) -> float:
        k = min(a[1], b[1]) + 1
        return float(np.abs(np.angle(np.exp(1j * (a[0][:k, 9:11] - b[0][:k, 9:11])))).max())

    b0, b1 = math.radians(80.0), math.radians(90.0)
    lo, hi = rollout(b0), rollout(b1)
    for _ in range(30):
        bm = 0.5 * (b0 + b1)
        mid = rollout(bm)
        if azimuth_gap(lo, mid) >= azimuth_gap(mid, hi):
            hi, b1 = mid, bm
        else:
            lo, b0 = mid, bm
    assert U * (b1 - b0) < 1e-9  # m/s between the two currents
    assert azimuth_gap(lo, hi) > math.radians(170.0)
    assert abs(path_value(*lo) - path_value(*hi)) > 1.0
