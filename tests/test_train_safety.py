"""Training loses nothing and fails closed on bad input.

- A run saves its model and the metadata ``train.evaluate`` needs on SIGINT (a real signal,
  in process and to a ``python -m train`` subprocess) and on an exception after the first
  update; checkpoints and the best model carry that metadata; every save is atomic.
- The output paths are checked before any env is built, and an earlier run is not
  overwritten without ``--overwrite``; ``--resume`` continues a saved model's step count.
- PPO arguments and policy_kwargs that SB3 or torch reject (or silently misread) are a
  ``ConfigError`` naming key, value and expectation, exit 2, before any env is built.
- ``train.evaluate`` on a missing, truncated or foreign file, and both CLIs without an
  ``[rl]`` module: one line on stderr, exit 2.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

from asv_gym.scenario import benchmark_scenario
from train import evaluate
from train.agent import load_agent, metadata_path, read_agent_zip, save_agent
from train.cli import build_parser, check_resume, config_from_args, main, train
from train.config import TrainConfig, apply_overrides, check_policy, load_hyperparams
from train.errors import RL_MODULES, AgentError, ConfigError, missing_extra

ROOT = Path(__file__).resolve().parents[1]

#: A tiny unshielded run: 2 envs x 64 steps a rollout (128 agent steps), 20 s episodes.
TINY = [
    "n_envs=2", "n_steps=64", "batch_size=64", "n_epochs=2",
    "policy_kwargs.net_arch=[16,16]", "env_wrapper.episode_seconds=20",
]  # fmt: skip


def argv(log_dir: Path, *extra: str, steps: int = 256) -> list[str]:
    return ["--hyperparams", *TINY, "--no-shield", "--n-timesteps", str(steps),
            "--log-dir", str(log_dir), "--eval-freq", "0", "--checkpoint-freq", "0",
            "--no-progress-bar", *extra]  # fmt: skip


def cfg_of(*args: str) -> TrainConfig:
    return config_from_args(build_parser().parse_args(list(args)))


def short_eval(path: Path) -> dict:
    """train.evaluate's agent episode on a 10 s paper scenario."""
    out = evaluate.evaluate_agent(str(path), benchmark_scenario(duration=10.0))
    assert out["t"] == pytest.approx(10.0) and math.isfinite(out["return"])
    return out


class _AfterFirstUpdate(BaseCallback):
    """At the first rollout start after an update: send SIGINT to this process, or raise."""

    def __init__(self, action: str) -> None:
        super().__init__()
        self.action = action
        self.steps_at: int | None = None

    def _on_rollout_start(self) -> None:
        if self.model._n_updates > 0 and self.steps_at is None:
            self.steps_at = self.model.num_timesteps
            if self.action == "sigint":
                os.kill(os.getpid(), signal.SIGINT)
                # Python runs the handler in the main thread at its next check; a signal
                # that lands on another thread (a library's worker thread, e.g. after a Ray
                # session in the same process) does not cut a sleep short, so poll
                for _ in range(100):
                    time.sleep(0.05)
                raise AssertionError("SIGINT was not delivered")
            raise RuntimeError("boom")

    def _on_step(self) -> bool:
        return True


