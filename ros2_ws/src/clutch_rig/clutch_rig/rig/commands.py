"""Validation of command inputs before they can reach the integrator.

A command is accepted only if it names a known input, is a finite float and lies inside the
configured limits. Everything else is rejected with a reason and counted; a rejected command never
changes the simulation.
"""

from __future__ import annotations

import math
import threading
from collections import Counter
from dataclasses import dataclass, field
from enum import Enum

__all__ = ["CommandGate", "CommandLimits", "Rejection", "Verdict"]


class Rejection(Enum):
    """Why a command was refused."""

    NON_FINITE = "non-finite value"
    NEGATIVE = "negative value"
    ABOVE_LIMIT = "above configured limit"
    BELOW_LIMIT = "below configured limit"
    UNKNOWN_ELEMENT = "unknown element"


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

    def check_pressure(self, element: str, pressure: float) -> Verdict:
        """Apply pressure [Pa] for a friction element: finite, >= 0, <= max_pressure, known name."""
        if element not in self.elements:
            return self._count(Verdict(False, Rejection.UNKNOWN_ELEMENT, repr(element)))
        if not isinstance(pressure, float | int) or not math.isfinite(pressure):
            return self._count(Verdict(False, Rejection.NON_FINITE, repr(pressure)))
        if pressure < 0.0:
            return self._count(Verdict(False, Rejection.NEGATIVE, f"{pressure!r} Pa"))
        if pressure > self.limits.max_pressure:
            detail = f"{pressure!r} Pa > {self.limits.max_pressure}"
            return self._count(Verdict(False, Rejection.ABOVE_LIMIT, detail))
        return self._count(Verdict(True))

    def check_torque(self, torque: float) -> Verdict:
        """Turbine torque [N m]: finite and inside [min_turbine_torque, max_turbine_torque]."""
        if not isinstance(torque, float | int) or not math.isfinite(torque):
            return self._count(Verdict(False, Rejection.NON_FINITE, repr(torque)))
        if torque > self.limits.max_turbine_torque:
            return self._count(Verdict(False, Rejection.ABOVE_LIMIT, f"{torque!r} N m"))
        if torque < self.limits.min_turbine_torque:
            return self._count(Verdict(False, Rejection.BELOW_LIMIT, f"{torque!r} N m"))
        return self._count(Verdict(True))
