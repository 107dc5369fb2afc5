"""The benchmark's outputs: the printed tables, CSV and JSON text, and the PNG plots.

Units in the outputs: metres, seconds, degrees for angles, kN s for the thrust impulse,
seconds for the time stuck (``stuck s``, :mod:`benchmarks.metrics`), microseconds for QP
solve times; NaN is printed "n/a" and written as an empty CSV cell or
JSON ``null``. The tables are plain text (one row per line, also in a log file); the files
are written by the caller, atomically (:mod:`benchmarks.results`, :mod:`asv_gym.atomic`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from asv_gym.atomic import atomic_path, atomic_write_text
from asv_gym.plotting import History, plot_barrier, plot_track
from benchmarks.metrics import EpisodeMetrics, SuiteSummary

__all__ = [
    "PLOT_FILES",
    "TextTable",
    "csv_text",
    "episode_rows",
    "json_text",
    "jsonable",
    "paper_table",
    "plot_barrier_paper",
    "plot_bars",
    "plot_tracks_paper",
    "print_tables",
    "suite_table",
    "summary_rows",
    "write_csv",
]

#: The plot files of the benchmark (:mod:`benchmarks.benchmark`).
PLOT_FILES = ("tracks_paper.png", "barrier_paper.png", "suite_bars.png")


def _fmt(x: float | None, digits: int = 2, scale: float = 1.0) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x * scale:.{digits}f}"


# ------------------------------------------------------------------------------- tables
@dataclass(frozen=True)
class TextTable:
    """A table of strings printed as aligned plain text (``left``: left-aligned columns)."""

    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    left: tuple[str, ...] = ("controller",)

    def render(self) -> str:
        widths = [
            max([len(c), *(len(r[i]) for r in self.rows)]) for i, c in enumerate(self.columns)
        ]

        def line(cells: Sequence[str]) -> str:
            out = []
            for c, w, cell in zip(self.columns, widths, cells, strict=True):
                out.append(cell.ljust(w) if c in self.left else cell.rjust(w))
            return "  ".join(out).rstrip()

        rule = "-" * len(line(self.columns))
        return "\n".join([self.title, rule, line(self.columns), rule,
                          *(line(r) for r in self.rows), rule])  # fmt: skip


def paper_table(paper: Mapping[str, EpisodeMetrics]) -> TextTable:
    """One row per controller on the fixed paper scenario."""
    cols = ("controller", "coll.", "min d m", "min h m", "pos RMSE m", "hdg RMSE deg",
            "t finish s", "impulse kN s", "stuck s", "interv. %", "fallbacks",
            "QP med/p99 us", "steps/s", "end")  # fmt: skip
    rows = tuple(
        (
            name,
            "yes" if m.collision else "no",
            _fmt(m.min_d),
            _fmt(m.min_h),
            _fmt(m.pos_rmse),
            _fmt(math.degrees(m.heading_rmse), 1),
            _fmt(m.t_finish, 1),
            _fmt(m.thrust_impulse, 1, 1e-3),
            _fmt(m.t_stuck, 1),
            _fmt(m.intervention_rate, 1, 100.0),
            str(m.fallbacks),
            f"{_fmt(m.qp_time_median, 1, 1e6)}/{_fmt(m.qp_time_p99, 1, 1e6)}",
            _fmt(m.steps_per_s, 0),
            m.termination,
        )
        for name, m in paper.items()
    )
    return TextTable(
        "Paper scenario (benchmark_scenario(): U_c = 1 m/s, beta_c = -60 deg)",
        cols, rows, ("controller", "end"),
    )  # fmt: skip


def suite_table(
    summary: Mapping[str, SuiteSummary], n: int, suite: str = "Randomised suite"
) -> TextTable:
    """One row per controller over the suite (worst / median over episodes); ``suite``
    names it in the title."""
    cols = ("controller", "coll. rate", "min d m", "min h m", "pos RMSE m",
            "hdg RMSE deg", "finished", "t finish s", "impulse kN s", "stuck s",
            "interv. %", "fallbacks", "QP med/p99 us", "steps/s")  # fmt: skip
    rows = tuple(
        (
            name,
            f"{s.collisions}/{s.episodes}",
            f"{_fmt(s.min_d_worst)} / {_fmt(s.min_d_median)}",
            f"{_fmt(s.min_h_worst)} / {_fmt(s.min_h_median)}",
            f"{_fmt(s.pos_rmse_worst)} / {_fmt(s.pos_rmse_median)}",
            _fmt(math.degrees(s.heading_rmse_median), 1),
            f"{s.finished:.0%}",
            _fmt(s.t_finish_median, 1),
            _fmt(s.thrust_impulse_median, 1, 1e-3),
            f"{_fmt(s.t_stuck_worst, 1)} / {_fmt(s.t_stuck_median, 1)}",
            _fmt(s.intervention_rate, 1, 100.0),
            str(s.fallbacks),
            f"{_fmt(s.qp_time_median, 1, 1e6)}/{_fmt(s.qp_time_p99, 1, 1e6)}",
            _fmt(s.steps_per_s, 0),
        )
        for name, s in summary.items()
    )
    return TextTable(f"{suite} ({n} scenarios): worst / median over episodes", cols, rows)


def print_tables(
    paper: Mapping[str, EpisodeMetrics],
    summary: Mapping[str, SuiteSummary],
    n_suite: int,
    file: TextIO | None = None,
    suite: str = "Randomised suite",
) -> None:
    """Print both tables (to ``file``, default standard output)."""
    out = sys.stdout if file is None else file
    if paper:
        print(paper_table(paper).render(), file=out)
    if summary:
        print(suite_table(summary, n_suite, suite).render(), file=out)


# ------------------------------------------------------------------------------- files
def jsonable(x: Any) -> Any:
    """``x`` with numpy scalars/arrays as Python values and NaN/inf as None."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    return x


