"""The robust CBF safety filter: the closest command that satisfies (61d) for every obstacle.

Given a nominal thruster command u_nom = (mu1 N, mu2 N, alpha1 rad, alpha2 rad) from any
policy, the filter first projects it on the actuator box of one sample (61e)-(61f), exactly
as the thrusters would (forces clipped and rate limited, azimuths the short way round):
Delta_u_nom. If Delta_u_nom satisfies every robust barrier row (61d) the nominal command is
returned unchanged (no intervention). Otherwise it solves

    minimise (Delta_u - Delta_u_nom)^T diag(w) (Delta_u - Delta_u_nom)
    s.t.     (61d) for every obstacle, (61e)-(61f)

(w from :class:`~safety_filter.params.ShieldParams`, by default the paper's rate weights
Omega = diag(1e-4 I_2, 2500 I_2) of (61a)) and returns u0 + Delta_u, u0 the actual thruster state.
When a barrier row cannot be met inside the box, the max-effort fallback of
:mod:`safety_filter.fallback` is applied, flagged and counted. The filter knows the design
model, the obstacles and the bound U_c_hat only, never the true current.

This is the one core behind :class:`safety_filter.shield.Shield` (a Gymnasium wrapper) and
:class:`safety_filter.shielded_policy.ShieldedPolicy` (a policy wrapper).
"""

from __future__ import annotations

import math

import numpy as np

from asv_gym.model import wrap_angle
from asv_gym.params import ThrusterParams, VesselParams
from asv_gym.state import ALPHA1, ALPHA2, MU1, MU2, PLANT
from asv_gym.validate import real_array
from safety_filter._config import check_T, obstacle_rows, resolve_robust
from safety_filter.checks import check_state, state_vector_ok
from safety_filter.core import (
    COUNTERS,
    DEC_SIZE,
    FAILED,
    FALLBACKS,
    FELL_BACK,
    FLAG,
    INFEASIBLE,
    INTERVENED,
    INTERVENTIONS,
    SAFE,
    SOLVE_TIME,
    STEPS,
    VIOLATION,
    FilterCore,
    new_filter_core,
)
from safety_filter.design_model import DesignModel
from safety_filter.errors import CommandError, ParameterError
from safety_filter.params import CBFParams, RobustParams, ShieldParams
from safety_filter.qp import (
    QPBuffers,
    apply_python_margins,
    kernel_estimates,
    kernel_full_params,
    python_margin,
)
from safety_filter.robust import RobustTerm, kernel_term
from safety_filter.solution import (
    STATUS_FALLBACK,
    STATUS_INACTIVE,
    STATUS_NON_FINITE,
    QPSolution,
)
from safety_filter.solve import (
    CODE_BAD_COMMAND,
    CODE_FAILED,
    CODE_FALLBACK,
    CODE_FALLBACK_APPLIED,
    CODE_INACTIVE,
    CODE_INTERVENED,
    CODE_NON_FINITE_STATE,
    CODE_SOLVED,
    book,
    fail_closed,
    fallback_change,
    filter_build,
    filter_constants,
    filter_finish,
    filter_step,
    solve_arrays,
)
from safety_filter.solvers import DEFAULT_SOLVER, QPBackend, make_backend
from safety_filter.solvers.base import STATUS_INFEASIBLE
from safety_filter.solvers.daqp_backend import DaqpBackend, exitflag_status
from safety_filter.solvers.daqp_compiled import (
    DaqpBinding,
    RebindsOnUnpickle,
    compiled_available,
)

__all__ = ["RobustCBFFilter", "check_command"]


def check_command(cmd: object, name: str = "nominal command") -> np.ndarray:
    """A finite float64 (4,) command (mu1 N, mu2 N, alpha1 rad, alpha2 rad), else CommandError.

    Only real numbers are commands: strings, bools and complex numbers raise.
    """
    if type(cmd) is np.ndarray and cmd.shape == (4,) and cmd.dtype == np.float64:
        a = cmd
    else:
        a = real_array(cmd)
        if a is None:
            raise CommandError(f"{name} must be 4 real numbers, got {cmd!r}")
        if a.shape != (4,):
            raise CommandError(f"{name} must have shape (4,), got shape {a.shape}: {cmd!r}")
    if not (math.isfinite(a[0]) and math.isfinite(a[1]) and math.isfinite(a[2])
            and math.isfinite(a[3])):  # fmt: skip
        raise CommandError(f"{name} must be finite, got {a.tolist()}")
    return a


