"""The exception tree of :mod:`train`: every user-facing error is a :class:`TrainError`."""

from __future__ import annotations

__all__ = ["AgentError", "ConfigError", "HyperparamsError", "TrainError"]


class TrainError(Exception):
    """Base class of the training package's errors."""


class ConfigError(TrainError, ValueError):
    """An invalid argument, setting or combination of settings."""


class HyperparamsError(ConfigError):
    """A missing or malformed hyperparameter file, env key or ``key=value`` override."""


class AgentError(TrainError):
    """A shipped agent or its metadata cannot be loaded."""
