"""The invariant shield for one ASVFerry env with the per-sample interface of a CBF filter.

:class:`InvariantCommandFilter` couples :class:`InvariantFilter` with the ``refine``
barrier's CBF-QP (:func:`refine_qp`) for the vessel, thrusters, obstacles and sample time of
an env, and offers what :class:`~safety_filter.shielded_policy.ShieldedPolicy` reads of
:class:`~safety_filter.filter.RobustCBFFilter`: :meth:`filter`, :attr:`intervened`,
:meth:`info`, :meth:`set_obstacles`, :meth:`reset_counters` and :attr:`robust` (whose
``U_c_hat`` is the bound the current warning compares with). Each :meth:`filter` call is
one physics sample of the shield (its decision period counts samples): a second call at
the same env time returns the first call's command, and a call after more than one sample
(the env stepped without the shield) raises :class:`~safety_filter.errors.StateError`;
:func:`check_one_sample_per_call` refuses an env that repeats each action.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from safety_filter.checks import check_state
from safety_filter.errors import ParameterError, StateError
from safety_filter.filter import RobustCBFFilter
from safety_filter.invariant.decide import S_BACKUP, S_FAR, S_HELD
from safety_filter.invariant.filter import InvariantFilter
from safety_filter.invariant.params import InvariantParams
from safety_filter.named import barrier_config
from safety_filter.solvers import DEFAULT_SOLVER

__all__ = [
    "SAMPLE_STATUS", "InvariantCommandFilter", "check_no_qp_arguments", "check_one_sample_per_call",
    "refine_qp",
]  # fmt: skip

#: ``qp_status`` of a sample: the far certificate passed the nominal, a verified command
#: (held over the decision period), or the backup
SAMPLE_STATUS = {S_FAR: "far", S_HELD: "verified", S_BACKUP: "backup"}


def refine_qp(base: Any, params: InvariantParams) -> RobustCBFFilter | None:
    """The ``refine`` barrier's CBF-QP for the env ``base`` (None if ``params.refine`` is
    None): its output is the first candidate of each decision."""
    if params.refine is None:
        return None
    robust, cbf = barrier_config(params.refine)
    return RobustCBFFilter(
        base.vessel, base.thruster_params, base.obstacles, T=base.dt, robust=robust, cbf=cbf
    )


def check_no_qp_arguments(barrier: str, cbf: Any, robust: Any, solver: Any) -> None:
    """ParameterError if a shield named ``barrier="invariant"`` is also given the CBF-QP's
    ``cbf``, ``robust`` or a ``solver`` other than the default (they do not apply to it)."""
    given = {"cbf": cbf, "robust": robust, "solver": None if solver == DEFAULT_SOLVER else solver}
    extra = {k: v for k, v in given.items() if v is not None}
    if extra:
        raise ParameterError(
            f"barrier={barrier!r} takes no {sorted(extra)} (got {extra!r}): the invariant "
            "shield is set by params=InvariantParams(...)"
        )


def check_one_sample_per_call(env: Any, who: str) -> None:
    """ParameterError if a wrapper of ``env`` repeats each action over several samples (an
    ``ActionRepeat`` with repeat > 1): a shield called once per action would hold its
    command for more samples than its decision verified."""
    e = env
    while e is not None:
        repeat = getattr(e, "repeat", 1)
        if isinstance(repeat, (int, np.integer)) and repeat > 1:
            raise ParameterError(
                f"{who} with the invariant barrier filters once per call, but "
                f"{type(e).__name__} repeats each action {int(repeat)} samples; put the "
                "shield inside the repeat (ActionRepeat(Shield(env, barrier='invariant'), k))"
            )
        e = getattr(e, "env", None)


class InvariantCommandFilter:
    """The invariant shield over the env ``base`` (an ASVFerryEnv) with ``params``."""

    def __init__(self, base: Any, params: InvariantParams | None = None) -> None:
        if params is not None and not isinstance(params, InvariantParams):
            raise ParameterError(
                f"the invariant barrier takes InvariantParams, got {type(params).__name__}"
            )
        self.params = params if params is not None else InvariantParams()
        self._base = base
        self.core: InvariantFilter
        self._qp: RobustCBFFilter | None = None
        self.solve_time = 0.0
        self.set_obstacles(base.obstacles)

    @property
    def robust(self) -> InvariantParams:
        """The parameters, whose ``U_c_hat`` (m/s) bounds the current (the warning's bound)."""
        return self.params

    def set_obstacles(self, obstacles: object) -> None:
        """Rebuild for the obstacle rows (x m, y m, r_obs m); the next call decides afresh."""
        b = self._base
        self.core = InvariantFilter(b.vessel, b.thruster_params, obstacles, self.params, b.dt)
        qp = refine_qp(b, self.params)
        if qp is not None:
            qp.set_obstacles(self.core.obstacles)
        self._qp = qp
        self.reset_counters()

    def reset_counters(self) -> None:
        """Start a new run (the next call decides) and zero the counters."""
        self.core.reset()
        self._counts = {"steps": 0, "interventions": 0, "fallbacks": 0, "infeasible": 0}
        self._t_last: float | None = None
        self._last = np.zeros(4)

    @property
    def intervened(self) -> bool:
        """True if the last command is the backup or differs from its decision's nominal."""
        return self.core.in_backup or self.core.modified

    @property
    def counters(self) -> dict[str, int]:
        """A copy of the cumulative counters (the Shield's keys: steps, interventions, ...)."""
        return dict(self._counts)

    def filter(self, s: np.ndarray, nominal: np.ndarray) -> np.ndarray:
        """The command (4,) to apply at the plant state s (13,) for this sample's nominal."""
        s = check_state(s)
        t, dt = float(self._base.t), self._base.dt
        if self._t_last is not None:
            if t == self._t_last:
                return self._last.copy()  # the same sample again
            if abs(t - self._t_last - dt) > 1e-6 * dt:
                raise StateError(
                    f"the invariant shield filters every sample, but the env went from "
                    f"t = {self._t_last} s to t = {t} s (dt = {dt} s) since its last command"
                )
        self._t_last = t
        qp = self._qp
        t0 = time.perf_counter()
        refine = None if qp is None else (lambda u: qp.filter(s, u))
        cmd = self.core.command(s, nominal, refine)
        self.solve_time = time.perf_counter() - t0
        c = self._counts
        c["steps"] += 1
        c["interventions"] += self.intervened
        c["fallbacks"] += self.core.in_backup
        self._last = cmd.copy()
        return cmd

    def info(self, nominal: np.ndarray, applied: np.ndarray) -> dict[str, object]:
        """The per-sample report: the keys of :class:`~safety_filter.shield.Shield` that
        apply (``qp_status``: :data:`SAMPLE_STATUS` of the sample's kind)."""
        f = self.core
        status = SAMPLE_STATUS[f.sample_code]
        return {
            "nominal_command": np.array(nominal),
            "applied_command": np.array(applied),
            "intervened": self.intervened,
            "qp_status": status,
            "solve_time": self.solve_time,
            "fallback": f.in_backup,
            "decisions": f.decisions,
            "rejections": f.rejections,
            "counters": self.counters,
        }