_NO_MEM = np.zeros(0, dtype=np.int64)  # DAQP's struct block of a core that only builds


class RobustCBFFilter(RebindsOnUnpickle):
    """The filter for one vessel, thruster set and static obstacles ((n, 3) rows x, y, r).

    After each :meth:`filter` call the attributes ``intervened``, ``status``, ``found``,
    ``fallback``, ``solve_time`` (s), ``violation`` (max barrier-row violation at the applied
    command, > 0 only under the fallback), ``h`` (m) and ``binding`` describe the sample;
    ``counters`` accumulates since construction or :meth:`reset_counters`.

    With the native DAQP backend (the default) and a verified daqp build, a sample is one
    compiled call (build, solve with DAQP's C routine, clip; see
    :mod:`safety_filter.solvers.daqp_compiled`); otherwise the backend is called from
    Python. ``solve_time`` is then DAQP's own setup + solve time.
    """

    def __init__(
        self,
        vessel: VesselParams,
        thrusters: ThrusterParams,
        obstacles: object = None,
        *,
        T: float = 0.01,
        cbf: CBFParams | None = None,
        robust: RobustParams | RobustTerm | str = "paper",
        params: ShieldParams | None = None,
        solver: str | QPBackend = DEFAULT_SOLVER,
    ) -> None:
        self.model = DesignModel(vessel, thrusters)
        self.T = check_T(T)
        self.cbf = cbf if cbf is not None else CBFParams()
        self.params = params if params is not None else ShieldParams()
        if not isinstance(self.cbf, CBFParams):
            raise ParameterError(f"cbf must be a CBFParams, got {self.cbf!r}")
        if not isinstance(self.params, ShieldParams):
            raise ParameterError(f"params must be a ShieldParams, got {self.params!r}")
        self.robust = resolve_robust(robust, vessel, thrusters, self.T)
        self.backend = make_backend(solver)
        self.wdiag = self.params.weights(self.T, thrusters.mu_rate, thrusters.alpha_rate)
        self._always = bool(self.params.always_solve)
        self.reset_counters()
        self.set_obstacles(obstacles)

    # ------------------------------------------------------------------ set-up
    def set_obstacles(self, obstacles: object) -> None:
        """Replace the obstacle rows (x m, y m, r_obs m)."""
        self.obstacles = obstacle_rows(obstacles)
        self.buf = QPBuffers(4, 0, self.obstacles.shape[0])
        self._estimates = kernel_estimates(self.robust)
        self._full = kernel_full_params(self.robust)
        self._term = kernel_term(self.robust)
        self._python_margin = python_margin(self.robust)
        self.intervened, self.status, self.found, self.fallback = False, "none", False, False
        self.solve_time, self.violation = 0.0, 0.0
        self.Delta_u = np.zeros(4)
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
        b = self.buf
        m = self.model
        self._cst = filter_constants(m, m.thr, self.T, self.cbf.k, self.cbf.phi, self.cbf.k_tau,
                                     self.wdiag, self._always,
                                     self.params.certify)  # fmt: skip
        self._build_core = new_filter_core(self._cst, self.obstacles, self._estimates, self._full,
                                           b.work, b.binding, _NO_MEM, self._counts,
                                           self._dec, self._term)  # fmt: skip
        if type(self.backend) is not DaqpBackend or not compiled_available():
            return
        self._daqp = DaqpBinding(b.Hq, b.f, b.A, b.bu, b.bl, self.backend.primal_tol,
                                 x=b.x, lam=b.lam)  # fmt: skip
        self._mem = self._daqp.mem
        self._core = new_filter_core(self._cst, self.obstacles, self._estimates, self._full,
                                     b.work, b.binding, self._mem, self._counts,
                                     self._dec, self._term)  # fmt: skip

    def reset_counters(self) -> None:
        """Zero the counters (in place: the compiled step books into the same array)."""
        if not hasattr(self, "_counts"):
            self._counts = np.zeros(len(COUNTERS), dtype=np.int64)  # see safety_filter.core
            self._dec = np.zeros(DEC_SIZE)  # the last compiled decision
        self._counts[:] = 0

    @property
    def n_steps(self) -> int:
        """Filtered samples since construction or :meth:`reset_counters`."""
        return int(self._counts[STEPS])

    @property
    def n_interventions(self) -> int:
        """Samples where the applied command differs from the nominal."""
        return int(self._counts[INTERVENTIONS])

    @property
    def n_fallback(self) -> int:
        """Samples where the max-effort fallback was applied."""
        return int(self._counts[FALLBACKS])

    @property
    def n_infeasible(self) -> int:
        """Samples whose barrier rows were infeasible inside the box."""
        return int(self._counts[INFEASIBLE])

    @property
    def n_failed(self) -> int:
        """Samples where the solver failed otherwise."""
        return int(self._counts[FAILED])

    @property
    def core(self) -> FilterCore | None:
        """The compiled records when every sample is one compiled call (the native DAQP
        backend on a verified build and a robust term with a compiled margin), else None.
        :func:`safety_filter.solve.shield_step` on it books the sample; :meth:`note` then
        sets this object's state from the code it returned."""
        return None if self._python_margin else self._core

    @property
    def h(self) -> np.ndarray:
        """Barrier values h (58) of the last sample (m), one per obstacle."""
        return self.buf.h

    @property
    def binding(self) -> np.ndarray:
        """Index of the binding current estimate per barrier row (-1: none)."""
        return self.buf.binding

    @property
    def counters(self) -> dict[str, int]:
        """The counters by name (safety_filter.core.COUNTERS)."""
        steps, interventions, fallbacks, infeasible, failed = self._counts.tolist()
        return {"steps": steps, "interventions": interventions, "fallbacks": fallbacks,
                "infeasible": infeasible, "solver_failures": failed}  # fmt: skip

    # ------------------------------------------------------------------ the filter
    def filter(self, s: np.ndarray, cmd_nom: object) -> np.ndarray:
        """The command to apply (4,) at plant state s (13,) for the nominal command.

        Returns ``cmd_nom`` itself (as a float64 array, never modified) when no intervention
        is needed, else a new array. Fails closed: a state that is not a finite real (13,)
        vector raises :class:`~safety_filter.errors.StateError`
        (:func:`safety_filter.checks.check_state`), a bad command
        :class:`~safety_filter.errors.CommandError`; nothing is filtered or counted then.
        """
        try:
            ok = state_vector_ok(s)  # a finite float64 (13,) array: read as is
        except (TypeError, ValueError):  # not a 1-D float64 array (numba's dispatch)
            ok = False
        if not ok:
            s = check_state(s)  # the slow way round: converts a real sequence, or raises
        if type(cmd_nom) is np.ndarray and cmd_nom.shape == (4,) and cmd_nom.dtype == np.float64:
            cmd = cmd_nom
        else:
            cmd = check_command(cmd_nom)
        core = self._core
        if core is None:
            check_command(cmd)
            return self._filter_python(s, cmd)
        b = self.buf
        if self._python_margin and b.n_obs:
            code = filter_step(core, s, cmd, True)
            if code == CODE_BAD_COMMAND:
                check_command(cmd)
            if code == CODE_NON_FINITE_STATE:
                return self.note(s, cmd, code)
            apply_python_margins(self.robust, s, b, self.obstacles)
            safe = float((b.A @ b.du_nom - b.bl[4:]).min()) >= 0.0
            code = filter_finish(core, s, safe)
        else:
            code = filter_step(core, s, cmd, False)
        return self.note(s, cmd, code)

    def note_inactive(self) -> None:
        """The state of a sample whose projected nominal met every row (no QP solved)."""
        self.intervened = self.found = self.fallback = False
        self.status = STATUS_INACTIVE
        self.solve_time = self.violation = 0.0
        self.Delta_u = self.buf.du_nom

    def note(self, s: np.ndarray, cmd: np.ndarray, code: int) -> np.ndarray:
        """The state after a compiled step on :attr:`core` at plant state s for the nominal
        cmd that returned ``code`` (booked by :func:`safety_filter.solve.book`, the decision
        in ``core.dec``), and the command to apply."""
        if code == CODE_INACTIVE:
            self.note_inactive()
            return cmd
        if code == CODE_BAD_COMMAND:
            check_command(cmd)  # raises
        dec = self._dec
        if code == CODE_FALLBACK or code == CODE_FALLBACK_APPLIED:
            status = STATUS_FALLBACK
        elif code == CODE_NON_FINITE_STATE:
            status = STATUS_NON_FINITE
        else:
            status = exitflag_status(int(dec[FLAG]))
        found = code == CODE_SOLVED or code == CODE_INTERVENED
        kernel_applied = code != CODE_FALLBACK and code != CODE_FAILED
        return self._note(s, cmd, status, found, kernel_applied)

    def _note(
        self, s: np.ndarray, cmd: np.ndarray, status: str, found: bool, kernel_applied: bool,
        du: np.ndarray | None = None,
    ) -> np.ndarray:  # fmt: skip
        """The state of a booked sample (``_dec``) that was not inactive, and the command to
        apply: ``cmd`` itself, the kernel's ``out`` (``kernel_applied``), the command of a
        solution ``du`` found in Python, or else the fallback (or hold) computed here."""
        b = self.buf
        d = self._dec.tolist()
        fb = d[FELL_BACK] > 0.0
        self.status, self.found, self.fallback = status, found, fb
        self.solve_time = d[SOLVE_TIME]
        if d[INTERVENED] == 0.0:
            self.intervened, self.violation, self.Delta_u = False, 0.0, b.du_nom
            return cmd
        self.intervened = True
        if kernel_applied:
            self.violation, self.Delta_u = d[VIOLATION], b.du
            return b.out.copy()
        if du is None:
            du, viol = fallback_change(b.A, b.bu, b.bl, 0, b.n_obs, fb)
        else:
            viol = d[VIOLATION]
        self.violation, self.Delta_u = viol, du
        out = np.empty(4)
        out[0] = s[MU1] + du[0]
        out[1] = s[MU2] + du[1]
        out[2] = wrap_angle(s[ALPHA1] + du[2])
        out[3] = wrap_angle(s[ALPHA2] + du[3])
        return out

    def _filter_python(self, s: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        """:meth:`filter` through the backend's Python ``solve`` (any backend), booked by
        the compiled path's :func:`safety_filter.solve.book`."""
        b = self.buf
        if not (np.isfinite(s[PLANT]).all()):  # fail closed, as the compiled step
            fail_closed(s, b.work, b.n_obs, self._dec)
            book(self._counts, self._dec, CODE_NON_FINITE_STATE, b.n_obs)
            return self.note(s, cmd, CODE_NON_FINITE_STATE)
        worst = filter_build(self._build_core, s, cmd)
        if self._python_margin and b.n_obs:
            apply_python_margins(self.robust, s, b, self.obstacles)
            worst = float((b.A @ b.du_nom - b.bl[4:]).min())
        safe = worst >= 0.0 or b.n_obs == 0
        dec = self._dec
        dec[SAFE], dec[FLAG], dec[SOLVE_TIME], dec[VIOLATION] = float(safe), 0.0, 0.0, 0.0
        if safe and not self._always:
            book(self._counts, dec, CODE_INACTIVE, b.n_obs)
            self.note_inactive()
            return cmd
        du, _, status, found, _, dt, viol = solve_arrays(
            b.Hq, b.f, b.A, b.bu, b.bl, b.feas, 0, self.backend
        )
        if found:
            code = CODE_INTERVENED if not safe else CODE_SOLVED
        else:
            code = CODE_FALLBACK if status == STATUS_FALLBACK else CODE_FAILED
            dec[FLAG] = -1.0 if status == STATUS_INFEASIBLE else 0.0
        dec[SOLVE_TIME], dec[VIOLATION] = dt, viol
        book(self._counts, dec, code, b.n_obs)
        return self._note(s, cmd, status, found, False, du)

    def solution(self) -> QPSolution:
        """The last sample as a record (allocates)."""
        return QPSolution(
            Delta_u=np.array(self.Delta_u), slack=np.zeros(0), h=self.buf.h.copy(),
            binding_estimate=self.buf.binding.copy(), status=self.status, found=self.found,
            fallback=self.fallback, solve_time=self.solve_time, violation=self.violation,
        )  # fmt: skip

    def info(self, nominal: np.ndarray, applied: np.ndarray) -> dict[str, object]:
        """The per-sample report (see :class:`safety_filter.shield.Shield` for the keys)."""
        return {
            "nominal_command": np.array(nominal),
            "applied_command": np.array(applied),
            "intervened": self.intervened,
            "qp_status": self.status,
            "solve_time": self.solve_time,
            "slack": self.violation,
            "h": self.buf.h.copy(),
            "binding_estimate": self.buf.binding.copy(),
            "fallback": self.fallback,
            "counters": self.counters,
        }
