"""The env stack the agent trains and is evaluated in, built from plain settings.

:func:`make_env` returns (outermost first)::

    ActionPenalty          training only: - w mean_i(a_i^2) on the agent's action (omitted: w = 0)
    ForceActions           actions "force": normalised body forces, allocated; for "residual"
                           ResidualActions: the same added to a tracking law's force
                           (omitted: "thrusters"; for residual_base "qp" see QPResidual)
    TrackingBonus          training only: + w max(0, 1 - |p - p_d| / scale) (omitted: w = 0)
    RewardScale            training only: reward * reward_scale (omitted when 1)
    ActionRepeat(k)        one agent decision per k physics steps (asv_gym.wrappers)
    QPResidual             residual_base "qp": the CLF-CBF-QP every physics step on the
                           agent's reference offset (train.qp_residual; the layers below
                           are then stepped substep by substep, not fused)
    SafetyInfo             every physics step: info["safety"], intervention penalty
    Shield(robust)         every physics step: the robust CBF-QP filter (omitted: no shield)
    ASVFerry-v0            gymnasium.make, scenario / randomisation / episode length (the env
                           ends itself at the scenario's duration; no TimeLimit)

The shield is inside the action repeat, so it filters every 0.01 s physics step even though
the agent decides every k steps. :func:`train.decision.make_safety_env` builds the three
inner layers and declares them to the fused loop: ActionRepeat hands each decision to
SafetyInfo, which runs the k substeps (shield, physics, bookkeeping) in one compiled loop
(:mod:`safety_filter.repeat`) with the same results as stepping the wrappers substep by
substep (``fused=False``; a ``render_mode`` steps substep by substep too, so every frame is
drawn). The same stack, without the training-only parts (reward scale, tracking bonus,
action and intervention penalties, randomisation, episode length, cross-track limit), is what
:func:`train.agent.make_agent_env` rebuilds for evaluation from an agent's metadata.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import asv_gym  # registers ASVFerry-v0; asv_gym.ConfigError below
from asv_gym.allocation import ForceActions
from asv_gym.detour import DetourParams
from asv_gym.residual import ResidualActions
from asv_gym.scenario import Randomization, Scenario, benchmark_scenario
from asv_gym.validate import real_number
from asv_gym.wrappers import ActionRepeat
from train.decision import make_safety_env
from train.errors import ConfigError, show
from train.qp_residual import QPResidual, QPResidualParams
from train.wrappers import ActionPenalty, RewardScale, TrackingBonus

__all__ = [
    "ACTION_KINDS",
    "ROBUST_TERMS",
    "EnvSettings",
    "episode_setup",
    "make_env",
    "parse_detour",
    "parse_qp_residual",
    "parse_randomization",
]

#: Robust terms of the shield the trainer accepts (safety_filter.robust registry names).
#: Action spaces the trainer offers (EnvSettings.actions).
ACTION_KINDS = ("thrusters", "force", "residual")
#: Base tracking laws of residual actions (EnvSettings.residual_base).
RESIDUAL_BASES = ("pid", "detour", "qp")

#: Shield barriers the trainer accepts (:func:`safety_filter.named.barrier_config` names):
#: the robust term, optionally with the thrust-lag barrier ("+lag").
ROBUST_TERMS = ("full", "full+lag", "paper", "paper+lag")

#: Most physics steps one decision may repeat (ActionRepeat k): 100 s at 0.01 s.
MAX_ACTION_REPEAT = 10_000
#: Most obstacles a training scenario may hold (each is a barrier row of the shield's QP).
MAX_OBSTACLES = 64

_RANGE_KEYS = ("beta_c", "U_c", "obstacle_s", "obstacle_offset")
_RAND_KEYS = frozenset(
    {*_RANGE_KEYS, "beta_c_deg", "start_position", "start_heading", "start_heading_deg"}
)


def _refuse_unknown_keys(spec: Mapping, allowed: frozenset | set, what: str) -> None:
    """ConfigError naming the keys of the mapping ``spec`` that are not in ``allowed``."""
    unknown = set(spec) - set(allowed)
    if unknown:
        raise ConfigError(
            f"unknown {what} key(s) {show(sorted(map(str, unknown)))}; "
            f"expected some of {sorted(allowed)}"
        )


def _number(name: str, value: object) -> float:
    """A finite real number (no bool, string, array or int beyond the float range)."""
    if isinstance(value, np.ndarray):  # real_number takes 0-d arrays; a YAML value is none
        raise ConfigError(f"{name} must be a number, got {show(value)}")
    try:
        return real_number(name, value, ConfigError)
    except ConfigError:
        raise ConfigError(f"{name} must be a finite number, got {show(value)}") from None


def _pair(name: str, value: object) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ConfigError(f"randomization {name} must be a [low, high] pair, got {show(value)}")
    lo, hi = (_number(f"randomization {name}", v) for v in value)  # type: ignore[union-attr]
    if lo > hi:
        raise ConfigError(f"randomization {name} must have low <= high, got {show(value)}")
    return lo, hi


def parse_randomization(spec: Mapping[str, Any] | Randomization | None) -> Randomization | None:
    """A :class:`~asv_gym.scenario.Randomization` from a mapping (the YAML form).

    Keys: ``beta_c`` (rad) or ``beta_c_deg`` (deg), ``U_c`` (m/s), ``obstacle_s`` (m along
    the path), ``obstacle_offset`` (m, + starboard), each a [low, high] pair;
    ``start_position`` (m), ``start_heading`` (rad) or ``start_heading_deg`` (deg) maxima.
    """
    if spec is None or isinstance(spec, Randomization):
        return spec
    if not isinstance(spec, Mapping):
        raise ConfigError(f"randomization must be a mapping or null, got {show(spec)}")
    _refuse_unknown_keys(spec, _RAND_KEYS, "randomization")
    if "beta_c" in spec and "beta_c_deg" in spec:
        raise ConfigError("give randomization beta_c (rad) or beta_c_deg (deg), not both")
    if "start_heading" in spec and "start_heading_deg" in spec:
        raise ConfigError("give start_heading (rad) or start_heading_deg (deg), not both")
    kw: dict[str, Any] = {}
    for key in _RANGE_KEYS:
        if spec.get(key) is not None:
            kw[key] = _pair(key, spec[key])
    if spec.get("beta_c_deg") is not None:
        lo, hi = _pair("beta_c_deg", spec["beta_c_deg"])
        kw["beta_c"] = (math.radians(lo), math.radians(hi))
    if "start_position" in spec:
        kw["start_position"] = _number("randomization start_position", spec["start_position"])
    if "start_heading" in spec:
        kw["start_heading"] = _number("randomization start_heading", spec["start_heading"])
    if "start_heading_deg" in spec:
        deg = _number("randomization start_heading_deg", spec["start_heading_deg"])
        kw["start_heading"] = math.radians(deg)
    try:
        return Randomization(**kw)
    except asv_gym.ConfigError as exc:
        raise ConfigError(str(exc)) from None


#: Keys of the ``detour`` mapping: the DetourParams fields, and lead_deg (lead in deg).
_DETOUR_KEYS = frozenset({*DetourParams.__dataclass_fields__, "lead_deg"})


def parse_detour(spec: Mapping[str, Any] | None) -> DetourParams:
    """The :class:`~asv_gym.detour.DetourParams` of the ``detour`` mapping (the YAML form):
    the default geometry with the mapping's fields replaced; ``lead`` (rad) or ``lead_deg``
    (deg). None or an empty mapping is the default geometry."""
    if spec is None:
        return DetourParams()
    if not isinstance(spec, Mapping):
        raise ConfigError(
            f"detour must be a mapping of DetourParams fields or null, got {show(spec)}"
        )
    _refuse_unknown_keys(spec, _DETOUR_KEYS, "detour")
    if "lead" in spec and "lead_deg" in spec:
        raise ConfigError("give detour lead (rad) or lead_deg (deg), not both")
    kw = dict(spec)
    if "lead_deg" in kw:
        kw["lead"] = math.radians(_number("detour lead_deg", kw.pop("lead_deg")))
    try:
        return DetourParams(**kw)
    except asv_gym.ConfigError as exc:
        raise ConfigError(str(exc)) from None


#: Keys of the ``qp_residual`` mapping: the QPResidualParams fields.
_QP_KEYS = frozenset(QPResidualParams.__dataclass_fields__)


def parse_qp_residual(spec: Mapping[str, Any] | None) -> QPResidualParams:
    """The :class:`~train.qp_residual.QPResidualParams` of the ``qp_residual`` mapping (the
    YAML form): ``barrier`` (the QP's barrier name), ``offset_max`` ([along, lateral] m),
    ``detour`` (a ``detour`` mapping of :func:`parse_detour`, or null: the QP tracks p_d) and
    ``detour_after_stuck`` (s, or null: the detour always), ``offset_tau`` (s, the lag of
    the offset, or null: none) and ``deadband`` (the dead zone of the action, a fraction of
    the authority in [0, 1); 0: none). None or an empty mapping is
    ``QPResidualParams()``: the QP on the path reference, offsets up to 10 m / 20 m."""
    if spec is None:
        return QPResidualParams()
    if not isinstance(spec, Mapping):
        raise ConfigError(
            f"qp_residual must be a mapping of QPResidualParams fields or null, got {show(spec)}"
        )
    _refuse_unknown_keys(spec, _QP_KEYS, "qp_residual")
    kw = dict(spec)
    if kw.get("detour") is not None:
        kw["detour"] = parse_detour(kw["detour"])
    if "offset_max" in kw and isinstance(kw["offset_max"], list):
        kw["offset_max"] = tuple(kw["offset_max"])
    return QPResidualParams(**kw)


@dataclass(frozen=True)
class EnvSettings:
    """Everything :func:`make_env` needs; the ``env_wrapper`` block of the hyperparameters.

    - ``robust``: the shield's barrier ("full", "paper", with "+lag" the thrust-lag barrier),
      or None for no shield.
    - ``action_repeat``: physics steps per agent decision (k >= 1; decision period k dt).
    - ``episode_seconds``: episode length (s); None keeps the scenario's (420 s).
    - ``max_cross_track``: distance from the path that ends an episode (m); None keeps 100 m.
    - ``obstacles``: number of obstacles in a training episode (copies of the scenario's first
      obstacle, each placed by the randomisation); None keeps the scenario's.
    - ``randomization``: the YAML mapping of :func:`parse_randomization`, or None.
    - ``intervention_penalty``: lambda of :class:`train.wrappers.SafetyInfo` (>= 0).
    - ``cost_penalty``: (training only) the weight of the collision cost subtracted from the
      training reward, per physics step with some d_j < 0 (:class:`train.cost.CostPenalty`,
      >= 0; 0: off). The trainer applies it outside SB3's ``Monitor``
      (:func:`train.cli.make_vec`), so the logged return is without it; :func:`make_env`
      itself does not.
    - ``reward_scale``: factor on the agent-step reward; None means 1 / action_repeat.
    - ``tracking_bonus``, ``tracking_scale``: weight and scale (m) of
      :class:`train.wrappers.TrackingBonus` (0: off).
    - ``action_penalty``: (training only) weight w of :class:`train.wrappers.ActionPenalty`,
      w mean_i(a_i^2) subtracted per agent step for the agent's normalised action a (>= 0;
      0: off): a pull towards a = 0, the base law of a residual agent.
    - ``actions``: "thrusters" (the env's own thruster commands) or "force" (normalised
      body-frame forces (X, Y, N), allocated to thruster commands once per decision,
      :class:`asv_gym.allocation.ForceActions`), or "residual" (the same force added to the
      force of a fixed PD tracking law, :class:`asv_gym.residual.ResidualActions`).
    - ``residual_base``: (actions "residual") the base law: "pid" tracks the path reference;
      "detour" tracks the detoured reference round a blocking obstacle
      (:class:`asv_gym.residual.ResidualActions` with ``detour=True``); "qp" is the unified
      CLF-CBF-QP run every physics step, the agent's action a reference offset
      (:class:`train.qp_residual.QPResidual`, below the action repeat; its substeps run
      through the Python wrappers, not the fused loop).
    - ``qp_residual``: (residual_base "qp", else a ConfigError) the mapping of
      :func:`parse_qp_residual`; None keeps ``QPResidualParams()``. :attr:`qp_params` is
      what it gives.
    - ``detour``: (residual_base "detour", else a ConfigError) the detour's geometry as a mapping of
      :class:`asv_gym.detour.DetourParams` fields to change (:func:`parse_detour`; ``lead_deg``
      for the lead in deg), e.g. ``{margin: 20.0, carrot: 4.0}``; None keeps
      ``DetourParams()``. :attr:`detour_params` is the geometry it gives.
    - ``fused``: run each agent decision's physics substeps in one compiled loop
      (:mod:`safety_filter.repeat`; the same results as substep by substep, faster); False
      steps through the Python wrappers substep by substep (for comparison). An env built
      with a ``render_mode`` steps substep by substep whatever this says; with another
      ``env_id`` whose stack the loop cannot run, true is a ParameterError at construction.
    - ``shield_report``: (training only) False leaves the shield's per-step report
      (``info["shield"]``) out of the training infos; ``info["safety"]``, which the training
      callbacks log, is unchanged (:class:`train.wrappers.SafetyInfo`). Evaluation
      (``training=False``) always reports.
    """

    env_id: str = "ASVFerry-v0"
    robust: str | None = "full"
    action_repeat: int = 10
    episode_seconds: float | None = None
    max_cross_track: float | None = None
    obstacles: int | None = None
    randomization: dict[str, Any] | None = field(default=None)
    intervention_penalty: float = 0.0
    cost_penalty: float = 0.0
    reward_scale: float | None = None
    tracking_bonus: float = 0.0
    tracking_scale: float = 50.0
    action_penalty: float = 0.0
    fused: bool = True
    actions: str = "thrusters"
    shield_report: bool = True
    residual_base: str = "pid"
    detour: dict[str, Any] | None = field(default=None)
    qp_residual: dict[str, Any] | None = field(default=None)

    def __post_init__(self) -> None:
        if self.residual_base not in RESIDUAL_BASES:
            raise ConfigError(
                f"residual_base must be one of {list(RESIDUAL_BASES)}, "
                f"got {show(self.residual_base)}"
            )
        if self.actions not in ACTION_KINDS:
            raise ConfigError(
                f"actions must be one of {list(ACTION_KINDS)}, got {show(self.actions)}"
            )
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ConfigError(f"env_id must be a non-empty string, got {show(self.env_id)}")
        if self.robust is not None and self.robust not in ROBUST_TERMS:
            raise ConfigError(
                f"robust must be one of {list(ROBUST_TERMS)} (or no shield), "
                f"got {show(self.robust)}"
            )
        k = self.action_repeat
        if (
            isinstance(k, bool)
            or not isinstance(k, (int, np.integer))
            or not (1 <= k <= MAX_ACTION_REPEAT)
        ):
            raise ConfigError(
                f"action_repeat must be an int in [1, {MAX_ACTION_REPEAT}], got {show(k)}"
            )
        n = self.obstacles
        if n is not None and (
            isinstance(n, bool)
            or not isinstance(n, (int, np.integer))
            or not 1 <= n <= MAX_OBSTACLES
        ):
            raise ConfigError(
                f"obstacles must be an int in [1, {MAX_OBSTACLES}] (or null), got {show(n)}"
            )
        for name in ("episode_seconds", "max_cross_track", "reward_scale"):
            v = getattr(self, name)
            if v is not None and _number(name, v) <= 0.0:
                raise ConfigError(f"{name} must be positive (or null), got {show(v)}")
        if _number("tracking_bonus", self.tracking_bonus) < 0.0:
            raise ConfigError(f"tracking_bonus must be >= 0, got {show(self.tracking_bonus)}")
        if _number("tracking_scale", self.tracking_scale) <= 0.0:
            raise ConfigError(f"tracking_scale must be positive, got {show(self.tracking_scale)}")
        if _number("action_penalty", self.action_penalty) < 0.0:
            raise ConfigError(f"action_penalty must be >= 0, got {show(self.action_penalty)}")
        p = _number("intervention_penalty", self.intervention_penalty)
        if p < 0.0:
            raise ConfigError(f"intervention_penalty must be >= 0, got {p!r}")
        if self.robust is None and p > 0.0:
            raise ConfigError("intervention_penalty needs the shield (it is 0 without one)")
        c = self.cost_penalty
        if isinstance(c, (bool, np.ndarray)) or not isinstance(c, (int, float, np.floating)):
            raise ConfigError(f"cost_penalty must be a finite number >= 0, got {show(c)}")
        if not math.isfinite(float(c)) or float(c) < 0.0:
            raise ConfigError(f"cost_penalty must be a finite number >= 0, got {show(c)}")
        if not isinstance(self.fused, (bool, np.bool_)):
            raise ConfigError(f"fused must be true or false, got {show(self.fused)}")
        if not isinstance(self.shield_report, (bool, np.bool_)):
            raise ConfigError(
                f"shield_report must be true or false, got {show(self.shield_report)}"
            )
        if self.detour is not None:
            parse_detour(self.detour)  # the keys and values, named
            if self.residual_base != "detour":
                raise ConfigError(
                    f"detour {show(self.detour)} needs residual_base 'detour' (with actions "
                    f"'residual'), got residual_base {show(self.residual_base)}"
                )
        if self.qp_residual is not None:
            parse_qp_residual(self.qp_residual)  # the keys and values, named
            if self.residual_base != "qp":
                raise ConfigError(
                    f"qp_residual {show(self.qp_residual)} needs residual_base 'qp' (with "
                    f"actions 'residual'), got residual_base {show(self.residual_base)}"
                )
        # validate now, not in a subprocess: the ranges, and that they fit the base scenario
        scenario, randomization = episode_setup(self)
        if randomization is not None:
            try:
                randomization.check(scenario)
            except asv_gym.ConfigError as exc:
                raise ConfigError(str(exc)) from None

    @property
    def shielded(self) -> bool:
        return self.robust is not None

    @property
    def detour_params(self) -> DetourParams | None:
        """The residual base law's detour geometry (None: the base law is not the detour)."""
        if self.actions != "residual" or self.residual_base != "detour":
            return None
        return parse_detour(self.detour)

    @property
    def qp_params(self) -> QPResidualParams | None:
        """The QP base's settings (None: the base law is not the QP)."""
        if self.actions != "residual" or self.residual_base != "qp":
            return None
        return parse_qp_residual(self.qp_residual)

    @property
    def effective_reward_scale(self) -> float:
        return 1.0 / self.action_repeat if self.reward_scale is None else float(self.reward_scale)

    def replace(self, **changes: Any) -> EnvSettings:
        d = asdict(self)
        d.update(changes)
        return EnvSettings(**d)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def episode_setup(
    settings: EnvSettings, scenario: Scenario | None = None, training: bool = True
) -> tuple[Scenario, Randomization | None]:
    """The scenario and randomisation :func:`make_env` builds the env with (the training
    vector env, :mod:`train.vec_env`, builds its envs with the same)."""
    if scenario is None:
        scenario = benchmark_scenario()
    elif not isinstance(scenario, Scenario):
        raise ConfigError(f"scenario must be a Scenario or None, got {show(scenario)}")
    changes: dict[str, Any] = {}
    if training and settings.obstacles is not None:
        if not scenario.obstacles:
            raise ConfigError("obstacles needs a scenario with an obstacle to copy")
        changes["obstacles"] = scenario.obstacles[:1] * int(settings.obstacles)
    if training and settings.episode_seconds is not None:
        changes["duration"] = float(settings.episode_seconds)
    if training and settings.max_cross_track is not None:
        changes["max_cross_track"] = float(settings.max_cross_track)
    if changes:
        scenario = scenario.replace(**changes)
    randomization = parse_randomization(settings.randomization) if training else None
    return scenario, randomization


