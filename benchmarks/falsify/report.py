"""The falsifier's results file (replayable worst cases, JSON) and its summary table."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from asv_gym.atomic import atomic_write_text
from benchmarks.falsify.case import Case, Outcome
from benchmarks.falsify.episode import measures
from benchmarks.falsify.errors import FalsifyError
from benchmarks.falsify.search import KINDS, SearchResult

__all__ = [
    "TABLE_HEADER",
    "load_cases",
    "results_dict",
    "summary_row",
    "summary_text",
    "write_results",
]

FORMAT = "asv-falsify/1"

#: what the results file's "distance" and "margin" name (benchmarks.falsify.episode.MEASURES)
MEANINGS = {
    "point": "d (57): distance of the reference point to the nearest obstacle (m)",
    "hull": "clearance of the hull disc (R_hull = 2.87 m about the reference point) to the "
    "nearest obstacle (m); min_point_d is d (57)",
    "h": "the shield's smallest barrier value h per filtered sample (m); h0 at the first",
    "S_V": "InvariantFilter.margin(z, V_c) of S_{V_c} at every decision state for the true "
    "current (m); h0: the margin of S at the start (the start set, margin >= 0)",
}

TABLE_HEADER = (
    "| barrier | adversarial episodes | Monte Carlo episodes | collisions | worst min d "
    "| budget/wall |\n|---|---|---|---|---|---|"
)


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None


def results_dict(res: SearchResult) -> dict[str, Any]:
    """The results file's content: the run, its figures and the worst cases."""
    cfg = res.config
    summary: dict[str, Any] = {"wall_s": res.wall, "cma_runs": res.cma_runs,
                               "finished": res.finished}  # fmt: skip
    worst = []
    for kind in KINDS:
        t = res.tallies[kind]
        summary[kind] = {
            "episodes": t.episodes, "rejected_starts": t.rejected,
            "collisions": t.collisions, "worst_min_d": _num(t.min_d),
            "worst_objective": _num(t.min_objective), "worst_min_h": _num(t.min_h),
            "worst_min_point_d": _num(t.min_point_d),
        }  # fmt: skip
        for ev in t.worst():
            if ev.case is None or ev.outcome is None:  # only "ok" evaluations are kept
                continue
            worst.append({**ev.case.to_dict(), **ev.outcome.to_dict(),
                          "objective": ev.outcome.objective})  # fmt: skip
    worst.sort(key=lambda c: c["objective"])
    config = asdict(cfg)
    config["families"] = list(cfg.families)
    distance, margin = measures(cfg.barrier)
    return {"format": FORMAT, "barrier": cfg.barrier, "degrade": cfg.degrade,
            "U_c_hat": cfg.U_c_hat,
            "distance": distance, "distance_means": MEANINGS[distance], "margin": margin,
            "margin_means": MEANINGS[margin], "config": config, "summary": summary,
            "cases": worst}  # fmt: skip


def write_results(path: str | Path, res: SearchResult) -> Path:
    """Write :func:`results_dict` to ``path`` atomically (:mod:`asv_gym.atomic`)."""
    return atomic_write_text(path, json.dumps(results_dict(res), indent=1) + "\n")


def load_cases(path: str | Path) -> list[tuple[Case, Outcome | None]]:
    """The cases of a results file, a list of case records or one case record, each with
    its recorded outcome when the record has one."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise FalsifyError(f"cannot read cases from {str(path)!r}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise FalsifyError(f"{str(path)!r} is not JSON: {exc}") from None
    if isinstance(data, dict) and "cases" in data:
        data = data["cases"]
    records = data if isinstance(data, list) else [data]
    out = []
    for rec in records:
        case = Case.from_dict(rec)
        outcome = Outcome.from_dict(rec) if isinstance(rec, dict) and "min_d" in rec else None
        out.append((case, outcome))
    return out


def _fmt_d(x: float) -> str:
    return f"{x:.3f} m" if math.isfinite(x) else "-"


def summary_row(res: SearchResult) -> str:
    """One markdown row of :data:`TABLE_HEADER` (collisions and worst min d: adversarial /
    Monte Carlo)."""
    a, m = res.tallies["adversarial"], res.tallies["monte_carlo"]
    cfg = res.config
    name = cfg.barrier if cfg.degrade == "none" else f"{cfg.barrier} ({cfg.degrade})"
    if cfg.U_c_hat is not None:
        name += f", U_c_hat {cfg.U_c_hat:g} m/s"
    unit = " (hull)" if measures(cfg.barrier)[0] == "hull" else ""
    return (
        f"| {name} | {a.episodes} x {cfg.horizon:g} s | {m.episodes} x "
        f"{cfg.mc_horizon:g} s | {a.collisions} / {m.collisions} | {_fmt_d(a.min_d)} / "
        f"{_fmt_d(m.min_d)}{unit} | {cfg.budget} + {cfg.mc} ep / {res.wall:.0f} s |"
    )


def summary_text(results: Sequence[SearchResult]) -> str:
    """The summary table and, per run, the rejected starts and the worst min h."""
    lines = [TABLE_HEADER, *(summary_row(r) for r in results)]
    for r in results:
        a, m = r.tallies["adversarial"], r.tallies["monte_carlo"]
        distance, margin = measures(r.config.barrier)
        lines.append(
            f"{r.config.barrier} (degradation {r.config.degrade}): rejected starts "
            f"{a.rejected} / {m.rejected}, worst min d after the first seconds "
            f"{_fmt_d(a.min_objective)} / {_fmt_d(m.min_objective)}, worst min {margin} "
            f"{_fmt_d(a.min_h)} / {_fmt_d(m.min_h)} (adversarial / Monte Carlo), "
            f"{r.cma_runs} CMA-ES runs, {r.config.workers} workers; d is the {distance} "
            f"distance: {MEANINGS[distance]}; {margin}: {MEANINGS[margin]}"
        )
        if distance != "point":
            lines.append(
                f"{r.config.barrier}: worst min point distance d (57) "
                f"{_fmt_d(a.min_point_d)} / {_fmt_d(m.min_point_d)}"
            )
    return "\n".join(lines)
