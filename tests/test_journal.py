"""Resumable long runs: the journal of finished jobs (a kill loses at most the record being
written), the executor that skips journalled jobs, and an interrupted current sweep that
keeps what it finished and resumes with the rest."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from benchmarks.backend import Backend
from benchmarks.journal import Journal, JournalError, journal_beside


class _Interrupt:
    """``x * x``, but a KeyboardInterrupt at job ``at``; counts the calls."""

    def __init__(self, at: int | None = None) -> None:
        self.at, self.calls = at, []

    def __call__(self, x: int) -> int:
        if x == self.at:
            raise KeyboardInterrupt
        self.calls.append(x)
        return x * x


def test_an_interrupted_run_keeps_its_jobs_and_a_resumed_one_runs_only_the_rest(
    tmp_path: Path,
) -> None:
    path = tmp_path / "run.journal"
    jobs = list(range(6))
    first = _Interrupt(at=3)
    with Journal(path) as j, pytest.raises(KeyboardInterrupt), Backend().open() as ex:
        list(ex.map(first, jobs, j))
    assert first.calls == [0, 1, 2]
    again = _Interrupt()
    with Journal(path, resume=True) as j, Backend().open() as ex:
        assert len(j) == 3 and 2 in j and 3 not in j
        got = list(ex.map(again, jobs, j))
    assert got == [x * x for x in jobs] and again.calls == [3, 4, 5]
    # unordered: the journalled jobs come first, every index once
    with Journal(path, resume=True) as j, Backend().open() as ex:
        pairs = list(ex.as_completed(_Interrupt(), jobs, j))
    assert sorted(pairs) == [(i, i * i) for i in jobs]
    # a new (not resumed) run starts an empty journal
    with Journal(path) as j:
        assert len(j) == 0


def test_a_torn_last_record_is_dropped_and_cut_off(tmp_path: Path) -> None:
    path = tmp_path / "run.journal"
    with Journal(path) as j:
        j.add(("a", 1.0), {"min_d": 1.5})
        j.add(("b", 2.0), {"min_d": -0.5})
    whole = path.stat().st_size
    with path.open("ab") as fh:
        fh.write(b"\x80\x05\x95\x10\x00")  # a record cut short by a kill
    with Journal(path, resume=True) as j:
        assert len(j) == 2 and j[("b", 2.0)] == {"min_d": -0.5}
    assert path.stat().st_size == whole


def test_a_foreign_file_is_no_journal(tmp_path: Path) -> None:
    path = tmp_path / "notes.journal"
    path.write_text("not a journal\n")
    with pytest.raises(JournalError, match="is not a journal"):
        Journal(path, resume=True)
    assert journal_beside(tmp_path / "rows.csv") == tmp_path / "rows.csv.journal"


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return [{k: v for k, v in r.items() if k != "wall"} for r in csv.DictReader(fh)]


@pytest.mark.slow
def test_an_interrupted_sweep_keeps_what_it_finished_and_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from benchmarks import sweep_currents

    out = tmp_path / "rows.csv"
    argv = ["--directions", "3", "--speeds", "1.0", "--duration", "2", "--workers", "1",
            "--robust", "paper", "--no-progress", "--csv", str(out)]  # fmt: skip
    real = sweep_currents.run_controller
    calls: list[tuple] = []

    def interrupted(job: tuple) -> dict:
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(job)
        return real(job)

    monkeypatch.setattr(sweep_currents, "run_controller", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sweep_currents.main(argv)
    assert not out.exists()  # no CSV of a half sweep
    with Journal(journal_beside(out), resume=True) as j:
        assert len(j) == 2 and all(job in j for job in calls)
    rest: list[tuple] = []

    def counted(job: tuple) -> dict:
        rest.append(job)
        return real(job)

    monkeypatch.setattr(sweep_currents, "run_controller", counted)
    assert sweep_currents.main([*argv, "--resume"]) == 0
    assert len(rest) == 1 and rest[0] not in calls  # only the unfinished run
    assert not journal_beside(out).exists()  # the CSV holds every row now
    resumed = _rows(out)
    monkeypatch.setattr(sweep_currents, "run_controller", real)
    assert sweep_currents.main(argv) == 0
    assert resumed == _rows(out)  # the same rows as an uninterrupted sweep


@pytest.mark.slow
def test_an_interrupted_benchmark_resumes_with_its_unfinished_episodes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from benchmarks import benchmark, runner

    out = tmp_path / "res"
    argv = ["--suite-size", "1", "--duration", "2", "--workers", "1", "--no-progress",
            "--no-plots", "--controllers", "dp-allocation", "--out", str(out)]  # fmt: skip
    real = runner.run_job
    ran: list[str] = []

    def interrupted(job: runner.Job) -> runner.EpisodeResult:
        if ran:
            raise KeyboardInterrupt
        ran.append(job.case.name)
        return real(job)

    monkeypatch.setattr(runner, "run_job", interrupted)
    with pytest.raises(KeyboardInterrupt):
        benchmark.main(argv)
    assert ran == ["paper"] and journal_beside(out).exists()
    rest: list[str] = []

    def counted(job: runner.Job) -> runner.EpisodeResult:
        rest.append(job.case.name)
        return real(job)

    monkeypatch.setattr(runner, "run_job", counted)
    assert benchmark.main([*argv, "--resume"]) == 0
    assert rest == ["suite-000"] and not journal_beside(out).exists()
    with (out / "episodes.csv").open() as fh:
        assert [r["case"] for r in csv.DictReader(fh)] == ["paper", "suite-000"]


@pytest.mark.slow
def test_a_resumed_falsifier_replays_its_search_from_the_journal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from benchmarks.falsify import search
    from benchmarks.falsify.report import results_dict

    cfg = search.SearchConfig(barrier="full+lag", budget=5, mc=2, horizon=2.0, mc_horizon=2.0,
                              families=("pwc",), restarts=1, keep=4)  # fmt: skip
    path = tmp_path / "f.json.journal"
    with Journal(path) as j:
        first = search.run_search(cfg, progress=False, journal=j)

    def no_episode(task: object) -> None:
        raise AssertionError("a journalled episode ran again")

    monkeypatch.setattr(search, "evaluate", no_episode)
    with Journal(path, resume=True) as j:
        assert len(j) == 7
        again = search.run_search(cfg, progress=False, journal=j)
    a, b = results_dict(first), results_dict(again)
    a["summary"].pop("wall_s"), b["summary"].pop("wall_s")
    assert a == b
