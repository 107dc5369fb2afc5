"""The unified robust CLF-CBF-QP (61) of one sample, with reused buffers (the hot path).

Per sample: the compiled kernel writes (61a)-(61f) into preallocated arrays, the backend
solves, :mod:`safety_filter.solve` applies the fallback rules. The integral states z and
the plant-state bookkeeping belong to the controller (:mod:`baselines.clf_cbf_qp`).
"""

from __future__ import annotations

import numpy as np

from asv_gym.params import ThrusterParams, VesselParams
from safety_filter._config import check_T, obstacle_rows, resolve_robust
from safety_filter.clf import IntegralCLF
from safety_filter.core import (
    COUNTERS,
    DEC_SIZE,
    FAILED,
    FALLBACKS,
    INFEASIBLE,
    STEPS,
    FilterCore,
    new_filter_core,
)
from safety_filter.design_model import DesignModel
from safety_filter.errors import ParameterError
from safety_filter.params import CBFParams, CLFParams, QPWeights, RobustParams
from safety_filter.qp import (
    N_CLF_ROWS,
    QPBuffers,
    apply_python_margins,
    kernel_estimates,
    kernel_full_params,
    python_margin,
)
from safety_filter.qp_arrays import AUX_Y
from safety_filter.robust import RobustTerm, kernel_term
from safety_filter.solution import STATUS_FALLBACK, QPSolution
from safety_filter.solve import (
    CODE_FAILED,
    CODE_FAILED_APPLIED,
    CODE_FALLBACK,
    CODE_FALLBACK_APPLIED,
    CODE_SOLVED,
    fallback_change,
    solve_arrays,
    unified_book,
    unified_build,
    unified_constants,
    unified_finish,
    unified_step,
)
from safety_filter.solvers import DEFAULT_SOLVER, QPBackend, make_backend
from safety_filter.solvers.base import STATUS_INFEASIBLE
from safety_filter.solvers.daqp_backend import DaqpBackend, exitflag_status
from safety_filter.solvers.daqp_compiled import (
    DaqpBinding,
    RebindsOnUnpickle,
    compiled_available,
)

__all__ = ["UnifiedQP"]


_NO_MEM = np.zeros(0, dtype=np.int64)  # DAQP's struct block of a core that only builds


