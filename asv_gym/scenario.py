"""Scenarios: path, obstacles, current, speed assignment, start state, and randomisation.

:func:`benchmark_scenario` is the paper's obstacle scenario as fixed in ``docs/model.md``: a
straight leg at -60 deg, the current beta_c = -60 deg at U_c = 1 m/s (a following current),
one 13 m obstacle 185 m along the path and 4.8 m to starboard, 420 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from asv_gym.errors import ConfigError
from asv_gym.obstacles import Circle, distances, obstacle_array
from asv_gym.path import Path, SpeedProfile
from asv_gym.validate import real_array, real_number, real_vector

__all__ = ["Randomization", "Scenario", "StartState", "benchmark_scenario"]


def _check_finite_vec(name: str, v: object, n: int) -> np.ndarray:
    return real_vector(name, v, n)


def _check_range(name: str, rng: object) -> tuple[float, float]:
    """A finite (low, high) of real numbers with low <= high, else ConfigError naming it."""
    if isinstance(rng, str) or not isinstance(rng, tuple | list | np.ndarray) or len(rng) != 2:
        raise ConfigError(f"randomization {name} must be a finite (low, high), got {rng!r}")
    lo, hi = (real_number(f"randomization {name}", x) for x in rng)
    if lo > hi:
        raise ConfigError(f"randomization {name} must be a finite (low, high), got {rng!r}")
    return lo, hi


@dataclass(frozen=True)
class StartState:
    """Initial plant and thruster state. ``eta=None`` starts on the first waypoint on the path
    heading. eta = (x_N m, y_E m, psi rad), nu = (u m/s, v m/s, r rad/s), mu (N), alpha (rad)."""

    eta: tuple[float, float, float] | None = None
    nu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mu: tuple[float, float] = (0.0, 0.0)
    alpha: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.eta is not None:
            _check_finite_vec("start eta", self.eta, 3)
        _check_finite_vec("start nu", self.nu, 3)
        _check_finite_vec("start mu", self.mu, 2)
        _check_finite_vec("start alpha", self.alpha, 2)


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario. Angles in rad, lengths in m, speeds in m/s, times in s."""

    waypoints: np.ndarray
    obstacles: tuple[Circle, ...] = ()
    U_c: float = 1.0  # m/s, current speed
    beta_c: float = math.radians(-60.0)  # rad, direction the current flows towards (NED)
    speed: SpeedProfile = field(default_factory=SpeedProfile)
    duration: float = 420.0  # s
    start: StartState = field(default_factory=StartState)
    max_cross_track: float = 100.0  # m, leaving the operating area ends the episode
    path: Path = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        for o in self.obstacles:
            if not isinstance(o, Circle):
                raise ConfigError(f"obstacles must be Circle instances, got {o!r}")
        for name in ("U_c", "beta_c", "duration", "max_cross_track"):
            object.__setattr__(self, name, real_number(name, getattr(self, name)))
        if not isinstance(self.speed, SpeedProfile):
            raise ConfigError(f"speed must be a SpeedProfile, got {self.speed!r}")
        if not isinstance(self.start, StartState):
            raise ConfigError(f"start must be a StartState, got {self.start!r}")
        wp = real_array(self.waypoints)
        if wp is None:
            raise ConfigError(
                f"waypoints must be a (K, 2) array of real numbers (m), got {self.waypoints!r}"
            )
        if self.U_c < 0.0:
            raise ConfigError(f"current speed U_c must be >= 0 m/s, got {self.U_c}")
        if self.duration <= 0.0:
            raise ConfigError(f"duration must be positive, got {self.duration} s")
        if self.max_cross_track <= 0.0:
            raise ConfigError(f"max_cross_track must be positive, got {self.max_cross_track} m")
        path = Path(wp)
        object.__setattr__(self, "waypoints", path.waypoints)
        object.__setattr__(self, "path", path)

    @property
    def V_c(self) -> np.ndarray:
        """Current velocity in NED, (2,) (m/s), Assumption 1."""
        return np.array([self.U_c * math.cos(self.beta_c), self.U_c * math.sin(self.beta_c)])

    def initial_eta(self) -> np.ndarray:
        if self.start.eta is not None:
            return np.array(self.start.eta, dtype=float)
        p0 = self.path.point(0.0)
        return np.array([p0[0], p0[1], self.path.heading(0.0)])

    def replace(self, **changes: object) -> Scenario:
        """A validated copy with some fields changed."""
        return replace(self, **changes)

    def start_distances(self) -> np.ndarray:
        """d_j (57) of the start position to every obstacle (m; empty without obstacles).

        The start is clear when every d_j >= 0 (the env refuses another start)."""
        if not self.obstacles:
            return np.empty(0)
        p = np.ascontiguousarray(self.initial_eta()[0:2])
        return distances(obstacle_array(self.obstacles), p)


#: Draws of the obstacles and the start before :meth:`Randomization.sample` gives up.
MAX_DRAWS = 1000


