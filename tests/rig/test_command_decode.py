"""The sim's command readers of clutch_rig/rig/commands.py (``decode_pressure``,
``decode_torque``) against rclpy's own serialization (``rclpy.serialization.serialize_message``,
rmw_fastrtps_cpp) of the same messages: they read the element and pressure (torque) that
``deserialize_message`` reads, for any header, element name and value; bytes they do not know
(truncated, another encapsulation, a bad string) give None, never a wrong value, and the intake
then deserializes them with rclpy."""

from __future__ import annotations

import math

import pytest
from clutch_msgs.msg import ApplyPressureCommand, TurbineTorqueCommand
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from clutch_rig.rig.commands import (
    PressureCommand,
    TorqueCommand,
    decode_pressure,
    decode_torque,
)

_floats = st.floats(allow_nan=True, allow_infinity=True)
_text = st.text(max_size=40)


def _pressure(frame_id: str, element: str, pressure: float, sec: int = 0) -> bytes:
    m = ApplyPressureCommand(element=element, pressure=pressure)
    m.header.frame_id = frame_id
    m.header.stamp.sec = sec
    m.header.stamp.nanosec = 123
    return bytes(serialize_message(m))


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


@settings(max_examples=200, deadline=None)
@given(frame_id=_text, element=_text, pressure=_floats, sec=st.integers(-2**31, 2**31 - 1))
def test_pressure_reads_what_rclpy_reads(frame_id: str, element: str, pressure: float,
                                         sec: int) -> None:
    raw = _pressure(frame_id, element, pressure, sec)
    ref = deserialize_message(raw, ApplyPressureCommand)
    got = decode_pressure(raw)
    assert isinstance(got, PressureCommand)
    assert got.element == ref.element and _same(got.pressure, ref.pressure)


@settings(max_examples=200, deadline=None)
@given(frame_id=_text, torque=_floats)
def test_torque_reads_what_rclpy_reads(frame_id: str, torque: float) -> None:
    m = TurbineTorqueCommand(torque=torque)
    m.header.frame_id = frame_id
    raw = bytes(serialize_message(m))
    got = decode_torque(raw)
    assert isinstance(got, TorqueCommand)
    assert _same(got.torque, deserialize_message(raw, TurbineTorqueCommand).torque)


def test_a_long_element_name() -> None:
    name = "x" * 1_000_000
    got = decode_pressure(_pressure("", name, 5.0))
    assert got == PressureCommand(name, 5.0)


def test_truncated_bytes_are_not_read() -> None:
    raw = _pressure("base", "C1", 1.5e5)
    # the whole message minus any tail: the pressure (or a string) would run past the end
    for cut in range(len(raw) - 1, -1, -1):
        assert decode_pressure(raw[:cut]) is None, cut
    t = bytes(serialize_message(TurbineTorqueCommand(torque=1.0)))
    for cut in range(len(t) - 1, -1, -1):
        assert decode_torque(t[:cut]) is None, cut


@pytest.mark.parametrize("mutate", ["big_endian", "string_without_nul", "huge_length",
                                    "bad_utf8"])
def test_bytes_it_does_not_know_are_not_read(mutate: str) -> None:
    raw = bytearray(_pressure("", "C1", 2.0))
    # layout (XCDR1 LE): 4 encapsulation, 8 stamp, frame_id length 1 at 12 + NUL at 16,
    # element length 3 at 20 + "C1\0" at 24, pressure 8-aligned at 4 + 24
    assert raw[20:24] == (3).to_bytes(4, "little") and raw[24:27] == b"C1\x00"
    if mutate == "big_endian":
        raw[1] = 0x00
    elif mutate == "string_without_nul":
        raw[26] = ord("x")
    elif mutate == "huge_length":
        raw[20:24] = (2**31).to_bytes(4, "little")
    else:
        raw[24] = 0xFF
    assert decode_pressure(bytes(raw)) is None


@pytest.mark.parametrize("value", [0.0, -0.0, 60.0, -1.5e300, math.inf, math.nan])
def test_an_empty_frame_id_is_read_as_rclpy_reads_it(value: float) -> None:
    """The rig's publishers send an empty frame_id: the readers' shortcut for that layout (the
    torque at byte 20, the element's length at byte 20) reads what rclpy reads; any stamp."""
    for sec in (0, -1, 2**31 - 1):
        raw = _pressure("", "C1", value, sec)
        got = decode_pressure(raw)
        ref = deserialize_message(raw, ApplyPressureCommand)
        assert got is not None and got.element == ref.element == "C1"
        assert _same(got.pressure, ref.pressure)
        m = TurbineTorqueCommand(torque=value)
        m.header.stamp.sec = sec
        raw = bytes(serialize_message(m))
        assert len(raw) == 28  # the layout the shortcut reads (XCDR1, empty frame_id)
        t = decode_torque(raw)
        assert t is not None and _same(t.torque, deserialize_message(raw,
                                                                     TurbineTorqueCommand).torque)
