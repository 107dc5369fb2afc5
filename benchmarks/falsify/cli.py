"""``python -m benchmarks.falsify``: the adversarial falsifier's command line.

Usage::

    python -m benchmarks.falsify --barrier full+lag --budget 300
    python -m benchmarks.falsify --barrier invariant --budget 40 --mc 40 --horizon 60
    python -m benchmarks.falsify --barrier full+lag --degrade setB --budget 60
    python -m benchmarks.falsify --barrier paper --budget 200 --mc 400 --seed 1 --workers 2
    python -m benchmarks.falsify --replay results/falsify_full+lag.json
    python -m benchmarks.falsify --replay results/falsify_full+lag.json --case 0
    python -m benchmarks.falsify --replay results/falsify_full+lag.json --barrier NEW

A run prints the summary table and writes the worst cases to ``--out`` (default
``results/falsify_<barrier>.json``, ``results/falsify_<barrier>_<degrade>.json`` under a
degradation) atomically after every CMA-ES generation. ``--degrade`` runs the episodes under
a real-world degradation (:mod:`benchmarks.falsify.degrade`). ``--replay`` re-runs the cases
of a file and compares min d with the recorded one (exit 1 on a mismatch); with
``--barrier`` or ``--degrade`` it runs them against that barrier or degradation instead (no
comparison). Bad arguments exit with status 2.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from asv_gym.atomic import check_writable_dir
from benchmarks.cli_args import (
    OneLineParser,
    add_backend_options,
    at_least,
    backend_from_args,
    cores,
    engine_errors,
    positive,
)
from benchmarks.falsify.degrade import DEGRADATIONS
from benchmarks.falsify.episode import MAX_HORIZON, make_shield, run_case
from benchmarks.falsify.errors import FalsifyError
from benchmarks.falsify.policies import DEFAULT_FAMILIES
from benchmarks.falsify.report import load_cases, summary_text, write_results
from benchmarks.falsify.search import SearchConfig, run_search
from benchmarks.journal import Journal, journal_beside
from safety_filter.errors import SafetyFilterError

__all__ = ["main", "parse_args"]

logger = logging.getLogger("benchmarks.falsify")


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(v) and 0.0 < v <= MAX_HORIZON):
        raise argparse.ArgumentTypeError(f"must be in (0, {MAX_HORIZON:g}] s, got {text!r}")
    return v


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog="python -m benchmarks.falsify",
        description="Adversarial falsifier of a shield: CMA-ES and Monte Carlo over start "
        "states in the barrier's safe set, currents and nominal policies; min distance d.",
    )
    p.add_argument("--barrier", help="barrier name, e.g. paper, full, full+lag, invariant")
    p.add_argument("--degrade", choices=DEGRADATIONS, default=None,
                   help="run under a real-world degradation (default: none)")  # fmt: skip
    p.add_argument("--u-c-hat", type=positive("m/s"), default=None,
                   help="the shield's bound on the current speed, m/s (default: the "
                   "shield's own, 1.1)")  # fmt: skip
    p.add_argument("--budget", type=at_least(0), default=100,
                   help="adversarial (CMA-ES) episodes (default 100)")  # fmt: skip
    p.add_argument("--mc", type=at_least(0), default=None,
                   help="Monte Carlo episodes (default: the budget)")  # fmt: skip
    p.add_argument("--seed", type=at_least(0), default=0)
    p.add_argument("--workers", type=at_least(1), default=cores(),
                   help="worker processes (default: the usable cores)")  # fmt: skip
    p.add_argument("--horizon", type=_seconds, default=120.0,
                   help="adversarial episode length, s (default 120)")  # fmt: skip
    p.add_argument("--mc-horizon", type=_seconds, default=60.0,
                   help="Monte Carlo episode length, s (default 60)")  # fmt: skip
    p.add_argument("--families", default=",".join(DEFAULT_FAMILIES),
                   help="policy families, comma-separated (default: all)")  # fmt: skip
    p.add_argument("--restarts", type=at_least(1), default=2,
                   help="CMA-ES runs per family (default 2)")  # fmt: skip
    p.add_argument("--keep", type=at_least(0), default=10,
                   help="worst cases kept per kind (default 10)")  # fmt: skip
    p.add_argument("--out", type=Path, default=None,
                   help="results file (default results/falsify_<barrier>.json)")  # fmt: skip
    p.add_argument("--replay", type=Path, default=None, help="re-run the cases of a file")
    p.add_argument("--case", type=at_least(0), default=None,
                   help="with --replay: only the case of this index (0: the worst)")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_backend_options(p, resume="<out>.journal, every episode of the run")
    return p


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse and validate the command line (errors exit with status 2)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.barrier is not None:
        try:
            make_shield(args.barrier, U_c_hat=args.u_c_hat)
        except SafetyFilterError as exc:
            parser.error(f"--barrier: {exc}")
    if args.replay is not None:
        try:
            args.cases = load_cases(args.replay)
        except FalsifyError as exc:
            parser.error(f"--replay: {exc}")
        if args.case is not None:
            if args.case >= len(args.cases):
                parser.error(f"--case {args.case}: the file has {len(args.cases)} case(s)")
            args.cases = [args.cases[args.case]]
        return args
    if args.barrier is None:
        parser.error("--barrier is required (or give --replay FILE)")
    if args.mc is None:
        args.mc = args.budget
    degrade = args.degrade or "none"
    try:
        args.config = SearchConfig(
            barrier=args.barrier, budget=args.budget, mc=args.mc, seed=args.seed,
            workers=args.workers, horizon=args.horizon, mc_horizon=args.mc_horizon,
            families=tuple(f.strip() for f in args.families.split(",") if f.strip()),
            restarts=args.restarts, keep=args.keep, degrade=degrade, U_c_hat=args.u_c_hat,
        )  # fmt: skip
    except FalsifyError as exc:
        parser.error(str(exc))
    if args.out is None:
        tail = "" if degrade == "none" else f"_{degrade}"
        tail += "" if args.u_c_hat is None else f"_U{args.u_c_hat:g}"
        args.out = Path("results") / f"falsify_{args.barrier}{tail}.json"
    try:
        check_writable_dir(args.out)
    except OSError as exc:
        parser.error(f"--out: {exc}")
    args.engine = backend_from_args(parser, args)
    return args


def replay(args: argparse.Namespace) -> int:
    """Re-run the loaded cases; 1 when a recorded min d is not reproduced exactly."""
    status = 0
    first = args.case or 0
    for i, (case, recorded) in enumerate(args.cases, start=first):
        changed = {k: v for k, v in (("barrier", args.barrier), ("degrade", args.degrade),
                                     ("U_c_hat", args.u_c_hat)) if v is not None}  # fmt: skip
        if changed:
            case = type(case).from_dict({**case.to_dict(), **changed})
        t0 = time.perf_counter()
        out = run_case(case)
        line = (
            f"case {i}: {case.barrier} ({case.degrade}) {case.family} ({case.kind}) min d "
            f"({out.distance}) {out.min_d:.6f} m at {out.t_min_d:.2f} s, min point d "
            f"{out.min_point_d:.3f} m, min {out.margin} {out.min_h:.4f} m, h0 {out.h0:.3g} m, "
            f"d0 {out.d0:.3f} m, {time.perf_counter() - t0:.1f} s"
        )
        if recorded is not None and not changed:
            same = out.min_d == recorded.min_d and out.t_min_d == recorded.t_min_d
            line += f"; recorded {recorded.min_d:.6f} m: {'reproduced' if same else 'DIFFERS'}"
            status = status or (0 if same else 1)
        print(line)
    return status


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = parse_args(argv)
    if args.replay is not None:
        return replay(args)
    cfg = args.config
    with (
        engine_errors("python -m benchmarks.falsify"),
        Journal(journal_beside(args.out), resume=args.resume) as journal,
    ):
        res = run_search(cfg, progress=not args.no_progress,
                         checkpoint=lambda r: write_results(args.out, r),
                         backend=args.engine, journal=journal)  # fmt: skip
    write_results(args.out, res)
    journal.remove()  # every episode's outcome that is kept is in --out now
    print(summary_text([res]))
    print(f"worst cases: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
