"""Input overrides of one simulator: a named input (an element's normal force / pressure, or a
torque source's value before its gain) replaced by a constant, and restored.

:class:`Overrides` knows every input's name, refuses a bad value with a one-line
:class:`~clutch_rig.errors.InputValidationError` (an unknown name with an
:class:`~clutch_rig.errors.UnknownElementError`), keeps the active overrides and writes them into
the :class:`~clutch_rig.physics.input_plan.InputPlan` the kernel reads."""

from __future__ import annotations

import math
from collections.abc import Mapping

from ..errors import InputValidationError, UnknownElementError
from ..network import Network
from .input_plan import InputPlan

__all__ = ["Overrides", "checked_override"]


class Overrides:
    """The active overrides of one network's inputs (written into ``plan``)."""

    def __init__(self, network: Network, plan: InputPlan) -> None:
        self._plan = plan
        self._input_of = {
            **{e.input_name: ("element", j) for j, e in enumerate(network.frictions)},
            **{s.name: ("source", j) for j, s in enumerate(network.sources)}}
        self._values: dict[str, float] = {}

    def set(self, input_name: str, value: float | None) -> bool:
        """Override ``input_name`` by ``value`` (``None``: restore its profile); whether this
        changed anything."""
        return self.set_many({input_name: value})

    def set_many(self, values: Mapping[str, float | None]) -> bool:
        """:meth:`set` for several inputs: every name and value is checked before any is
        applied (a bad one changes nothing); whether anything changed."""
        checked = []
        for input_name, value in values.items():
            if input_name not in self._input_of:
                raise UnknownElementError(
                    f"unknown input {input_name!r} (known: {sorted(self._input_of)})")
            kind, j = self._input_of[input_name]
            checked.append((input_name, kind, j,
                            None if value is None else checked_override(input_name, kind, value)))
        changed = False
        for input_name, kind, j, v in checked:
            if self._values.get(input_name) == v:
                continue
            changed = True
            if v is None:
                self._values.pop(input_name, None)
            else:
                self._values[input_name] = v
            if kind == "element":
                self._plan.override_element(j, v)
            else:
                self._plan.override_source(j, v)
        return changed

    def active(self) -> dict[str, float]:
        """A copy of the active overrides by input name."""
        return dict(self._values)


def checked_override(name: str, kind: str, value: float) -> float:
    """``value`` as a finite float (>= 0 for an element's normal force / pressure)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputValidationError(f"override {name!r}: not a number") from exc
    if not math.isfinite(v):
        raise InputValidationError(f"override {name!r}: value must be finite")
    if kind == "element" and v < 0.0:
        raise InputValidationError(
            f"override {name!r}: normal force / pressure must be >= 0")
    return v
