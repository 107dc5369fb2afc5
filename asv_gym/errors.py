"""The exception tree of :mod:`asv_gym`.

Every error raised for bad user input derives from :class:`ASVGymError`; the concrete classes
also derive from the built-in :class:`ValueError` so that ``except ValueError`` keeps working.
"""


class ASVGymError(Exception):
    """Base class of every error raised by :mod:`asv_gym`."""


class ConfigError(ASVGymError, ValueError):
    """An invalid parameter, scenario or environment argument (raised at construction)."""


class ActionError(ASVGymError, ValueError):
    """An action that is not a finite array of the expected shape."""
