"""Per-row wall time of benchmark runs (prints figures): the summed closed-loop wall time of
each controller's episodes (``episodes.csv``'s ``wall_time``, s), one column per run.

Compares the rows of runs of two versions of the code made back to back (``python
benchmarks/benchmark.py --out DIR --no-plots`` in each checkout):

    python -m benchmarks.bench_rows /tmp/main_out /tmp/branch_out
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path


def row_wall_times(out: Path) -> dict[str, float]:
    """controller -> summed episode wall time (s) of the run in the directory ``out``."""
    sums: dict[str, float] = defaultdict(float)
    with (out / "episodes.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            sums[row["controller"]] += float(row["wall_time"])
    return dict(sums)


def main() -> None:
    ap = argparse.ArgumentParser(description="per-row summed episode wall time of runs")
    ap.add_argument("runs", nargs="+", type=Path, help="benchmark output directories")
    args = ap.parse_args()
    for d in args.runs:
        if not (d / "episodes.csv").is_file():
            ap.error(f"{d} has no episodes.csv (a benchmark output directory expected)")
    try:
        tables = [row_wall_times(d) for d in args.runs]
    except (KeyError, ValueError) as e:
        print(f"bench_rows: not a benchmark episodes.csv: {e}", file=sys.stderr)
        sys.exit(2)
    names = list(dict.fromkeys(n for t in tables for n in t))
    width = max(len(n) for n in names) + 2
    print("summed episode wall time (s)".ljust(width) + "".join(f"{i:>10}" for i in
                                                              range(len(tables))))  # fmt: skip
    for n in names:
        print(n.ljust(width) + "".join(f"{t.get(n, float('nan')):10.1f}" for t in tables))
    print("total".ljust(width) + "".join(f"{sum(t.values()):10.1f}" for t in tables))
    for i, d in enumerate(args.runs):
        print(f"{i}: {d}")


if __name__ == "__main__":
    main()