@dataclass(frozen=True)
class Randomization:
    """Ranges that ``reset`` draws from ``env.np_random`` (uniformly). ``None`` keeps the
    scenario's value. Angles in rad, lengths in m, speeds in m/s.

    - beta_c: (low, high) current direction; U_c: (low, high) current speed.
    - obstacle_s: (low, high) position along the path of every obstacle (theta, m), inside
      [0, path length] (checked against each scenario drawn around; never clamped);
      obstacle_offset: (low, high) lateral offset, positive to starboard.
    - start_position: max |offset| of the start position in North and East (m);
      start_heading: max |offset| of the start heading (rad).

    The obstacles and the start are drawn together until the start is clear of every
    obstacle (:meth:`Scenario.start_distances` >= 0): uniform draws conditioned on a clear
    start, by rejection. A draw that is clear at once (every draw of ranges that keep the
    obstacles away from the start) uses the generator exactly as one draw does; after
    :data:`MAX_DRAWS` draws with the start inside an obstacle, ConfigError names the ranges.
    """

    beta_c: tuple[float, float] | None = None
    U_c: tuple[float, float] | None = None
    obstacle_s: tuple[float, float] | None = None
    obstacle_offset: tuple[float, float] | None = None
    start_position: float = 0.0
    start_heading: float = 0.0

    def __post_init__(self) -> None:
        for name in ("beta_c", "U_c", "obstacle_s", "obstacle_offset"):
            rng = getattr(self, name)
            if rng is not None:
                object.__setattr__(self, name, _check_range(name, rng))
        if self.U_c is not None and self.U_c[0] < 0.0:
            raise ConfigError(f"randomization U_c must be >= 0 m/s, got {self.U_c}")
        if self.obstacle_s is not None and self.obstacle_s[0] < 0.0:
            raise ConfigError(
                f"randomization obstacle_s must lie on the path, theta >= 0 m, got "
                f"{self.obstacle_s}"
            )
        for name in ("start_position", "start_heading"):
            v = real_number(f"randomization {name}", getattr(self, name))
            if v < 0.0:
                raise ConfigError(f"randomization {name} must be finite and >= 0, got {v!r}")
            object.__setattr__(self, name, v)

    def check(self, base: Scenario) -> None:
        """ConfigError when the ranges do not fit ``base``: obstacle_s beyond its path, or no
        clear start in :data:`MAX_DRAWS` draws (a fixed generator, so the answer is the same
        on every call; :meth:`sample` then cannot give a scenario either)."""
        self._check_path(base)
        self.sample(base, np.random.default_rng(0))

    def _check_path(self, base: Scenario) -> None:
        """ConfigError when obstacle_s reaches beyond the path of ``base``."""
        if self.obstacle_s is not None and base.obstacles:
            L = base.path.length
            if self.obstacle_s[1] > L:
                raise ConfigError(
                    f"randomization obstacle_s = {self.obstacle_s} m reaches beyond the path, "
                    f"whose length is {L:.6g} m; expected a range inside [0, {L:.6g}]"
                )

    def sample(self, base: Scenario, rng: np.random.Generator) -> Scenario:
        """A scenario drawn around ``base`` with ``rng`` (the env's ``np_random``), its start
        clear of every obstacle (see the class docstring)."""
        self._check_path(base)
        changes: dict[str, object] = {}
        if self.beta_c is not None:
            changes["beta_c"] = float(rng.uniform(*self.beta_c))
        if self.U_c is not None:
            changes["U_c"] = float(rng.uniform(*self.U_c))
        for _ in range(MAX_DRAWS):
            drawn = self._placement(base, rng)
            scenario = base.replace(**changes, **drawn) if changes or drawn else base
            d = scenario.start_distances()
            if not drawn or d.size == 0 or float(d.min()) >= 0.0:
                return scenario
        raise ConfigError(
            f"randomization obstacle_s = {self.obstacle_s} m, obstacle_offset = "
            f"{self.obstacle_offset} m and start_position = {self.start_position} m put the "
            f"start inside an obstacle in all {MAX_DRAWS} draws; expected "
            "ranges that keep the obstacles away from the start"
        )

    def _placement(self, base: Scenario, rng: np.random.Generator) -> dict[str, object]:
        """One draw of the obstacles' places and the start (the scenario fields changed)."""
        changes: dict[str, object] = {}
        if base.obstacles and (self.obstacle_s is not None or self.obstacle_offset is not None):
            obs = []
            for o in base.obstacles:
                theta0 = base.path.project(np.array([o.x, o.y]))
                s = float(rng.uniform(*self.obstacle_s)) if self.obstacle_s else theta0
                off = float(rng.uniform(*self.obstacle_offset)) if self.obstacle_offset else 0.0
                p = base.path.point(s)
                psi = base.path.heading(s)
                n = np.array([-math.sin(psi), math.cos(psi)])  # starboard normal
                obs.append(Circle(float(p[0] + off * n[0]), float(p[1] + off * n[1]), o.radius))
            changes["obstacles"] = tuple(obs)
        if self.start_position > 0.0 or self.start_heading > 0.0:
            eta0 = base.initial_eta()
            dp = rng.uniform(-self.start_position, self.start_position, size=2)
            dpsi = rng.uniform(-self.start_heading, self.start_heading)
            eta = (float(eta0[0] + dp[0]), float(eta0[1] + dp[1]), float(eta0[2] + dpsi))
            changes["start"] = replace(base.start, eta=eta)
        return changes


#: Waypoints of the benchmark scenario (x_N, y_E) in m: a straight leg heading -60 deg.
BENCHMARK_WAYPOINTS = np.array([[0.0, 0.0], [112.5, -194.86], [225.0, -389.71]])


def benchmark_scenario(**changes: object) -> Scenario:
    """The paper's obstacle scenario as fixed in ``docs/model.md`` (optionally with changes)."""
    base = Scenario(
        waypoints=BENCHMARK_WAYPOINTS,
        obstacles=(Circle(96.657, -157.815, 13.0),),
        U_c=1.0,
        beta_c=math.radians(-60.0),
        speed=SpeedProfile(U_r=1.0, zeta=1.0, omega_n=0.3),
        duration=420.0,
    )
    return base.replace(**changes) if changes else base
