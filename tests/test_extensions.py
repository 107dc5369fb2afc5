"""A new obstacle kind and a new compiled robust term, added the way docs/extending.md says.

Both toys live in this file alone: a moving circle (another vessel at constant velocity) is a
compiled ``point(row, x, y)`` of :mod:`asv_gym.geometry`, and a uniform disturbance bound is
a record plus its ``term_margin`` implementation (:mod:`safety_filter.robust`). The barrier
rows of the filter QP are built by the same compiled kernel as the shield's
(:func:`safety_filter.qp_arrays.shield_qp_arrays`), with the toy in the
:class:`~safety_filter.qp_arrays.Barriers` record.

The checks run in one subprocess with a kernel cache of its own: a cached kernel compiled
for a record type of this file would name this module in its cache index, and a later
process without ``tests`` on its path could not read that index.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from numba import njit, types
from numba.extending import overload

from asv_gym.geometry import ObstaclePoint, closest_point
from asv_gym.params import ThrusterParams, VesselParams
from safety_filter.core import filter_constants
from safety_filter.design_model import DesignModel, design_nu_dot
from safety_filter.filter import RobustCBFFilter
from safety_filter.params import CBFParams
from safety_filter.qp import QPBuffers, filter_arrays
from safety_filter.qp_arrays import Barriers, shield_qp_arrays
from safety_filter.robust import make_robust, term_margin
from safety_filter.solve import _filter_build

V, TH = VesselParams(), ThrusterParams()
DM = DesignModel(V, TH)
CBF = CBFParams()
T = 0.01
WDIAG = np.ones(4)
NO_EST, NO_FULL = np.zeros((0, 2)), np.zeros(0)


# ---------------------------------------------------------------- the toy obstacle kind
@njit(inline="always")
def moving_circle(row: np.ndarray, x: float, y: float) -> ObstaclePoint:
    """A circle moving at constant velocity: row = (x_N, y_E, r, v_N, v_E) (m, m/s)."""
    return ObstaclePoint(row[0], row[1], row[3], row[4], row[2])


@njit
def _moving_rows(s, cmd, cst, obs, est, rp, qp, du_nom):
    bar = Barriers(obs, est, rp, moving_circle, ())
    return shield_qp_arrays(s, cmd, cst, bar, qp, du_nom)


def _build_moving(s: np.ndarray, cmd: np.ndarray, obs: np.ndarray) -> QPBuffers:
    buf = QPBuffers(4, 0, obs.shape[0])
    cst = filter_constants(DM, DM.thr, T, CBF.k, CBF.phi, 0.0, WDIAG, False, False)
    obs = np.ascontiguousarray(obs)
    _moving_rows(s, cmd, cst, obs, NO_EST, NO_FULL, buf.arrays(), buf.du_nom)
    return buf


def _state(rng: np.random.Generator) -> np.ndarray:
    s = np.zeros(13)
    s[0:3] = rng.uniform(-40, -20), rng.uniform(-10, 10), rng.uniform(-math.pi, math.pi)
    s[3:6] = rng.uniform(0.3, 2.0), rng.uniform(-0.3, 0.3), rng.uniform(-0.05, 0.05)
    s[6:8] = rng.uniform(20, 300, 2)
    s[8:10] = rng.uniform(-1, 1, 2)
    return s


def _h(eta: np.ndarray, nu: np.ndarray, q: np.ndarray, q_dot: np.ndarray, r: float) -> float:
    """h = d + k d_dot (58) of a circle of radius r centred at q moving at q_dot (numpy)."""
    c, s = math.cos(eta[2]), math.sin(eta[2])
    p_dot = np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1]])
    rel = eta[:2] - q
    rho = float(np.hypot(*rel))
    return rho - r + CBF.k * float(rel @ (p_dot - q_dot)) / rho


def check_moving_circle_at_rest_builds_the_static_circle_rows_bit_for_bit():
    rng = np.random.default_rng(0)
    for _ in range(50):
        s = _state(rng)
        cmd = np.concatenate([rng.uniform(-200, 400, 2), rng.uniform(-2, 2, 2)])
        static = np.array([[0.0, 0.0, 13.0], [-5.0, 25.0, 4.0]])
        moving = np.column_stack([static, np.zeros((2, 2))])
        want, du_want = filter_arrays(s, cmd, DM, CBF, make_robust("none", V), WDIAG, T, static,
                                      False)  # fmt: skip
        got = _build_moving(s, cmd, moving)
        for name in ("Hq", "f", "A", "bu", "bl", "h", "feas"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
        np.testing.assert_array_equal(got.du_nom, du_want)


def check_moving_circle_row_is_the_time_derivative_of_its_barrier():
    """(59)-(60) for a moving obstacle: L_fh + L_gh Delta_u = dh/dt along the design model
    nu_dot = a + G Delta_u (no current) with the obstacle moving at q_dot, and h = d + k d_dot
    with d_dot measured relative to the obstacle (58)."""
    rng = np.random.default_rng(1)
    worst_static = 0.0
    for _ in range(40):
        s = _state(rng)
        q, q_dot, r = np.array([0.0, 0.0]), rng.uniform(-1.5, 1.5, 2), 13.0
        row = np.array([[q[0], q[1], r, q_dot[0], q_dot[1]]])
        buf = _build_moving(s, s[6:10].copy(), row)
        h, Lgh = buf.h[0], buf.A[0, :4]
        Lfh = -buf.bl[4] - CBF.phi * h  # the row: L_gh du >= -L_fh - phi h (no robust term)
        eta, nu = s[0:3], s[3:6]
        assert h == pytest.approx(_h(eta, nu, q, q_dot, r), rel=1e-12, abs=1e-9)
        du = rng.normal(size=4) * np.array([20.0, 20.0, 0.02, 0.02])
        a, G = design_nu_dot(nu, s[6:8], s[8:10], DM.M, DM.M_inv, DM.D_l, DM.thr)
        c, sn = math.cos(eta[2]), math.sin(eta[2])
        eta_dot = np.array([c * nu[0] - sn * nu[1], sn * nu[0] + c * nu[1], nu[2]])
        nu_dot = a + G @ du
        e = 1e-5
        hp = _h(eta + e * eta_dot, nu + e * nu_dot, q + e * q_dot, q_dot, r)
        hm = _h(eta - e * eta_dot, nu - e * nu_dot, q - e * q_dot, q_dot, r)
        h_dot = (hp - hm) / (2 * e)
        assert Lfh + Lgh @ du == pytest.approx(h_dot, rel=1e-6, abs=1e-6)
        # the static form (q_dot ignored) is wrong for a moving obstacle: the test can fail
        static = _build_moving(s, s[6:10].copy(), np.column_stack([row[:, :3], np.zeros((1, 2))]))
        Lfh0 = -static.bl[4] - CBF.phi * static.h[0]
        worst_static = max(worst_static, abs(Lfh0 + static.A[0, :4] @ du - h_dot))
    assert worst_static > 0.1


# ---------------------------------------------------------------- the toy robust term
class UniformBound(NamedTuple):
    """|vartheta| <= w (m/s^2) in every component: c . vartheta >= -w |c|_1."""

    w: float


@overload(term_margin)
def _uniform_margin(term, psi, nu, c, radius):
    if isinstance(term, types.BaseNamedTuple) and term.instance_class is UniformBound:

        def impl(term, psi, nu, c, radius):
            return -term.w * (abs(c[0]) + abs(c[1]) + abs(c[2]))

        return impl
    return None


class UniformTerm:
    """The RobustTerm protocol (safety_filter.robust) with the compiled margin above."""

    name = "uniform"
    kernel_estimates = None

    def __init__(self, w: float) -> None:
        self.kernel_term = UniformBound(float(w))

    def margin(self, psi: float, nu: np.ndarray, c: np.ndarray) -> tuple[float, int]:
        return -self.kernel_term.w * float(np.abs(c).sum()), -1


# Compiled code that reads a record of this file is compiled here, never cached (the kernel
# cache is keyed on the sources of asv_gym and safety_filter only).
@njit
def _rows_with_term(s, cmd, cst, obs, est, rp, term, qp, du_nom):
    return shield_qp_arrays(s, cmd, cst, Barriers(obs, est, rp, closest_point, term), qp, du_nom)


@njit
def _core_build(core, s, cmd):
    return _filter_build(core, s, cmd)


def _build_term(s: np.ndarray, cmd: np.ndarray, obs: np.ndarray, term: tuple) -> QPBuffers:
    buf = QPBuffers(4, 0, obs.shape[0])
    cst = filter_constants(DM, DM.thr, T, CBF.k, CBF.phi, CBF.k_tau, WDIAG, False, True)
    _rows_with_term(s, cmd, cst, obs, NO_EST, NO_FULL, term, buf.arrays(), buf.du_nom)
    return buf


def check_uniform_bound_term_shifts_each_row_by_its_margin_in_the_compiled_build():
    """(61d) with a further robust term m(c) = -w |c|_1: each row's bound rises by w |c|_1
    (bl - m) and its box slack feas by m; h, A and the cost are those of the plain rows."""
    rng = np.random.default_rng(2)
    obs = np.array([[0.0, 0.0, 13.0], [-5.0, 25.0, 4.0]])
    for _ in range(30):
        s = _state(rng)
        cmd = np.concatenate([rng.uniform(-200, 400, 2), rng.uniform(-2, 2, 2)])
        want = _build_term(s, cmd, obs, ())
        got = _build_term(s, cmd, obs, UniformBound(0.05))
        m = -0.05 * (np.abs(want.c[:, 0]) + np.abs(want.c[:, 1]) + np.abs(want.c[:, 2]))
        assert (m < 0.0).all()
        np.testing.assert_array_equal(got.bl[4:], want.bl[4:] - m)
        np.testing.assert_array_equal(got.feas, want.feas + m)
        for name in ("Hq", "f", "A", "bu", "h", "c"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def check_uniform_bound_term_rides_in_the_filter_core_without_python_margins():
    """RobustCBFFilter carries the term's record into its compiled core (no Python margin
    call per row), and the core's build is the rows above."""
    obs = np.array([[0.0, 0.0, 13.0]])
    f = RobustCBFFilter(V, TH, obstacles=obs, robust=UniformTerm(0.05), T=T)
    assert not f._python_margin and f._term == UniformBound(0.05)
    rng = np.random.default_rng(3)
    for _ in range(10):
        s = _state(rng)
        cmd = np.concatenate([rng.uniform(-200, 400, 2), rng.uniform(-2, 2, 2)])
        _core_build(f._build_core, s, cmd)
        cst = filter_constants(DM, DM.thr, T, CBF.k, CBF.phi, CBF.k_tau, f.wdiag, False, True)
        want = QPBuffers(4, 0, 1)
        _rows_with_term(s, cmd, cst, obs, NO_EST, NO_FULL, UniformBound(0.05), want.arrays(),
                        want.du_nom)  # fmt: skip
        np.testing.assert_array_equal(f.buf.bl, want.bl)
        np.testing.assert_array_equal(f.buf.A, want.A)
        assert f.buf.feas[0] == want.feas[0]


# ---------------------------------------------------------------- the tests
CHECKS = (
    "check_moving_circle_at_rest_builds_the_static_circle_rows_bit_for_bit",
    "check_moving_circle_row_is_the_time_derivative_of_its_barrier",
    "check_uniform_bound_term_shifts_each_row_by_its_margin_in_the_compiled_build",
    "check_uniform_bound_term_rides_in_the_filter_core_without_python_margins",
)
_SCRIPT = """
import json, sys, traceback
sys.path.insert(0, {tests!r})
import test_extensions as t
res = {{}}
for name in t.CHECKS:
    try:
        getattr(t, name)()
        res[name] = "ok"
    except Exception:
        res[name] = traceback.format_exc()
print(json.dumps(res))
"""


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONPATH=str(root),
               NUMBA_CACHE_DIR=str(tmp_path_factory.mktemp("numba")))  # fmt: skip
    script = _SCRIPT.format(tests=str(root / "tests"))
    out = subprocess.run([sys.executable, "-c", script], env=env, cwd=root, check=True,
                         capture_output=True, text=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("name", CHECKS)
def test_toy_extension(results: dict[str, str], name: str) -> None:
    """Each check of this file passes (run in the subprocess of ``results``)."""
    assert results[name] == "ok", results[name]
