"""The benchmark's scenarios: the fixed paper scenario and a seeded suite of randomised ones.

Every case is :func:`asv_gym.scenario.benchmark_scenario` (the straight leg at -60 deg with
one 13 m obstacle) with some fields changed:

- the paper case (``"paper"``) changes only the duration (see :data:`EPISODE_DURATION`);
- suite case i (``"suite-000"``, ...) draws, with :class:`asv_gym.scenario.Randomization`
  and one ``numpy`` generator seeded by ``seed``, the current direction beta_c uniform in
  [0, 360) deg, the current speed U_c uniform in [0, U_c_hat] with U_c_hat = 1.1 m/s (the
  bound the robust terms assume), the obstacle's position along the path uniform in
  :data:`OBSTACLE_S` and its lateral offset uniform in :data:`OBSTACLE_OFFSET` (positive to
  starboard; |offset| < r_obs = 13 m, so the obstacle always blocks the path).

The cases depend on ``seed`` and ``n`` only, never on the number of workers, and case i is
the same for every n > i.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from asv_gym.scenario import Randomization, Scenario, benchmark_scenario

__all__ = [
    "CURRENT_SPEED_MAX",
    "EPISODE_DURATION",
    "OBSTACLE_OFFSET",
    "OBSTACLE_S",
    "Case",
    "make_cases",
    "paper_case",
    "suite_cases",
    "suite_randomization",
]

#: Episode length (s). The paper scenario lasts 420 s, but its reference reaches the end of
#: the 450 m path only at about 457 s (where the env ends the episode, "end_of_path"); 480 s
#: lets every controller finish. The first 420 s are exactly the paper scenario's.
EPISODE_DURATION = 480.0
#: U_c_hat (m/s): the largest current speed of the suite, the bound of the robust terms.
CURRENT_SPEED_MAX = 1.1
#: Obstacle centre position along the path, theta (m); the paper scenario's is 185 m.
OBSTACLE_S = (120.0, 320.0)
#: Obstacle centre lateral offset from the path (m), positive to starboard; paper: +4.8 m.
OBSTACLE_OFFSET = (-8.0, 8.0)


@dataclass(frozen=True)
class Case:
    """One benchmark scenario: ``name`` ("paper" or "suite-NNN"), ``index`` (-1 for the
    paper case, else the suite position) and the :class:`Scenario` itself."""

    name: str
    index: int
    scenario: Scenario

    @property
    def is_paper(self) -> bool:
        return self.index < 0

    def describe(self) -> dict[str, float | str]:
        """User-facing parameters: current (m/s, deg in [0, 360)) and obstacle (m)."""
        sc = self.scenario
        o = sc.obstacles[0]
        theta = sc.path.project(np.array([o.x, o.y]))
        p = sc.path.point(theta)
        psi = sc.path.heading(theta)
        offset = -(o.x - p[0]) * math.sin(psi) + (o.y - p[1]) * math.cos(psi)
        return {
            "case": self.name,
            "U_c_m_s": sc.U_c,
            "beta_c_deg": math.degrees(sc.beta_c) % 360.0,
            "obstacle_s_m": float(theta),
            "obstacle_offset_m": float(offset),
            "obstacle_x_m": o.x,
            "obstacle_y_m": o.y,
            "duration_s": sc.duration,
        }


def suite_randomization() -> Randomization:
    """The ranges of the randomised suite (see the module docstring)."""
    return Randomization(
        beta_c=(0.0, 2.0 * math.pi),
        U_c=(0.0, CURRENT_SPEED_MAX),
        obstacle_s=OBSTACLE_S,
        obstacle_offset=OBSTACLE_OFFSET,
    )


def paper_case(duration: float = EPISODE_DURATION) -> Case:
    """The fixed paper scenario, run for ``duration`` seconds."""
    return Case("paper", -1, benchmark_scenario(duration=float(duration)))


def suite_cases(n: int, seed: int, duration: float = EPISODE_DURATION) -> list[Case]:
    """``n`` randomised cases drawn from one generator seeded by ``seed``."""
    rng = np.random.default_rng(seed)
    base = benchmark_scenario(duration=float(duration))
    rand = suite_randomization()
    return [Case(f"suite-{i:03d}", i, rand.sample(base, rng)) for i in range(n)]


def make_cases(n: int, seed: int, duration: float = EPISODE_DURATION) -> list[Case]:
    """The paper case followed by the ``n`` suite cases."""
    return [paper_case(duration), *suite_cases(n, seed, duration)]
