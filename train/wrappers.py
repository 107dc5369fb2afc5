"""Training wrappers: per-episode safety statistics, the intervention penalty, reward scaling.

:class:`SafetyInfo` sits between the shield and the decision-rate wrapper,
``ActionRepeat(SafetyInfo(Shield(env)), k)``, so it sees every physics step. It

- accumulates the episode's safety statistics in ``info["safety"]`` (a fresh dict every step,
  so the last substep's info that :class:`~asv_gym.wrappers.ActionRepeat` returns carries the
  episode totals so far; under ActionRepeat's substep protocol only the substep infos it
  returns carry it, see :meth:`SafetyInfo.substep`): ``steps`` (physics steps),
  ``collisions`` (sum of ``info["cost"]``, i.e. physics steps with some d_j < 0),
  ``interventions``, ``fallbacks``, ``infeasible`` and ``solver_failures`` (the shield's
  counters), ``min_h`` (m, the smallest barrier value h (58)
  seen, ``inf`` without a shield or obstacles), ``min_d`` (m, the smallest distance d_j (57))
  and ``penalty`` (the summed intervention penalty);
- optionally subtracts the intervention penalty (training-only reward shaping)::

      r <- r - lambda * gap(a_applied, a_proposed),
      gap = ||delta||^2 / 16 in [0, 1],

  with delta the difference of the normalised actions the shield applied and the policy
  proposed (the proposal clipped to [-1, 1], as the env would), azimuth components
  (indices 2, 3; angle = pi a) wrapped onto (-1, 1] so +-1 (both pi) are equal. The penalty
  is exactly 0 in a physics step where the shield did not intervene, and at most lambda.
  It is reported per physics step in ``info["intervention_penalty"]``.

:class:`TrackingBonus` (training-only shaping, outermost) adds, per agent step,
``w * max(0, 1 - |p - p_d| / scale)``: the env's position term exp(-(|p - p_d| / 5 m)^2)
vanishes beyond ~10 m, so an agent the current has pushed away from the reference gets no
signal to come back; this linear term keeps a gradient up to ``scale`` (50 m by default). It
is never negative, so ending an episode early (leaving the operating area) never pays.

:class:`RewardScale` multiplies the reward (by default the trainer uses 1 / action_repeat, so an
agent step's reward is the mean of its physics steps' rewards, bounded like the env's).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from asv_gym.state import X_N, Y_E
from safety_filter.repeat import (
    STOP_DONE,
    STOP_SHIELD,
    T_COLLISION,
    T_COLLISIONS,
    T_COST,
    T_DMIN,
    T_INTERVENTIONS,
    T_MIN_D,
    T_MIN_H,
    T_PENALTY,
    T_REWARD,
    T_STEPS,
    T_SUBSTEPS,
    FusedChain,
    new_tally,
)
from train.errors import ConfigError

__all__ = [
    "SAFETY_COUNTERS",
    "SHIELD_COUNTERS",
    "TALLIED_STATS",
    "ActionPenalty",
    "RewardScale",
    "SafetyInfo",
    "SafetyStats",
    "TrackingBonus",
    "account_step",
    "action_gap",
    "episode_stats",
    "safety_stats",
    "scale_reward",
    "stats_to_tally",
    "tally_to_stats",
    "tracking_bonus",
]

#: Additive per-episode counters of ``info["safety"]``.
SAFETY_COUNTERS = (
    "steps", "collisions", "interventions", "fallbacks", "infeasible", "solver_failures",
    "penalty",
)  # fmt: skip


def action_gap(applied: np.ndarray, proposed: np.ndarray) -> float:
    """||delta||^2 / 16 in [0, 1] between two normalised actions (4,), azimuths wrapped."""
    d = np.asarray(applied, dtype=np.float64) - np.asarray(proposed, dtype=np.float64)
    d0, d1 = float(d[0]), float(d[1])
    d2 = float(d[2]) - 2.0 * math.ceil((float(d[2]) - 1.0) / 2.0)
    d3 = float(d[3]) - 2.0 * math.ceil((float(d[3]) - 1.0) / 2.0)
    return (d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) / 16.0


def _check_nonneg(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x) or x < 0.0:
        raise ConfigError(f"{name} must be finite and >= 0, got {value!r}")
    return x


#: ``info["safety"]``'s statistics the fused loop tallies: (key, tally column, type)
TALLIED_STATS = (
    ("steps", T_STEPS, int), ("collisions", T_COLLISIONS, float), ("min_d", T_MIN_D, float),
    ("min_h", T_MIN_H, float), ("interventions", T_INTERVENTIONS, int),
    ("penalty", T_PENALTY, float),
)  # fmt: skip
#: ``info["safety"]``'s copies of the shield's cumulative counters (its report's "counters")
SHIELD_COUNTERS = ("fallbacks", "infeasible", "solver_failures")


def episode_stats(reset_info: Mapping[str, Any]) -> dict[str, Any]:
    """An episode's statistics at its reset: the counters 0, ``min_h`` inf, ``min_d`` the
    reset's ``info["d_min"]`` (m; inf without one)."""
    st: dict[str, Any] = dict.fromkeys(SAFETY_COUNTERS, 0)
    st["penalty"] = 0.0
    st["collisions"] = 0.0
    st["min_h"] = math.inf
    st["min_d"] = float(reset_info.get("d_min", math.inf))
    return st


