"""Named barrier configurations: ``"<robust term>[+lag]"``.

The benchmark, the sweeps, the trainer, :class:`~safety_filter.shield.Shield` and
:class:`~safety_filter.shielded_policy.ShieldedPolicy` name a shield or a controller's
barrier by one string: the robust term of (61d) (a :mod:`safety_filter.robust` registry name
such as ``"paper"`` or ``"full"``), optionally followed by ``"+lag"`` for the thrust-lag
barrier with k_tau = :data:`safety_filter.thrust_lag.K_TAU` (:mod:`safety_filter.thrust_lag`).
"""

from __future__ import annotations

from safety_filter.errors import ParameterError
from safety_filter.params import CBFParams, RobustParams
from safety_filter.robust import RobustTerm, robust_names
from safety_filter.thrust_lag import K_TAU

__all__ = [
    "DEFAULT_BARRIER", "DEFAULT_ROBUST", "INVARIANT", "barrier_config", "is_invariant",
    "resolve_barrier",
]  # fmt: skip

#: The strongest barrier of the project, the shields' default: the full-mismatch robust
#: term with the thrust-lag barrier (docs/robust_barrier.md).
DEFAULT_BARRIER = "full+lag"

#: The robust term of a shield given only ``cbf=`` (the robust term of DEFAULT_BARRIER).
DEFAULT_ROBUST = "full"

#: The name of the invariant shield (backup rollouts on the exact plant, docs/invariance.md).
INVARIANT = "invariant"


def is_invariant(barrier: object) -> bool:
    """True if ``barrier`` names the invariant shield (:data:`INVARIANT`)."""
    return isinstance(barrier, str) and barrier == INVARIANT


def barrier_config(name: str) -> tuple[str, CBFParams]:
    """(robust term, barrier parameters) of a name such as ``"full+lag"``.

    Raises :class:`~safety_filter.errors.ParameterError` naming the valid forms.
    """
    if not isinstance(name, str):
        raise ParameterError(f"barrier name must be a string, got {name!r}")
    if name == INVARIANT:
        raise ParameterError(
            f"{name!r} names the invariant shield, not a CBF-QP barrier: build it with "
            "Shield(env, barrier='invariant') or ShieldedPolicy(policy, env, "
            "barrier='invariant'); a QP barrier is '<robust>' or '<robust>+lag'"
        )
    robust, plus, variant = name.partition("+")
    if robust not in robust_names() or (plus and variant != "lag"):
        raise ParameterError(
            f"unknown barrier {name!r}; expected '<robust>' or '<robust>+lag' with <robust> "
            f"one of {sorted(robust_names())}"
        )
    return robust, CBFParams(k_tau=K_TAU if variant == "lag" else 0.0)


def resolve_barrier(
    barrier: str | None,
    robust: RobustParams | RobustTerm | str | None,
    cbf: CBFParams | None,
) -> tuple[RobustParams | RobustTerm | str, CBFParams | None]:
    """The (robust, cbf) arguments of the filter from a shield's ``barrier``/``robust``/``cbf``.

    - ``barrier`` (a name for :func:`barrier_config`) sets both; giving ``robust`` or ``cbf``
      as well is a :class:`~safety_filter.errors.ParameterError` (they would conflict);
    - ``robust`` and/or ``cbf`` alone: as given, ``robust`` defaulting to
      :data:`DEFAULT_ROBUST` and ``cbf`` to ``CBFParams()`` (no thrust lag);
    - none of them: :data:`DEFAULT_BARRIER`.
    """
    if barrier is not None:
        if robust is not None or cbf is not None:
            raise ParameterError(
                f"give barrier={barrier!r} or robust=/cbf=, not both (got robust={robust!r}, "
                f"cbf={cbf!r}); robust= and cbf= set custom barrier parameters"
            )
        return barrier_config(barrier)
    if robust is None and cbf is None:
        return barrier_config(DEFAULT_BARRIER)
    return (robust if robust is not None else DEFAULT_ROBUST), cbf
