"""The controller benchmark: every controller on the paper scenario and a randomised suite.

Usage::

    python benchmarks/benchmark.py                        # default suite, all cores
    python benchmarks/benchmark.py --quick                # 2 scenarios of 240 s
    python benchmarks/benchmark.py --suite-size 40 --seed 3 --workers 2 --out results/big
    python benchmarks/benchmark.py --controllers 'clf-cbf-qp/*' 'shield(full)+clf-qp'
    python benchmarks/benchmark.py --backend ray --address auto   # on a Ray cluster
    python benchmarks/benchmark.py --resume                       # after an interrupt
    python benchmarks/benchmark.py --heldout --controllers 'clf-cbf-qp/full+lag'

Runs each selected controller (:mod:`benchmarks.controllers`) on the fixed paper scenario
and on ``--suite-size`` randomised scenarios (:mod:`benchmarks.suite`), or with
``--heldout`` on the 32 scenarios of the held-out suite (``benchmarks.suite.HELDOUT``: seeds
never used in training or model selection; 1-3 obstacles on and off the path), episodes in
parallel over ``--workers`` processes or Ray tasks (``--backend ray``, on a new local
instance or the cluster of ``--address``: :mod:`benchmarks.backend`; the same table either
way); computes the metrics of
:mod:`benchmarks.metrics`; prints two tables and writes to ``--out`` (default ``results/``):
``benchmark.csv`` (one row per controller: suite summary and paper episode), ``episodes.csv``
(one row per episode), the plots ``tracks_paper.png``, ``barrier_paper.png``,
``suite_bars.png``, and last ``benchmark.json`` (settings, cases, summary, episodes, skipped
rows, the git commit, and the SHA-256 of every file of the set: :mod:`benchmarks.results`).
Every file is written to a temporary name and renamed; the previous run's files are removed
first, so the directory never mixes two runs, and a directory without ``benchmark.json``
holds an unfinished set. ``--out`` is created (or rejected) before the run. Every finished
episode is kept in ``<out>.journal`` beside the directory (:mod:`benchmarks.journal`) until
the set is written; ``--resume`` runs only the episodes an interrupted run of the same
command did not finish.

PPO rows are skipped, with a logged reason, when the agent (``--agent``) or its loader is
not available (torch and stable-baselines3 come with the ``rl`` extra); the other rows need
neither. The exit status is 0, 1 when some episode failed (its traceback is logged), 2 for
bad arguments, an output directory that cannot be written or a Ray cluster that cannot be
joined.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from asv_gym.provenance import git_commit, package_versions
from benchmarks.agent import DEFAULT_AGENT, agent_unavailable
from benchmarks.cli_args import (
    OneLineParser,
    add_backend_options,
    at_least,
    backend_from_args,
    cores,
    engine_errors,
    positive,
)
from benchmarks.controllers import ControllerSpec, controller_names, select_controllers
from benchmarks.journal import Journal, journal_beside
from benchmarks.metrics import FINISH_RADIUS, EpisodeMetrics, SuiteSummary, summarize
from benchmarks.report import (
    PLOT_FILES,
    csv_text,
    episode_rows,
    jsonable,
    plot_barrier_paper,
    plot_bars,
    plot_tracks_paper,
    print_tables,
    summary_rows,
)
from benchmarks.results import ResultSet
from benchmarks.runner import EpisodeResult, Job, run_jobs
from benchmarks.suite import (
    CURRENT_SPEED_MAX,
    EPISODE_DURATION,
    HELDOUT,
    OBSTACLE_OFFSET,
    OBSTACLE_S,
    Case,
    heldout_cases,
    make_cases,
    paper_case,
)

__all__ = [
    "DEFAULT_SUITE_SIZE",
    "MANIFEST",
    "QUICK_DURATION",
    "QUICK_SUITE_SIZE",
    "SET_FILES",
    "main",
    "parse_args",
    "result_set",
]

logger = logging.getLogger("benchmarks.benchmark")

#: Default number of randomised scenarios: the whole default command takes a few minutes on
#: two cores.
DEFAULT_SUITE_SIZE = 8
#: ``--quick``: scenarios and episode length (s; past the paper scenario's obstacle at 195 s).
QUICK_SUITE_SIZE = 2
QUICK_DURATION = 240.0
#: The manifest of a benchmark results set, written last, and the other files of a set.
MANIFEST = "benchmark.json"
SET_FILES = ("benchmark.csv", "episodes.csv", *PLOT_FILES)
#: The program's name in its messages.
PROG = "python benchmarks/benchmark.py"
#: Distributions whose versions the manifest records.
VERSIONED = ("asv-safety-gym", "numpy", "numba", "scipy", "gymnasium", "daqp", "clarabel")


def result_set(out: Path) -> ResultSet:
    """The benchmark's results set in directory ``out``."""
    return ResultSet(out, MANIFEST, SET_FILES)


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=PROG,
        description="Benchmark every controller on the paper scenario and a randomised suite.",
        epilog="controllers: " + ", ".join(controller_names()),
    )
    p.add_argument(
        "--suite-size",
        type=at_least(0),
        default=None,
        metavar="N",
        help=f"randomised scenarios (default {DEFAULT_SUITE_SIZE}; "
        f"--quick: {QUICK_SUITE_SIZE}; 0: paper scenario only)",
    )
    p.add_argument(
        "--seed",
        type=at_least(0),
        default=0,
        help="seed of the suite and of the random policy (default 0)",
    )
    p.add_argument(
        "--workers",
        type=at_least(1),
        default=cores(),
        help="worker processes, or CPUs of a local Ray instance (default: the number of "
        "cores, %(default)s)",
    )
    add_backend_options(p, resume="<out>.journal beside the directory")
    p.add_argument(
        "--controllers",
        nargs="+",
        default=None,
        metavar="NAME",
        help="subset by name or shell pattern, space or comma separated (default: all)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        metavar="DIR",
        help="output directory (default results/)",
    )
    p.add_argument(
        "--duration",
        type=positive("seconds"),
        default=None,
        metavar="S",
        help=f"episode length in s (default {EPISODE_DURATION:g}; --quick: {QUICK_DURATION:g})",
    )
    p.add_argument(
        "--agent",
        type=Path,
        default=DEFAULT_AGENT,
        metavar="ZIP",
        help="PPO agent for the ppo rows (default agents/ppo_residual_full_lag.zip)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"smoke run: {QUICK_SUITE_SIZE} scenarios of {QUICK_DURATION:g} s "
        "(explicit --suite-size / --duration win)",
    )
    p.add_argument(
        "--heldout",
        action="store_true",
        help=f"the held-out suite ({HELDOUT.size} scenarios, seed {HELDOUT.seed}) instead of "
        "the randomised one (not with --seed; --suite-size N: its first N)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    return p  # fmt: skip


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse and validate the command line (argparse errors exit with status 2)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.heldout and args.seed != 0:
        parser.error("--heldout is drawn with its own fixed seed: give no --seed")
    if args.heldout and args.suite_size is not None and args.suite_size > HELDOUT.size:
        parser.error(f"--heldout has {HELDOUT.size} scenarios, got --suite-size {args.suite_size}")
    if args.heldout and args.suite_size is None:
        args.suite_size = HELDOUT.size
    if args.suite_size is None:
        args.suite_size = QUICK_SUITE_SIZE if args.quick else DEFAULT_SUITE_SIZE
    if args.duration is None:
        args.duration = QUICK_DURATION if args.quick else EPISODE_DURATION
    patterns = None
    if args.controllers is not None:
        patterns = [p for tok in args.controllers for p in tok.split(",") if p.strip()]
        if not patterns:
            parser.error("--controllers needs at least one name")
    try:
        args.specs = select_controllers(patterns)
    except ValueError as exc:
        parser.error(f"--controllers: {exc}")
    try:  # before the run, not after it: create the directory or fail now
        result_set(args.out).check()
    except OSError as exc:
        parser.error(f"--out {str(args.out)!r} cannot be written: {exc}")
    args.engine = backend_from_args(parser, args)
    return args


def _drop_unavailable(specs: list[ControllerSpec], agent: Path) -> tuple[list, dict[str, str]]:
    need = [s.name for s in specs if s.needs_agent]
    if not need:
        return specs, {}
    reason = agent_unavailable(agent)
    if reason is None:
        return specs, {}
    logger.warning("skipping the PPO rows %s: %s", ", ".join(need), reason)
    return [s for s in specs if not s.needs_agent], dict.fromkeys(need, reason)


def _jobs(specs: Sequence[ControllerSpec], cases: Sequence[Case], seed: int, agent: Path) -> list:
    return [
        Job(s.name, c, seed, str(agent) if s.needs_agent else None, keep_history=c.is_paper)
        for c in cases
        for s in specs
    ]


def _collect(
    specs: Sequence[ControllerSpec], results: Sequence[EpisodeResult]
) -> tuple[dict[str, EpisodeMetrics], dict[str, SuiteSummary], list, list]:
    paper: dict[str, EpisodeMetrics] = {}
    histories = []
    summary: dict[str, SuiteSummary] = {}
    for s in specs:
        mine = [r for r in results if r.controller == s.name and r.metrics is not None]
        for r in mine:
            if r.index < 0:
                paper[s.name] = r.metrics  # type: ignore[assignment]
                if r.history is not None:
                    histories.append(r.history)
        suite = [r for r in mine if r.index >= 0]
        if suite:
            summary[s.name] = summarize(
                s.name,
                [r.metrics for r in suite],
                [r.solve_times for r in suite],  # type: ignore[misc]
            )
    failed = [r for r in results if r.error is not None]
    return paper, summary, histories, failed


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns the exit status."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = parse_args(argv)
    t_start = time.perf_counter()
    specs, skipped = _drop_unavailable(list(args.specs), args.agent)
    if not specs:
        logger.error("no controller left to run (skipped: %s)", ", ".join(skipped))
        return 2
    if args.heldout:
        cases = [paper_case(args.duration), *heldout_cases(args.duration)[: args.suite_size]]
    else:
        cases = make_cases(args.suite_size, args.seed, args.duration)
    jobs = _jobs(specs, cases, args.seed, args.agent)
    where = f"{args.workers} workers" if args.address is None else f"Ray at {args.address}"
    logger.info(
        "%d controllers x (paper + %d suite scenarios) = %d episodes of %g s on %s (%s)",
        len(specs), args.suite_size, len(jobs), args.duration, where, args.backend,
    )  # fmt: skip
    with engine_errors(PROG), Journal(journal_beside(args.out), resume=args.resume) as journal:
        results = run_jobs(jobs, args.engine, progress=not args.no_progress, journal=journal)
    paper, summary, histories, failed = _collect(specs, results)
    for r in failed:
        logger.error("episode %s on %s failed:\n%s", r.controller, r.case, r.error)

    print_tables(paper, summary, args.suite_size,
                 suite="Held-out suite" if args.heldout else "Randomised suite")  # fmt: skip
    described = {c.name: c.describe() for c in cases}
    ep = [(r.controller, described[r.case], r.metrics) for r in results if r.metrics is not None]
    out = result_set(args.out)
    out.begin()  # the previous run's manifest first, then its other files
    files = [
        out.write_text("benchmark.csv", csv_text(summary_rows(summary, paper))),
        out.write_text("episodes.csv", csv_text(episode_rows(ep))),
    ]
    if not args.no_plots:
        if histories:
            with out.path("tracks_paper.png") as tmp:
                plot_tracks_paper(histories, cases[0].scenario, tmp)
            with out.path("barrier_paper.png") as tmp:
                plot_barrier_paper(histories, tmp)
            files += [args.out / "tracks_paper.png", args.out / "barrier_paper.png"]
        if summary:
            with out.path("suite_bars.png") as tmp:
                plot_bars(summary, args.suite_size, tmp)
            files.append(args.out / "suite_bars.png")
    wall = time.perf_counter() - t_start
    meta: dict[str, Any] = {
        "command": " ".join(["python benchmarks/benchmark.py", *(argv or sys.argv[1:])]),
        "git_commit": git_commit(),
        "versions": package_versions(VERSIONED),
        "seed": args.seed,
        "suite_size": args.suite_size,
        "duration_s": args.duration,
        "workers": args.workers,
        "backend": args.backend,
        "address": args.address,
        "wall_time_s": wall,
        "controllers": {s.name: s.description for s in specs},
        "skipped": skipped,
        "failed": [{"controller": r.controller, "case": r.case, "error": r.error} for r in failed],
        "suite": {
            "heldout": args.heldout,
            "U_c_m_s": [0.0, CURRENT_SPEED_MAX],
            "beta_c_deg": [0.0, 360.0],
            **(
                {"heldout_suite": dataclasses.asdict(HELDOUT)}
                if args.heldout
                else {"obstacle_s_m": list(OBSTACLE_S), "obstacle_offset_m": list(OBSTACLE_OFFSET)}
            ),
        },
        "finish_radius_m": FINISH_RADIUS,
    }
    data = {
        **meta,
        "cases": list(described.values()),
        "paper": {k: m.as_dict() for k, m in paper.items()},
        "summary": {k: s.as_dict() for k, s in summary.items()},
        "episodes": episode_rows(ep),
    }
    files.append(out.finish(jsonable(data)))  # last: the manifest names the finished set
    journal.remove()  # the set holds every episode now
    logger.info("wrote %s", ", ".join(str(f) for f in files))
    logger.info("wall time %.1f s", wall)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