def account_step(st: dict[str, Any], info: Mapping[str, Any], info_key: str, lam: float) -> float:
    """One physics step's share of the episode statistics ``st`` (updated in place) from
    its ``info`` (the shield's report ``info[info_key]``, if any); returns its intervention
    penalty ``lam * gap(applied, proposed)`` (0 unless the shield intervened). The Python
    twin of the fused loop's accounting (:mod:`safety_filter.repeat`)."""
    st["steps"] += 1
    st["collisions"] += float(info.get("cost", 0.0))
    st["min_d"] = min(st["min_d"], float(info.get("d_min", math.inf)))
    penalty = 0.0
    rep = info.get(info_key)
    if rep is not None:
        if rep["intervened"]:
            st["interventions"] += 1
            if lam > 0.0:
                penalty = lam * action_gap(rep["applied_action"], rep["nominal_action"])
        h = rep["h"]
        if len(h):
            # min over a few values: np.min's call overhead dominates, so min() of the
            # list; a NaN (its sum is NaN) takes np.min's path, which propagates it
            hl = h.tolist() if type(h) is np.ndarray else list(h)
            t = sum(hl)
            m = min(hl) if t == t else float(np.min(h))
            st["min_h"] = min(st["min_h"], m)
    st["penalty"] += penalty
    return penalty


def stats_to_tally(st: Mapping[str, Any], tally: np.ndarray) -> None:
    """The episode statistics into the fused loop's tally (:mod:`safety_filter.repeat`)."""
    for key, col, _ in TALLIED_STATS:
        tally[col] = st[key]


def tally_to_stats(tally: np.ndarray, st: dict[str, Any]) -> None:
    """The fused loop's episode statistics back into ``st`` (counts as ints)."""
    for key, col, kind in TALLIED_STATS:
        st[key] = kind(tally[col])


def safety_stats(st: dict[str, Any], counters: Mapping[str, Any] | None) -> SafetyStats:
    """``info["safety"]``: the statistics ``st`` with the shield's cumulative counters
    (:data:`SHIELD_COUNTERS`, copied into ``st``), if shielded."""
    if counters is not None:
        for key in SHIELD_COUNTERS:
            st[key] = counters[key]
    return SafetyStats(st)


def scale_reward(reward: Any, scale: float) -> Any:
    """:class:`RewardScale`'s rule: ``reward * scale`` (a float or an array over envs)."""
    return reward * scale


def tracking_bonus(dx: Any, dy: Any, weight: float, scale: float) -> Any:
    """:class:`TrackingBonus`'s rule: ``weight * max(0, 1 - |(dx, dy)| / scale)``, with
    (dx, dy) = p - p_d (m); floats or arrays over envs (the same operations either way)."""
    return weight * np.maximum(0.0, 1.0 - np.hypot(dx, dy) / scale)


