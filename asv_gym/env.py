"""``ASVFerry-v0``: the milliAmpere ferry in an ocean current as a Gymnasium environment.

One :meth:`ASVFerryEnv.step` is one physics sample of ``dt``: thrusters, RK4 of eq. (13) and
the reference (37)-(38) (:func:`asv_gym.state.step_plant`), then the observation, reward and
termination in one compiled kernel (:func:`advance`) on the records of :mod:`asv_gym.core`
(``env.core``). Decide at a slower rate with
:class:`asv_gym.wrappers.ActionRepeat`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from asv_gym.actions import action_to_command, check_action
from asv_gym.core import (
    AUX_SIZE,
    COLLIDED,
    CROSS,
    D_MIN,
    HULL_MIN,
    REWARD,
    THETA_P,
    EnvBuffers,
    EnvConfig,
    EnvCore,
    Plant,
    Reference,
    new_core,
)
from asv_gym.errors import ActionError, ConfigError, EpisodeOverError
from asv_gym.hull import Footprint, hull_clearance
from asv_gym.model import tau_thrusters, wrap_angle
from asv_gym.observation import obs_size, observation_space, observe, track_projection
from asv_gym.obstacles import Circle, obstacle_array
from asv_gym.params import MU_MAX, MU_MIN, ThrusterParams, VesselParams, vessel_preset
from asv_gym.path import path_point, reference
from asv_gym.reward import RewardWeights, reward
from asv_gym.scenario import Randomization, Scenario, StartState, benchmark_scenario
from asv_gym.state import (
    ALPHA,
    ALPHA1,
    ALPHA2,
    ETA,
    MU,
    MU1,
    MU2,
    NU,
    POS,
    PSI,
    REF,
    STATE_SIZE,
    SURGE,
    SWAY,
    THETA,
    X_N,
    Y_E,
    PlantState,
    step_plant,
)
from asv_gym.validate import real_array, real_number

__all__ = ["COLLISION_MODES", "RESET_OPTIONS", "TERMINATION_REASONS", "ASVFerryEnv"]

logger = logging.getLogger(__name__)

#: ``info["termination_code"]`` -> ``info["termination"]``.
TERMINATION_REASONS: dict[int, str | None] = {
    0: None,
    1: "collision",
    2: "left_operating_area",
    3: "end_of_path",
    4: "non_finite_state",
    5: "time_limit",
}

#: Values of the ``collision`` argument: the hull footprint (:mod:`asv_gym.hull`) or the
#: reference point of eq. (57) touches an obstacle.
COLLISION_MODES = ("hull", "point")

#: Keys accepted in ``reset(options=...)``.
RESET_OPTIONS = frozenset(
    {"scenario", "U_c", "beta_c", "beta_c_deg", "obstacles", "waypoints", "start"}
)

#: The most physics steps an episode may have (duration / dt), far beyond any real use.
_MAX_STEPS = 1e15


@njit(cache=True)
def evaluate(core: EnvCore) -> int:
    """Observation, distances (57), hull clearance, reward and termination code of the state
    (in place).

    Returns 4 (and writes nothing) when the state is not finite.
    """
    plant, ref, cfg, buf = core.plant, core.ref, core.cfg, core.buf
    s, eta_d, aux, dist = buf.s, buf.eta_d, buf.aux, buf.dist
    breaks, coef, obstacles, thr = ref.breaks, ref.coef, cfg.obstacles, plant.thr
    for i in range(s.shape[0]):
        if not math.isfinite(s[i]):
            return 4
    p = s[POS]
    th = track_projection(breaks, coef, p, aux[THETA_P], 3)
    aux[THETA_P] = th
    q = path_point(breaks, coef, th)
    cross = math.hypot(q.x - p[0], q.y - p[1])
    aux[CROSS] = cross
    c, sn = math.cos(s[PSI]), math.sin(s[PSI])
    xdot = c * s[SURGE] - sn * s[SWAY]
    ydot = sn * s[SURGE] + c * s[SWAY]
    sp = math.hypot(q.x1, q.y1)
    v_t = (xdot * q.x1 + ydot * q.y1) / sp
    d_min = math.inf
    for j in range(obstacles.shape[0]):
        dj = math.hypot(obstacles[j, 0] - p[0], obstacles[j, 1] - p[1]) - obstacles[j, 2]  # (57)
        dist[j] = dj
        d_min = min(d_min, dj)
    aux[D_MIN] = d_min
    hull = hull_clearance(obstacles, s, cfg.footprint)
    aux[HULL_MIN] = hull
    collision = hull < 0.0 if cfg.collision_hull else d_min < 0.0
    aux[COLLIDED] = 1.0 if collision else 0.0
    observe(s, eta_d, obstacles, dist, thr, cfg.path_length, buf.obs)
    e_p = math.hypot(s[X_N] - eta_d[0, 0], s[Y_E] - eta_d[0, 1])
    e_psi = wrap_angle(s[PSI] - eta_d[0, 2])
    aux[REWARD] = reward(cfg.weights, (e_p, e_psi), v_t, cfg.U_r, (s[MU1], s[MU2]),
                         (thr[MU_MIN], thr[MU_MAX]), collision)  # fmt: skip
    if collision and cfg.terminate_on_collision:
        return 1
    if cross > cfg.max_cross_track:
        return 2
    if s[THETA] >= breaks[-1]:
        return 3
    return 0


@njit(cache=True)
def advance(core: EnvCore, a: np.ndarray) -> int:
    """One env step: check and clip the action, one physics step, then :func:`evaluate`.

    Returns -1 (nothing changed) for a non-finite action, else the termination code.
    """
    ac = np.empty(4)
    for i in range(4):
        x = float(a[i])
        if not math.isfinite(x):
            return -1
        ac[i] = min(max(x, -1.0), 1.0)
    plant, buf = core.plant, core.buf
    mu_c, alpha_c = action_to_command(ac, plant.thr)
    cmd = np.empty(4)
    cmd[0], cmd[1], cmd[2], cmd[3] = mu_c[0], mu_c[1], alpha_c[0], alpha_c[1]
    step_plant(plant, core.ref, core.cfg.V_c, core.cfg.dt, buf.s, cmd, buf.eta_d, buf.tau)
    return evaluate(core)


def _as_float(name: str, value: object) -> float:
    """A finite real number (not a string, bool or complex), else ConfigError naming it."""
    return real_number(name, value)


def _parse_waypoints(value: object) -> np.ndarray:
    """Waypoints (K, 2) of real numbers (x_N m, y_E m), else ConfigError naming the value."""
    wp = real_array(value)
    if wp is None or wp.ndim != 2 or wp.shape[1] != 2:
        raise ConfigError(
            f"reset option 'waypoints' must be a (K, 2) array of real numbers (m), got {value!r}"
        )
    return wp


def _check_clear_start(scenario: Scenario) -> None:
    """ConfigError when the start position lies inside an obstacle (some d_j < 0, eq. (57))."""
    d = scenario.start_distances()
    if d.size and float(d.min()) < 0.0:
        p = scenario.initial_eta()[0:2]
        j = int(np.argmin(d))
        o = scenario.obstacles[j]
        raise ConfigError(
            f"the start position ({p[0]:.6g}, {p[1]:.6g}) m lies inside obstacle {j} "
            f"{o!r}: d = {float(d[j]):.6g} m < 0; move the obstacle or the start"
        )


def _parse_obstacles(value: object) -> tuple[Circle, ...]:
    """Obstacles from Circle instances or (x_N, y_E, r) rows (m)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, Sequence) or isinstance(value, str | bytes):
        raise ConfigError(f"obstacles must be a sequence of Circle or (x, y, r), got {value!r}")
    out = []
    for o in value:
        if isinstance(o, Circle):
            out.append(o)
        elif isinstance(o, Sequence) and not isinstance(o, str | bytes) and len(o) == 3:
            out.append(Circle(*(_as_float("obstacle entry", v) for v in o)))
        else:
            raise ConfigError(f"obstacle must be a Circle or (x, y, r), got {o!r}")
    return tuple(out)


