"""Exceptions of the physics core (all subclass builtins so callers may catch those)."""

from __future__ import annotations

__all__ = [
    "ClutchRigError",
    "ConfigError",
    "InputValidationError",
    "SolverDivergence",
    "UnknownElementError",
]


class ClutchRigError(Exception):
    """Base class of every clutch_rig error."""


class ConfigError(ClutchRigError, ValueError):
    """A network description or option set is invalid (bad YAML, missing field, bad value)."""


class UnknownElementError(ClutchRigError, KeyError):
    """A name (coordinate, element, input) does not exist in the network."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else "unknown element"


class InputValidationError(ClutchRigError, ValueError):
    """An override / command value is not acceptable (non-finite, negative pressure, ...)."""


class SolverDivergence(ClutchRigError, RuntimeError):  # noqa: N818 (agreed API name)
    """The integration produced a non-finite state or an energy blow-up."""
