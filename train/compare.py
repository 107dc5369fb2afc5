"""Do two training configurations learn alike at the same number of agent steps?

``python -m train.compare ROOT_A ROOT_B --window 50000`` reads the seeds' runs under each
root (:func:`train.summary.find_runs`), and from every run's ``episodes.csv``
(:mod:`train.episode_log`) takes each episode's training return per decision (return over
length, so episodes of different lengths weigh alike) and averages the episodes that end in
each window of agent steps (:func:`seed_windows`). Per window it reports both
configurations' mean and sample sd over the seeds, the difference B - A and its Welch
t-interval (the seeds of the two configurations are independent samples with possibly
different spreads; with 3-5 seeds a bootstrap interval would be too narrow).

Two aggregates per seed settle the question, as safe-RL papers compare runs:

- **whole run**: the mean of the seed's window values (the area under its curve);
- **final**: the mean of its last ``final_windows`` windows.

:func:`compare` says the curves **match within seed noise** when the 95 % interval of the
difference contains 0 for both aggregates. That is a failure to find a difference with these
seeds, not a proof of equality: the report prints the intervals, so a reader sees how large
a difference the seeds could have hidden. With ``--out`` it writes ``compare.json``,
``compare.md`` and ``compare.png`` (mean over the seeds, band: +- one sd).
"""

from __future__ import annotations

import json
import logging
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from train.episode_log import read_episodes
from train.errors import ConfigError, cli_exit, show

logger = logging.getLogger("train.compare")

__all__ = ["Aggregate", "Comparison", "WindowRow", "compare", "main", "seed_windows"]


@dataclass(frozen=True)
class WindowRow:
    """One window of agent steps [lo, hi): per configuration the mean, sd and number of
    seeds with an episode ending in it, and the difference B - A with its interval."""

    lo: int
    hi: int
    mean_a: float
    sd_a: float
    n_a: int
    mean_b: float
    sd_b: float
    n_b: int
    diff: float
    ci_low: float
    ci_high: float


@dataclass(frozen=True)
class Aggregate:
    """A per-seed aggregate (``name``: "whole run" or "final") of both configurations."""

    name: str
    values_a: tuple[float, ...]
    values_b: tuple[float, ...]
    diff: float
    ci_low: float
    ci_high: float

    @property
    def contains_zero(self) -> bool:
        return self.ci_low <= 0.0 <= self.ci_high


@dataclass(frozen=True)
class Comparison:
    """:func:`compare`'s result."""

    names: tuple[str, str]
    window: int
    confidence: float
    windows: tuple[WindowRow, ...]
    aggregates: tuple[Aggregate, ...]

    @property
    def match(self) -> bool:
        """Every aggregate's interval of B - A contains 0."""
        return all(a.contains_zero for a in self.aggregates)

    @property
    def windows_apart(self) -> int:
        """Windows whose interval excludes 0 (about 5 % of them by chance at 95 %)."""
        return sum(1 for w in self.windows if not w.ci_low <= 0.0 <= w.ci_high)

    def table(self) -> str:
        """The per-window and aggregate figures as markdown."""
        a, b = self.names
        pct = f"{100 * self.confidence:g} %"
        lines = [
            f"| agent steps | {a} | {b} | {b} - {a} [{pct} Welch interval] |",
            "|---|---|---|---|",
        ]
        for w in self.windows:
            lines.append(
                f"| {_span(w.lo, w.hi)} | {_pm(w.mean_a, w.sd_a, w.n_a)} | "
                f"{_pm(w.mean_b, w.sd_b, w.n_b)} | {_ci(w.diff, w.ci_low, w.ci_high)} |"
            )
        lines += ["", f"| per seed | {a} | {b} | {b} - {a} [{pct} Welch interval] |",
                  "|---|---|---|---|"]  # fmt: skip
        for g in self.aggregates:
            va, vb = np.asarray(g.values_a), np.asarray(g.values_b)
            lines.append(
                f"| {g.name} | {_pm(va.mean(), _sd(va), va.size)} | "
                f"{_pm(vb.mean(), _sd(vb), vb.size)} | {_ci(g.diff, g.ci_low, g.ci_high)} |"
            )
        verdict = ("match within seed noise" if self.match
                   else "differ: an aggregate's interval excludes 0")  # fmt: skip
        lines += ["", f"Verdict: {verdict}; {self.windows_apart} of {len(self.windows)} "
                  "windows' intervals exclude 0."]  # fmt: skip
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["match"] = self.match
        d["windows_apart"] = self.windows_apart
        return d


