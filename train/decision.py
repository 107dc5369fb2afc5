"""The decision-rate env stack with its fused loop, declared where it is built.

:func:`make_decision_env` returns (outermost first)::

    ActionRepeat(repeat)   one agent decision per ``repeat`` physics steps (asv_gym.wrappers)
    SafetyInfo             every physics step: info["safety"], the intervention penalty
    Shield(barrier)        every physics step: the robust CBF-QP (omitted: barrier None)
    OrderEnforcing         gymnasium.make's (step before reset raises ResetNeeded)
    ASVFerryEnv            gymnasium.make(env_id, disable_env_checker=True, **env_kwargs)

and :func:`make_safety_env` the same without the ActionRepeat. Having built the parts, they
declare them to the fused loop: a :class:`safety_filter.repeat.FusedChain` of the base env,
the OrderEnforcing and the Shield, handed to :class:`~train.wrappers.SafetyInfo`, so each
decision's substeps run in one compiled call with the results of stepping the wrappers
substep by substep. Nothing is looked up by type or through private attributes later.

No TimeLimit: ``ASVFerry-v0`` registers no ``max_episode_steps``, and the env ends its episodes
itself at its scenario's duration (``episode_steps`` = ceil(duration / dt) physics steps,
truncated, ``info["termination"] == "time_limit"``), which the fused loop counts. (A
TimeLimit of more steps than that never fires, one of fewer would cut the scenario short:
pass ``duration=`` instead; ``max_episode_steps=`` with ``fused=True`` is refused.)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

import asv_gym  # noqa: F401  (registers ASVFerry-v0)
from asv_gym.wrappers import ActionRepeat
from safety_filter.errors import ParameterError
from safety_filter.named import DEFAULT_BARRIER, is_invariant
from safety_filter.repeat import FusedChain
from safety_filter.shield import Shield
from train.errors import ConfigError, show
from train.wrappers import SafetyInfo

__all__ = ["make_decision_env", "make_safety_env"]


def make_safety_env(
    *,
    barrier: str | None = DEFAULT_BARRIER,
    intervention_penalty: float = 0.0,
    shield_report: bool = True,
    fused: bool = True,
    env_id: str = "ASVFerry-v0",
    **env_kwargs: Any,
) -> SafetyInfo:
    """``SafetyInfo([Shield](gymnasium.make(env_id, ...)))`` with its fused chain declared.

    The stack of :func:`make_decision_env` below its ActionRepeat; the arguments are the
    same. Wrap it in :class:`~asv_gym.wrappers.ActionRepeat` (directly: the repeat hands
    its decisions to this SafetyInfo) for the fused loop.
    """
    if not isinstance(fused, (bool, np.bool_)):
        raise ConfigError(f"fused must be a bool, got {show(fused)}")
    if is_invariant(barrier):
        raise ParameterError(
            f"barrier {barrier!r}: SafetyInfo's statistics read the CBF-QP shield's report "
            "(h per obstacle); use ActionRepeat(Shield(env, barrier='invariant'), k)"
        )
    env_kwargs.setdefault("disable_env_checker", True)
    made = gym.make(env_id, **env_kwargs)
    top: gym.Env = made
    shield = None
    if barrier is not None:
        top = shield = Shield(made, barrier=barrier)
    chain = None
    if fused:
        base = made.unwrapped
        chain = FusedChain(base, shield, order=None if made is base else made)
    return SafetyInfo(top, intervention_penalty, chain=chain, shield_report=shield_report)


def make_decision_env(
    repeat: int = 10,
    *,
    barrier: str | None = DEFAULT_BARRIER,
    intervention_penalty: float = 0.0,
    shield_report: bool = True,
    fused: bool = True,
    env_id: str = "ASVFerry-v0",
    **env_kwargs: Any,
) -> ActionRepeat:
    """The ferry deciding every ``repeat`` physics steps, every step shielded, in one loop.

    Builds ``ActionRepeat(SafetyInfo(Shield(gymnasium.make(env_id, **env_kwargs), barrier=
    barrier), intervention_penalty), repeat)`` (module docstring) and declares its parts to
    the fused loop of :mod:`safety_filter.repeat`: a decision's ``repeat`` substeps (shield,
    physics step, bookkeeping) run in one compiled call. Observations, rewards, terminations,
    infos and states are those of stepping the same wrappers substep by substep
    (``fused=False``), bit for bit.

    Args:
        repeat: physics steps per decision (int >= 1; a decision period of repeat * dt s).
        barrier: the shield's barrier, a :func:`safety_filter.named.barrier_config` name
            (``"full+lag"``, ``"full"``, ``"paper"``, ...); None: no shield (the fused loop
            runs the bare env).
        intervention_penalty: lambda >= 0 of :class:`~train.wrappers.SafetyInfo`: the reward
            of a physics step where the shield intervened loses lambda * gap(applied,
            proposed) (0: the env's reward).
        shield_report: False leaves the shield's per-step report (``info["shield"]``) out
            of the infos (``info["safety"]`` keeps the episode's counts).
        fused: False steps the same stack substep by substep (for comparison or debugging).
        env_id: the registered env (``ASVFerry-v0``, or one registered with its entry point).
        **env_kwargs: the env's arguments (``scenario``, ``randomization``, ``duration``,
            ...), passed to ``gymnasium.make`` with ``disable_env_checker=True``.

    Returns:
        The :class:`~asv_gym.wrappers.ActionRepeat`; its ``get_wrapper_attr("fused")`` says
        whether the chain is declared. A decision the loop cannot run at that moment (before
        the first reset, after the episode's end, a filter without the compiled DAQP core)
        runs substep by substep, with the same result.

    Raises:
        safety_filter.errors.ParameterError: with ``fused=True``, a stack the loop cannot run
            (a ``render_mode``, ``max_episode_steps`` (a TimeLimit), the env checker, an env
            id whose env or wrappers it does not know), naming it; ``fused=False`` builds it.
            An unknown barrier name, or the invariant shield (``"invariant"``, whose report
            SafetyInfo does not read).
        asv_gym.errors.ConfigError: a bad ``repeat`` or env argument.
        train.errors.ConfigError: a bad ``intervention_penalty``, ``shield_report`` or
            ``fused``.

    Example:
        >>> from train.decision import make_decision_env
        >>> env = make_decision_env(10, barrier="full+lag")
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> info["substeps"], info["safety"]["steps"]
        (10, 10)
    """
    inner = make_safety_env(
        barrier=barrier, intervention_penalty=intervention_penalty,
        shield_report=shield_report, fused=fused, env_id=env_id, **env_kwargs,
    )  # fmt: skip
    return ActionRepeat(inner, repeat)
