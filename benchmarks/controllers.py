"""The benchmark's controller line-up: stable names and how each closed loop is built.

A name is ``[shield(<barrier>)+]<nominal>``: the nominal policy alone, or with the robust
CBF shield (:class:`safety_filter.shield.Shield`, filtering every 0.01 s physics step) with
the barrier ``"paper"`` (the paper's P estimates (27)), ``"full"`` (the full-mismatch bound
valid for every current direction) or ``"full+lag"`` (the same with the thrust-lag barrier
that includes the thruster state, :mod:`safety_filter.thrust_lag`); see
:func:`safety_filter.named.barrier_config`. Nominal policies:

- ``clf-cbf-qp/<barrier>``: the paper's unified robust CLF-CBF-QP (61)
  (:class:`baselines.clf_cbf_qp.CLFCBFQP`), barrier "paper", "full", "full+lag" or "none";
  ``clf-cbf-qp/full+aw`` adds the anti-windup of :data:`ANTI_WINDUP` (not in the paper);
- ``clf-qp``: the CLF-QP tracker alone, no barrier (:class:`baselines.clf_qp.CLFQP`);
- ``dp-allocation``: decoupled DP PID + pseudo-inverse allocation
  (:class:`baselines.dp_allocation.DPAllocation`); under the "full+lag" shield it is the
  tracking law that a residual-action agent (:mod:`asv_gym.residual`) adds its force to;
- ``ppo``: the shipped PPO agent (:mod:`benchmarks.agent`), with the action repeat of its
  metadata; "shield(full+lag)+ppo" is the agent as trained;
- ``random``: uniform random actions in [-1, 1]^4, each held :data:`RANDOM_HOLD` s.

Model-based controllers decide every physics step (T = dt = 0.01 s). A :class:`Rig` is a
built closed loop: the env stack below the decision-rate wrapper, the decision period in
physics steps, and the policy (SB3's ``predict`` seam).
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from asv_gym.env import ASVFerryEnv
from asv_gym.scenario import Scenario
from safety_filter.named import barrier_config
from safety_filter.shield import Shield

if TYPE_CHECKING:
    from baselines.closed_loop import ClosedLoop
    from safety_filter.repeat import FusedChain

__all__ = [
    "CONTROLLERS",
    "INVARIANT",
    "RANDOM_HOLD",
    "ControllerSpec",
    "RandomPolicy",
    "Rig",
    "build_rig",
    "controller_names",
    "select_controllers",
]

#: Conditional integration of the "+aw" controller: integrate while |y_1| <= 1 m, |y_2| <= 5 deg.
ANTI_WINDUP = (1.0, math.radians(5.0))

#: Shield name of the invariant shield (:class:`safety_filter.invariant.InvariantShield`,
#: docs/invariance.md); its rows are opt-in: it costs about 0.5 ms per physics step near an
#: obstacle.
INVARIANT = "invariant"

#: Hold time (s) of each random action: long enough to move the thrusters (30 deg/s).
RANDOM_HOLD = 2.0


@dataclass(frozen=True)
class ControllerSpec:
    """One row of the benchmark: ``nominal`` policy kind, its barrier name ``robust``
    (CLF-CBF-QP only) and the ``shield``'s barrier name (None: no shield)."""

    name: str
    nominal: str
    robust: str | None = None
    shield: str | None = None
    description: str = ""
    anti_windup: bool = False
    opt_in: bool = False  # run only when selected by name or pattern (slow rows)

    @property
    def needs_agent(self) -> bool:
        return self.nominal == "ppo"


