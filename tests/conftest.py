"""Shared fixtures: a headless matplotlib, the env factory and seeded RNGs.

Without the ``[rl]`` extra (``pip install -e ".[dev]"``) the test modules of the learning
parts (:data:`RL_TEST_MODULES`) are not collected and the header says so (``test_readme.py``
skips the training commands); everything else runs.
"""

from __future__ import annotations

import importlib.util
import math
import signal
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pytest

import asv_gym
from asv_gym.env import ASVFerryEnv
from asv_gym.obstacles import Circle
from asv_gym.scenario import Scenario
from train.errors import RL_MODULES

matplotlib.use("Agg")  # headless: the suite must not need a display

#: Modules of the ``[rl]`` extra that are not installed.
MISSING_RL = sorted(m for m in RL_MODULES if importlib.util.find_spec(m) is None)
#: Test modules of the learning parts (SB3, torch, the training CLI): they need the extra.
RL_TEST_MODULES = ("test_fuzz_config.py", "test_train.py", "test_train_safety.py")


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    if MISSING_RL and collection_path.name in RL_TEST_MODULES:
        return True
    return None


def pytest_report_header(config: pytest.Config) -> str | None:
    if MISSING_RL:
        return (
            f"[rl] extra not installed ({', '.join(MISSING_RL)} missing): not collecting "
            f"{', '.join(RL_TEST_MODULES)}"
        )
    return None


def _sigint_ignored() -> bool:
    """Whether SIGINT is ignored at the OS level (a library can set that behind Python's back;
    a child process inherits it)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("SigIgn:"):
                    return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))
    except OSError:
        pass
    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


@pytest.fixture(autouse=True)
def _sigint_is_python_s(request: pytest.FixtureRequest) -> None:
    """Every test starts with Python's own SIGINT handler (the SIGINT tests of the training
    CLI need it; a pytest-xdist worker starts with SIGINT ignored); a test that leaves another
    one behind is named in a warning, and the handler is put back, so no test depends on which
    tests ran before it in its process."""
    if _sigint_ignored() or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    if _sigint_ignored() or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        warnings.warn(
            f"{request.node.nodeid} left SIGINT handled by "
            f"{'SIG_IGN' if _sigint_ignored() else signal.getsignal(signal.SIGINT)!r}; "
            "restored Python's default handler",
            stacklevel=1,
        )
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def env() -> ASVFerryEnv:
    """A fresh default environment (benchmark scenario, Set A), reset with seed 0."""
    e = ASVFerryEnv()
    e.reset(seed=0)
    yield e
    e.close()


@pytest.fixture
def obstacle_ahead() -> Callable[[float], Scenario]:
    """A factory: the paper scenario of ``duration`` s with its obstacle 16 m ahead on the
    path (d = 3 m at the start), so that a shield acts within seconds."""

    def make(duration: float) -> Scenario:
        from benchmarks.suite import paper_case

        sc = paper_case(duration).scenario
        p = sc.path.point(16.0)
        return sc.replace(obstacles=(Circle(float(p[0]), float(p[1]), sc.obstacles[0].radius),))

    return make


#: The fields of a per-physics-step record (:class:`safety_filter.step_log.StepLog`) that
#: two paths through one closed loop give bit for bit (not the measured solve time).
EXACT_LOG_FIELDS = ("t", "state", "eta_d", "dist", "cost", "reward")


@pytest.fixture
def same_step_log() -> Callable[[Any, Any], int]:
    """A check: two StepLogs of one closed loop are equal bit for bit in
    :data:`EXACT_LOG_FIELDS`, and of the measured solve time only "a QP was solved in this
    step or not" is the same. Returns the number of rows (row 0: the reset)."""

    def check(a: Any, b: Any) -> int:
        n = int(a.n[0])
        assert n == int(b.n[0])
        for f in EXACT_LOG_FIELDS:
            x, y = getattr(a, f)[:n], getattr(b, f)[:n]
            assert np.array_equal(x, y, equal_nan=True), f"record field {f!r} differs"
        assert np.array_equal(a.qp_time[:n] > 0.0, b.qp_time[:n] > 0.0)
        assert a.qp_time[0] == b.qp_time[0] == 0.0 and math.isnan(a.reward[0])
        return n

    return check


#: EpisodeMetrics fields that are measured times, not results of the closed loop.
TIMING_METRICS = frozenset({"qp_time_median", "qp_time_p99", "wall_time", "steps_per_s"})


@pytest.fixture
def same_metrics() -> Callable[[Any, Any], None]:
    """A check: two EpisodeMetrics of one closed loop are equal in every field but the
    timings (:data:`TIMING_METRICS`), NaN equal to NaN."""
    import dataclasses

    def check(a: Any, b: Any) -> None:
        x, y = dataclasses.asdict(a), dataclasses.asdict(b)
        for k in x:
            if k not in TIMING_METRICS:
                same = x[k] == y[k] or (isinstance(x[k], float) and math.isnan(x[k])
                                        and math.isnan(y[k]))  # fmt: skip
                assert same, f"{k}: {x[k]!r} != {y[k]!r}"

    return check


@pytest.fixture
def tiny_training_weights(tmp_path: Path) -> Callable[[Path, list[str], int], list[np.ndarray]]:
    """A factory: the policy's weights after a tiny PPO run of the hyperparameter file
    ``yml`` with ``overrides`` (KEY=VALUE) and 128 agent steps, seeded ``seed``, one torch
    thread (for the determinism tests of each training configuration)."""

    def run(yml: Path, overrides: list[str], seed: int) -> list[np.ndarray]:
        import torch

        from train.cli import build_model, make_vec
        from train.config import TrainConfig, apply_overrides, load_hyperparams

        hp = apply_overrides(load_hyperparams(yml), overrides)
        hp["n_timesteps"] = 128
        cfg = TrainConfig.from_hyperparams(
            hp, seed=seed, log_dir=str(tmp_path), eval_freq=0, checkpoint_freq=0,
            progress_bar=False,
        )  # fmt: skip
        torch.set_num_threads(1)
        env = make_vec(cfg, cfg.n_envs, cfg.seed)
        model = build_model(cfg, env)
        model.learn(cfg.n_timesteps)
        env.close()
        return [p.detach().numpy().copy() for p in model.policy.parameters()]

    return run


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(params=sorted(asv_gym.PRESETS))
def preset(request: pytest.FixtureRequest) -> asv_gym.VesselParams:
    """Every vessel parameter preset."""
    return asv_gym.PRESETS[request.param]


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the shield's and the env's kernels once, in the process that starts the
    pytest-xdist workers (or the only one), before any test: the workers and the programs the
    tests start then load them from the kernel cache instead of each compiling them at once.
    Nothing is asserted here (the tests check these kernels)."""
    if hasattr(session.config, "workerinput"):
        return  # a worker: the controller has compiled them
    from asv_gym.wrappers import ActionRepeat
    from safety_filter.shield import Shield

    for barrier in ("paper", "full", "full+lag"):
        env = ActionRepeat(Shield(ASVFerryEnv(), barrier=barrier), 2)
        env.reset(seed=0)
        env.step(np.zeros(4))
        env.close()
