"""The search: CMA-ES with restarts over the start set and policy parameters, and a uniform
Monte Carlo over the same set, evaluated in parallel.

Adversarial runs: ``restarts`` CMA-ES runs per policy family (``cma``'s ask/tell, the unit
cube as box constraints, x0 uniform at random, sigma0 = 0.3), the families taken in turn and
the population doubled in every round (IPOP); a run that stops early hands its budget on to
the next. The objective is the episode's min d (57) (a collision is d < 0), skipping the
first seconds unless they collide (:attr:`benchmarks.falsify.case.Outcome.objective`); a
candidate whose start could not be put in the safe set scores :data:`PENALTY`. Monte Carlo:
candidates uniform in the unit cube, the families in turn.

Every candidate is one call of :func:`benchmarks.falsify.episode.evaluate` (a pure function
of the vector and the seed) on a :class:`benchmarks.backend.Backend`: local worker processes
(or this process for one worker) or Ray, with the same results. With a
:class:`benchmarks.journal.Journal` every evaluation is kept as it arrives; a resumed search
replays the same deterministic steps and takes the journalled evaluations instead of running
them again.
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from benchmarks.backend import Backend
from benchmarks.falsify.degrade import check_degradation, start_box
from benchmarks.falsify.episode import Evaluation, Task, evaluate
from benchmarks.falsify.errors import FalsifyError
from benchmarks.falsify.policies import DEFAULT_FAMILIES, family
from benchmarks.falsify.space import SCENARIO_DIM, StartBox
from benchmarks.journal import Journal

__all__ = ["KINDS", "PENALTY", "SearchConfig", "SearchResult", "Tally", "run_search"]

logger = logging.getLogger("benchmarks.falsify")

PENALTY = 1e3  # m, objective of a candidate whose start is not in the safe set
SIGMA0 = 0.3  # initial CMA-ES step size in the unit cube
KINDS = ("adversarial", "monte_carlo")


@dataclass(frozen=True)
class SearchConfig:
    """One falsifier run (episode counts, seconds, SI units)."""

    barrier: str
    budget: int  # adversarial episodes
    mc: int  # Monte Carlo episodes
    seed: int = 0
    workers: int = 1
    horizon: float = 120.0  # s, adversarial episodes
    mc_horizon: float = 60.0  # s, Monte Carlo episodes
    families: tuple[str, ...] = DEFAULT_FAMILIES
    restarts: int = 2  # CMA-ES runs per family
    keep: int = 10  # worst cases kept per kind
    decision_period: float = 0.1  # s
    box: StartBox | None = None  # None: the degradation's (degrade.start_box)
    degrade: str = "none"  # benchmarks.falsify.degrade.DEGRADATIONS
    U_c_hat: float | None = None  # m/s, the shield's current bound (None: its default)

    def __post_init__(self) -> None:
        if self.box is None:
            object.__setattr__(self, "box", start_box(check_degradation(self.degrade)))
        for name in ("budget", "mc", "workers", "restarts", "keep", "seed"):
            v = getattr(self, name)
            lo = 1 if name in ("workers", "restarts") else 0
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise FalsifyError(f"{name} must be an integer >= {lo}, got {v!r}")
        if not self.families:
            raise FalsifyError("families must name at least one policy family")
        for f in self.families:
            family(f)
        for name in ("horizon", "mc_horizon", "decision_period"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise FalsifyError(f"{name} must be a positive number of seconds, got {v!r}")


@dataclass
class Tally:
    """Counts and extremes of one kind of episode, and its worst cases (by the objective:
    collisions first, then the smallest min d after the first seconds)."""

    keep: int
    episodes: int = 0
    rejected: int = 0  # candidates whose start could not be put in the safe set
    collisions: int = 0
    min_d: float = math.inf  # m
    min_objective: float = math.inf  # m, of Outcome.objective (min d after the first seconds)
    min_h: float = math.inf  # m
    min_point_d: float = math.inf  # m, of d (57) of the reference point
    _worst: list[tuple[float, int, Evaluation]] = field(default_factory=list)

    def add(self, ev: Evaluation) -> None:
        self.episodes += 1
        if ev.status != "ok" or ev.outcome is None:
            self.rejected += 1
            return
        o = ev.outcome
        self.collisions += o.collided
        self.min_d = min(self.min_d, o.min_d)
        self.min_objective = min(self.min_objective, o.objective)
        self.min_h = min(self.min_h, o.min_h)
        if math.isfinite(o.min_point_d):
            self.min_point_d = min(self.min_point_d, o.min_point_d)
        item = (-o.objective, self.episodes, ev)  # a max-heap of the smallest objectives
        if len(self._worst) < self.keep:
            heapq.heappush(self._worst, item)
        elif self.keep and item[0] > self._worst[0][0]:
            heapq.heapreplace(self._worst, item)

    def worst(self) -> list[Evaluation]:
        """The kept cases, worst (smallest objective) first."""
        return [ev for _, _, ev in sorted(self._worst, key=lambda t: (-t[0], t[1]))]


@dataclass
class SearchResult:
    config: SearchConfig
    tallies: dict[str, Tally]
    wall: float = 0.0  # s
    cma_runs: int = 0
    finished: bool = False


class _Progress:
    """tqdm when importable, else a log line every 10 % of the episodes."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.done, self._next = total, 0, 0.1
        self._bar = None
        if enabled:
            try:
                from tqdm import tqdm
            except ImportError:
                pass
            else:
                self._bar = tqdm(total=total, desc="episodes", unit="ep")
        self._log = enabled and self._bar is None

    def update(self, collisions: int) -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.update()
            self._bar.set_postfix(collisions=collisions, refresh=False)
        elif self._log and self.total and self.done >= self._next * self.total:
            logger.info("%d / %d episodes, %d collisions", self.done, self.total, collisions)
            self._next += 0.1

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _dim(name: str) -> int:
    return SCENARIO_DIM + family(name).n_params()