@pytest.fixture
def no_envs(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Make building an env fail loudly: the checks must come first."""
    built: list[str] = []

    def refuse(*args: object, **kwargs: object) -> None:
        built.append("env")
        raise RuntimeError("an env was built")

    monkeypatch.setattr("train.cli.make_vec", refuse)
    return built


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One tiny run: 256 steps, a checkpoint every 128, an evaluation at 256."""
    log = tmp_path_factory.mktemp("run")
    assert main(argv(log, "--checkpoint-freq", "128", "--eval-freq", "256", "--seed", "1")) == 0
    return log


# ------------------------------------------------------------------ nothing lost
def test_sigint_after_first_update_saves_a_model_that_evaluates(tmp_path: Path) -> None:
    cfg = cfg_of(*argv(tmp_path, steps=100_000))
    stop = _AfterFirstUpdate("sigint")
    with pytest.raises(KeyboardInterrupt):
        train(cfg, command="test", callbacks=[stop])
    assert stop.steps_at == 128  # one rollout of 2 x 64, then the first update
    model, meta = load_agent(tmp_path / "final.zip")
    assert meta["status"] == "interrupted" and meta["error"] is None
    assert meta["total_env_steps"] == model.num_timesteps == 128 and meta["n_updates"] == 2
    assert meta["env_settings"]["robust"] is None and meta["command"] == "test"
    assert meta["training_safety"]["steps"] == 128 * 10
    short_eval(tmp_path / "final.zip")
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary file left behind


def test_exception_after_first_update_saves_before_it_propagates(tmp_path: Path) -> None:
    cfg = cfg_of(*argv(tmp_path, steps=100_000))
    with pytest.raises(RuntimeError, match="boom"):
        train(cfg, callbacks=[_AfterFirstUpdate("raise")])
    _, meta = load_agent(tmp_path / "final.zip")
    assert meta["status"] == "failed" and meta["error"] == "RuntimeError: boom"
    assert meta["total_env_steps"] == 128


def test_exception_before_the_first_update_saves_nothing(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    class Early(BaseCallback):
        def _on_step(self) -> bool:
            raise RuntimeError("early")

    with pytest.raises(RuntimeError, match="early"):
        train(cfg_of(*argv(tmp_path)), callbacks=[Early()])
    assert not (tmp_path / "final.zip").exists()
    assert "failed before the first update: no model to save" in caplog.text


def test_cli_sigint_subprocess_saves_and_exits_130(tmp_path: Path) -> None:
    """``python -m train`` sent SIGINT once its first checkpoint (after the first update)
    exists: exit 130, one log line naming the save, the saved model loads and evaluates."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "train", *argv(tmp_path, "--checkpoint-freq", "256",
                                                 steps=1_000_000)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    checkpoint = tmp_path / "checkpoints" / "ppo_256_steps.json"
    try:
        deadline = time.monotonic() + 240.0
        while not checkpoint.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert checkpoint.exists(), proc.stderr.read() if proc.poll() is not None else "slow"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "model and metadata saved to" in err
    _, meta = load_agent(tmp_path / "final.zip")
    assert meta["status"] == "interrupted" and meta["total_env_steps"] >= 256
    assert json.loads(checkpoint.read_text())["status"] == "checkpoint"
    short_eval(tmp_path / "final.zip")


def test_checkpoints_and_best_model_carry_the_metadata(run_dir: Path) -> None:
    final = json.loads((run_dir / "final.json").read_text())
    assert final["status"] == "complete" and final["total_env_steps"] == 256
    for steps in (128, 256):
        path = run_dir / "checkpoints" / f"ppo_{steps}_steps.zip"
        model, meta = load_agent(path)  # train.evaluate's loader: zip + metadata
        assert meta["status"] == "checkpoint" and meta["total_env_steps"] == steps
        assert model.num_timesteps == steps
        assert meta["env_settings"] == final["env_settings"] and meta["seed"] == 1
    _, best = load_agent(run_dir / "best" / "best_model.zip")
    assert best["status"] == "best" and math.isfinite(best["best_mean_reward"])
    short_eval(run_dir / "checkpoints" / "ppo_128_steps.zip")
    assert not list(run_dir.rglob(".*.tmp"))


def test_resume_continues_the_step_count(run_dir: Path, tmp_path: Path) -> None:
    ckpt = run_dir / "checkpoints" / "ppo_128_steps.zip"
    before, ckpt_meta = load_agent(ckpt)
    assert main([*argv(tmp_path, "--seed", "1", steps=384), "--resume", str(ckpt)]) == 0
    model, meta = load_agent(tmp_path / "final.zip")
    assert model.num_timesteps == meta["total_env_steps"] == 384  # 128 resumed + 256 more
    assert meta["resumed_from"] == str(ckpt) and meta["resumed_at_steps"] == 128
    assert meta["n_updates"] == ckpt_meta["n_updates"] + 2 * 2  # two more rollouts, 2 epochs
    # the run's safety totals go on from the checkpoint's
    assert meta["training_safety"]["steps"] == 384 * 10
    changed = [
        not torch.equal(a, b)
        for a, b in zip(before.policy.parameters(), model.policy.parameters(), strict=True)
    ]
    assert any(changed)  # it trained on
    events = list(tmp_path.glob("PPO_*/events.out.tfevents.*"))
    assert events  # TensorBoard logging continues in the new log directory


def test_resume_refuses_what_cannot_continue(
    run_dir: Path, tmp_path: Path, no_envs: list[str]
) -> None:
    ckpt = str(run_dir / "checkpoints" / "ppo_256_steps.zip")
    cases = [
        ([], r"has trained 256 steps; n_timesteps \(256"),
        (["--n-timesteps", "512", "--hyperparams", *TINY, "policy_kwargs.net_arch=[8]"],
         "was trained with policy_kwargs"),
        (["--n-timesteps", "512", "--action-repeat", "5"],
         r"other env settings \(action_repeat: 10 != 5\)"),
    ]  # fmt: skip
    for i, (extra, match) in enumerate(cases):
        cfg = cfg_of(*argv(tmp_path / str(i)), "--resume", ckpt, *extra)
        with pytest.raises(ConfigError, match=match):
            check_resume(cfg)
        assert main([*argv(tmp_path / str(i)), "--resume", ckpt, *extra]) == 2
    bad = tmp_path / "bad.zip"
    bad.write_text("not a zip")
    with pytest.raises(AgentError, match="not a readable SB3 model zip"):
        check_resume(cfg_of(*argv(tmp_path), "--resume", str(bad)))
    assert not no_envs


def test_save_agent_is_atomic_and_holds_sigint(tmp_path: Path) -> None:
    target = tmp_path / "a.zip"

    class Fake:
        def __init__(self, fail: bool, interrupt: bool = False) -> None:
            self.fail, self.interrupt = fail, interrupt

        def save(self, path: Path) -> None:
            Path(path).write_bytes(b"new-partial")
            if self.interrupt:
                os.kill(os.getpid(), signal.SIGINT)  # held until both files are written
            if self.fail:
                raise OSError("disk full")

    save_agent(Fake(False), {"v": 1}, target)
    assert target.read_bytes() == b"new-partial" and json.loads(metadata_path(target).read_text())
    target.write_bytes(b"old")
    with pytest.raises(OSError, match="disk full"):
        save_agent(Fake(True), {"v": 2}, target)
    assert target.read_bytes() == b"old"  # the old model, untouched
    assert json.loads(metadata_path(target).read_text()) == {"v": 1}
    with pytest.raises(KeyboardInterrupt):
        save_agent(Fake(False, interrupt=True), {"v": 3}, target)
    assert json.loads(metadata_path(target).read_text()) == {"v": 3}  # both written first
    assert not list(tmp_path.glob(".*.tmp"))


# ------------------------------------------------------------------ paths, before any env
def test_bad_save_paths_fail_before_any_env(
    tmp_path: Path, no_envs: list[str], caplog: pytest.LogCaptureFixture
) -> None:
    (tmp_path / "dir.zip").mkdir()
    (tmp_path / "file").write_text("x")
    cases = [
        (["--save-path", str(tmp_path / "dir.zip")], "is a directory; expected a file path"),
        (["--save-path", str(tmp_path / "file" / "a.zip")], "is a file; expected a directory"),
        (["--save-path", str(tmp_path / "file" / "sub" / "a.zip")], "cannot be written"),
        (["--save-path", str(tmp_path / "a.pt")], "must end in .zip"),
        (["--log-dir", str(tmp_path / "file")], "is a file; expected a directory"),
    ]
    for extra, match in cases:
        caplog.clear()
        assert main([*argv(tmp_path / "log"), *extra]) == 2
        errors = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
        assert len(errors) == 1 and match in errors[0] and "\n" not in errors[0]
    assert not no_envs


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_log_directory_fails_before_any_env(tmp_path: Path, no_envs: list[str]) -> None:
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    try:
        assert main(argv(ro / "log")) == 2
        assert main([*argv(tmp_path / "ok"), "--save-path", str(ro / "a.zip")]) == 2
    finally:
        ro.chmod(0o700)
    assert not no_envs


def test_an_earlier_run_is_not_overwritten_unless_asked(
    tmp_path: Path, no_envs: list[str], caplog: pytest.LogCaptureFixture
) -> None:
    for i, earlier in enumerate(("final.zip", "final.json", "checkpoints/ppo_128_steps.zip")):
        log = tmp_path / f"run{i}"
        (log / earlier).parent.mkdir(parents=True)
        (log / earlier).write_bytes(b"earlier run")
        assert main([*argv(log), "--checkpoint-freq", "128"]) == 2
        assert "an earlier run is there" in caplog.text and "--overwrite" in caplog.text
        assert (log / earlier).read_bytes() == b"earlier run" and not no_envs
    with pytest.raises(RuntimeError, match="an env was built"):  # the checks pass
        main([*argv(log), "--checkpoint-freq", "128", "--overwrite"])


# ------------------------------------------------------------------ config validation
@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("policy_kwargs.net_arc=[8]", r"unknown policy_kwargs key\(s\) \['net_arc'\]"),
        ("policy_kwargs.net_arch=[-3]", r"net_arch must be a list of layer widths \(ints >= 1\)"),
        ("policy_kwargs.net_arch=big", "net_arch must be a list of layer widths.*got 'big'"),
        ("policy_kwargs.net_arch={pi: [8], qf: [8]}", "map 'pi' and 'vf'"),
        ("policy_kwargs.net_arch=[100000,100000]", "at most 10,000,000 expected"),
        ("policy_kwargs.log_std_init=abc", "log_std_init must be a finite number, got 'abc'"),
        ("policy_kwargs.log_std_init=.nan", "log_std_init must be a finite number"),
        ("policy_kwargs.ortho_init=maybe", "ortho_init must be true or false, got 'maybe'"),
        ("policy_kwargs.optimizer_kwargs={foo: 1}", "unexpected keyword argument 'foo'"),
        ("policy_kwargs.squash_output=true", "only available when using gSDE"),
        ("policy=MlpPolicyy", r"policy must be one of \['CnnPolicy', 'MlpPolicy'"),
        ("policy=CnnPolicy", "rejected by SB3: AssertionError: You should use NatureCNN"),
        ("target_kl=-1", r"target_kl must be a finite number > 0 or null \(off\), got -1"),
        ("clip_range_vf=-1", r"clip_range_vf must be a finite number > 0 or null"),
        ("use_sde='no'", "use_sde must be true or false, got 'no'"),
        ("normalize_advantage=1", "normalize_advantage must be true or false, got 1"),
        ("sde_sample_freq=-2", "sde_sample_freq must be an int >= -1, got -2"),
        ("max_grad_norm=0", "max_grad_norm must be a finite number > 0, got 0"),
        ("batch_size=1", "batch_size must be >= 2 with normalize_advantage"),
        ("n_timesteps=1e6", "n_timesteps must be an int >= 1, got 1000000.0"),
        ("n_envs=1000", "n_envs must be at most 256, got 1000"),
        ("n_steps=10000000", r"n_steps \* n_envs = 10,000,000 \* 4 agent steps exceeds 1,048,576"),
    ],
)
def test_values_sb3_or_torch_reject_are_config_errors(override: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        cfg_of("--hyperparams", override)


def test_cli_reports_them_in_one_line_before_any_env(
    tmp_path: Path, no_envs: list[str], caplog: pytest.LogCaptureFixture
) -> None:
    for override in ("policy_kwargs.net_arc=[8]", "policy_kwargs.log_std_init=abc",
                     "policy=MlpPolicyy", "target_kl=-1"):  # fmt: skip
        caplog.clear()
        assert main([*argv(tmp_path), "--hyperparams", override]) == 2
        (err,) = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
        assert "\n" not in err and override.split("=")[0].split(".")[-1] in err
    assert not no_envs


def test_the_shipped_config_passes_and_checking_leaves_torch_rng_alone() -> None:
    hp = apply_overrides(load_hyperparams(), ["use_sde=true", "policy_kwargs.squash_output=true"])
    torch.manual_seed(0)
    expected = torch.rand(3)
    torch.manual_seed(0)
    check_policy(hp["policy"], hp["policy_kwargs"], use_sde=True)  # accepted with gSDE
    assert torch.equal(torch.rand(3), expected)
    cfg = cfg_of()
    assert cfg.policy == "MlpPolicy" and cfg.ppo["policy_kwargs"]["log_std_init"] == -1.0


# ------------------------------------------------------------------ train.evaluate
def _bad_agents(tmp_path: Path) -> dict[str, Path]:
    shipped = ROOT / "agents" / "ppo_residual_full_lag.zip"
    data = shipped.read_bytes()
    files = {
        "missing": tmp_path / "missing.zip",
        "truncated": tmp_path / "truncated.zip",
        "not a zip": tmp_path / "text.zip",
        "zip without a model": tmp_path / "other.zip",
        "directory": tmp_path / "dir.zip",
        "no metadata": tmp_path / "nometa.zip",
    }
    files["truncated"].write_bytes(data[: len(data) // 2])
    files["not a zip"].write_text("hello")
    with zipfile.ZipFile(files["zip without a model"], "w") as z:
        z.writestr("notes.txt", "no model")
    files["directory"].mkdir()
    files["no metadata"].write_bytes(data)
    for name in ("truncated", "not a zip", "zip without a model"):
        metadata_path(files[name]).write_text(metadata_path(shipped).read_text())
    return files


def test_evaluate_on_a_bad_agent_file_is_one_line_exit_2(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    for what, path in _bad_agents(tmp_path).items():
        caplog.clear()
        assert evaluate.main([str(path)]) == 2, what
        (err,) = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
        assert str(path.with_suffix("")) in err and "\n" not in err, (what, err)
        assert "No data found" not in err
        if what != "no metadata":
            with pytest.raises(AgentError):
                read_agent_zip(path)
    assert evaluate.main(["x.zip", "--robust", "fast"]) == 2  # a bad argument, one line


def test_evaluate_duration_sets_the_episode_length(
    capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    """--duration S runs S seconds of the benchmark scenario (default 420 s); a length that is
    not a positive finite number is one line, exit 2, before the agent is loaded."""
    assert evaluate.main(["agents/ppo_residual_full_lag.zip", "--duration", "1.5"]) == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert json.loads(line)["t"] == pytest.approx(1.5)
    for bad in ("-1", "0", "nan", "inf", "long"):
        caplog.clear()
        assert evaluate.main(["missing.zip", "--duration", bad]) == 2, bad
        (err,) = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
        assert "duration" in err and "missing.zip" not in err, (bad, err)


def test_evaluate_subprocess_prints_no_traceback(tmp_path: Path) -> None:
    path = _bad_agents(tmp_path)["truncated"]
    out = subprocess.run([sys.executable, "-m", "train.evaluate", str(path)], cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.count("\n") == 1 and str(path) in out.stderr


# ------------------------------------------------------------------ without the [rl] extra
def _without(module: str, run: str, *args: str) -> subprocess.CompletedProcess[str]:
    code = (
        f"import runpy, sys; sys.modules[{module!r}] = None; "
        f"sys.argv = [{run!r}, *{list(args)!r}]; "
        f"runpy.run_module({run!r}, run_name='__main__', alter_sys=True)"
    )
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip


@pytest.mark.parametrize(
    ("module", "run", "dist"),
    [
        ("yaml", "train", "pyyaml"),
        ("stable_baselines3", "train", "stable-baselines3"),
        ("torch", "train", "torch"),
        ("stable_baselines3", "train.evaluate", "stable-baselines3"),
    ],
)
def test_a_missing_rl_module_names_the_extra(
    module: str, run: str, dist: str, tmp_path: Path
) -> None:
    args = ["agents/ppo_residual_full_lag.zip"] if run == "train.evaluate" else argv(tmp_path)
    out = _without(module, run, *args)
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr and out.stderr.count("\n") == 1
    assert f"{dist} (module {module!r}) is not installed" in out.stderr
    assert 'pip install -e ".[rl]"' in out.stderr


def test_rl_modules_match_the_rl_extra() -> None:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    extra = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]["rl"]
    dists = {req.split(">")[0].split("=")[0].split("[")[0].strip().lower() for req in extra}
    assert set(RL_MODULES.values()) == dists
    assert missing_extra(ModuleNotFoundError("x", name="numpy")) is None
    err = missing_extra(ModuleNotFoundError("x", name="torch._C"))
    assert err is not None and "torch" in str(err)


def test_a_missing_core_module_is_not_blamed_on_the_extra(tmp_path: Path) -> None:
    """A missing module outside the [rl] extra is a broken install: it propagates."""
    out = _without("numba", "train", *argv(tmp_path))
    assert out.returncode == 1 and "ModuleNotFoundError" in out.stderr
