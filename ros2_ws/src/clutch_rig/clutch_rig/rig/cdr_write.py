"""Serialized messages written straight from numbers (no ROS import): the writer counterpart of
:mod:`clutch_rig.rig.cdr`.

The sim publishes three messages every 1 ms loop period. Building the rclpy message objects
(``.tolist()`` of every array, one nested message per friction element) and having rclpy
serialize them costs a large part of the period in Python (issue 11). An encoder here is built
once from what never changes between periods (names, element names, array lengths, frame_id):
it lays the whole serialized message out in a preallocated buffer and remembers where the numbers
go. Each period it only writes the numbers there -- float arrays through numpy views of the buffer,
the stamp and scalars with :func:`struct.pack_into` at the offsets found at build time -- and
returns the bytes, which ``rclpy.publisher.Publisher.publish`` sends as they are (it takes
``bytes`` as an already-serialized message).

Wire format (the one rmw_fastrtps_cpp writes, checked byte for byte against
``rclpy.serialization.serialize_message`` in ``tests/rig/test_cdr_write.py``): the 4-byte
encapsulation header ``00 01 00 00`` (plain CDR, little endian), then the fields in the order of
the ``.msg`` file, each aligned to its own size counted from the end of that header (float64 to 8,
uint32 / int32 to 4, uint8 to 1); a string is a uint32 length including the terminating NUL, then
the UTF-8 bytes and the NUL; a sequence is a uint32 count, then the elements (a sequence of
float64 is aligned to 8 only when it has elements); nothing follows the last field. The padding
bytes are zero here; rmw_fastrtps leaves them as whatever its buffer held (readers skip them).

Every float64 of a message sits at a multiple of 8 after the header, so one ``<f8`` view of the
buffer from byte 4 on reaches all of them; a float array is a slice of it. A friction element (a
state code, the padding up to its floats, 7 floats) is one ``pack_into`` with a ``Struct`` made
for it at build time: with a few elements that is cheaper than any numpy call.

Bad numbers (an array of the wrong length, a code outside uint8, a stamp beyond int32 seconds)
raise :class:`~clutch_rig.errors.InputValidationError` and bad names (a NUL in a string)
:class:`~clutch_rig.errors.ConfigError`; every period rewrites every number, so a refused period
leaves nothing behind in the next one.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, InputValidationError

__all__ = [
    "ENCAPSULATION",
    "FRICTION_FIELDS",
    "RIG_DIAGNOSTICS_FIELDS",
    "ClockEncoder",
    "CommandEncoder",
    "ElementFields",
    "FrictionElementStatesEncoder",
    "JointStateEncoder",
    "PowertrainStateEncoder",
    "RigDiagnosticsEncoder",
    "Slots",
    "split_stamp",
    "stamp_ns",
]

#: plain CDR, little endian, no options (the encapsulation rmw_fastrtps_cpp writes)
ENCAPSULATION = b"\x00\x01\x00\x00"
_HEAD = len(ENCAPSULATION)

#: the float64 fields of ``clutch_msgs/FrictionElementState`` in wire order (the columns of the
#: ``values`` array :meth:`FrictionElementStatesEncoder.encode` takes)
FRICTION_FIELDS = ("slip_speed", "transmitted_torque", "holding_torque", "shearing_torque",
                   "normal_force", "apply_pressure", "friction_coefficient")

_NS = 1_000_000_000
_TIME = struct.Struct("<iI")  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_F64_U8 = struct.Struct("<dB")
_F64 = struct.Struct("<d")
_CLOCK = struct.Struct("<4siI")

#: what the float arrays may be given as: one float per slot
Floats = Sequence[float] | NDArray[np.floating]


class ElementFields(Protocol):
    """What :meth:`FrictionElementStatesEncoder.encode_elements` reads of an element snapshot
    (:class:`clutch_rig.engine.ElementSnapshot` has these)."""

    @property
    def state(self) -> Any: ...
    @property
    def slip(self) -> float: ...
    @property
    def torque(self) -> float: ...
    @property
    def tst(self) -> float: ...
    @property
    def tint(self) -> float: ...
    @property
    def normal_force(self) -> float: ...
    @property
    def mu(self) -> float: ...


def stamp_ns(t: float) -> int:
    """The stamp of simulation time ``t`` [s] in integer nanoseconds, rounded as the sim rounds
    its stamps (nearest nanosecond)."""
    return round(t * 1e9)


def split_stamp(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a ROS Time of ``ns`` nanoseconds (int32 seconds, else refused)."""
    if type(ns) is not int:  # an int (the sim's stamps, every period) needs no conversion
        try:
            ns = operator.index(ns)
        except TypeError as exc:
            raise InputValidationError(f"stamp {ns!r} is not an integer number of ns") from exc
    sec, nsec = divmod(ns, _NS)
    if not -(2**31) <= sec < 2**31:
        raise InputValidationError(f"stamp {ns} ns is outside the int32 seconds of a ROS Time")
    return sec, nsec


