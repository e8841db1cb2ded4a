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
import struct
import threading
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

__all__ = [
    "DETAIL_CHARS",
    "BatchVerdict",
    "CommandGate",
    "CommandLimits",
    "PressureCommand",
    "Rejection",
    "TorqueCommand",
    "Verdict",
    "decode_pressure",
    "decode_torque",
    "shorten",
]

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
class BatchVerdict:
    """What a batch of commands (one publisher's, in order) came to: how many were accepted and
    rejected, and the verdict of the first one rejected (None: none was) and its place in the
    batch (-1: none)."""

    accepted: int
    rejected: int
    first_rejection: Verdict | None = None
    first_index: int = -1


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

    def reject(self, reason: Rejection, detail: str = "", count: int = 1) -> Verdict:
        """Count a rejection decided outside the value checks (e.g. control ownership); ``count``
        commands refused for the same reason at once (one verdict for all of them)."""
        if count < 1:
            raise ValueError(f"count must be at least 1, got {count}")
        verdict = Verdict(False, reason, detail)
        with self._lock:
            self.rejected += count
            self.reasons[reason] += count
        return verdict

    def check_pressure(self, element: str, pressure: float) -> Verdict:
        """Apply pressure [Pa] for a friction element: finite, >= 0, <= max_pressure, known name."""
        return self._count(self._pressure_verdict(element, pressure))

    def check_torque(self, torque: float) -> Verdict:
        """Turbine torque [N m]: finite and inside [min_turbine_torque, max_turbine_torque]."""
        return self._count(self._torque_verdict(torque))

    def check_pressures(self, commands: Iterable[tuple[str, float]]
                        ) -> tuple[dict[str, float], BatchVerdict]:
        """:meth:`check_pressure` for a batch of (element, pressure) commands in one pass, counted
        at once: the newest accepted pressure of each element (the only one that can act when the
        batch is applied before the next physics step) and the batch's verdict. Each command is
        judged by the checks of :meth:`check_pressure` (a command inside the limits passes one
        chained comparison; any other is judged by those checks), so the reasons are the
        same."""
        elements, top = self.elements, self.limits.max_pressure
        finite_top = math.isfinite(top)  # then the comparison refuses inf and NaN as well
        newest: dict[str, float] = {}
        n = 0
        out = _Rejections()
        for element, pressure in commands:
            n += 1
            try:
                ok = element in elements and 0.0 <= pressure <= top and (
                    finite_top or math.isfinite(pressure))
            except TypeError:  # not a number (or an unhashable name): judged below
                ok = False
            if ok:
                newest[element] = float(pressure)
                continue
            verdict = self._pressure_verdict(element, pressure)
            if verdict.accepted:  # cannot happen for a float; kept exact for other numbers
                newest[element] = float(pressure)
                continue
            out.add(verdict, n - 1)
        self._count_batch(n - len(out.reasons), out.reasons)
        return newest, out.verdict(n)

    def check_torques(self, torques: Iterable[float]) -> tuple[float | None, BatchVerdict]:
        """:meth:`check_torque` for a batch of torques in one pass, counted at once: the newest
        accepted torque (None: none accepted) and the batch's verdict, judged as
        :meth:`check_pressures` judges pressures."""
        lo, hi = self.limits.min_turbine_torque, self.limits.max_turbine_torque
        finite = math.isfinite(lo) and math.isfinite(hi)
        newest: float | None = None
        n = 0
        out = _Rejections()
        for torque in torques:
            n += 1
            try:
                ok = lo <= torque <= hi and (finite or math.isfinite(torque))
            except TypeError:
                ok = False
            if ok:
                newest = float(torque)
                continue
            verdict = self._torque_verdict(torque)
            if verdict.accepted:
                newest = float(torque)
                continue
            out.add(verdict, n - 1)
        self._count_batch(n - len(out.reasons), out.reasons)
        return newest, out.verdict(n)

    def _count_batch(self, accepted: int, reasons: list[Rejection]) -> None:
        with self._lock:
            self.accepted += accepted
            if reasons:
                self.rejected += len(reasons)
                self.reasons.update(reasons)

    def _pressure_verdict(self, element: str, pressure: float) -> Verdict:
        """The verdict of :meth:`check_pressure`, not counted."""
        if element not in self.elements:
            return Verdict(False, Rejection.UNKNOWN_ELEMENT, shorten(element))
        if not isinstance(pressure, float | int) or not math.isfinite(pressure):
            return Verdict(False, Rejection.NON_FINITE, shorten(pressure))
        if pressure < 0.0:
            return Verdict(False, Rejection.NEGATIVE, f"{pressure!r} Pa")
        if pressure > self.limits.max_pressure:
            return Verdict(False, Rejection.ABOVE_LIMIT,
                           f"{pressure!r} Pa > {self.limits.max_pressure}")
        return _ACCEPTED

    def _torque_verdict(self, torque: float) -> Verdict:
        """The verdict of :meth:`check_torque`, not counted."""
        if not isinstance(torque, float | int) or not math.isfinite(torque):
            return Verdict(False, Rejection.NON_FINITE, shorten(torque))
        if torque > self.limits.max_turbine_torque:
            return Verdict(False, Rejection.ABOVE_LIMIT, f"{torque!r} N m")
        if torque < self.limits.min_turbine_torque:
            return Verdict(False, Rejection.BELOW_LIMIT, f"{torque!r} N m")
        return _ACCEPTED


