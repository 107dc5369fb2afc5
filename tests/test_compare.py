"""train.compare: do two training configurations learn alike at the same agent steps? Windows
of training return per decision, per-seed aggregates with Welch intervals, the verdict, the
CLI's files and its errors."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from train.compare import compare, main, seed_windows
from train.episode_log import EPISODE_COLUMNS
from train.errors import ConfigError


def _run(d: Path, episodes: list[tuple[int, float, int]], steps: int | None = None) -> Path:
    """A run directory with final.json and episodes.csv rows (agent_steps, return, length)."""
    d.mkdir(parents=True)
    meta = {"seed": int(d.name.split("_")[-1]), "status": "complete", "env_settings": {},
            "total_env_steps": steps or max(s for s, _, _ in episodes)}  # fmt: skip
    (d / "final.json").write_text(json.dumps(meta))
    with (d / "episodes.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(EPISODE_COLUMNS)
        for s, ret, length in episodes:
            w.writerow([s, 0, ret, length, 0.0, 0, 0, 10 * length, 5.0, ""])
    return d


def _group(root: Path, level: float, n_seeds: int, rng: np.random.Generator) -> list[Path]:
    """Seeds whose return per decision is ``level`` plus seed noise (sd 0.05) plus an episode
    noise, 4 episodes in each of 10 windows of 1000 agent steps."""
    runs = []
    for seed in range(n_seeds):
        offset = rng.normal(0.0, 0.05)
        eps = []
        for k in range(40):
            length = int(rng.integers(50, 150))
            per = level + offset + rng.normal(0.0, 0.05)
            eps.append((250 * k + 100, per * length, length))
        runs.append(_run(root / f"seed_{seed}", eps, steps=10_000))
    return runs


def test_seed_windows_average_the_return_per_decision_of_the_episodes_ending_in_each(
    tmp_path: Path,
) -> None:
    d = _run(tmp_path / "seed_0", [(100, 10.0, 10), (300, 60.0, 20), (1200, 8.0, 4)])
    edges = np.array([0.0, 1000.0, 2000.0, 3000.0])
    # window 1: 1.0 and 3.0 per decision (not 70 / 30): episodes weigh alike
    np.testing.assert_allclose(seed_windows(d, edges), [2.0, 2.0, np.nan])


def test_same_learning_matches_and_a_shifted_curve_does_not(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    a = _group(tmp_path / "a", 1.0, 5, rng)
    same = _group(tmp_path / "same", 1.0, 5, rng)
    lower = _group(tmp_path / "lower", 0.8, 5, rng)
    res = compare(a, same, window=1000, names=("a", "same"))
    assert res.match and len(res.windows) == 10
    assert [w.n_a for w in res.windows] == [5] * 10
    whole, final = res.aggregates
    assert whole.ci_low < 0.0 < whole.ci_high and final.name == "final 4 windows"
    worse = compare(a, lower, window=1000, names=("a", "lower"))
    assert not worse.match and worse.windows_apart >= 8
    assert worse.aggregates[0].diff == pytest.approx(-0.2, abs=0.08)
    assert worse.aggregates[0].ci_high < 0.0
    # the interval is Welch's: half-width t * sqrt(sa^2/na + sb^2/nb) from the seeds' values
    g = worse.aggregates[0]
    va, vb = np.array(g.values_a), np.array(g.values_b)
    se = math.sqrt(va.var(ddof=1) / 5 + vb.var(ddof=1) / 5)
    assert 2.0 * se < g.ci_high - g.ci_low < 2.0 * 3.0 * se
    assert "Verdict: differ" in worse.table() and "Verdict: match" in res.table()


def test_windows_stop_at_the_shortest_run(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    a = _group(tmp_path / "a", 1.0, 3, rng)
    short = [_run(tmp_path / "b" / f"seed_{i}", [(100, 1.0, 1), (2500, 1.0, 1)], steps=2600)
             for i in range(2)]  # fmt: skip
    assert [(w.lo, w.hi) for w in compare(a, short, window=1000).windows] == [
        (0, 1000), (1000, 2000)
    ]  # fmt: skip


def test_bad_input_is_a_config_error_naming_it(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    a = _group(tmp_path / "a", 1.0, 2, rng)
    with pytest.raises(ConfigError, match=r"window must be a positive.*got 0"):
        compare(a, a, window=0)
    with pytest.raises(ConfigError, match="confidence must be in"):
        compare(a, a, window=1000, confidence=1.5)
    with pytest.raises(ConfigError, match="B needs at least 2 runs"):
        compare(a, a[:1], window=1000)
    with pytest.raises(ConfigError, match="longer than the runs' 10000"):
        compare(a, a, window=20_000)
    (a[1] / "episodes.csv").unlink()
    with pytest.raises(ConfigError, match=r"has no episodes\.csv"):
        compare(a, a, window=1000)


def test_cli_prints_the_table_and_writes_its_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rng = np.random.default_rng(3)
    _group(tmp_path / "n4", 1.0, 3, rng)
    _group(tmp_path / "n16", 1.0, 3, rng)
    out = tmp_path / "out"
    argv = [str(tmp_path / "n4"), str(tmp_path / "n16"), "--window", "2500", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "| agent steps | n4 | n16 |" in printed and "| 0k-2500 |" not in printed
    assert "| 0-2500 |" in printed and (out / "compare.md").read_text() == printed
    data = json.loads((out / "compare.json").read_text())
    assert data["names"] == ["n4", "n16"] and len(data["windows"]) == 4
    assert (out / "compare.png").stat().st_size > 5_000
    assert main([str(tmp_path / "n4"), str(tmp_path / "nowhere")]) == 2
    assert main([str(tmp_path / "n4"), str(tmp_path / "n16"), "--window", "-5"]) == 2
