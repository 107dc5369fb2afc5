"""Learning curves of multi-seed runs: return, cost and interventions against agent steps.

From every run's ``episodes.csv`` (:mod:`train.episode_log`) the episodes are binned by the
agent step at which they ended (:func:`binned`: the mean of the episodes ending in each of
``n_bins`` equal bins up to the longest run); per method the curve is the mean over the
seeds with a band from the smallest to the largest seed. A fourth panel shows SB3's
evaluations (``eval/evaluations.npz``: mean evaluation return) where the runs have them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from train.episode_log import read_episodes

__all__ = ["CURVES", "binned", "method_curve", "plot_curves", "save_png"]

#: Panels: (column of episodes.csv, y label).
CURVES = (
    ("return", "episode return (training reward)"),
    ("cost", "episode cost (physics steps with d < 0)"),
    ("interventions", "shield interventions per episode"),
)


def binned(steps: Sequence[float], values: Sequence[float], edges: np.ndarray) -> np.ndarray:
    """Mean of ``values`` whose ``steps`` fall in each bin [edges[i], edges[i+1]) (the last
    bin closed); NaN for an empty bin."""
    s, v = np.asarray(steps, float), np.asarray(values, float)
    idx = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(edges) - 2)
    out = np.full(len(edges) - 1, np.nan)
    for i in range(len(edges) - 1):
        sel = (idx == i) & ~np.isnan(v)
        if sel.any():
            out[i] = v[sel].mean()
    return out


def method_curve(
    run_dirs: Sequence[str | Path], column: str, edges: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, low, high) over the runs of the binned ``column`` (NaN where no run has data)."""
    rows = []
    for d in run_dirs:
        ep = read_episodes(Path(d) / "episodes.csv")
        rows.append(binned(ep["agent_steps"], ep[column], edges))
    a = np.vstack(rows) if rows else np.full((1, len(edges) - 1), np.nan)
    empty = np.all(np.isnan(a), axis=0)
    filled = np.where(np.isnan(a), 0.0, a)
    n = np.maximum((~np.isnan(a)).sum(axis=0), 1)
    mean = np.where(empty, np.nan, filled.sum(axis=0) / n)
    low = np.where(empty, np.nan, np.where(np.isnan(a), np.inf, a).min(axis=0))
    high = np.where(empty, np.nan, np.where(np.isnan(a), -np.inf, a).max(axis=0))
    return mean, low, high


def _max_steps(run_dirs: Sequence[Path]) -> float:
    top = 0.0
    for d in run_dirs:
        ep = read_episodes(d / "episodes.csv")
        if ep["agent_steps"]:
            top = max(top, max(ep["agent_steps"]))
    return top


def plot_curves(methods: Mapping[str, Sequence[str | Path]], path: str | Path,
                n_bins: int = 50) -> Path:  # fmt: skip
    """A PNG of the :data:`CURVES` panels (and the evaluations) of every method's runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dirs = {m: [Path(d) for d in ds if (Path(d) / "episodes.csv").is_file()]
            for m, ds in methods.items()}  # fmt: skip
    top = max([_max_steps(ds) for ds in dirs.values()] + [1.0])
    edges = np.linspace(0.0, top, n_bins + 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    fig, axes = plt.subplots(1, len(CURVES) + 1, figsize=(5 * (len(CURVES) + 1), 3.8))
    for name, ds in dirs.items():
        seeds = f"{name} ({len(ds)} seeds)"
        for ax, (col, _) in zip(axes, CURVES, strict=False):
            if not ds:
                continue
            mean, low, high = method_curve(ds, col, edges)
            ok = ~np.isnan(mean)
            (line,) = ax.plot(centres[ok], mean[ok], label=seeds)
            ax.fill_between(centres[ok], low[ok], high[ok], color=line.get_color(), alpha=0.2)
        ev = []
        for d in methods[name]:
            f = Path(d) / "eval" / "evaluations.npz"
            if f.is_file():
                with np.load(f) as z:
                    ev.append((z["timesteps"], z["results"].mean(axis=1)))
        if ev:
            n = min(len(t) for t, _ in ev)
            if n:
                t = ev[0][0][:n]
                r = np.vstack([v[:n] for _, v in ev])
                (line,) = axes[-1].plot(t, r.mean(axis=0), marker="o", label=seeds)
                axes[-1].fill_between(t, r.min(axis=0), r.max(axis=0), color=line.get_color(),
                                      alpha=0.2)  # fmt: skip
    for ax, (_, label) in zip(axes, [*CURVES, ("", "evaluation return (benchmark scenario)")],
                              strict=True):  # fmt: skip
        ax.set_xlabel("agent steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("mean over seeds; band: min to max seed")
    return save_png(fig, path)


def save_png(fig: Any, path: str | Path) -> Path:
    """Lay out ``fig`` (a pyplot figure), write it as PNG to ``path`` atomically (its
    directory made if missing) and close it."""
    import matplotlib.pyplot as plt

    from asv_gym.atomic import atomic_path

    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(p) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    return p
