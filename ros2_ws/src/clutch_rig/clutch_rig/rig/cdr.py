"""Partial decoding of serialized ``clutch_msgs/FrictionElementStates`` (no ROS import).

A controller whose law reads one number of the 1 kHz friction stream (the C1 slip speed of the
slip-triggered ramp) subscribes with ``raw=True`` and reads that number out of the CDR bytes:
no Python message object is built for the 7 floats x N elements it does not read.

Layout (OMG CDR, the encapsulation header's second byte says the byte order; alignment counted
from the end of the 4-byte header): ``header.stamp`` (int32 sec, uint32 nanosec),
``header.frame_id`` (uint32 length incl. NUL, bytes), ``sim_time`` (float64), ``elements``
(uint32 count, then per element: ``name`` string, ``state`` uint8, 7 float64 of which
``slip_speed`` is the first). ``clutch_msgs/msg/FrictionElementState.msg`` defines the order;
``tests/ros/test_lean_controller.py`` checks this against rclpy's own serialization.
"""

from __future__ import annotations

import struct

__all__ = ["CdrError", "clock_time", "friction_slip"]

_FLOATS_PER_ELEMENT = 7  # slip_speed .. friction_coefficient


class CdrError(ValueError):
    """The bytes are not a FrictionElementStates message."""


def _align(off: int, n: int) -> int:
    return off + (-off) % n


def friction_slip(raw: bytes, element: bytes) -> tuple[float, float | None]:
    """(sim_time, slip speed of ``element``) from a serialized FrictionElementStates; the slip is
    None when the message has no such element."""
    if len(raw) < 4 or raw[1] not in (0, 1):
        raise CdrError("not a CDR encapsulation")
    e = "<" if raw[1] == 1 else ">"
    u32 = struct.Struct(e + "I").unpack_from
    f64 = struct.Struct(e + "d").unpack_from
    body = memoryview(raw)[4:]
    try:
        off = 8  # stamp
        (n,) = u32(body, off)
        off = _align(off + 4 + n, 8)
        (sim_time,) = f64(body, off)
        off += 8
        (count,) = u32(body, off)
        off += 4
        for _ in range(count):
            off = _align(off, 4)
            (n,) = u32(body, off)
            name = bytes(body[off + 4:off + 3 + n])  # without the NUL
            off = _align(off + 4 + n + 1, 8)  # + state (uint8)
            if name == element:
                (slip,) = f64(body, off)
                return sim_time, slip
            off += 8 * _FLOATS_PER_ELEMENT
    except struct.error as exc:
        raise CdrError(f"truncated FrictionElementStates ({len(raw)} bytes)") from exc
    return sim_time, None


def clock_time(raw: bytes) -> tuple[int, int]:
    """(sec, nanosec) of a serialized ``rosgraph_msgs/Clock``."""
    if len(raw) < 12 or raw[1] not in (0, 1):
        raise CdrError(f"not a serialized Clock ({len(raw)} bytes)")
    sec, nanosec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    return sec, nanosec