class UnifiedQP(RebindsOnUnpickle):
    """The QP (61a)-(61f) for a vessel, thrusters and static obstacles ((n, 3) rows).

    ``use_barrier=False`` drops the barrier rows (61d): the CLF-QP nominal controller.
    ``robust`` is a strategy name ("paper", "none", ...), :class:`RobustParams` or object.
    With the native DAQP backend and a verified daqp build a sample is one compiled call
    (see :mod:`safety_filter.solvers.daqp_compiled`); ``solve_time`` is then DAQP's own.
    """

    def __init__(
        self,
        vessel: VesselParams,
        thrusters: ThrusterParams,
        obstacles: object = None,
        *,
        T: float = 0.01,
        clf: CLFParams | None = None,
        cbf: CBFParams | None = None,
        robust: RobustParams | RobustTerm | str = "paper",
        weights: QPWeights | None = None,
        solver: str | QPBackend = DEFAULT_SOLVER,
        use_barrier: bool = True,
    ) -> None:
        self.model = DesignModel(vessel, thrusters)
        self.T = check_T(T)
        self.clf_params = clf if clf is not None else CLFParams()
        self.cbf = cbf if cbf is not None else CBFParams()
        self.weights = weights if weights is not None else QPWeights()
        for name, val, cls in (("clf", self.clf_params, CLFParams), ("cbf", self.cbf, CBFParams),
                               ("weights", self.weights, QPWeights)):  # fmt: skip
            if not isinstance(val, cls):
                raise ParameterError(f"{name} must be a {cls.__name__}, got {val!r}")
        self.clf1 = IntegralCLF(tuple(self.clf_params.Q1), 2)
        self.clf2 = IntegralCLF(tuple(self.clf_params.Q2), 1)
        self.robust = resolve_robust(robust, vessel, thrusters, self.T)
        self.backend = make_backend(solver)
        self.use_barrier = bool(use_barrier)
        self._wts = np.array(
            [self.weights.H1, self.weights.Omega_mu, self.weights.Omega_alpha, self.weights.W]
        )
        # samples, fallbacks, infeasible samples, solver failures (safety_filter.core's
        # COUNTERS layout; booked by safety_filter.solve.unified_book alone)
        self.counts = np.zeros(len(COUNTERS), dtype=np.int64)
        self.set_obstacles(obstacles)

    n_steps = property(lambda self: int(self.counts[STEPS]), doc="samples so far")
    n_fallback = property(lambda self: int(self.counts[FALLBACKS]),
                          doc="samples where the fallback was applied")  # fmt: skip
    n_infeasible = property(lambda self: int(self.counts[INFEASIBLE]),
                            doc="samples with a barrier row infeasible in the box")  # fmt: skip
    n_failed = property(lambda self: int(self.counts[FAILED]),
                        doc="samples where the solver failed otherwise")  # fmt: skip

    def set_obstacles(self, obstacles: object) -> None:
        """Replace the obstacle rows (x m, y m, r_obs m) (ignored without barrier)."""
        obs = obstacle_rows(obstacles) if self.use_barrier else np.zeros((0, 3))
        self.obstacles = obs
        self.buf = QPBuffers(6, N_CLF_ROWS, obs.shape[0])
        self._estimates = kernel_estimates(self.robust)
        self._full = kernel_full_params(self.robust)
        self._term = kernel_term(self.robust)
        self._python_margin = python_margin(self.robust)
        self.Delta_u = np.zeros(4)
        self.slack = np.zeros(2)
        self.status, self.found, self.fallback = "none", False, False
        self.solve_time, self.violation = 0.0, 0.0
        self._bind()

    def __getstate__(self) -> dict:
        """The state to pickle, without the compiled records (``_bind`` rebuilds them)."""
        state = super().__getstate__()
        state.pop("_build_core", None)
        return state

    def _bind(self) -> None:
        """Set up the compiled path (constants and DAQP structs) when it applies; the QP is
        built by the compiled kernel on every path (``_build_core``)."""
        self._daqp: DaqpBinding | None = None
        self._mem: np.ndarray | None = None
        self._core: FilterCore | None = None
        b, m = self.buf, self.model
        self._cst = unified_constants(
            m, m.thr, self.T, self.cbf.k, self.cbf.phi, self.cbf.k_tau, self.clf1.gamma,
            self.clf2.gamma, self._wts, self.clf1.P, self.clf1.FP, self.clf2.P, self.clf2.FP,
        )  # fmt: skip
        self._build_core = self._new_core(_NO_MEM)
        if type(self.backend) is not DaqpBackend or not compiled_available():
            return
        self._daqp = DaqpBinding(b.Hq, b.f, b.A, b.bu, b.bl, self.backend.primal_tol,
                                 x=b.x, lam=b.lam)  # fmt: skip
        self._mem = self._daqp.mem
        self._core = self._new_core(self._mem)

    def _new_core(self, mem: np.ndarray) -> FilterCore:
        """The records of the compiled steps over this controller's buffers and its counters
        (:attr:`counts`, booked by :func:`~safety_filter.solve.unified_book`)."""
        b = self.buf
        return new_filter_core(self._cst, self.obstacles, self._estimates, self._full, b.work,
                               b.binding, mem, self.counts, np.zeros(DEC_SIZE),
                               self._term)  # fmt: skip

    @property
    def core(self) -> FilterCore | None:
        """The records of the compiled sample (:func:`~safety_filter.solve.unified_step`),
        or None when the sample is solved from Python (another backend, no native DAQP)."""
        return self._core

    @property
    def python_margins(self) -> bool:
        """Whether the robust margins are added in Python between build and solve (then a
        sample is not one compiled call)."""
        return bool(self._python_margin and self.buf.n_obs)

    @property
    def y(self) -> np.ndarray:
        """The configuration error y (41) of the last sample (m, m, rad)."""
        return self.buf.aux[AUX_Y]

    def step(self, s: np.ndarray, eta_d: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Delta_u (4,) for plant state s (13,), reference eta_d (3, 3), integral z (3,)."""
        core = self._core
        if core is None:
            return self._step_python(s, eta_d, z)
        b = self.buf
        if self._python_margin and b.n_obs:
            unified_step(core, s, eta_d, z, True)
            apply_python_margins(self.robust, s, b, self.obstacles)
            code, flag, dt, viol = unified_finish(core)
        else:
            code, flag, dt, viol = unified_step(core, s, eta_d, z, False)
        return self.finish_step(code, flag, dt, viol)

    def finish_step(
        self, code: int, flag: int, dt: float, viol: float, booked: bool = False
    ) -> np.ndarray:
        """The rest of :meth:`step` after the compiled sample returned (code, exitflag,
        solve time s, violation): book it (unless ``booked``: a compiled loop did, by the
        same rule), the fallback in Python when the kernel left it, and this sample's
        record (Delta_u, slack, status, ...). Returns Delta_u (4,)."""
        b = self.buf
        if not booked:
            unified_book(self._core, code, flag)
        if code == CODE_SOLVED:
            du = b.du.copy()
            self.Delta_u, self.slack = du, b.rest.copy()
            self.status, self.found, self.fallback = exitflag_status(flag), True, False
            self.solve_time, self.violation = dt, viol
            return du
        infeasible = code == CODE_FALLBACK or code == CODE_FALLBACK_APPLIED
        fb = infeasible or b.n_obs > 0
        status = STATUS_FALLBACK if infeasible else exitflag_status(flag)
        if code == CODE_FALLBACK_APPLIED or code == CODE_FAILED_APPLIED:
            du = b.du.copy()  # the kernel applied the fallback or the hold
        else:
            du, viol = fallback_change(b.A, b.bu, b.bl, N_CLF_ROWS, b.n_obs, fb)
        self._record(du, np.zeros(2), status, False, fb, 0.0 if infeasible else dt, viol)
        return du

    def _step_python(self, s: np.ndarray, eta_d: np.ndarray, z: np.ndarray) -> np.ndarray:
        """:meth:`step` through the backend's Python ``solve`` (any backend)."""
        b = self.buf
        unified_build(self._build_core, s, eta_d, z)
        if self._python_margin and b.n_obs:
            apply_python_margins(self.robust, s, b, self.obstacles)
        du, rest, status, found, fb, dt, viol = solve_arrays(
            b.Hq, b.f, b.A, b.bu, b.bl, b.feas, N_CLF_ROWS, self.backend
        )
        # the kernel's code and exitflag of this outcome, booked by the one rule
        if found:
            code, flag = CODE_SOLVED, 1
        elif status == STATUS_FALLBACK:
            code, flag = CODE_FALLBACK, 0
        else:
            code, flag = CODE_FAILED, -1 if status == STATUS_INFEASIBLE else 0
        unified_book(self._build_core, code, flag)
        self._record(du, rest, status, found, fb, dt, viol)
        return du

    def _record(
        self, du: np.ndarray, rest: np.ndarray, status: str, found: bool, fb: bool, dt: float,
        viol: float,
    ) -> None:  # fmt: skip
        self.Delta_u, self.slack = du, rest
        self.status, self.found, self.fallback = status, found, fb
        self.solve_time, self.violation = dt, viol

    def solution(self) -> QPSolution:
        """The last sample's result as a record (allocates; not for the hot path)."""
        return QPSolution(
            Delta_u=self.Delta_u.copy(), slack=self.slack.copy(), h=self.buf.h.copy(),
            binding_estimate=self.buf.binding.copy(), status=self.status, found=self.found,
            fallback=self.fallback, solve_time=self.solve_time, violation=self.violation,
        )  # fmt: skip