def _span(lo: int, hi: int) -> str:
    if lo % 1000 == 0 and hi % 1000 == 0:
        return f"{lo // 1000}k-{hi // 1000}k"
    return f"{lo}-{hi}"


def _sd(x: np.ndarray) -> float:
    return float(x.std(ddof=1)) if x.size > 1 else math.nan


def _pm(mean: float, sd: float, n: int) -> str:
    if n == 0:
        return "-"
    return f"{mean:.3f} +- {sd:.3f} ({n})" if math.isfinite(sd) else f"{mean:.3f} ({n})"


def _ci(diff: float, lo: float, hi: float) -> str:
    if not math.isfinite(diff):
        return "-"
    return f"{diff:+.3f} [{lo:+.3f}, {hi:+.3f}]"


def _episodes(run_dir: str | Path) -> dict[str, list[float]]:
    f = Path(run_dir) / "episodes.csv"
    if not f.is_file():
        raise ConfigError(f"run {str(run_dir)!r} has no episodes.csv")
    return read_episodes(f)


def _run_steps(run_dir: str | Path) -> int:
    """The run's agent steps: ``total_env_steps`` of its ``final.json``, else the end of its
    last episode."""
    meta = Path(run_dir) / "final.json"
    if meta.is_file():
        steps = json.loads(meta.read_text()).get("total_env_steps")
        if steps:
            return int(steps)
    s = _episodes(run_dir)["agent_steps"]
    if not s:
        raise ConfigError(f"run {str(run_dir)!r} has no finished episode in episodes.csv")
    return int(max(s))


def seed_windows(run_dir: str | Path, edges: np.ndarray) -> np.ndarray:
    """The mean training return per decision of the run's episodes ending in each window
    [edges[i], edges[i+1]) of agent steps (NaN for a window in which none ends)."""
    ep = _episodes(run_dir)
    steps = np.asarray(ep["agent_steps"], float)
    ret, length = np.asarray(ep["return"], float), np.asarray(ep["length"], float)
    per = np.where(length > 0, ret / np.maximum(length, 1.0), np.nan)
    idx = np.searchsorted(edges, steps, side="right") - 1
    out = np.full(len(edges) - 1, np.nan)
    for i in range(len(edges) - 1):
        sel = (idx == i) & np.isfinite(per)
        if sel.any():
            out[i] = per[sel].mean()
    return out


def _welch(a: np.ndarray, b: np.ndarray, confidence: float) -> tuple[float, float, float]:
    """b.mean() - a.mean() and its Welch t-interval (NaN with fewer than 2 values a side)."""
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size < 2 or b.size < 2:
        return math.nan, math.nan, math.nan
    diff = float(b.mean() - a.mean())
    if a.std() == 0.0 and b.std() == 0.0:
        return diff, diff, diff
    import warnings

    from scipy.stats import ttest_ind

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # scipy's note on a constant side
        ci = ttest_ind(b, a, equal_var=False).confidence_interval(confidence)
    return diff, float(ci.low), float(ci.high)


