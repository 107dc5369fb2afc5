"""Ray as the engine of the long runs gives the process pool's results: on a local Ray
instance (2 CPUs, started once for the module) the benchmark's tables and CSV rows, a
falsifier run and a current sweep equal those of the local process pool, field by field,
apart from wall and solver times. Bad engine options end the programs in one line, exit 2."""

from __future__ import annotations

import csv
import re
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="ray is not installed (the [ray] extra)")

from benchmarks import benchmark, sweep_currents  # noqa: E402
from benchmarks.backend import Backend  # noqa: E402
from benchmarks.falsify import cli as falsify_cli  # noqa: E402
from benchmarks.falsify.report import results_dict  # noqa: E402
from benchmarks.falsify.search import SearchConfig, run_search  # noqa: E402

#: Measured times of the runs (they differ between any two runs).
TIMING = {"qp_time_median", "qp_time_p99", "wall_time", "steps_per_s", "wall"}
#: Table columns of measured times.
TIMING_COLUMNS = {"QP med/p99 us", "steps/s"}


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    """A local Ray instance of 2 CPUs for the module; the executors use it as it is."""
    ray.init(address="local", num_cpus=2, include_dashboard=False,
             object_store_memory=100 * 2**20, logging_level="ERROR")  # fmt: skip
    try:
        yield
    finally:
        ray.shutdown()


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return [{k: v for k, v in row.items() if k.removeprefix("paper_") not in TIMING}
                for row in csv.DictReader(fh)]  # fmt: skip


def _tables(text: str) -> list[list[str]]:
    """The rows of the printed tables (cells split on the column gaps), timing columns out."""
    out: list[list[str]] = []
    drop: set[int] = set()
    for line in text.splitlines():
        if not line.strip() or set(line) == {"-"}:
            continue
        cells = re.split(r"\s{2,}", line.strip())
        if cells[0] == "controller":
            drop = {i for i, c in enumerate(cells) if c in TIMING_COLUMNS}
        out.append([c for i, c in enumerate(cells) if i not in drop])
    return out


@pytest.mark.slow
def test_the_benchmark_table_on_ray_is_the_process_pools(
    local_ray: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--suite-size", "1", "--duration", "3", "--workers", "2", "--no-progress",
            "--no-plots", "--controllers", "clf-cbf-qp/paper",
            "shield(full+lag)+random"]  # fmt: skip
    printed = {}
    for kind in ("process", "ray"):
        assert benchmark.main([*argv, "--backend", kind, "--out", str(tmp_path / kind)]) == 0
        printed[kind] = capsys.readouterr().out
    tables = _tables(printed["ray"])
    assert tables == _tables(printed["process"])
    assert sum(r[0] == "controller" for r in tables) == 2  # the paper and the suite table
    for name in ("benchmark.csv", "episodes.csv"):
        rows = _csv(tmp_path / "ray" / name)
        assert rows == _csv(tmp_path / "process" / name) and rows
    assert len(_csv(tmp_path / "ray" / "episodes.csv")) == 4  # 2 controllers x 2 cases
    assert not (tmp_path / "ray.journal").exists()  # the set is complete


@pytest.mark.slow
def test_a_falsifier_run_on_ray_is_the_process_pools(local_ray: None) -> None:
    cfg = SearchConfig(barrier="full+lag", budget=6, mc=3, horizon=2.0, mc_horizon=2.0,
                       families=("pwc",), restarts=1, keep=5)  # fmt: skip
    runs = [
        run_search(cfg, progress=False, backend=Backend(kind, 2)) for kind in ("process", "ray")
    ]
    a, b = (results_dict(r) for r in runs)
    assert a["summary"].pop("wall_s") > 0.0 and b["summary"].pop("wall_s") > 0.0
    assert a == b
    assert runs[1].tallies["adversarial"].episodes == 6
    assert runs[1].tallies["monte_carlo"].episodes == 3


