"""Shared fixtures: a headless matplotlib, the env factory and seeded RNGs.

Without the ``[rl]`` extra (``pip install -e ".[dev]"``) the test modules of the learning
parts (:data:`RL_TEST_MODULES`) are not collected and the header says so (``test_readme.py``
skips the training commands); everything else runs.
"""

from __future__ import annotations

import importlib.util
import signal
import warnings
from collections.abc import Callable
from pathlib import Path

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