class _Layout:
    """A serialized message being laid out: fixed parts written, the offsets of the number slots
    returned; padding bytes stay zero and are remembered (:attr:`padding`)."""

    def __init__(self, start: bytes = ENCAPSULATION,
                 padding: Sequence[tuple[int, int]] = ()) -> None:
        """A new message, or (``start``, ``padding``) one laid out so far to go on from."""
        self.buf = bytearray(start)
        self.padding: list[tuple[int, int]] = list(padding)  # (offset, length) in the buffer

    def _align(self, n: int) -> None:
        pad = -(len(self.buf) - _HEAD) % n
        if pad:
            self.padding.append((len(self.buf), pad))
            self.buf += bytes(pad)

    def _slot(self, align: int, size: int) -> int:
        self._align(align)
        off = len(self.buf)
        self.buf += bytes(size)
        return off

    def u32(self, value: int) -> None:
        self._align(4)
        self.buf += struct.pack("<I", value)

    def time(self) -> int:
        return self._slot(4, 8)

    def f64(self) -> int:
        return self._slot(8, 8)

    def u8(self) -> int:
        return self._slot(1, 1)

    def string(self, text: str, what: str, error: type[Exception] = ConfigError) -> None:
        """A string; ``error``: what a non-string or a NUL character raises (a name given at
        set-up is a configuration; a value at run time is input)."""
        if not isinstance(text, str):
            raise error(f"{what} must be a string, got {text!r}")
        raw = text.encode("utf-8")
        if b"\x00" in raw:
            raise error(f"{what} {text!r} contains a NUL character")
        self.u32(len(raw) + 1)
        self.buf += raw + b"\x00"

    def packed(self, st: struct.Struct, value: Any, what: str) -> None:
        """A number of struct ``st`` (aligned to its size); a value it cannot hold is refused
        as input."""
        try:
            raw = st.pack(value)
        except struct.error as exc:
            raise InputValidationError(f"{what} {value!r}: {exc}") from exc
        self._align(st.size)
        self.buf += raw

    def header(self, frame_id: str) -> int:
        """std_msgs/Header: the offset of its stamp."""
        off = self.time()
        self.string(frame_id, "frame_id")
        return off

    def strings(self, texts: Sequence[str], what: str) -> None:
        if isinstance(texts, str):
            raise ConfigError(f"{what} must be a sequence of strings, not one string {texts!r}")
        self.u32(len(texts))
        for i, s in enumerate(texts):
            self.string(s, f"{what}[{i}]")

    def f64_seq(self, n: int) -> int:
        """A float64 sequence of ``n`` elements: the offset of its first element."""
        self.u32(n)
        return self._slot(8, 8 * n) if n else len(self.buf)

    def finish(self) -> tuple[bytearray, NDArray[np.float64]]:
        """The buffer and its ``<f8`` view from the end of the header on (every float64 slot is
        a whole element of it)."""
        buf = self.buf
        return buf, np.frombuffer(buf, dtype="<f8", offset=_HEAD, count=(len(buf) - _HEAD) // 8)


@dataclass(frozen=True)
class Slots:
    """Where the numbers of a laid-out message go, for a writer of its bytes other than its
    encoder (:class:`clutch_rig.rig.frame.FrameWriter`): ``template`` is the serialized message
    with every fixed part written (names, lengths, frame_id; the numbers as last encoded), and
    the offsets are byte offsets into it: ``stamp`` of the header's builtin_interfaces/Time
    (int32 sec, uint32 nanosec), ``f64[name]`` (offset of the first float64, count) and
    ``u8[name]`` of a uint8. Every float64 slot sits at a multiple of 8 after the 4-byte
    encapsulation header."""

    template: bytes
    stamp: int
    f64: Mapping[str, tuple[int, int]]
    u8: Mapping[str, int]


class _Encoder:
    _buf: bytearray
    _f64: NDArray[np.float64]
    padding: tuple[tuple[int, int], ...]

    def _done(self, lay: _Layout) -> None:
        self._buf, self._f64 = lay.finish()
        self.padding = tuple(lay.padding)  #: (offset, length) of every padding run

    def _view(self, off: int, n: int) -> NDArray[np.float64]:
        return self._f64[(off - _HEAD) // 8:(off - _HEAD) // 8 + n]

    @property
    def size(self) -> int:
        """Length of the serialized message [bytes] (the same every period)."""
        return len(self._buf)


def _put(view: NDArray[np.float64], values: Floats, what: str) -> None:
    """``view[:] = values`` with the length checked (numpy would broadcast a single value)."""
    try:
        n = len(values)
        if n == len(view):
            view[:] = values
            return
    except (TypeError, ValueError) as exc:
        raise InputValidationError(f"{what} is not {len(view)} float64 values ({exc})") from exc
    raise InputValidationError(f"{what} has {n} values, the message was laid out for {len(view)}")


class ClockEncoder:
    """``rosgraph_msgs/Clock``: ``builtin_interfaces/Time clock``."""

    size = _CLOCK.size

    def encode(self, stamp: int) -> bytes:
        """The serialized Clock at ``stamp`` [ns]."""
        return _CLOCK.pack(ENCAPSULATION, *split_stamp(stamp))


class PowertrainStateEncoder(_Encoder):
    """``clutch_msgs/PowertrainState`` for fixed coordinate and shaft names (and frame_id)."""

    def __init__(self, coordinate_names: Sequence[str], shaft_names: Sequence[str],
                 frame_id: str = "") -> None:
        lay = _Layout()
        self._stamp = lay.header(frame_id)
        self._sim_time = lay.f64()
        lay.u8()  # phase, right after sim_time: written together with it
        n, m = len(coordinate_names), len(shaft_names)
        lay.strings(coordinate_names, "coordinate_names")
        offs = [lay.f64_seq(n) for _ in range(3)]
        lay.strings(shaft_names, "shaft_names")
        offs.append(lay.f64_seq(m))
        self._done(lay)
        self._angle, self._omega, self._alpha = (self._view(o, n) for o in offs[:3])
        self._shaft = self._view(offs[3], m)
        self._arrays = {"angle": (offs[0], n), "angular_velocity": (offs[1], n),
                        "angular_acceleration": (offs[2], n), "shaft_torque": (offs[3], m)}

    @property
    def slots(self) -> Slots:
        """``f64``: ``sim_time`` and the arrays by their field names; ``u8``: ``phase``."""
        return Slots(bytes(self._buf), self._stamp, {"sim_time": (self._sim_time, 1),
                                                     **self._arrays},
                     {"phase": self._sim_time + 8})

    def encode(self, stamp: int, sim_time: float, phase: int, angle: Floats,
               omega: Floats, alpha: Floats, shaft_torque: Floats) -> bytes:
        """The serialized message: header stamp ``stamp`` [ns], ``phase`` a ``PHASE_*`` code,
        the arrays in the order of the names given at construction."""
        a, w, x, s = self._angle, self._omega, self._alpha, self._shaft
        try:  # the lengths first: numpy would broadcast a single value into a slot
            fits = (len(angle) == len(a) and len(omega) == len(w) and len(alpha) == len(x)
                    and len(shaft_torque) == len(s))
        except TypeError:
            fits = False
        if fits:
            try:
                a[:] = angle
                w[:] = omega
                x[:] = alpha
                s[:] = shaft_torque
            except (TypeError, ValueError):
                fits = False
        if not fits:  # which one, and why
            _put(a, angle, "angle")
            _put(w, omega, "angular_velocity")
            _put(x, alpha, "angular_acceleration")
            _put(s, shaft_torque, "shaft_torque")
        buf = self._buf
        try:
            _TIME.pack_into(buf, self._stamp, *split_stamp(stamp))
            _F64_U8.pack_into(buf, self._sim_time, sim_time, phase)
        except struct.error as exc:
            raise InputValidationError(
                f"sim_time {sim_time!r} / phase {phase!r} not a float64 / uint8 ({exc})") from exc
        return bytes(buf)


class FrictionElementStatesEncoder(_Encoder):
    """``clutch_msgs/FrictionElementStates`` for fixed element names (and frame_id)."""

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        lay = _Layout()
        self._stamp = lay.header(frame_id)
        self._sim_time = lay.f64()
        if isinstance(names, str):
            raise ConfigError(f"element names must be a sequence of strings, not {names!r}")
        lay.u32(len(names))
        packers = []
        for i, name in enumerate(names):
            lay.string(name, f"element name [{i}]")
            at = lay.u8()
            first = lay.f64()
            for _ in FRICTION_FIELDS[1:]:
                lay.f64()  # contiguous: no padding between float64s
            # state, the padding up to the floats, the floats: one pack_into per element
            packers.append((at, struct.Struct(f"<B{first - at - 1}x{len(FRICTION_FIELDS)}d")))
        self._done(lay)
        self._packers = tuple(packers)

    @property
    def slots(self) -> Slots:
        """``f64``: ``sim_time`` and ``element[i]``, element i's :data:`FRICTION_FIELDS` (7
        contiguous float64); ``u8``: ``state[i]``, its state code."""
        f64 = {"sim_time": (self._sim_time, 1)}
        u8 = {}
        for i, (at, packer) in enumerate(self._packers):
            f64[f"element[{i}]"] = (at + packer.size - 8 * len(FRICTION_FIELDS),
                                    len(FRICTION_FIELDS))
            u8[f"state[{i}]"] = at
        return Slots(bytes(self._buf), self._stamp, f64, u8)

    def encode(self, stamp: int, sim_time: float, states: Sequence[int],
               values: Sequence[Sequence[float]] | NDArray[np.floating]) -> bytes:
        """The serialized message: header stamp ``stamp`` [ns]; per element (in the order of the
        names) its state code (``STUCK`` / ``SLIPPING`` / ``OPEN``) and a row of the
        :data:`FRICTION_FIELDS` values (``values``: one row per element, e.g. a list of 7-tuples
        or an array of shape (elements, 7))."""
        buf = self._buf
        try:
            for (at, packer), code, row in zip(self._packers, states, values, strict=True):
                packer.pack_into(buf, at, code, *row)
        except (struct.error, TypeError, ValueError) as exc:
            raise InputValidationError(
                f"element states / values do not fit the {len(self._packers)} elements the "
                f"message was laid out for (a uint8 code and {len(FRICTION_FIELDS)} float64 "
                f"each): {exc}") from exc
        _TIME.pack_into(buf, self._stamp, *split_stamp(stamp))
        _F64.pack_into(buf, self._sim_time, sim_time)
        return bytes(buf)

    def encode_elements(self, stamp: int, sim_time: float, elements: Sequence[ElementFields],
                        codes: Mapping[Any, int], areas: Sequence[float | None]) -> bytes:
        """:meth:`encode` straight from element snapshots (the sim's, one per element in the
        order of the names): the state code ``codes[e.state]``, then ``slip``, ``torque``,
        ``tst``, ``tint``, ``normal_force``, the apply pressure ``normal_force / area`` (NaN
        where the area is 0 or None) and ``mu``; the same bytes as :meth:`encode` of those
        rows, without building the rows (one ``pack_into`` per element, every loop period)."""
        buf = self._buf
        try:
            for (at, packer), e, area in zip(self._packers, elements, areas, strict=True):
                force = e.normal_force
                packer.pack_into(buf, at, codes[e.state], e.slip, e.torque, e.tst, e.tint,
                                 force, force / area if area else math.nan, e.mu)
        except (struct.error, TypeError, ValueError, KeyError) as exc:
            raise InputValidationError(
                f"element snapshots do not fit the {len(self._packers)} elements the message was "
                f"laid out for (a known state, a uint8 code and {len(FRICTION_FIELDS)} float64 "
                f"each): {exc!r}") from exc
        _TIME.pack_into(buf, self._stamp, *split_stamp(stamp))
        _F64.pack_into(buf, self._sim_time, sim_time)
        return bytes(buf)


class JointStateEncoder(_Encoder):
    """``sensor_msgs/JointState`` for fixed joint names (and frame_id). ``position``,
    ``velocity`` and ``effort`` each either have one value per joint or are left empty (False):
    the message definition allows empty arrays for what a publisher does not report."""

    def __init__(self, names: Sequence[str], *, position: bool = True, velocity: bool = True,
                 effort: bool = True, frame_id: str = "") -> None:
        lay = _Layout()
        self._stamp = lay.header(frame_id)
        lay.strings(names, "joint names")
        n = len(names)
        present = (position, velocity, effort)
        offs = [lay.f64_seq(n if p else 0) for p in present]
        self._done(lay)
        self._views = tuple(self._view(o, n) if p else None
                            for o, p in zip(offs, present, strict=True))
        self._arrays = {name: (o, n) for name, o, p in
                        zip(("position", "velocity", "effort"), offs, present, strict=True) if p}

    @property
    def slots(self) -> Slots:
        """``f64``: the arrays the encoder was built with (``position``, ``velocity``,
        ``effort``)."""
        return Slots(bytes(self._buf), self._stamp, dict(self._arrays), {})

    def encode(self, stamp: int, position: Floats | None = None,
               velocity: Floats | None = None, effort: Floats | None = None) -> bytes:
        """The serialized message at header stamp ``stamp`` [ns]; give exactly the arrays the
        encoder was built with (one value per joint each)."""
        for view, values, what in zip(self._views, (position, velocity, effort),
                                      ("position", "velocity", "effort"), strict=True):
            if view is None:
                if values is not None:
                    raise InputValidationError(f"{what} given, the message was laid out "
                                               f"without it")
            elif values is None:
                raise InputValidationError(f"{what} missing, the message was laid out with it")
            else:
                _put(view, values, what)
        _TIME.pack_into(self._buf, self._stamp, *split_stamp(stamp))
        return bytes(self._buf)


class CommandEncoder(_Encoder):
    """A command of one float64 after its header: ``clutch_msgs/ApplyPressureCommand`` (header,
    ``element``, ``pressure``) for ``CommandEncoder("C1")``, ``clutch_msgs/TurbineTorqueCommand``
    (header, ``torque``) for ``CommandEncoder(None)``. What a controller publishes every tick:
    one stamp and one number written into a prebuilt buffer instead of a message object that
    rclpy serializes (~2 us against ~10 us per command)."""

    def __init__(self, element: str | None, frame_id: str = "") -> None:
        lay = _Layout()
        self._stamp = lay.header(frame_id)
        if element is not None:
            lay.string(element, "element")
        self._value = lay.f64()
        self._done(lay)

    def encode(self, stamp: int, value: float) -> bytes:
        """The serialized command at header stamp ``stamp`` [ns] carrying ``value``."""
        buf = self._buf
        try:
            _F64.pack_into(buf, self._value, value)
        except struct.error as exc:
            raise InputValidationError(f"command value {value!r} is not a float64: {exc}") from exc
        _TIME.pack_into(buf, self._stamp, *split_stamp(stamp))
        return bytes(buf)


#: the fields of ``clutch_msgs/RigDiagnostics`` after its header, in wire order, with their
#: struct codes: float64 d, uint64 Q, uint32 I, bool ?, string s
RIG_DIAGNOSTICS_FIELDS = (
    ("sim_time", "d"), ("real_time_factor", "d"), ("steps", "Q"), ("deadline_misses", "Q"),
    ("step_time_p50", "d"), ("step_time_p99", "d"), ("commands_accepted", "Q"),
    ("commands_rejected", "Q"), ("command_timeout", "?"), ("status", "s"),
    ("state_subscribers", "I"), ("event_subscribers", "I"), ("diagnostics_subscribers", "I"),
    ("commands_not_in_control", "Q"), ("pressure_controller", "s"), ("torque_controller", "s"),
    ("qos_incompatible", "I"), ("commands_dropped", "Q"), ("commands_admitted_peak", "I"),
    ("commands_waiting_peak", "I"))
_STRUCTS = {c: struct.Struct("<" + c) for c in "dQI?"}


def _refuse_fields(values: Mapping[str, Any]) -> None:
    wrong = sorted({n for n, _c in RIG_DIAGNOSTICS_FIELDS} ^ set(values))
    raise InputValidationError(f"RigDiagnostics fields missing or unknown: {wrong}")


class RigDiagnosticsEncoder:
    """``clutch_msgs/RigDiagnostics`` written field by field (its three strings make the layout
    differ from message to message): what the sim publishes at ``diagnostics_rate``, on its
    physics thread. Building the rclpy message (22 checked field setters) and having rclpy
    serialize it cost ~0.2 ms of that thread after a sleep; this ~10 us.

    :attr:`padding` and :attr:`size`: the padding runs and the length of the last message
    encoded (the wire test's view of it)."""

    def __init__(self, frame_id: str = "") -> None:
        lay = _Layout()
        self._stamp = lay.header(frame_id)
        self._head = bytes(lay.buf)
        self._head_padding = tuple(lay.padding)
        self.padding: tuple[tuple[int, int], ...] = ()
        self.size = 0

    def encode(self, stamp: int, **values: Any) -> bytes:
        """The serialized message at header stamp ``stamp`` [ns]; ``values``: every field of
        :data:`RIG_DIAGNOSTICS_FIELDS` by name (a missing or extra one is refused)."""
        if len(values) != len(RIG_DIAGNOSTICS_FIELDS):
            _refuse_fields(values)
        lay = _Layout(self._head, self._head_padding)
        _TIME.pack_into(lay.buf, self._stamp, *split_stamp(stamp))
        for name, code in RIG_DIAGNOSTICS_FIELDS:
            try:
                value = values[name]
            except KeyError:
                _refuse_fields(values)
            if code == "s":
                lay.string(value, f"RigDiagnostics {name}", InputValidationError)
            else:
                lay.packed(_STRUCTS[code], value, f"RigDiagnostics {name}")
        self.padding = tuple(lay.padding)
        self.size = len(lay.buf)
        return bytes(lay.buf)
