"""Every clutch_rig exception, one hierarchy under :class:`ClutchRigError` (each also subclasses
a builtin, so callers may catch that): configuration, names, inputs, the solver, and the bags
(:class:`BagError`, re-exported by :mod:`clutch_rig.bag`)."""

from __future__ import annotations

__all__ = [
    "BagError",
    "ClutchRigError",
    "ConfigError",
    "InputValidationError",
    "NotAnMcapFileError",
    "RecorderStartError",
    "RecorderWriteError",
    "SchemaError",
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


class BagError(ClutchRigError):
    """Base class of the MCAP bag errors (:mod:`clutch_rig.bag`)."""


class SchemaError(BagError, LookupError):
    """A message definition (or one of its dependencies) could not be found."""


class NotAnMcapFileError(BagError, ValueError):
    """The file does not start like an MCAP file (as opposed to one that ends early)."""


class RecorderStartError(BagError, RuntimeError):
    """The output cannot be recorded to (unwritable, existing file, disk full): said at start."""


class RecorderWriteError(BagError, RuntimeError):
    """Writing failed while recording (disk full, I/O error, free space below the floor)."""