def _spec(
    nominal: str,
    shield: str | None = None,
    robust: str | None = None,
    aw: bool = False,
    opt_in: bool = False,
) -> ControllerSpec:
    base = f"{nominal}/{robust}" if robust else nominal
    base += "+aw" if aw else ""
    name = f"shield({shield})+{base}" if shield else base
    desc = {
        "clf-cbf-qp": f"unified robust CLF-CBF-QP (61), robust term {robust!r}",
        "clf-qp": "CLF-QP tracker, no barrier",
        "dp-allocation": "DP PID + pseudo-inverse allocation, no barrier",
        "ppo": "shipped PPO agent",
        "random": f"uniform random actions held {RANDOM_HOLD:g} s",
    }[nominal]
    if aw:
        desc += ", anti-windup by conditional integration"
    if shield == INVARIANT:
        desc += ", invariant shield (backup rollouts, safety_filter.invariant)"
    elif shield:
        desc += f", shield with robust term {shield!r}"
    return ControllerSpec(name, nominal, robust, shield, desc, aw, opt_in)


#: Every controller of the benchmark, in table order.
CONTROLLERS: dict[str, ControllerSpec] = {
    s.name: s
    for s in (
        _spec("clf-cbf-qp", robust="paper"),
        _spec("clf-cbf-qp", robust="full"),
        _spec("clf-cbf-qp", robust="full", aw=True),
        _spec("clf-cbf-qp", robust="full+lag"),
        _spec("clf-cbf-qp", robust="none"),
        _spec("clf-qp"),
        _spec("clf-qp", shield="paper"),
        _spec("clf-qp", shield="full"),
        _spec("clf-qp", shield="full+lag"),
        _spec("clf-qp", shield=INVARIANT, opt_in=True),
        _spec("dp-allocation"),
        _spec("dp-allocation", shield="full+lag"),
        _spec("ppo"),
        _spec("ppo", shield="full"),
        _spec("ppo", shield="full+lag"),
        _spec("ppo", shield="paper"),
        _spec("random", shield="full"),
        _spec("random", shield="full+lag"),
        _spec("random", shield="paper"),
    )
}


def controller_names() -> list[str]:
    return list(CONTROLLERS)


def select_controllers(patterns: Iterable[str] | None) -> list[ControllerSpec]:
    """The controllers matching any of ``patterns`` (exact names or shell patterns such as
    ``"clf-cbf-qp/*"``), in table order; None selects all. Raises ValueError naming the
    valid names when a pattern matches nothing. Opt-in rows (``shield(invariant)+...``) run
    only when a pattern names them: by their exact name, or a pattern with "invariant"."""
    if patterns is None:
        return [s for s in CONTROLLERS.values() if not s.opt_in]
    chosen: set[str] = set()
    for pat in patterns:
        pat = pat.strip()
        hits = [
            n
            for n, s in CONTROLLERS.items()
            if n == pat or (fnmatch.fnmatchcase(n, pat) and (not s.opt_in or INVARIANT in pat))
        ]
        if not hits:
            raise ValueError(
                f"unknown controller {pat!r}; choose from {', '.join(CONTROLLERS)} "
                "(shell patterns such as 'shield(*)+clf-qp' are allowed)"
            )
        chosen.update(hits)
    return [s for n, s in CONTROLLERS.items() if n in chosen]


class RandomPolicy:
    """Uniform random normalised actions, each held ``hold`` seconds of the bound env's time
    (SB3's ``predict`` seam). Seeded: the same seed gives the same action sequence."""

    def __init__(self, env: gym.Env, seed: int | np.random.SeedSequence, hold: float = RANDOM_HOLD):
        if not hold > 0.0:
            raise ValueError(f"hold must be positive, got {hold!r} s")
        self.env = env
        self.hold = float(hold)
        self._seed = seed
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.default_rng(self._seed)
        self._next = -np.inf
        self._action = np.zeros(4, dtype=np.float32)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        t = float(self.env.unwrapped.t)
        if t >= self._next:
            self._action = self.rng.uniform(-1.0, 1.0, 4).astype(np.float32)
            self._next = t + self.hold - 1e-9
        return self._action.copy(), state