def make_env(
    settings: EnvSettings | None = None,
    *,
    scenario: Scenario | None = None,
    training: bool = True,
    render_mode: str | None = None,
    **overrides: Any,
) -> gym.Env:
    """The env stack of the module docstring for ``settings`` (keyword overrides allowed).

    ``scenario`` replaces the benchmark scenario as the base (before the episode length and
    randomisation). ``training=False`` drops the training-only parts: the obstacle count, the
    episode length, the cross-track limit, randomisation, the intervention penalty and the
    reward scale, and ``shield_report`` False (the evaluation stack of a shipped agent: the
    scenario as given, 420 s by default).
    """
    if settings is None:
        settings = EnvSettings(**overrides)
    elif overrides:
        settings = settings.replace(**overrides)
    scenario, randomization = episode_setup(settings, scenario, training)
    qp = settings.qp_params
    # No TimeLimit: the env ends itself at scenario.duration (ASVFerry-v0 registers no
    # max_episode_steps), so a scenario longer than 420 s runs to its end.
    env: gym.Env = make_safety_env(
        barrier=settings.robust,
        intervention_penalty=settings.intervention_penalty if training else 0.0,
        shield_report=bool(settings.shield_report) or not training,
        fused=bool(settings.fused) and render_mode is None and qp is None,
        env_id=settings.env_id,
        scenario=scenario,
        randomization=randomization,
        render_mode=render_mode,
    )
    if qp is not None:  # the QP every physics step, below the action repeat
        env = QPResidual(env, qp)
    if settings.action_repeat > 1:
        env = ActionRepeat(env, settings.action_repeat)
    scale = settings.effective_reward_scale if training else 1.0
    if scale != 1.0:
        env = RewardScale(env, scale)
    if training and settings.tracking_bonus > 0.0:
        env = TrackingBonus(env, settings.tracking_bonus, settings.tracking_scale)
    if settings.actions == "force":
        env = ForceActions(env)
    elif settings.actions == "residual" and qp is None:
        detour = settings.detour_params
        env = ResidualActions(env, detour=False if detour is None else detour)
    if training and settings.action_penalty > 0.0:  # outermost: the agent's own action
        env = ActionPenalty(env, settings.action_penalty)
    return env