class SafetyInfo(gym.Wrapper):
    """Episode safety statistics and the intervention penalty (see the module docstring).

    ``info_key`` is the shield's info key; without it (an unshielded env) interventions,
    fallbacks and infeasible QPs stay 0 and ``min_h`` stays ``inf``. With ``shield_report``
    False the infos this wrapper returns leave out the shield's per-step report
    (``info[info_key]``, read here first): ``info["safety"]`` still carries the episode's
    counts. A training option: stable-baselines3's DummyVecEnv deep-copies every agent step's
    info, and nothing in training reads the report.

    ``chain`` is the declared stack below, a :class:`safety_filter.repeat.FusedChain` whose
    :attr:`~safety_filter.repeat.FusedChain.top` is ``env``: with it, the decisions of an
    :class:`~asv_gym.wrappers.ActionRepeat` around this wrapper run in the fused loop
    (:meth:`repeat_step`); None (the default) steps substep by substep.
    :func:`train.decision.make_decision_env` builds the stack with its chain.
    """

    def __init__(
        self,
        env: gym.Env,
        intervention_penalty: float = 0.0,
        info_key: str = "shield",
        chain: FusedChain | None = None,
        shield_report: bool = True,
    ) -> None:
        super().__init__(env)
        self.intervention_penalty = _check_nonneg("intervention_penalty", intervention_penalty)
        self.info_key = info_key
        if not isinstance(shield_report, (bool, np.bool_)):
            raise ConfigError(f"shield_report must be a bool, got {shield_report!r}")
        if chain is not None:
            if not isinstance(chain, FusedChain):
                raise ConfigError(
                    f"chain must be a safety_filter.repeat.FusedChain or None, got {chain!r}"
                )
            if chain.top is not env:
                raise ConfigError(
                    f"chain must be the stack SafetyInfo wraps: its top is {chain.top}, "
                    f"the env is {env}"
                )
            if chain.shield is not None and chain.shield.info_key != info_key:
                raise ConfigError(
                    f"the chain's shield reports under {chain.shield.info_key!r}, "
                    f"SafetyInfo reads info_key {info_key!r}"
                )
        self.chain = chain
        self.shield_report = bool(shield_report)
        self._stats: dict[str, float] = {}
        self._clear()

    @property
    def fused(self) -> bool:
        """Whether decisions run in the fused loop (a declared chain; see :meth:`repeat_step`)."""
        return self.chain is not None

    def _clear(self) -> None:
        self._stats = episode_stats({})

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        info = dict(info)
        self._stats = episode_stats(info)
        info["safety"] = safety_stats(self._stats, None)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        return self.substep(action, True)

    def substep(
        self, action: Any, last: bool
    ) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """``step`` under the substep protocol of :class:`asv_gym.wrappers.ActionRepeat`.

        The statistics are updated every physics step; ``info["safety"]`` (and the shield's
        cumulative counters copied into it) is materialised only when ``last`` is True or
        the step terminates or truncates, i.e. in every info ActionRepeat returns. The other
        substeps' infos, which ActionRepeat discards, carry no ``"safety"`` key. The protocol
        is passed on: an inner env with ``substep`` (:class:`~safety_filter.shield.Shield`)
        gets the same ``last``, and its short report of such a substep (``"intervened"``,
        ``"h"``) is read here at once; the counters come from the full report of the last.
        """
        env = self.env
        sub = getattr(type(env), "substep", None)  # the shield's side of the protocol
        if sub is None:
            obs, reward, terminated, truncated, info = env.step(action)
        else:
            obs, reward, terminated, truncated, info = sub(env, action, last)
        return self._account(obs, reward, terminated, truncated, info, last)

    def _account(
        self, obs: Any, reward: SupportsFloat, terminated: bool, truncated: bool,
        info: dict[str, Any], last: bool,
    ) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:  # fmt: skip
        """The statistics and penalty of one inner step's result (see :meth:`substep`)."""
        st = self._stats
        penalty = account_step(st, info, self.info_key, self.intervention_penalty)
        rep = info.get(self.info_key)
        info["intervention_penalty"] = penalty
        if last or terminated or truncated:
            self._materialise(info, rep["counters"] if rep is not None else None)
        if rep is not None and not self.shield_report:
            del info[self.info_key]
        return obs, float(reward) - penalty, terminated, truncated, info

    def _materialise(self, info: dict[str, Any], counters: Any) -> None:
        """``info["safety"]`` (with the shield's cumulative counters, if shielded)."""
        info["safety"] = safety_stats(self._stats, counters)

    def repeat_step(
        self, action: Any, n: int
    ) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]] | None:
        """ActionRepeat's whole decision of ``n`` substeps in the fused loop, or None.

        The delegation protocol of :class:`asv_gym.wrappers.ActionRepeat`: the result is
        what ActionRepeat's own loop over :meth:`substep` returns (the same trajectory,
        rewards, episode end, statistics and returned info), computed by the declared
        :class:`safety_filter.repeat.FusedChain` (see that module). None (nothing done)
        without a chain, when the chain is not :meth:`~safety_filter.repeat.FusedChain.ready`
        or the action is not a float array of shape (4,); ActionRepeat then steps substep by
        substep.
        """
        chain = self.chain
        if chain is None or not chain.ready():
            return None
        if not (type(action) is np.ndarray and action.shape == (4,) and action.dtype.char in "fd"):
            return None
        st = self._stats
        tally = new_tally()
        stats_to_tally(st, tally)
        k = 0
        while True:
            out = chain.run(action, n - k, tally, self.intervention_penalty)
            k += out.substeps
            stop = out.stop
            if stop == STOP_DONE:
                obs, terminated, truncated, info = chain.last_info(out, self.shield_report)
                self._untally(tally)
                info["intervention_penalty"] = float(out.penalty)
                self._materialise(info, chain.counters())
                break
            # a substep the loop cannot do: Python's path (an active shield, a bad action)
            self._untally(tally)
            last = k == n - 1
            if stop == STOP_SHIELD:
                res = chain.finish_shield(action, out)
            else:
                res = self.env.step(action)  # raises the env's error
            obs, r, terminated, truncated, info = self._account(*res, last)
            stats_to_tally(st, tally)
            # ActionRepeat's sums, as its loop adds them
            tally[T_REWARD] += float(r)
            cost = float(info.get("cost", 0.0))
            tally[T_COST] += cost
            tally[T_DMIN] = min(tally[T_DMIN], float(info.get("d_min", math.inf)))
            if bool(info.get("collision", False)):
                tally[T_COLLISION] = 1.0
            tally[T_SUBSTEPS] += 1.0
            k += 1
            if terminated or truncated or k == n:
                break
        info = dict(info)
        info["cost"] = float(tally[T_COST])
        info["d_min"] = float(tally[T_DMIN])
        info["collision"] = bool(tally[T_COLLISION])
        info["substeps"] = int(tally[T_SUBSTEPS])
        return obs, float(tally[T_REWARD]), terminated, truncated, info

    def _untally(self, tally: np.ndarray) -> None:
        """Write the fused loop's episode statistics back into the stats dict."""
        tally_to_stats(tally, self._stats)


