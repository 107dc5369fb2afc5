"""The exception tree of :mod:`safety_filter` (and of the controllers in :mod:`baselines`).

Every error raised for bad user input derives from :class:`SafetyFilterError`; the concrete
classes also derive from the built-in :class:`ValueError`, so ``except ValueError`` works.
"""

from __future__ import annotations

__all__ = ["CommandError", "ParameterError", "SafetyFilterError", "SolverError"]


class SafetyFilterError(Exception):
    """Base class of every error raised by :mod:`safety_filter` and :mod:`baselines`."""


class ParameterError(SafetyFilterError, ValueError):
    """An invalid parameter (raised at construction): P < 1, U_c_hat < 0, phi <= 0, ..."""


class CommandError(SafetyFilterError, ValueError):
    """A nominal command or action that is wrongly shaped or not finite."""


class SolverError(SafetyFilterError, ValueError):
    """An unknown or unusable QP solver backend."""
