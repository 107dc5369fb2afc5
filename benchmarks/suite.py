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

The held-out suite (:data:`HELDOUT`, cases ``"heldout-000"``, ...) is the final test of a
trained agent, and of the controllers it is compared with: :data:`HELDOUT_SIZE` = 32 cases
drawn from a generator seeded by :data:`HELDOUT_SEED`, a seed that no training run, its
evaluation env, or the model selection on the suite above (seeds 0 and 1) uses
(``tests/test_train.py`` checks the configurations and the trainer refuses it,
:class:`train.config.TrainConfig`). Case i draws, in this order: the current as above
(beta_c in [0, 360) deg, U_c in [0, U_c_hat]); the number of obstacles from
:attr:`HeldoutSuite.obstacle_counts` (uniformly; 1 to 3, so several in some); and for each
obstacle k of n its position along the path uniform in the k-th of n equal bins of
:attr:`HeldoutSuite.obstacle_s`, at least :attr:`HeldoutSuite.obstacle_gap` / 2 inside the
bin's edges (centres at least ``obstacle_gap`` apart), and its lateral offset uniform in
:attr:`HeldoutSuite.obstacle_offset` = (-24, 24) m: with r_obs = 13 m an obstacle with
|offset| < 13 m blocks the path and one beyond passes beside it (on and off the path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from asv_gym.obstacles import Circle
from asv_gym.scenario import Randomization, Scenario, benchmark_scenario

__all__ = [
    "CURRENT_SPEED_MAX",
    "EPISODE_DURATION",
    "HELDOUT",
    "HELDOUT_SEED",
    "HELDOUT_SIZE",
    "OBSTACLE_OFFSET",
    "OBSTACLE_S",
    "Case",
    "HeldoutSuite",
    "heldout_cases",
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
#: The generator seed of the held-out suite: used by nothing else (see the module docstring).
HELDOUT_SEED = 914_067_325
#: Cases of the held-out suite.
HELDOUT_SIZE = 32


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

    def obstacle_places(self) -> list[tuple[float, float]]:
        """(theta m along the path, lateral offset m, + starboard) of every obstacle centre."""
        sc = self.scenario
        out = []
        for o in sc.obstacles:
            theta = sc.path.project(np.array([o.x, o.y]))
            p = sc.path.point(theta)
            psi = sc.path.heading(theta)
            offset = -(o.x - p[0]) * math.sin(psi) + (o.y - p[1]) * math.cos(psi)
            out.append((float(theta), float(offset)))
        return out

    def describe(self) -> dict[str, float | str | int]:
        """User-facing parameters: current (m/s, deg in [0, 360)), the first obstacle (m),
        the number of obstacles, how many block the path (|offset| < r), and every
        obstacle's "theta/offset" (m) separated by ";"."""
        sc = self.scenario
        o = sc.obstacles[0]
        places = self.obstacle_places()
        theta, offset = places[0]
        radii = [ob.radius for ob in sc.obstacles]
        on_path = sum(abs(off) < r for (_, off), r in zip(places, radii, strict=True))
        return {
            "case": self.name,
            "U_c_m_s": sc.U_c,
            "beta_c_deg": math.degrees(sc.beta_c) % 360.0,
            "obstacle_s_m": theta,
            "obstacle_offset_m": offset,
            "obstacle_x_m": o.x,
            "obstacle_y_m": o.y,
            "obstacles": len(places),
            "obstacles_on_path": on_path,
            "obstacle_places_m": "; ".join(f"{t:.1f}/{off:+.1f}" for t, off in places),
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


@dataclass(frozen=True)
class HeldoutSuite:
    """The held-out suite's definition (see the module docstring; lengths in m)."""

    seed: int = HELDOUT_SEED
    size: int = HELDOUT_SIZE
    obstacle_counts: tuple[int, ...] = (1, 2, 3)
    obstacle_s: tuple[float, float] = (100.0, 350.0)
    obstacle_offset: tuple[float, float] = (-24.0, 24.0)
    obstacle_gap: float = 60.0

    def cases(self, duration: float = EPISODE_DURATION) -> list[Case]:
        """The ``size`` cases, drawn from one generator seeded by ``seed``."""
        rng = np.random.default_rng(self.seed)
        base = benchmark_scenario(duration=float(duration))
        radius = base.obstacles[0].radius
        lo, hi = self.obstacle_s
        out = []
        for i in range(self.size):
            beta_c = float(rng.uniform(0.0, 2.0 * math.pi))
            U_c = float(rng.uniform(0.0, CURRENT_SPEED_MAX))
            n = int(rng.choice(self.obstacle_counts))
            width = (hi - lo) / n
            margin = min(0.5 * self.obstacle_gap, 0.5 * width)
            obstacles = []
            for k in range(n):
                s = float(rng.uniform(lo + k * width + margin, lo + (k + 1) * width - margin))
                off = float(rng.uniform(*self.obstacle_offset))
                p = base.path.point(s)
                psi = base.path.heading(s)
                x, y = p[0] - off * math.sin(psi), p[1] + off * math.cos(psi)  # + starboard
                obstacles.append(Circle(float(x), float(y), radius))
            sc = base.replace(beta_c=beta_c, U_c=U_c, obstacles=tuple(obstacles))
            out.append(Case(f"heldout-{i:03d}", i, sc))
        return out


#: The held-out suite.
HELDOUT = HeldoutSuite()


def heldout_cases(duration: float = EPISODE_DURATION) -> list[Case]:
    """The cases of :data:`HELDOUT`."""
    return HELDOUT.cases(duration)


def make_cases(n: int, seed: int, duration: float = EPISODE_DURATION) -> list[Case]:
    """The paper case followed by the ``n`` suite cases."""
    return [paper_case(duration), *suite_cases(n, seed, duration)]
