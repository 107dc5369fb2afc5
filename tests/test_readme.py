"""Every command of the documentation runs, and the README's quick start matches CI.

Every fenced ``bash`` / ``sh`` / ``shell`` / ``console`` block of README.md, train/README.md
and docs/*.md is split into commands (``\\`` continuations joined, comments dropped, ``&&``
chains split). Each distinct command is either

- run with a tiny budget: the documented command with the options of :data:`BUDGETS`
  replaced or added (``--hyperparams`` lists extended), outputs in a temporary directory.
  ``python <file>.py`` runs in a subprocess (the script's own import path, worker processes
  included), ``python -m <module>`` in this process exactly as ``-m`` runs it
  (:func:`runpy.run_module`), other programs in a subprocess; or
- listed in :data:`NOT_RUN` with the reason.

A new documented command that is neither fails
:func:`test_every_documented_command_is_run_or_listed`. The Python blocks of README.md run
as written; the quick start's install command is checked against ``.ci/run``. The tiny runs
are marked ``slow``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import runpy
import shlex
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from train.errors import RL_MODULES

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
DOCS = [ROOT / "README.md", ROOT / "train" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(?:bash|sh|shell|console)[ \t]*\n(.*?)^```", re.S | re.M)

#: Documented commands that the test does not run, with the reason.
NOT_RUN = {
    "python3 -m venv .venv": "quick-start install: checked against .ci/run (test below)",
    ". .venv/bin/activate": "quick-start install: checked against .ci/run (test below)",
    "pip install -c constraints.txt -e .[all]": "quick-start install: checked against .ci/run",
    "python -m pytest -q -n 2 --dist loadfile": "the test suite itself (CI runs it)",
    "python -m pytest -q -m not slow": "the test suite itself, its quick part",
    "bash .ci/run": "CI itself: a clean install into a new virtual environment (minutes)",
    "tensorboard --logdir runs/": "a server that runs until it is stopped",
    "ray start --head --port 6379": "starts a Ray cluster's head node (a server; cluster setup)",
    "ray start --address HEAD_IP:6379": "joins a node to a Ray cluster (cluster setup)",
    "ray stop": "stops every Ray process of the machine (cluster setup)",
    "python benchmarks/benchmark.py --backend ray --address auto --suite-size 200": (
        "needs a running Ray cluster; tests/test_ray.py runs the benchmark on a local instance"
    ),
    "python -m benchmarks.sweep_currents --backend ray --address auto --part all --csv "
    "results/sweep.csv --shield-csv results/shield.csv": (
        "needs a running Ray cluster; tests/test_ray.py runs a sweep on a local instance"
    ),
    "python -m benchmarks.falsify --barrier full+lag --budget 2000 --mc 10000 --backend ray "
    "--address auto": (
        "needs a running Ray cluster; tests/test_ray.py runs the falsifier on a local instance"
    ),
    **{
        c: "a sweep of the detour base law over a 32-case suite per setting (minutes each); "
        "tests/test_detour.py checks the law's parameters"
        for c in (
            "python results/detour_base/sweep.py --suite-seed 20261217 --config default "
            "--config margin=20 --config carrot=15 --config margin=25 "
            "--out results/detour_base/val_sweep1.json",
            "python results/detour_base/sweep.py --suite-seed 20261217 --config "
            "margin=20,speed=0.6 --config margin=20,carrot=4 "
            "--out results/detour_base/val_sweep2.json",
            "python results/detour_base/sweep.py --suite-seed 0 --heldout --config margin=20 "
            "--config default --out results/detour_base/heldout_base.json",
            "python results/detour_base/sweep.py --suite-seed 0 --heldout --config "
            "margin=20,carrot=4 --out results/detour_base/heldout_base2.json",
            "python results/detour_base/sweep.py --suite-seed 20261218 --config "
            "margin=20,carrot=4 --config mode=level,margin=20 "
            "--out results/detour_base/val_level.json",
            "python results/detour_base/sweep.py --suite-seed 20261218 --config "
            "mode=level,margin=20,slope=0.7,smooth=4,guard=12 "
            "--out results/detour_base/val_level2.json",
            "python results/detour_base/sweep.py --suite-seed 0 --heldout --config "
            "mode=level,margin=20,slope=0.7,smooth=4,guard=12 "
            "--out results/detour_base/heldout_level.json",
        )
    },
    **{
        c: "a sweep of the QP base (a = 0) over a 32-case suite per setting (minutes each); "
        "tests/test_qp_residual.py checks the base and its options"
        for c in (
            "python results/qp_base/sweep.py --suite-seed 20261218 --config qp "
            "--config detour=level,slope=0.7,smooth=4,guard=12,margin=20,after=5 "
            "--config detour=level,slope=0.7,smooth=4,guard=12,margin=20,after=10 "
            "--config detour=level,slope=0.7,smooth=4,guard=12,margin=20 "
            "--config detour=level,slope=0.7,smooth=4,guard=12,margin=15 "
            "--config detour=level,slope=0.7,smooth=4,guard=12,margin=10 "
            "--out results/qp_base/val_qp.json",
            "python results/qp_base/sweep.py --suite-seed 20261218 --shield none --config qp "
            "--out results/qp_base/val_qp_noshield.json",
            "python results/qp_base/sweep.py --suite-seed 20261218 "
            "--config detour=level,slope=0.7,smooth=4,guard=12,margin=17.5 "
            "--config detour=level,slope=0.7,smooth=4,guard=12,margin=12.5 "
            "--out results/qp_base/val_qp_margins.json",
        )
    },
    "python -m train.seeds --config ppo --seeds 0 1 2 3 --grid learning_rate=1e-4 "
    "learning_rate=3e-4 --backend ray --address auto": (
        "needs a running Ray cluster; tests/test_ray.py runs a Tune grid on a local instance"
    ),
}

#: ``"{tmp}"`` in a value is the command's temporary output directory.
Budget = list[tuple[str, list[str]]]
#: Per program (module, script as module path, or executable): the options that make its
#: documented commands tiny. An option present in the command is replaced (``--hyperparams``:
#: extended), an absent one is added.
BUDGETS: dict[str, Budget] = {
    "benchmarks.benchmark": [
        ("--suite-size", ["1"]), ("--duration", ["2"]), ("--workers", ["2"]),
        ("--controllers", ["clf-cbf-qp/paper", "shield(full)+clf-qp"]), ("--out", ["{tmp}"]),
        ("--no-progress", []),
    ],
    "benchmarks.reproduce_paper": [
        ("--out", ["{tmp}"]), ("--deadband", ["10"]), ("--duration", ["2"]),
    ],
    "benchmarks.sweep_currents": [
        ("--directions", ["1"]), ("--speeds", ["1.0"]), ("--duration", ["2"]),
        ("--shield-duration", ["1"]), ("--workers", ["2"]),
    ],
    "benchmarks.bench_env": [("--steps", ["200"]), ("--rounds", ["1"])],
    "benchmarks.mc_vector": [
        ("--episodes", ["2"]), ("--seconds", ["0.3"]), ("--workers", ["1"]), ("--n-envs", ["2"]),
    ],
    "benchmarks.bench_filter": [("--steps", ["200"]), ("--rounds", ["1"])],
    "benchmarks.bench_vector": [
        ("--num-envs", ["2"]), ("--action-repeat", ["2"]), ("--steps", ["2"]),
        ("--dummy-steps", ["1"]), ("--rounds", ["1"]),
    ],
    "benchmarks.bench_train": [
        ("--steps", ["16"]), ("--rounds", ["1"]), ("--only", ["dummy"]),
        ("--hyperparams", ["n_envs=1", "n_steps=16", "batch_size=16"]),
    ],
    "train": [
        ("--n-timesteps", ["16"]), ("--eval-freq", ["0"]), ("--checkpoint-freq", ["0"]),
        ("--log-dir", ["{tmp}"]), ("--save-path", ["{tmp}/final.zip"]),
        ("--no-progress-bar", []), ("--hyperparams", ["n_steps=8", "batch_size=8"]),
    ],
    "benchmarks.falsify": [
        ("--budget", ["2"]), ("--mc", ["1"]), ("--horizon", ["2"]), ("--mc-horizon", ["2"]),
        ("--workers", ["1"]), ("--restarts", ["1"]), ("--families", ["pwc"]),
        ("--out", ["{tmp}/falsify.json"]), ("--no-progress", []),
    ],
    # before ``--``: the seeds runner's own options; after it, "train"'s budget (see
    # :func:`_seeds_args`; the runner sets each seed's paths itself)
    "train.seeds": [("--seeds", ["0"]), ("--root", ["{tmp}/seeds"]), ("--eval-seconds", ["1"])],
    "train.summary": [("--out", ["{tmp}"])],
    "train.evaluate": [("--duration", ["3"])],
    "ruff": [],
}  # fmt: skip
#: Options that take a list to which the budget's values are added.
EXTENDED = {"--hyperparams"}


def documented_commands() -> dict[str, list[str]]:
    """``{command (tokens joined by spaces): [the files that show it]}``."""
    found: dict[str, list[str]] = {}
    for doc in DOCS:
        for block in FENCE.findall(doc.read_text()):
            for line in block.replace("\\\n", " ").splitlines():
                tokens = shlex.split(line, comments=True)
                while tokens:
                    cut = tokens.index("&&") if "&&" in tokens else len(tokens)
                    if tokens[:cut]:
                        cmd = " ".join(tokens[:cut])
                        found.setdefault(cmd, []).append(str(doc.relative_to(ROOT)))
                    tokens = tokens[cut + 1 :]
    return found


def program(tokens: list[str]) -> tuple[str, str]:
    """(the program's key in :data:`BUDGETS`, how it runs: "module", "file" or "exe")."""
    if tokens[0] in ("python", "python3") and len(tokens) > 1:
        if tokens[1] == "-m":
            return tokens[2], "module"
        if tokens[1].endswith(".py"):
            return tokens[1][: -len(".py")].replace("/", "."), "file"
    return tokens[0], "exe"


def with_budget(args: list[str], budget: Budget, tmp: Path) -> list[str]:
    """``args`` with each budget option replaced, extended or added."""
    out = list(args)
    for opt, values in budget:
        values = [v.replace("{tmp}", str(tmp)) for v in values]
        if opt in out:
            i = out.index(opt)
            j = i + 1
            while j < len(out) and not out[j].startswith("--"):
                j += 1
            kept = out[i + 1 : j] if opt in EXTENDED else []
            out[i + 1 : j] = kept + values
        else:
            out += [opt, *values]
    return out


def _check_benchmark(tmp: Path) -> None:
    from benchmarks.results import read_manifest

    data = read_manifest(tmp, "benchmark.json")
    assert set(data["paper"]) == {"clf-cbf-qp/paper", "shield(full)+clf-qp"}
    assert len(data["files"]) == 5  # two CSVs and three plots


def _check_reproduce(tmp: Path) -> None:
    from benchmarks.results import read_manifest

    data = read_manifest(tmp, "reproduce_paper.json")
    assert len(data["files"]) == 5 and data["duration_s"] == 2.0


def _check_train(tmp: Path) -> None:
    assert (tmp / "final.zip").is_file() and (tmp / "final.json").is_file()


#: Checks of a tiny run's outputs, per program.
CHECKS: dict[str, Callable[[Path], None]] = {
    "benchmarks.benchmark": _check_benchmark,
    "benchmarks.reproduce_paper": _check_reproduce,
    "train": _check_train,
}


def test_every_documented_command_is_run_or_listed() -> None:
    commands = documented_commands()
    assert len(commands) >= 15  # the parser finds the documentation's commands
    unknown = [c for c in commands if c not in NOT_RUN and program(c.split())[0] not in BUDGETS]
    assert not unknown, (
        f"documented commands neither run nor listed: {unknown}; give their program a tiny "
        "budget in BUDGETS or list them in NOT_RUN with the reason"
    )
    stale = [c for c in NOT_RUN if c not in commands]
    assert not stale, f"NOT_RUN lists commands no document shows: {stale}"
    # the chained quick start and the continued multi-line command were split and joined
    assert "python benchmarks/benchmark.py" in commands
    assert any(c.startswith("python -m train --n-timesteps 200000") and "--save-path" in c
               for c in commands)  # fmt: skip


def test_budget_options_are_replaced_extended_or_added(tmp_path: Path) -> None:
    args = ["--quick", "--hyperparams", "a=1", "b=2", "--out", "results/x", "--seed", "-1"]
    got = with_budget(args, [("--out", ["{tmp}"]), ("--hyperparams", ["c=3"]),
                             ("--steps", ["5"])], tmp_path)  # fmt: skip
    assert got == ["--quick", "--hyperparams", "a=1", "b=2", "c=3", "--out", str(tmp_path),
                   "--seed", "-1", "--steps", "5"]  # fmt: skip


def _run_module(module: str, args: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(sys, "argv", [module, *args])
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except SystemExit as exc:
        assert exc.code in (0, None), f"python -m {module} {shlex.join(args)}: exit {exc.code}"


def _run_subprocess(cmd: list[str]) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    run = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"{shlex.join(cmd)}: exit {run.returncode}\n{run.stderr[-3000:]}"


#: Programs whose documented commands take about a second (the others are ``slow``).
FAST = {"ruff"}
#: Programs of the learning parts: they need the ``[rl]`` extra (skipped without it).
LEARNING = {"train", "train.evaluate", "benchmarks.bench_train"}
#: Modules of the ``[rl]`` extra that are not installed.
MISSING_RL = sorted(m for m in RL_MODULES if importlib.util.find_spec(m) is None)


def _marks(command: str) -> list:
    key = program(command.split())[0]
    marks = [] if key in FAST else [pytest.mark.slow]
    if key in LEARNING and MISSING_RL:
        marks.append(pytest.mark.skip(reason=f"needs the [rl] extra ({MISSING_RL} missing)"))
    return marks


def _runnable() -> list:
    return [
        pytest.param(c, marks=_marks(c), id=c)
        for c in sorted(documented_commands())
        if c not in NOT_RUN
    ]


def _prepare_resume(tokens: list[str], tmp: Path, monkeypatch: pytest.MonkeyPatch) -> Budget:
    """A documented ``--resume ZIP`` continues an earlier run: make one, tiny, and point at it.

    The earlier run trains one rollout (the configured envs x 8 steps); the returned budget
    gives the resumed run a total of twice that, so it has steps left to train.
    """
    i = tokens.index("--resume")
    earlier = tmp / "earlier"
    earlier.mkdir()
    args = with_budget([], BUDGETS["train"], earlier)
    args[args.index("--n-timesteps") + 1] = "8"
    _run_module("train", args, monkeypatch)
    tokens[i + 1] = str(earlier / "final.zip")
    trained = json.loads((earlier / "final.json").read_text())["total_env_steps"]
    return [(o, [str(2 * trained)] if o == "--n-timesteps" else v) for o, v in BUDGETS["train"]]


#: "train"'s budget without the paths, for the runs ``train.seeds`` starts.
SEED_RUN_BUDGET = [(o, v) for o, v in BUDGETS["train"] if o not in ("--log-dir", "--save-path")]


def _seeds_args(args: list[str], tmp: Path) -> list[str]:
    """A ``train.seeds`` command's arguments with its budget before ``--``, train's after."""
    cut = args.index("--") if "--" in args else len(args)
    head, tail = args[:cut], args[cut + 1 :]
    return [*with_budget(head, BUDGETS["train.seeds"], tmp), "--",
            *with_budget(tail, SEED_RUN_BUDGET, tmp)]  # fmt: skip


def _prepare_summary(tokens: list[str], tmp: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A documented ``train.summary ROOT ...`` reads seed runs: make one tiny run per root."""
    import shutil

    seeds = tmp / "made"
    _run_module("train.seeds", _seeds_args(["--config", "ppo", "--seeds", "0"], seeds),
                monkeypatch)  # fmt: skip
    i = 3
    while i < len(tokens) and not tokens[i].startswith("--"):
        root = tmp / "roots" / Path(tokens[i]).name
        shutil.copytree(seeds / "seeds", root)
        tokens[i] = str(root)
        i += 1


def _prepare_replay(tokens: list[str], tmp: Path, monkeypatch: pytest.MonkeyPatch) -> Budget:
    """A documented ``--replay FILE`` re-runs a falsifier's results: make a tiny file first.

    The replay itself runs as documented (its file replaced), with no search budget.
    """
    i = tokens.index("--replay")
    earlier = tmp / "earlier"
    earlier.mkdir()
    args = with_budget(["--barrier", "full+lag"], BUDGETS["benchmarks.falsify"], earlier)
    _run_module("benchmarks.falsify", args, monkeypatch)
    tokens[i + 1] = str(earlier / "falsify.json")
    return []


@pytest.mark.parametrize("command", _runnable())
def test_documented_command_runs(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tokens = command.split()
    key, how = program(tokens)
    budget = BUDGETS[key]
    if key == "train" and "--resume" in tokens:
        budget = _prepare_resume(tokens, tmp_path, monkeypatch)
    if key == "benchmarks.falsify" and "--replay" in tokens:
        budget = _prepare_replay(tokens, tmp_path, monkeypatch)
    if key == "train.summary":
        _prepare_summary(tokens, tmp_path, monkeypatch)
    if key == "train.seeds":
        _run_module(key, _seeds_args(tokens[3:], tmp_path), monkeypatch)
    elif how == "module":
        _run_module(key, with_budget(tokens[3:], budget, tmp_path), monkeypatch)
    elif how == "file":
        _run_subprocess([sys.executable, tokens[1], *with_budget(tokens[2:], budget, tmp_path)])
    else:
        _run_subprocess([tokens[0], *with_budget(tokens[1:], budget, tmp_path)])
    if key in CHECKS:
        CHECKS[key](tmp_path)


def test_python_blocks_run() -> None:
    blocks = re.findall(r"```python\n(.*?)```", README, re.S)
    assert len(blocks) >= 2
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})


def test_quick_start_is_two_commands_and_ci_runs_the_same_tests() -> None:
    quick = README.split("## Quick start", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    commands = [line for line in quick.splitlines() if line.strip()]
    assert len(commands) == 2
    ci = (ROOT / ".ci" / "run").read_text()
    assert commands[1] in ci
    assert "-c constraints.txt" in commands[0] and "-c constraints.txt" in ci