def _parse_start(value: object) -> StartState:
    if isinstance(value, StartState):
        return value
    if isinstance(value, Mapping):
        unknown = set(value) - {"eta", "nu", "mu", "alpha"}
        if unknown:
            raise ConfigError(
                f"unknown start state key(s) {sorted(map(repr, unknown))}; "
                "expected some of ['alpha', 'eta', 'mu', 'nu']"
            )
        return StartState(**value)
    raise ConfigError(f"start must be a StartState or a mapping, got {value!r}")


class ASVFerryEnv(gym.Env):
    """The milliAmpere double-ended ferry (5 m, two azimuth thrusters) in an ocean current.

    ## Description

    A 3-DOF model of milliAmpere (eq. (13)-(14) of the paper, parameters in ``docs/model.md``)
    in a constant, irrotational current V_c = U_c (cos beta_c, sin beta_c) (Assumption 1).
    Two azimuth thrusters at l_x = +-1.8 m produce tau = B(alpha) mu, eq. (15)-(16), with
    force and azimuth rate limits, force limits and a deadband (Table I). The task is the
    manoeuvring problem of Section IV-A: follow a cubic-spline path whose reference point
    moves at the speed u_d of the filter (38), and stay clear of circular obstacles
    (d_j >= 0, eq. (57)). The current is unknown to the agent: it is not observed.

    The default scenario is :func:`asv_gym.scenario.benchmark_scenario`: a straight leg
    heading -60 deg through (0, 0), (112.5, -194.86), (225, -389.71) m (North, East); the
    current beta_c = -60 deg (following) at U_c = 1 m/s; one obstacle of radius 13 m centred
    185 m along the path and 4.8 m to starboard, (96.657, -157.815) m; U_r = 1 m/s filtered
    with zeta = 1, omega_n = 0.3 rad/s; 420 s. The ferry starts at rest on the first waypoint
    on the path heading.

    One step is one physics sample of ``dt`` (default 0.01 s, the paper's T).

    ## Action Space

    ``Box(-1, 1, (4,), float32)``: normalised thruster commands (:mod:`asv_gym.actions`).

    | Index | Command | Mapping | Unit |
    |---|---|---|---|
    | 0, 1 | force mu_1, mu_2 (fore, aft) | a mu_max (a >= 0), -a mu_min (a < 0) | N |
    | 2, 3 | azimuth alpha_1, alpha_2 | pi a | rad |

    The actual forces and angles follow the commands under the rate limits (160 N/s,
    30 deg/s) and force limits [-293, 500] N. Finite actions outside [-1, 1] are clipped;
    NaN, inf or a shape other than (4,) raise :class:`~asv_gym.errors.ActionError`.

    ## Observation Space

    ``Box(-1, 1, (18 + 5 K,), float32)`` with K = ``n_obstacles_obs`` (default 2, size 28);
    every feature is scaled and clipped to [-1, 1] (:mod:`asv_gym.observation`):

    | Index | Observation | Scale |
    |---|---|---|
    | 0-1 | position error R(psi)^T (p - p_d), body frame | 50 m |
    | 2-3 | sin, cos of the heading error psi - psi_d | 1 |
    | 4-6 | u, v (m/s), r (rad/s) | 4 m/s, 4 m/s, 0.5 rad/s |
    | 7-8 | desired velocity R(psi)^T (x_d_dot, y_d_dot) (m/s), eq. (39) | 4 m/s |
    | 9 | desired yaw rate psi_d_dot (rad/s), eq. (39) | 0.5 rad/s |
    | 10-11 | actual forces mu_i / mu_max | 1 |
    | 12-15 | sin, cos of alpha_1, alpha_2 | 1 |
    | 16 | speed reference u_d (m/s), eq. (38) | 4 m/s |
    | 17 | reference progress theta / L | 1 |
    | 18+5j, 19+5j | obstacle j centre relative to the ferry, body frame (m) | 100 m |
    | 20+5j | distance d_j (m), eq. (57) | 100 m |
    | 21+5j | d_dot_j (m/s) | 4 m/s |
    | 22+5j | 1 if slot j holds an obstacle, 0 for padding | 1 |

    Obstacle slots are the K nearest (by d), nearest first; padding is (0, 0, 1, 0, 0).

    ## Rewards

    :mod:`asv_gym.reward`, weights :class:`~asv_gym.reward.RewardWeights`::

        r = w_p exp(-(|p - p_d| / l_p)^2) + w_psi exp(-(e_psi / l_psi)^2)
            + w_prog clip(v_t / U_r, -1, 1) - w_u mean_i (mu_i / mu_lim_i)^2 - w_col [collision]

    with v_t the ground speed along the path tangent at the nearest path point. Defaults
    (1, 0.5, 0.5, 0.1, 0; l_p = 5 m, l_psi = 0.5 rad) bound r to [-0.6, 2.0]; in general
    [-(w_prog + w_u + w_col), w_p + w_psi + w_prog]. ``info["cost"]`` is 1.0 in a step with
    a collision, else 0.0 (safety-gymnasium convention).

    ## Collisions

    ``collision="hull"`` (default): a collision is some obstacle overlapping the hull's
    footprint, the ``length`` x ``beam`` rectangle of the vessel centred on the reference
    point (:mod:`asv_gym.hull`), i.e. ``info["hull_clearance"] < 0``. ``collision="point"``:
    the paper's rule, some d_j < 0 of eq. (57) for the reference point
    (``info["d_min"] < 0``); the benchmark and the paper reproduction count collisions this
    way. Both quantities are in ``info`` either way: ``"distances"`` (d_j, m) and ``"d_min"``
    (their minimum, m) of the reference point, ``"hull_clearance"`` (m, the least distance
    from the footprint to an obstacle's circle, negative when they overlap; inf without
    obstacles). ``"collision"`` and ``"cost"`` follow the chosen rule; the observation holds
    the point distances.

    ## Starting State

    ``scenario.start``: by default on the first waypoint on the path heading, nu = 0,
    mu = 0, alpha = 0; the reference starts at theta = 0, u_d = 0, u_d_dot = 0. A
    :class:`~asv_gym.scenario.Randomization` draws the current, the obstacle placement and a
    start offset from ``env.np_random`` in every reset.

    ## Episode End

    ``info["termination_code"]`` / ``info["termination"]``:

    | Code | Reason | Kind |
    |---|---|---|
    | 0 | None | running |
    | 1 | ``"collision"`` (see Collisions; only with ``terminate_on_collision``) | terminated |
    | 2 | ``"left_operating_area"``: distance to path > ``max_cross_track`` | terminated |
    | 3 | ``"end_of_path"``: the reference theta reached the path length | terminated |
    | 4 | ``"non_finite_state"``: the plant state became NaN/inf | terminated |
    | 5 | ``"time_limit"``: t >= ``scenario.duration`` | truncated |

    The env truncates itself at t >= ``scenario.duration`` (so any ``dt`` and any duration
    work; ``ASVFerry-v0`` is registered without a ``TimeLimit``: the default episode is
    42 000 steps, 420 s at 0.01 s). After a non-finite state the last finite observation is
    returned with reward 0. A ``step`` after the episode ended (terminated or truncated)
    raises :class:`~asv_gym.errors.EpisodeOverError` (Gymnasium leaves it undefined); call
    ``reset`` first.

    ## Arguments

    - ``scenario``: :class:`~asv_gym.scenario.Scenario` (default: the benchmark scenario).
    - ``vessel``: preset name ``"A"`` (default), ``"A-cubic"``, ``"B"``, or a
      :class:`~asv_gym.params.VesselParams`.
    - ``thrusters``: :class:`~asv_gym.params.ThrusterParams` (default: Table I, 10 N deadband).
    - ``dt``: sample time (s), > 0, default 0.01.
    - ``randomization``: :class:`~asv_gym.scenario.Randomization` or None.
    - ``terminate_on_collision``: end the episode at a collision (default False).
    - ``collision``: ``"hull"`` (default) or ``"point"``, the collision rule (see Collisions).
    - ``n_obstacles_obs``: obstacle slots K in the observation (default 2).
    - ``reward_weights``: :class:`~asv_gym.reward.RewardWeights`.
    - ``current_speed`` (m/s), ``current_direction_deg`` (deg): override the scenario's current.
    - ``render_mode``: None, ``"rgb_array"`` or ``"human"`` (matplotlib, :mod:`asv_gym.render`;
      ``"human"`` draws every 1 / render_fps s of simulated time, off-screen without a
      display).
    - ``duration`` (s): override the scenario's duration (the episode's length).

    ``reset(seed, options)`` accepts the options ``"scenario"`` (a Scenario), ``"waypoints"``
    ((K, 2) m), ``"obstacles"`` (Circles or (x, y, r) rows, m), ``"start"`` (StartState or a
    mapping), ``"U_c"`` (m/s), ``"beta_c"`` (rad) or ``"beta_c_deg"`` (deg), applied for that
    episode on top of the randomisation; unknown keys raise ConfigError. Numbers must be
    real (a string such as ``"1.0"`` or a bool raises ConfigError), and a start position
    inside an obstacle (some d_j < 0 at reset) raises ConfigError.

    ## Typed state for controllers and filters (on ``env.unwrapped``)

    ``s`` (13,) state vector (layout in :mod:`asv_gym.state`; read-only by convention),
    ``eta_d`` (3, 3) rows eta_d, eta_d_dot, eta_d_ddot, ``tau`` (3,) last force (N, N, N m),
    ``t`` (s), ``dt`` (s), ``step_count``, ``vessel``, ``thruster_params``, ``scenario``,
    ``obstacles`` ((n, 3) x, y, r in m), ``footprint`` (:class:`~asv_gym.hull.Footprint`),
    ``collision``, :meth:`plant_state`, ``episode_over``.

    ``core`` (:class:`asv_gym.core.EnvCore`) holds the records the compiled step reads, over
    the same arrays: one step is :func:`advance` on it; a caller that runs steps in its own
    compiled loop (:mod:`safety_filter.repeat`) accounts them with :meth:`count_steps` and
    takes the last step's return value from :meth:`step_result`; ``episode_steps`` is the
    episode's own step limit.

    ## Version History

    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: Scenario | None = None,
        vessel: str | VesselParams = "A",
        thrusters: ThrusterParams | None = None,
        dt: float = 0.01,
        randomization: Randomization | None = None,
        terminate_on_collision: bool = False,
        n_obstacles_obs: int = 2,
        reward_weights: RewardWeights | None = None,
        current_speed: float | None = None,
        current_direction_deg: float | None = None,
        render_mode: str | None = None,
        duration: float | None = None,
        collision: str = "hull",
    ) -> None:
        if scenario is None:
            scenario = benchmark_scenario()
        elif not isinstance(scenario, Scenario):
            raise ConfigError(f"scenario must be a Scenario or None, got {scenario!r}")
        changes: dict[str, float] = {}
        if current_speed is not None:
            changes["U_c"] = _as_float("current_speed", current_speed)
        if current_direction_deg is not None:
            deg = _as_float("current_direction_deg", current_direction_deg)
            changes["beta_c"] = math.radians(deg)
        if duration is not None:
            changes["duration"] = _as_float("duration", duration)
        self.base_scenario: Scenario = scenario.replace(**changes) if changes else scenario

        if isinstance(vessel, str):
            vessel = vessel_preset(vessel)
        elif not isinstance(vessel, VesselParams):
            raise ConfigError(f"vessel must be a preset name or VesselParams, got {vessel!r}")
        if thrusters is None:
            thrusters = ThrusterParams()
        elif not isinstance(thrusters, ThrusterParams):
            raise ConfigError(f"thrusters must be ThrusterParams or None, got {thrusters!r}")
        dt = _as_float("dt", dt)
        if dt <= 0.0:
            raise ConfigError(f"dt must be positive, got {dt} s")
        if randomization is not None:
            if not isinstance(randomization, Randomization):
                raise ConfigError(
                    f"randomization must be Randomization or None, got {randomization!r}"
                )
            randomization.check(self.base_scenario)
        if not isinstance(terminate_on_collision, (bool, np.bool_)):
            raise ConfigError(
                f"terminate_on_collision must be a bool, got {terminate_on_collision!r}"
            )
        if not isinstance(collision, str) or collision not in COLLISION_MODES:
            raise ConfigError(f"collision must be 'hull' or 'point', got {collision!r}")
        if (
            isinstance(n_obstacles_obs, (bool, np.bool_))
            or not isinstance(n_obstacles_obs, (int, np.integer))
            or n_obstacles_obs < 0
        ):
            raise ConfigError(f"n_obstacles_obs must be an int >= 0, got {n_obstacles_obs!r}")
        if reward_weights is None:
            reward_weights = RewardWeights()
        elif not isinstance(reward_weights, RewardWeights):
            raise ConfigError(f"reward_weights must be RewardWeights, got {reward_weights!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}"
            )

        self.vessel: VesselParams = vessel
        self.thruster_params: ThrusterParams = thrusters
        self.dt: float = dt
        self.randomization = randomization
        self.terminate_on_collision = bool(terminate_on_collision)
        self.collision: str = collision
        self.footprint: Footprint = Footprint.of(vessel)
        self.n_obstacles_obs = int(n_obstacles_obs)
        self.reward_weights = reward_weights
        self.render_mode = render_mode

        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.observation_space = observation_space(self.n_obstacles_obs)

        M, M_inv, D_l, d = vessel.arrays()
        self._M, self._M_inv, self._D_l, self._d = (
            np.ascontiguousarray(x, dtype=np.float64) for x in (M, M_inv, D_l, d)
        )
        self._thr = np.ascontiguousarray(thrusters.array(), dtype=np.float64)
        self._w = reward_weights.terms()
        self._plant = Plant(self._M, self._M_inv, self._D_l, self._d, self._thr)
        self._obs = np.zeros(obs_size(self.n_obstacles_obs), dtype=np.float32)
        self._aux = np.zeros(AUX_SIZE)
        self._renderer: Any = None
        self._next_frame_t = 0.0
        self._setup_episode(self.base_scenario)

    # ------------------------------------------------------------------ episode set-up
    def _episode_scenario(self, options: Mapping[str, Any] | None) -> Scenario:
        """This episode's scenario: options' base, randomisation, then explicit overrides."""
        if options is None:
            options = {}
        if not isinstance(options, Mapping):
            raise ConfigError(f"reset options must be a mapping or None, got {options!r}")
        unknown = set(options) - RESET_OPTIONS
        if unknown:
            raise ConfigError(
                f"unknown reset option(s) {sorted(map(str, unknown))}; "
                f"expected some of {sorted(RESET_OPTIONS)}"
            )
        base = options.get("scenario", self.base_scenario)
        if not isinstance(base, Scenario):
            raise ConfigError(f"reset option 'scenario' must be a Scenario, got {base!r}")
        if "waypoints" in options:
            base = base.replace(waypoints=_parse_waypoints(options["waypoints"]))
        sc = base
        if self.randomization is not None:
            sc = self.randomization.sample(base, self.np_random)
        over: dict[str, Any] = {}
        if "beta_c" in options and "beta_c_deg" in options:
            raise ConfigError("give reset option 'beta_c' (rad) or 'beta_c_deg' (deg), not both")
        if "U_c" in options:
            over["U_c"] = _as_float("U_c", options["U_c"])
        if "beta_c" in options:
            over["beta_c"] = _as_float("beta_c", options["beta_c"])
        if "beta_c_deg" in options:
            over["beta_c"] = math.radians(_as_float("beta_c_deg", options["beta_c_deg"]))
        if "obstacles" in options:
            over["obstacles"] = _parse_obstacles(options["obstacles"])
        if "start" in options:
            over["start"] = _parse_start(options["start"])
        return sc.replace(**over) if over else sc

    def _setup_episode(self, scenario: Scenario) -> None:
        _check_clear_start(scenario)
        n_steps = scenario.duration / self.dt
        if not n_steps <= _MAX_STEPS:
            raise ConfigError(
                f"duration / dt = {scenario.duration!r} s / {self.dt!r} s is too many steps "
                f"(at most {_MAX_STEPS:.0e})"
            )
        th = self.thruster_params
        for i, mu in enumerate(scenario.start.mu):
            if not th.mu_min <= mu <= th.mu_max:
                raise ConfigError(
                    f"start mu_{i + 1} = {mu!r} N is outside the thruster's range "
                    f"[{th.mu_min}, {th.mu_max}] N"
                )
        self.scenario: Scenario = scenario
        self.obstacles: np.ndarray = obstacle_array(scenario.obstacles)
        path = scenario.path
        self._breaks, self._coef = path.breaks, path.coef
        self._spd = scenario.speed.array()
        self._V_c = scenario.V_c
        self._n_steps = max(1, math.ceil(scenario.duration / self.dt - 1e-9))
        eta0 = scenario.initial_eta()
        st = scenario.start
        s = np.zeros(STATE_SIZE)
        s[ETA] = eta0
        s[PSI] = wrap_angle(float(eta0[2]))
        s[NU] = st.nu
        s[MU] = st.mu
        s[ALPHA1] = wrap_angle(float(st.alpha[0]))
        s[ALPHA2] = wrap_angle(float(st.alpha[1]))
        self.s: np.ndarray = s
        self.eta_d: np.ndarray = np.ascontiguousarray(reference(self._breaks, self._coef, s[REF]))
        self.tau: np.ndarray = tau_thrusters(self._thr, s[MU].copy(), s[ALPHA].copy())
        self.t: float = 0.0
        self.step_count: int = 0
        self._dist = np.zeros(self.obstacles.shape[0])
        self._aux[:] = 0.0
        self._aux[THETA_P] = path.project(s[POS])
        self._bind_core()
        evaluate(self.core)
        self._next_frame_t = 0.0
        self._over = False  # the episode ended: step raises until the next reset

    def _bind_core(self) -> None:
        """``self.core``: the episode's records over the env's arrays (shared, not copied)."""
        sc = self.scenario
        cfg = EnvConfig(self._V_c, float(self.dt), float(sc.speed.U_r),
                        float(sc.max_cross_track), bool(self.terminate_on_collision),
                        float(sc.path.length), self.obstacles, self._w, self.footprint.array(),
                        self.collision == "hull")  # fmt: skip
        buf = EnvBuffers(self.s, self.eta_d, self.tau, self._aux, self._dist, self._obs)
        ref = Reference(self._breaks, self._coef, self._spd)
        self.core: EnvCore = new_core(self._plant, ref, cfg, buf)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("core", None)  # compiled records: rebuilt over the unpickled arrays
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if "scenario" in state:
            self._bind_core()

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (Gymnasium API): the scenario (drawn when randomised), the
        first observation and info."""
        super().reset(seed=seed)
        self._setup_episode(self._episode_scenario(options))
        if self.render_mode == "human":
            self._render_human()
        return self._obs.copy(), self._info(0, False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One decision of the agent (Gymnasium API): (obs, reward, terminated, truncated,
        info)."""
        if self.episode_over:
            self._raise_over()
        a = action
        if type(a) is not np.ndarray or a.shape != (4,) or a.dtype.char not in "fd":
            a = check_action(action)
        code = advance(self.core, a)
        if code < 0:
            raise ActionError(
                f"action must be a finite array of shape (4,), got {np.asarray(action).tolist()}"
            )
        self.count_steps(1)
        return self.step_result(code)

    # ------------------------------------------------------------------ compiled steps
    @property
    def episode_steps(self) -> int:
        """The episode's own step limit, ceil(duration / dt): truncated at step_count >= it."""
        return self._n_steps

    def count_steps(self, n: int) -> None:
        """Account ``n`` steps taken by the compiled step on :attr:`core` (:func:`advance`
        here or a caller's compiled loop): ``step_count`` and ``t``."""
        self.step_count += n
        self.t = self.step_count * self.dt

    def step_result(self, code: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """``step``'s return value after a compiled step that gave termination ``code``
        (read from the buffers of :attr:`core`; counted by :meth:`count_steps`)."""
        truncated = self.step_count >= self._n_steps
        if code > 0 or truncated:
            self._over = True
        if code == 4:
            rew = 0.0
            logger.debug("non-finite plant state at t = %s s: %s", self.t, self.s)
        else:
            rew = float(self._aux[REWARD])
        if self.render_mode == "human" and self.t >= self._next_frame_t:
            self._render_human()
        return self._obs.copy(), rew, code > 0, truncated, self._info(code, truncated)

    def _raise_over(self) -> None:
        raise EpisodeOverError(
            f"step() after the episode ended at t = {self.t} s (step {self.step_count}); "
            "call reset() first"
        )

    def _info(self, code: int, truncated: bool) -> dict[str, Any]:
        d_min = float(self._aux[D_MIN])
        collision = bool(self._aux[COLLIDED])
        if code == 0 and truncated:
            code = 5
        return {
            "t": self.t,
            "cost": 1.0 if collision else 0.0,
            "distances": self._dist.copy(),
            "d_min": d_min,
            "hull_clearance": float(self._aux[HULL_MIN]),
            "collision": collision,
            "termination": TERMINATION_REASONS[code],
            "termination_code": code,
            "state": self.s.copy(),
            "eta_d": self.eta_d.copy(),
        }

    # ------------------------------------------------------------------ typed access
    def plant_state(self) -> PlantState:
        """A snapshot (copies) of the plant, the reference and the last force."""
        return PlantState.from_vector(self.t, self.s, self.eta_d, self.tau)

    @property
    def episode_over(self) -> bool:
        """True once a step terminated or truncated the episode, until the next reset (then
        ``step`` raises :class:`~asv_gym.errors.EpisodeOverError`)."""
        return self._over or self.step_count >= self._n_steps

    @property
    def cross_track(self) -> float:
        """Distance from the ferry to the nearest point of the path (m)."""
        return float(self._aux[CROSS])

    # ------------------------------------------------------------------ time-varying current
    @property
    def V_c(self) -> np.ndarray:
        """The current the next step applies, NED (2,) (m/s) (a copy)."""
        return self._V_c.copy()

    def set_current(self, V_c: object) -> None:
        """Apply the current V_c (NED (2,), m/s) from the next step on: a time-varying current
        outside Assumption 1 (each sample holds it constant in (13)). ``scenario`` keeps the
        episode's own current and the next reset restores it."""
        a = real_array(V_c)
        if a is None or a.shape != (2,) or not np.isfinite(a).all():
            raise ConfigError(f"V_c must be 2 finite real numbers (m/s, NED), got {V_c!r}")
        self._V_c[:] = a

    # ------------------------------------------------------------------ rendering
    def _get_renderer(self) -> Any:
        if self._renderer is None:
            from asv_gym.render import Renderer

            self._renderer = Renderer(
                self.vessel, self.thruster_params, human=self.render_mode == "human"
            )
        return self._renderer

    def _render_human(self) -> None:
        self._get_renderer().draw(self)
        self._get_renderer().show()
        self._next_frame_t = self.t + 1.0 / self.metadata["render_fps"] - 1e-9

    def render(self) -> np.ndarray | None:
        """The frame of the render mode (Gymnasium API), or None without one."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode=...")
            return None
        if self.render_mode == "rgb_array":
            return self._get_renderer().draw(self)
        self._render_human()
        return None

    def close(self) -> None:
        """Close the renderer, if any (Gymnasium API)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