def _objective(ev: Evaluation) -> float:
    return ev.outcome.objective if ev.status == "ok" and ev.outcome is not None else PENALTY


def run_search(
    cfg: SearchConfig,
    progress: bool = True,
    checkpoint: Callable[[SearchResult], None] | None = None,
    backend: Backend | None = None,
    journal: Journal | None = None,
) -> SearchResult:
    """Run the adversarial search and the Monte Carlo of ``cfg``; ``checkpoint`` is called
    with the partial result after every CMA-ES generation and Monte Carlo batch. ``backend``
    (default: ``cfg.workers`` local processes) runs the episodes; ``journal`` keeps them."""
    import cma

    res = SearchResult(cfg, {k: Tally(cfg.keep) for k in KINDS})
    t0 = time.perf_counter()
    bar = _Progress(cfg.budget + cfg.mc, progress)
    runner = (backend or Backend("process", cfg.workers)).open()

    def consume(kind: str, tasks: Sequence[Task]) -> list[Evaluation]:
        out = []
        for ev in runner.map(evaluate, tasks, journal):
            res.tallies[kind].add(ev)
            out.append(ev)
            bar.update(sum(t.collisions for t in res.tallies.values()))
        res.wall = time.perf_counter() - t0
        if checkpoint is not None:
            checkpoint(res)
        return out

    def tasks(kind: str, fam: str, zs: Iterable[np.ndarray], horizon: float) -> list[Task]:
        return [Task(cfg.barrier, fam, tuple(float(x) for x in z), cfg.seed, horizon, kind,
                     cfg.decision_period, cfg.box, cfg.degrade, cfg.U_c_hat)
                for z in zs]  # fmt: skip

    try:
        nf = len(cfg.families)
        planned = cfg.restarts * nf
        used, i = 0, 0
        while used < cfg.budget:
            fam = cfg.families[i % nf]
            dim = _dim(fam)
            rng = np.random.default_rng([cfg.seed, i])
            popsize = (4 + int(3 * math.log(dim))) * 2 ** (i // nf)
            es = cma.CMAEvolutionStrategy(
                rng.uniform(size=dim), SIGMA0,
                {"bounds": [0.0, 1.0], "popsize": popsize, "verbose": -9,
                 "seed": int(rng.integers(1, 2**31 - 1))},
            )  # fmt: skip
            allowance = math.ceil((cfg.budget - used) / max(1, planned - i))
            run_used = 0
            while run_used < allowance and not es.stop():
                X = es.ask()
                take = min(len(X), allowance - run_used)
                evs = consume("adversarial", tasks("adversarial", fam, X[:take], cfg.horizon))
                if take == len(X):
                    es.tell(X, [_objective(ev) for ev in evs])
                run_used += take
            used += run_used
            i += 1
            res.cma_runs = i
        rng = np.random.default_rng([cfg.seed, 2**20])
        batch = max(4, 4 * runner.slots)  # the batch size does not change the draws
        for j0 in range(0, cfg.mc, batch):
            group: list[Task] = []
            for j in range(j0, min(cfg.mc, j0 + batch)):
                fam = cfg.families[j % len(cfg.families)]
                group += tasks("monte_carlo", fam, [rng.uniform(size=_dim(fam))], cfg.mc_horizon)
            consume("monte_carlo", group)
        res.finished = True
    finally:
        runner.close()
        bar.close()
        res.wall = time.perf_counter() - t0
    return res