class SafetyStats(dict):
    """``info["safety"]``: a plain dict of numbers with a fast deepcopy (a shallow copy).

    stable-baselines3's DummyVecEnv deep-copies every agent step's infos; the values are
    immutable numbers, so a shallow copy is an independent copy (anything else: deepcopy).
    """

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any]) -> dict[str, Any]:
        if all(type(v) in (int, float, bool) for v in self.values()):
            out = SafetyStats(self)
        else:
            out = SafetyStats({k: copy.deepcopy(v, memo) for k, v in self.items()})
        memo[id(self)] = out
        return out


class RewardScale(gym.Wrapper):
    """Multiply every reward by ``scale`` (> 0); observations, costs and infos are untouched."""

    def __init__(self, env: gym.Env, scale: float) -> None:
        s = _check_nonneg("reward scale", scale)
        if s == 0.0:
            raise ConfigError("reward scale must be positive, got 0")
        super().__init__(env)
        self.scale = s

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, float(scale_reward(float(reward), self.scale)), terminated, truncated, info


class TrackingBonus(gym.Wrapper):
    """Add ``weight * max(0, 1 - |p - p_d| / scale)`` per step (training-only shaping).

    p is the ferry's position and p_d the moving reference point (m), read from the base env
    after the step. ``weight`` >= 0, ``scale`` > 0 (m).
    """

    def __init__(self, env: gym.Env, weight: float, scale: float = 50.0) -> None:
        self.weight = _check_nonneg("tracking_bonus", weight)
        self.scale = _check_nonneg("tracking_scale", scale)
        if self.scale == 0.0:
            raise ConfigError("tracking_scale must be positive, got 0")
        super().__init__(env)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        base = self.env.unwrapped
        dx, dy = base.s[X_N] - base.eta_d[0, 0], base.s[Y_E] - base.eta_d[0, 1]
        bonus = float(tracking_bonus(dx, dy, self.weight, self.scale))
        info["tracking_bonus"] = bonus
        return obs, float(reward) + bonus, terminated, truncated, info


class ActionPenalty(gym.Wrapper):
    """Subtract ``weight * mean_i(a_i^2)`` per agent step (training-only shaping).

    a is the agent's action clipped to the action space, a Box in [-1, 1] (a ConfigError
    otherwise), so the penalty lies in [0, weight]; ``info["action_penalty"]`` is what was
    subtracted. For a residual agent a = 0 is its base law: the penalty pulls towards it.
    """

    def __init__(self, env: gym.Env, weight: float) -> None:
        self.weight = _check_nonneg("action_penalty", weight)
        space = env.action_space
        if not (
            isinstance(space, gym.spaces.Box)
            and np.all(space.low == -1.0)
            and np.all(space.high == 1.0)
        ):
            raise ConfigError(f"action_penalty needs a Box action space in [-1, 1], got {space}")
        super().__init__(env)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        penalty = self.weight * float(np.mean(a * a))
        info["action_penalty"] = penalty
        return obs, float(reward) - penalty, terminated, truncated, info
