"""Safe RL of the milliAmpere ferry: SB3 PPO on ``ASVFerry-v0`` with the CBF shield in the loop.

``python -m train`` (:func:`train.cli.main`) trains; :func:`train.envs.make_env` builds the env
stack ``RewardScale(ActionRepeat(SafetyInfo(Shield(env)), k))``, whose decision layers
:func:`train.decision.make_decision_env` gives on their own (the compiled decision loop
declared, not discovered); :func:`train.agent.load_agent` loads a shipped agent and its
metadata. See ``train/README.md`` for the learning signal.
"""

from __future__ import annotations

from train.errors import AgentError, ConfigError, HyperparamsError, TrainError

__all__ = ["AgentError", "ConfigError", "HyperparamsError", "TrainError"]
