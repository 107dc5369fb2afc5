"""Named barrier configurations: ``"<robust term>[+lag]"``.

The benchmark, the sweeps and the trainer name a shield or a controller's barrier by one
string: the robust term of (61d) (a :mod:`safety_filter.robust` registry name such as
``"paper"`` or ``"full"``), optionally followed by ``"+lag"`` for the thrust-lag barrier with
k_tau = :data:`safety_filter.thrust_lag.K_TAU` (:mod:`safety_filter.thrust_lag`).
"""

from __future__ import annotations

from safety_filter.errors import ParameterError
from safety_filter.params import CBFParams
from safety_filter.robust import robust_names
from safety_filter.thrust_lag import K_TAU

__all__ = ["barrier_config"]


def barrier_config(name: str) -> tuple[str, CBFParams]:
    """(robust term, barrier parameters) of a name such as ``"full+lag"``.

    Raises :class:`~safety_filter.errors.ParameterError` naming the valid forms.
    """
    if not isinstance(name, str):
        raise ParameterError(f"barrier name must be a string, got {name!r}")
    robust, plus, variant = name.partition("+")
    if robust not in robust_names() or (plus and variant != "lag"):
        raise ParameterError(
            f"unknown barrier {name!r}; expected '<robust>' or '<robust>+lag' with <robust> "
            f"one of {sorted(robust_names())}"
        )
    return robust, CBFParams(k_tau=K_TAU if variant == "lag" else 0.0)
