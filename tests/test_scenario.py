"""The randomisation's draws keep the start clear of the obstacles (the env refuses a start
inside one, d_j (57) < 0), and ranges that cannot are refused when the env is built."""

from __future__ import annotations

import numpy as np
import pytest

from asv_gym.env import ASVFerryEnv
from asv_gym.errors import ConfigError
from asv_gym.scenario import Randomization, benchmark_scenario


def test_ranges_that_always_put_the_start_inside_an_obstacle_are_refused() -> None:
    # an obstacle of 13 m radius at most 10 m beside the path's first point
    rand = Randomization(obstacle_s=(0.0, 0.0), obstacle_offset=(-10.0, 10.0))
    with pytest.raises(ConfigError, match=r"obstacle_s = \(0.0, 0.0\) m.*start inside"):
        rand.check(benchmark_scenario())
    with pytest.raises(ConfigError, match="start inside"):
        ASVFerryEnv(randomization=rand)


def test_a_range_that_sometimes_covers_the_start_draws_only_clear_starts() -> None:
    # obstacles within 0-30 m of the start along the path: a third of the draws cover it
    rand = Randomization(obstacle_s=(0.0, 30.0), obstacle_offset=(-5.0, 5.0), start_position=3.0)
    base = benchmark_scenario()
    rng = np.random.default_rng(7)
    s = [rand.sample(base, rng) for _ in range(200)]
    assert min(float(sc.start_distances().min()) for sc in s) >= 0.0
    # the draws still spread over the range beyond the start (uniform, conditioned)
    theta = [base.path.project(np.array([sc.obstacles[0].x, sc.obstacles[0].y])) for sc in s]
    assert max(theta) > 25.0 and min(theta) < 20.0
    env = ASVFerryEnv(randomization=rand)
    for seed in range(20):
        _, info = env.reset(seed=seed)
        assert info["d_min"] >= 0.0


def test_a_clear_first_draw_uses_the_generator_as_one_draw() -> None:
    """Ranges far from the start: the same scenario as one draw of every range in order."""
    rand = Randomization(beta_c=(-1.0, 1.0), U_c=(0.0, 1.1), obstacle_s=(60.0, 380.0),
                         obstacle_offset=(-10.0, 10.0), start_position=3.0)  # fmt: skip
    base = benchmark_scenario()
    sc = rand.sample(base, np.random.default_rng(3))
    g = np.random.default_rng(3)
    beta, U, s, off = g.uniform(-1, 1), g.uniform(0, 1.1), g.uniform(60, 380), g.uniform(-10, 10)
    assert (sc.beta_c, sc.U_c) == (beta, U)
    p, psi = base.path.point(s), base.path.heading(s)
    assert sc.obstacles[0].x == float(p[0] - off * np.sin(psi))
    assert sc.obstacles[0].y == float(p[1] + off * np.cos(psi))