_ACCEPTED = Verdict(True)


class _Rejections:
    """The rejections of one batch check, in order: their reasons and the first one."""

    def __init__(self) -> None:
        self.reasons: list[Rejection] = []
        self.first: Verdict | None = None
        self.first_index = -1

    def add(self, verdict: Verdict, index: int) -> None:
        assert verdict.reason is not None
        self.reasons.append(verdict.reason)
        if self.first is None:
            self.first, self.first_index = verdict, index

    def verdict(self, n: int) -> BatchVerdict:
        """The batch's verdict of ``n`` commands."""
        rejected = len(self.reasons)
        return BatchVerdict(n - rejected, rejected, self.first, self.first_index)


# -- commands read straight from their serialized CDR -------------------------------------------
# clutch_msgs/ApplyPressureCommand is ``std_msgs/Header header, string element, float64
# pressure``, TurbineTorqueCommand ``std_msgs/Header header, float64 torque``. In XCDR1 little
# endian (the 4-byte encapsulation 00 01 00 00 that rmw_fastrtps writes on this platform, then the
# payload, aligned relative to its start): header.stamp int32 sec + uint32 nanosec,
# header.frame_id and element as uint32 length (with the terminating NUL) + bytes, then the
# float64 8-aligned. rclpy's deserialize_message builds three Python message objects per command
# (~18 us against ~2 us for these, which read the two fields the sim uses).

class PressureCommand(NamedTuple):
    """The fields of an ApplyPressureCommand the sim reads."""

    element: str
    pressure: float


class TorqueCommand(NamedTuple):
    """The field of a TurbineTorqueCommand the sim reads."""

    torque: float


_CDR_LE = b"\x00\x01"
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
_HEADER_END = 4 + 8  # encapsulation + stamp: frame_id's length comes next


def _string_end(raw: bytes, off: int) -> tuple[int, int]:
    """The payload span of the CDR string whose length is at byte ``off`` (4-aligned): (start,
    end) of its characters, without the NUL; ValueError if it does not fit."""
    (n,) = _U32.unpack_from(raw, off)
    start, end = off + 4, off + 4 + n
    if n < 1 or end > len(raw) or raw[end - 1] != 0:
        raise ValueError("not a CDR string")
    return start, end - 1


def _f64_at(raw: bytes, off: int) -> float:
    off = 4 + ((off - 4 + 7) & ~7)  # 8-aligned in the payload
    if off + 8 > len(raw):
        raise ValueError("truncated")
    return float(_F64.unpack_from(raw, off)[0])


#: the encapsulation's first two bytes, then the stamp (8 bytes, any), then an empty frame_id
#: (length 1: the NUL): what the rig's publishers send; the element's length follows at byte 20
_EMPTY_FRAME_AT = _HEADER_END
_EMPTY_FRAME = b"\x01\x00\x00\x00\x00"
_AFTER_EMPTY_FRAME = _HEADER_END + 8  # 4-aligned for the element's length, 8 for a float64
_TORQUE_SIZE = _AFTER_EMPTY_FRAME + 8  # a TurbineTorqueCommand with an empty frame_id


def decode_pressure(raw: bytes) -> PressureCommand | None:
    """An ApplyPressureCommand's element and pressure from its serialized bytes; None when the bytes
    are not what this reader knows (another encapsulation, malformed): decode them fully then."""
    try:
        if raw[:2] != _CDR_LE:
            return None
        if raw[_EMPTY_FRAME_AT:_AFTER_EMPTY_FRAME - 3] == _EMPTY_FRAME:  # the common case
            off = _AFTER_EMPTY_FRAME
        else:
            _s, end = _string_end(raw, _HEADER_END)  # frame_id
            off = 4 + ((end + 1 - 4 + 3) & ~3)
        start, end = _string_end(raw, off)  # element
        return PressureCommand(raw[start:end].decode(), _f64_at(raw, end + 1))
    except (ValueError, struct.error):  # UnicodeDecodeError is a ValueError
        return None


def decode_torque(raw: bytes) -> TorqueCommand | None:
    """A TurbineTorqueCommand's torque from its serialized bytes; None as
    :func:`decode_pressure`."""
    try:
        if raw[:2] != _CDR_LE:
            return None
        if len(raw) == _TORQUE_SIZE and raw[_EMPTY_FRAME_AT:_AFTER_EMPTY_FRAME - 3] \
                == _EMPTY_FRAME:  # the common case: an empty frame_id
            return TorqueCommand(_F64.unpack_from(raw, _AFTER_EMPTY_FRAME)[0])
        _s, end = _string_end(raw, _HEADER_END)  # frame_id
        return TorqueCommand(_f64_at(raw, end + 1))
    except (ValueError, struct.error):
        return None
