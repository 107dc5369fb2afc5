"""Shared fixtures: a headless matplotlib, the env factory and seeded RNGs."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

import asv_gym
from asv_gym.env import ASVFerryEnv

matplotlib.use("Agg")  # headless: the suite must not need a display


@pytest.fixture
def env() -> ASVFerryEnv:
    """A fresh default environment (benchmark scenario, Set A), reset with seed 0."""
    e = ASVFerryEnv()
    e.reset(seed=0)
    yield e
    e.close()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(params=sorted(asv_gym.PRESETS))
def preset(request: pytest.FixtureRequest) -> asv_gym.VesselParams:
    """Every vessel parameter preset."""
    return asv_gym.PRESETS[request.param]