def compare(runs_a: Sequence[str | Path], runs_b: Sequence[str | Path], *, window: int,
            names: tuple[str, str] = ("A", "B"), final_windows: int = 4,
            confidence: float = 0.95, max_steps: int | None = None) -> Comparison:  # fmt: skip
    """Compare the run directories ``runs_a`` with ``runs_b`` in windows of ``window`` agent
    steps up to ``max_steps`` (default: the shortest run's agent steps, so every window
    compared has every run in it)."""
    if isinstance(window, bool) or not isinstance(window, int) or window <= 0:
        raise ConfigError(f"window must be a positive number of agent steps, got {show(window)}")
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"confidence must be in (0, 1), got {show(confidence)}")
    if isinstance(final_windows, bool) or not isinstance(final_windows, int) or final_windows < 1:
        raise ConfigError(f"final_windows must be an integer >= 1, got {show(final_windows)}")
    for side, runs in zip(names, (runs_a, runs_b), strict=True):
        if len(runs) < 2:
            raise ConfigError(f"{side} needs at least 2 runs (seeds) to measure seed noise, "
                              f"got {len(runs)}")  # fmt: skip
    if max_steps is None:
        max_steps = min(_run_steps(d) for d in [*runs_a, *runs_b])
    n = int(max_steps) // window
    if n < 1:
        raise ConfigError(f"window {window} is longer than the runs' {max_steps} agent steps")
    edges = np.arange(n + 1, dtype=float) * window
    va = np.vstack([seed_windows(d, edges) for d in runs_a])
    vb = np.vstack([seed_windows(d, edges) for d in runs_b])
    rows = []
    for i in range(n):
        a, b = va[:, i][np.isfinite(va[:, i])], vb[:, i][np.isfinite(vb[:, i])]
        diff, lo, hi = _welch(a, b, confidence)
        rows.append(WindowRow(int(edges[i]), int(edges[i + 1]),
                              float(a.mean()) if a.size else math.nan, _sd(a), int(a.size),
                              float(b.mean()) if b.size else math.nan, _sd(b), int(b.size),
                              diff, lo, hi))  # fmt: skip
    k = min(final_windows, n)
    aggs = []
    for name, sl in (("whole run", slice(0, n)), (f"final {k} windows", slice(n - k, n))):
        a, b = np.nanmean(va[:, sl], axis=1), np.nanmean(vb[:, sl], axis=1)
        diff, lo, hi = _welch(a, b, confidence)
        aggs.append(Aggregate(name, tuple(map(float, a)), tuple(map(float, b)), diff, lo, hi))
    return Comparison(names, window, confidence, tuple(rows), tuple(aggs))


def plot(result: Comparison, path: str | Path) -> Path:
    """A PNG of both configurations' curves: mean over the seeds, band +- one sd."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from train.curves import save_png

    fig, ax = plt.subplots(figsize=(7, 4))
    mid = np.array([0.5 * (w.lo + w.hi) for w in result.windows])
    for side, name in zip(("a", "b"), result.names, strict=True):
        m = np.array([getattr(w, f"mean_{side}") for w in result.windows])
        s = np.nan_to_num(np.array([getattr(w, f"sd_{side}") for w in result.windows]))
        n = max(getattr(w, f"n_{side}") for w in result.windows)
        (line,) = ax.plot(mid, m, marker="o", ms=3, label=f"{name} ({n} seeds)")
        ax.fill_between(mid, m - s, m + s, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("agent steps")
    ax.set_ylabel("training return per decision")
    ax.set_title("mean over seeds; band: +- one sd")
    ax.grid(alpha=0.3)
    ax.legend()
    return save_png(fig, path)


def _parser() -> Any:
    from train.cli import ConfigErrorParser

    p = ConfigErrorParser(prog="python -m train.compare", description=__doc__.split("\n")[0])
    p.add_argument("root_a", help="directory of configuration A's seeds (train.seeds --root)")
    p.add_argument("root_b", help="directory of configuration B's seeds")
    p.add_argument("--window", type=int, default=50_000, help="agent steps per window")
    p.add_argument("--final-windows", type=int, default=4,
                   help="windows at the end that make the 'final' aggregate")  # fmt: skip
    p.add_argument("--names", nargs=2, metavar=("A", "B"), help="labels (default: root names)")
    p.add_argument("--out", help="directory for compare.json, compare.md, compare.png")
    return p


def run(argv: Sequence[str] | None = None) -> Comparison:
    from train.summary import find_runs

    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    names = tuple(args.names or (Path(args.root_a).name, Path(args.root_b).name))
    runs_a, runs_b = ([r.path for r in find_runs(root)] for root in (args.root_a, args.root_b))
    res = compare(runs_a, runs_b, window=args.window, names=names,
                  final_windows=args.final_windows)  # fmt: skip
    sys.stdout.write(res.table() + "\n")
    if args.out:
        from asv_gym.atomic import atomic_write_text

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "compare.json", json.dumps(res.to_json(), indent=2) + "\n")
        atomic_write_text(out / "compare.md", res.table() + "\n")
        logger.info("wrote %s, compare.json and compare.md", plot(res, out / "compare.png"))
    return res


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m train.compare``: exit 0, or 2 with one line for a bad argument."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    return cli_exit(lambda: run(argv), logger)


if __name__ == "__main__":
    raise SystemExit(main())
