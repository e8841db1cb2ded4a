"""Validation of command inputs before they can reach the integrator.

A command is accepted only if it names a known input, is a finite float and lies inside the
configured limits. Everything else is rejected with a reason and counted; a rejected command never
changes the simulation.

A verdict's ``detail`` quotes the rejected value shortened by :func:`shorten` (at most
``DETAIL_CHARS`` characters plus the original length): a command naming a 10 MB element must not
make a 10 MB log line, nor keep the string alive in a verdict.
"""

from __future__ import annotations

import math
import threading
from collections import Counter
from dataclasses import dataclass, field
from enum import Enum

__all__ = ["DETAIL_CHARS", "CommandGate", "CommandLimits", "Rejection", "Verdict", "shorten"]

DETAIL_CHARS = 64  #: the longest quoted value in a verdict detail


class Rejection(Enum):
    """Why a command was refused."""

    NON_FINITE = "non-finite value"
    NEGATIVE = "negative value"
    ABOVE_LIMIT = "above configured limit"
    BELOW_LIMIT = "below configured limit"
    UNKNOWN_ELEMENT = "unknown element"
    NOT_IN_CONTROL = "another publisher holds control of this command topic"


def shorten(value: object, limit: int = DETAIL_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters, with the original length when cut. Strings are
    cut before ``repr`` runs, so the cost does not grow with the input."""
    if isinstance(value, str) and len(value) > limit:
        return f"{value[:limit]!r}... ({len(value)} characters)"
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


@dataclass(frozen=True)
class Verdict:
    accepted: bool
    reason: Rejection | None = None
    detail: str = ""


@dataclass(frozen=True)
class CommandLimits:
    """Limits of the command inputs: apply pressures in Pa, turbine torque in N m."""

    max_pressure: float = 2.0e6
    min_turbine_torque: float = -1000.0
    max_turbine_torque: float = 1000.0


@dataclass
class CommandGate:
    """Validates apply-pressure and turbine-torque commands and keeps the counters (thread-safe)."""

    elements: frozenset[str]
    limits: CommandLimits = field(default_factory=CommandLimits)
    accepted: int = 0
    rejected: int = 0
    reasons: Counter[Rejection] = field(default_factory=Counter)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def _count(self, verdict: Verdict) -> Verdict:
        with self._lock:
            if verdict.accepted:
                self.accepted += 1
            else:
                self.rejected += 1
                assert verdict.reason is not None
                self.reasons[verdict.reason] += 1
        return verdict

    def reject(self, reason: Rejection, detail: str = "") -> Verdict:
        """Count a rejection decided outside the value checks (e.g. control ownership)."""
        return self._count(Verdict(False, reason, detail))

    def check_pressure(self, element: str, pressure: float) -> Verdict:
        """Apply pressure [Pa] for a friction element: finite, >= 0, <= max_pressure, known name."""
        if element not in self.elements:
            return self._count(Verdict(False, Rejection.UNKNOWN_ELEMENT, shorten(element)))
        if not isinstance(pressure, float | int) or not math.isfinite(pressure):
            return self._count(Verdict(False, Rejection.NON_FINITE, shorten(pressure)))
        if pressure < 0.0:
            return self._count(Verdict(False, Rejection.NEGATIVE, f"{pressure!r} Pa"))
        if pressure > self.limits.max_pressure:
            detail = f"{pressure!r} Pa > {self.limits.max_pressure}"
            return self._count(Verdict(False, Rejection.ABOVE_LIMIT, detail))
        return self._count(Verdict(True))

    def check_torque(self, torque: float) -> Verdict:
        """Turbine torque [N m]: finite and inside [min_turbine_torque, max_turbine_torque]."""
        if not isinstance(torque, float | int) or not math.isfinite(torque):
            return self._count(Verdict(False, Rejection.NON_FINITE, shorten(torque)))
        if torque > self.limits.max_turbine_torque:
            return self._count(Verdict(False, Rejection.ABOVE_LIMIT, f"{torque!r} N m"))
        if torque < self.limits.min_turbine_torque:
            return self._count(Verdict(False, Rejection.BELOW_LIMIT, f"{torque!r} N m"))
        return self._count(Verdict(True))