def summary_rows(
    summary: Mapping[str, SuiteSummary], paper: Mapping[str, EpisodeMetrics]
) -> list[dict[str, Any]]:
    """One flat row per controller: the suite summary and the paper episode (``paper_*``)."""
    rows = []
    for name in dict.fromkeys([*paper, *summary]):
        row: dict[str, Any] = {"controller": name}
        if name in summary:
            row.update({k: v for k, v in summary[name].as_dict().items() if k != "controller"})
        if name in paper:
            row.update({f"paper_{k}": v for k, v in paper[name].as_dict().items()})
        rows.append(row)
    return rows


def episode_rows(
    episodes: Sequence[tuple[str, Mapping[str, Any], EpisodeMetrics]],
) -> list[dict[str, Any]]:
    """One flat row per episode: controller, the case's parameters and the metrics."""
    return [{"controller": c, **case, **m.as_dict()} for c, case, m in episodes]


def csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    """Rows (dicts) as CSV text; the header is the union of keys in first-seen order."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if jsonable(r.get(k)) is None else jsonable(r.get(k)) for k in keys})
    return buf.getvalue()


def write_csv(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Rows (dicts) to a CSV file, atomically (:func:`asv_gym.atomic.atomic_write_text`)."""
    return atomic_write_text(path, csv_text(rows))


def json_text(data: Mapping[str, Any]) -> str:
    """``data`` as JSON text (numpy values converted, NaN as null)."""
    return json.dumps(jsonable(data), indent=1, allow_nan=False) + "\n"


# ------------------------------------------------------------------------------- plots
def _colors(n: int) -> list[Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab20"] if n > 10 else colormaps["tab10"]
    return [cmap(i % cmap.N) for i in range(n)]


def _save(fig: Figure, file: str | Path) -> Path:
    """Write ``fig`` as PNG to ``file``, atomically."""
    with atomic_path(file) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    return Path(file)


def _figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_tracks_paper(histories: Sequence[History], scenario: Any, file: str | Path) -> Path:
    """Tracks of every controller on the paper scenario: whole path and a zoom on the
    obstacle."""
    fig = _figure((15, 7))
    ax_all, ax_zoom = fig.subplots(1, 2, width_ratios=(1.0, 1.2))
    for ax in (ax_all, ax_zoom):
        ax.set_prop_cycle(color=_colors(len(histories)))
        plot_track(ax, histories, path=scenario, heading_every=None)
    o = scenario.obstacles[0]
    w = 4.0 * o.radius
    ax_zoom.set_aspect("equal", adjustable="box")
    ax_zoom.set_xlim(o.y - w, o.y + w)
    ax_zoom.set_ylim(o.x - w, o.x + w)
    ax_zoom.set_title("around the obstacle")
    ax_all.get_legend().remove()
    ax_zoom.legend(fontsize=7, loc="best")
    ax_all.set_title("paper scenario: tracks")
    return _save(fig, file)


def plot_barrier_paper(histories: Sequence[History], file: str | Path) -> Path:
    """h = d + k d_dot (58) against time on the paper scenario: whole episode and the
    avoidance window (around the closest approach)."""
    fig = _figure((15, 6))
    ax_all, ax_zoom = fig.subplots(1, 2)
    t_close = [float(h.t[int(np.argmin(h.distances.min(axis=1)))]) for h in histories]
    for ax in (ax_all, ax_zoom):
        ax.set_prop_cycle(color=_colors(len(histories)))
        plot_barrier(ax, histories, quantity="h")
    if t_close:
        tc = float(np.median(t_close))
        ax_zoom.set_xlim(tc - 40.0, tc + 40.0)
        ax_zoom.set_ylim(-15.0, 30.0)
    ax_all.set_title("paper scenario: barrier h = d + k d_dot (k = 20/3 s)")
    ax_zoom.set_title("around the closest approach")
    ax_zoom.legend(fontsize=7, loc="best")
    return _save(fig, file)


def _barh(ax: Axes, names: Sequence[str], values: Sequence[float], xlabel: str) -> None:
    y = np.arange(len(names))
    vals = np.nan_to_num(np.asarray(values, dtype=float), nan=0.0)
    bars = ax.barh(y, vals, color=_colors(len(names)))
    ax.bar_label(bars, [_fmt(v, 1) for v in values], fontsize=7, padding=2)
    ax.set_yticks(y, names, fontsize=8)
    ax.set_xlabel(xlabel)
    ax.grid(True, axis="x", alpha=0.3)


def plot_bars(summary: Mapping[str, SuiteSummary], n: int, file: str | Path) -> Path:
    """Collision rate and median position RMSE per controller over the suite."""
    names = list(summary)
    fig = _figure((13, 0.45 * len(names) + 1.8))
    ax1, ax2 = fig.subplots(1, 2, sharey=True)
    _barh(ax1, names, [100.0 * summary[k].collision_rate for k in names], "collision rate (%)")
    ax1.set_xlim(0.0, 110.0)
    ax1.invert_yaxis()  # shared: table order from the top
    _barh(ax2, names, [summary[k].pos_rmse_median for k in names], "position RMSE, median (m)")
    fig.suptitle(f"randomised suite of {n} scenarios")
    return _save(fig, file)