@pytest.mark.slow
def test_a_sweep_on_ray_is_the_process_pools(local_ray: None, tmp_path: Path) -> None:
    argv = ["--directions", "2", "--speeds", "1.0", "--duration", "2", "--shield-duration", "1",
            "--workers", "2", "--robust", "paper", "--shield-robust", "full+lag", "--part",
            "all", "--no-progress"]  # fmt: skip
    for kind in ("process", "ray"):
        d = tmp_path / kind
        out = ["--csv", str(d / "c.csv"), "--shield-csv", str(d / "s.csv")]
        assert sweep_currents.main([*argv, *out, "--backend", kind]) == 0
    for name in ("c.csv", "s.csv"):
        rows = _csv(tmp_path / "ray" / name)
        assert rows == _csv(tmp_path / "process" / name) and rows
    assert len(_csv(tmp_path / "ray" / "s.csv")) == 2 * 3 * 2  # nominals x V0 x directions


def _closed_port() -> int:
    """A loopback port with nothing listening on it."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_bad_engine_options_exit_2_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    port = _closed_port()
    bench, fals = (
        ["--out", str(tmp_path / "b")],
        ["--barrier", "full", "--out", str(tmp_path / "f.json")],
    )
    closed = ["--backend", "ray", "--address", f"127.0.0.1:{port}"]
    cases = [
        (benchmark.parse_args, [*bench, "--backend", "dask"], "invalid choice: 'dask'"),
        (benchmark.parse_args, [*bench, "--address", "auto"], "needs --backend ray"),
        (benchmark.parse_args, [*bench, *closed], "no Ray cluster reachable"),
        (benchmark.parse_args, [*bench, "--backend", "ray", "--address", "nohost"], "HOST:PORT"),
        (sweep_currents.parse_args, closed, "no Ray cluster reachable"),
        (sweep_currents.parse_args, ["--resume"], "--resume needs --csv"),
        (falsify_cli.parse_args, [*fals, "--backend", "spark"], "invalid choice: 'spark'"),
        (falsify_cli.parse_args, [*fals, *closed], "no Ray cluster reachable"),
    ]
    for parse, argv, message in cases:
        with pytest.raises(SystemExit) as exc:
            parse(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], (argv, err)


#: A tiny training run of each seed (after ``--`` of ``python -m train.seeds``).
TINY_TRAIN = ["--", "--n-timesteps", "16", "--eval-freq", "0", "--checkpoint-freq", "0",
              "--hyperparams", "n_steps=8", "batch_size=8"]  # fmt: skip


@pytest.mark.slow
def test_a_tune_grid_of_seeds_and_settings_trains_what_the_local_runner_trains(
    local_ray: None, tmp_path: Path
) -> None:
    pytest.importorskip("ray.tune", reason="Ray Tune is not installed (the [ray] extra)")
    pytest.importorskip("stable_baselines3", reason="needs the [rl] extra")
    import json

    from stable_baselines3 import PPO

    from train.seeds import main as seeds_main

    head = ["--config", "ppo", "--seeds", "3", "--eval-seconds", "1", "--no-plot",
            "--grid", "gamma=0.9", "gamma=0.99"]  # fmt: skip
    import signal

    sigint = signal.getsignal(signal.SIGINT)
    for kind in ("process", "ray"):
        root = tmp_path / kind
        assert seeds_main([*head, "--root", str(root), "--backend", kind, *TINY_TRAIN]) == 0
    # Tune's own SIGINT handler does not outlive the run: Ctrl-C still interrupts
    assert signal.getsignal(signal.SIGINT) is sigint
    runs = sorted(p.relative_to(tmp_path / "ray") for p in (tmp_path / "ray").glob("*/seed_*"))
    assert [str(p) for p in runs] == ["gamma=0.9/seed_3", "gamma=0.99/seed_3"]
    for run in runs:
        a, b = (PPO.load(tmp_path / kind / run / "final.zip") for kind in ("process", "ray"))
        assert a.gamma == b.gamma == float(run.parent.name.split("=")[1])
        pa, pb = a.policy.state_dict(), b.policy.state_dict()
        assert all((pa[k] == pb[k]).all() for k in pa)  # the same training, bit for bit
        ev = [json.loads((tmp_path / kind / run / "final_eval.json").read_text())
              for kind in ("process", "ray")]  # fmt: skip
        for e in ev:
            e.pop("wall_time_s")
        assert ev[0] == ev[1]
    summary = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert [m["method"] for m in summary["methods"]] == ["gamma=0.9", "gamma=0.99"]
    assert (tmp_path / "ray" / "tune").is_dir()  # Tune's experiment state
