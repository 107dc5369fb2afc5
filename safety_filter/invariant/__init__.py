"""A shield that keeps a declared safe set forward invariant (backup rollouts, exact plant).

See ``docs/invariance.md``. :class:`InvariantFilter` is the pure filter (safe set margin,
``contains``, the per-sample decision); :class:`InvariantShield` wraps an ``ASVFerry-v0``.

Not the default shield: the barrier name ``"invariant"`` builds it
(``Shield(env, barrier="invariant")``, ``ShieldedPolicy(policy, env, barrier="invariant")``,
the benchmark's opt-in row ``shield(invariant)+clf-qp``, the falsifier's ``--barrier
invariant``). Its invariance argument rests on assumptions that are checked numerically,
not proven (``docs/invariance.md`` names them), and an accepted decision near an obstacle
costs milliseconds.
"""

from __future__ import annotations

from safety_filter.invariant.filter import InvariantFilter
from safety_filter.invariant.params import InvariantParams, current_cover
from safety_filter.invariant.wrapper import InvariantShield

__all__ = ["InvariantFilter", "InvariantParams", "InvariantShield", "current_cover"]
