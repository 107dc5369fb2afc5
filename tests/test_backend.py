"""The executor seam of the long runs (:mod:`benchmarks.backend`) without Ray: the local
process pool keeps job order, and bad engine options are typed errors or one line, exit 2
(the runs on Ray: ``tests/test_ray.py``)."""

from __future__ import annotations

import logging
import re
from pathlib import Path

import pytest

from benchmarks.backend import Backend, BackendError


def _square(x: int) -> int:
    return x * x


@pytest.mark.slow
def test_the_process_pool_keeps_job_order() -> None:
    jobs = list(range(9))
    with Backend("process", 2).open() as ex:
        assert list(ex.map(_square, jobs)) == [x * x for x in jobs]
        assert sorted(ex.as_completed(_square, jobs)) == [(x, x * x) for x in jobs]


def test_bad_backends_are_rejected() -> None:
    with pytest.raises(BackendError, match="unknown backend 'dask'"):
        Backend("dask")
    with pytest.raises(BackendError, match="needs --backend ray"):
        Backend("process", 2, "auto")
    with pytest.raises(BackendError, match="workers must be >= 1, got 0"):
        Backend("process", 0)


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--backend", "dask"], "invalid choice: 'dask'"),
        (["--address", "auto"], "--address 'auto' needs --backend ray"),
        (["--grid", "gamma"], "--grid 'gamma': expected KEY=VALUE"),
        (["--grid", "gamma=0.9", "gamma=0.9"], "--grid 'gamma=0.9' is given twice"),
        (["--cpus-per-trial", "0"], "--cpus-per-trial must be >= 1, got 0"),
    ],
)
def test_seeds_bad_engine_options_exit_2_in_one_line(
    argv: list[str], match: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    pytest.importorskip("yaml", reason="train.seeds needs the [rl] extra")
    from train.seeds import main as seeds_main

    base = ["--config", "ppo", "--seeds", "0", "--root", str(tmp_path / "runs")]
    with caplog.at_level(logging.ERROR, logger="train.seeds"):
        assert seeds_main([*base, *argv]) == 2
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "\n" not in errors[0] and re.search(re.escape(match), errors[0])
    assert not (tmp_path / "runs").exists()  # nothing was trained