@dataclass
class Rig:
    """A built closed loop. ``env`` is the stack below the decision-rate wrapper (every step
    is one physics step); the runner applies ``ActionRepeat(repeat)`` when repeat > 1.
    ``qp`` is the nominal controller's QP (for solve times) or None; ``shielded`` says
    whether ``info["shield"]`` is reported. ``chain``: the fused decision loop declared
    below ``env`` (:class:`safety_filter.repeat.FusedChain`; ``env`` is then the
    :class:`train.wrappers.SafetyInfo` it delegates through, always wrapped in the
    ``ActionRepeat``, and the loop writes the per-step record), or None. ``loop``: the
    compiled closed loop of a CLF-(CBF-)QP controller on ``env``
    (:class:`baselines.closed_loop.ClosedLoop`, which writes the record), or None."""

    env: gym.Env
    policy: Any
    repeat: int = 1
    qp: Any = None
    shielded: bool = False
    counters: Callable[[], dict[str, int]] | None = None
    chain: FusedChain | None = None
    loop: ClosedLoop | None = None


def _model_based(spec: ControllerSpec, scenario: Scenario, seed: int, fused: bool) -> Rig:
    from baselines.clf_cbf_qp import CLFCBFQP
    from baselines.clf_qp import CLFQP
    from baselines.dp_allocation import DPAllocation

    base = ASVFerryEnv(scenario=scenario)
    env: gym.Env = base
    if spec.shield == INVARIANT:
        from safety_filter.invariant import InvariantShield

        env = InvariantShield(env)
    elif spec.shield:
        robust, cbf = barrier_config(spec.shield)
        env = Shield(env, robust=robust, cbf=cbf)
    if spec.nominal == "clf-cbf-qp":
        from safety_filter.params import CLFParams

        clf = CLFParams(integrate_below=ANTI_WINDUP) if spec.anti_windup else None
        robust, cbf = barrier_config(spec.robust)
        pol: Any = CLFCBFQP(env, robust=robust, cbf=cbf, clf=clf)
    elif spec.nominal == "clf-qp":
        pol = CLFQP(env)
    elif spec.nominal == "dp-allocation":
        pol = DPAllocation(env)
    elif spec.nominal == "random":
        pol = RandomPolicy(env, np.random.SeedSequence([seed, 0x5EED]))
    else:
        raise ValueError(f"{spec.name!r} is not a model-based controller")
    qp = getattr(pol, "qp", None)
    counters = getattr(type(pol), "counters", None)
    loop = None
    if fused and isinstance(pol, (CLFCBFQP, DPAllocation)) and spec.shield != INVARIANT:
        from baselines.closed_loop import ClosedLoop

        loop = ClosedLoop(pol, base, env if spec.shield else None)
    return Rig(
        env,
        pol,
        1,
        None if loop is not None else qp,
        spec.shield is not None,
        (lambda: pol.counters) if counters is not None else None,
        loop=loop,
    )


def build_rig(
    spec: ControllerSpec,
    scenario: Scenario,
    seed: int,
    agent: str | Path | None = None,
    fused: bool = True,
) -> Rig:
    """The closed loop of ``spec`` on ``scenario``; ``seed`` seeds the random policy;
    ``agent`` is the PPO agent's path (PPO rows only), run in the fused decision loop
    unless ``fused`` is False (:func:`benchmarks.agent.ppo_rig`; the same episode); a
    CLF-(CBF-)QP or DP controller (without the invariant shield) likewise runs in its compiled
    closed loop (:class:`baselines.closed_loop.ClosedLoop`) unless ``fused`` is False."""
    if spec.needs_agent:
        from benchmarks.agent import ppo_rig

        if agent is None:
            raise ValueError(f"{spec.name!r} needs an agent path")
        return ppo_rig(agent, scenario, spec.shield, fused)
    return _model_based(spec, scenario, seed, fused)


def names_needing_agent(specs: Sequence[ControllerSpec]) -> list[str]:
    return [s.name for s in specs if s.needs_agent]
