"""The message encoders of clutch_rig/rig/cdr_write.py against rclpy's own serialization
(``rclpy.serialization.serialize_message`` / ``deserialize_message``, rmw_fastrtps_cpp) of equal
messages.

What "equal bytes" means here, from what rmw_fastrtps does (seen in the bytes it returns): its
alignment padding bytes are not written (they hold whatever its buffer held before: heap
pointers, other strings), so the comparison puts zero at the padding positions the encoder
declares, after checking that each declared run is an alignment gap (under 8 bytes, ending at a
4-aligned payload offset) and that the encoder wrote zeros there. And ``serialize_message``
returns as many bytes as Fast CDR's size estimate, which counts the 8-alignment of an empty
float64 sequence that is never written: with an empty float array its output is longer by the
unwritten tail. So: rclpy's bytes, padding zeroed, start with the encoder's bytes; they are as
long when no float64 sequence is empty; rclpy reads the encoder's bytes back to the same values;
and one byte fewer is not a message any more (the encoder's bytes end where the message ends).
Over DDS (two participants of this process): ``publish(bytes)`` sends the encoder's bytes as they
are, and a typed publish of the equal message puts exactly the encoder's bytes (padding aside)
on the wire, with no size-estimate tail.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clutch_rig.errors import ConfigError, InputValidationError
from clutch_rig.rig.cdr_write import (
    ENCAPSULATION,
    FRICTION_FIELDS,
    RIG_DIAGNOSTICS_FIELDS,
    ClockEncoder,
    CommandEncoder,
    FrictionElementStatesEncoder,
    JointStateEncoder,
    PowertrainStateEncoder,
    RigDiagnosticsEncoder,
    stamp_ns,
)

pytestmark = pytest.mark.ros

try:
    from builtin_interfaces.msg import Time
    from clutch_msgs.msg import (
        ApplyPressureCommand,
        FrictionElementState,
        FrictionElementStates,
        PowertrainState,
        RigDiagnostics,
        TurbineTorqueCommand,
    )
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
except ImportError as _exc:  # pragma: no cover - environment guard
    pytest.fail(f"ROS 2 environment not active ({_exc}); run the suite with scripts/test",
                pytrace=False)

NS = 1_000_000_000
#: special values every float slot gets in some period
SPECIAL = (math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, -1.7976931348623157e308)
#: stamps at the int32 seconds limits of builtin_interfaces/Time and around a second
STAMPS = (0, 1, NS - 1, NS, -1, -(2**31) * NS, 2**31 * NS - 1, 1_765_000_000_123_456_789)
#: the names of the 13-DOF rig (clutch_rig.powertrain: 13 coordinates) and a 22-shaft list
AT13_LIKE = [f"coordinate_{i}" for i in range(13)]
SHAFTS_22 = [f"shaft_{i:02d}_between_members" for i in range(22)]
LONG = "element_" + "x" * 300  # longer than any small-string optimisation or 256-byte count
NAMES = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=40)


def _bits(values: Sequence[float]) -> list[int]:
    """The float64 bit patterns (NaN and -0.0 compared exactly)."""
    return np.asarray(values, dtype="<f8").view("<u8").tolist()


def _time(ns: int) -> Time:
    sec, nsec = divmod(ns, NS)
    return Time(sec=sec, nanosec=nsec)


def _padding_zeroed(theirs: bytes, ours: bytes, enc: Any) -> bytearray:
    """``theirs`` with zeros at the padding runs the encoder declares, once each run is checked
    to be one (an alignment gap, zero in ``ours``)."""
    out = bytearray(theirs)
    assert isinstance(ours, bytes) and len(ours) == enc.size
    assert ours[:4] == ENCAPSULATION == out[:4]
    for off, n in enc.padding:
        assert 0 < n < 8 and (off + n - 4) % 4 == 0, (off, n)
        assert ours[off:off + n] == bytes(n)
        if off + n <= len(out):
            out[off:off + n] = bytes(n)
    return out


def _assert_wire(ours: bytes, enc: Any, msg: Any, empty_float_seq: bool) -> None:
    """``ours`` is rclpy's serialization of ``msg`` (see the module docstring)."""
    theirs = _padding_zeroed(serialize_message(msg), ours, enc)
    if empty_float_seq:
        assert len(theirs) >= len(ours)
    else:
        assert len(theirs) == len(ours)
    assert bytes(theirs[:len(ours)]) == ours
    with pytest.raises(Exception, match="deserializ"):
        deserialize_message(ours[:-1], type(msg))


def _values(rng: np.random.Generator, n: int, period: int) -> np.ndarray:
    v = rng.normal(scale=10.0 ** rng.integers(-3, 6), size=n)
    if n:
        v[rng.integers(n)] = SPECIAL[period % len(SPECIAL)]
    return v


# -- PowertrainState ----------------------------------------------------------------------------

def _state_msg(stamp: int, t: float, phase: int, coords: list[str], shafts: list[str],
               arrays: list[np.ndarray], frame_id: str) -> PowertrainState:
    m = PowertrainState(sim_time=t, phase=phase, coordinate_names=coords, shaft_names=shafts)
    m.header.stamp = _time(stamp)
    m.header.frame_id = frame_id
    m.angle, m.angular_velocity, m.angular_acceleration, m.shaft_torque = (
        a.tolist() for a in arrays)
    return m


def _check_state(raw: bytes | PowertrainState, want: PowertrainState) -> None:
    got = raw if isinstance(raw, PowertrainState) else deserialize_message(raw, PowertrainState)
    assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == (
        want.header.stamp.sec, want.header.stamp.nanosec, want.header.frame_id)
    assert _bits([got.sim_time]) == _bits([want.sim_time]) and got.phase == want.phase
    assert list(got.coordinate_names) == list(want.coordinate_names)
    assert list(got.shaft_names) == list(want.shaft_names)
    for f in ("angle", "angular_velocity", "angular_acceleration", "shaft_torque"):
        assert _bits(getattr(got, f)) == _bits(getattr(want, f)), f


@pytest.mark.parametrize(("coords", "shafts", "frame_id"), [
    ([], [], ""),
    (["a"], ["bb", "ccc"], "odd"),
    (AT13_LIKE, SHAFTS_22, ""),
    (AT13_LIKE, [], "base_link"),
    ([LONG, "é", "二档"], SHAFTS_22[:5], "x" * 7),
])
def test_powertrain_state_equals_rclpy(coords: list[str], shafts: list[str],
                                       frame_id: str) -> None:
    enc = PowertrainStateEncoder(coords, shafts, frame_id)
    rng = np.random.default_rng(len(coords) * 100 + len(shafts))
    n, m = len(coords), len(shafts)
    for period in range(12):  # one encoder, many periods: no value of an earlier one stays
        arrays = [_values(rng, n, period + k) for k in range(3)] + [_values(rng, m, period)]
        stamp = STAMPS[period % len(STAMPS)]
        t = float(rng.normal()) if period % 4 else SPECIAL[period % len(SPECIAL)]
        phase = (0, 1, 2, 3, 4, 5, 255)[period % 7]
        raw = enc.encode(stamp, t, phase, *arrays)
        msg = _state_msg(stamp, t, phase, coords, shafts, arrays, frame_id)
        _assert_wire(raw, enc, msg, empty_float_seq=(n == 0 or m == 0))
        _check_state(raw, msg)


@settings(max_examples=60, deadline=None)
@given(coords=st.lists(NAMES, max_size=15), shafts=st.lists(NAMES, max_size=24),
       data=st.data())
def test_powertrain_state_any_names_and_floats(coords: list[str], shafts: list[str],
                                              data: st.DataObject) -> None:
    enc = PowertrainStateEncoder(coords, shafts)
    floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
    arrays = [np.array(data.draw(st.lists(floats, min_size=k, max_size=k)), dtype=np.float64)
              for k in (len(coords),) * 3 + (len(shafts),)]
    stamp = data.draw(st.integers(-(2**31) * NS, 2**31 * NS - 1))
    t, phase = data.draw(floats), data.draw(st.integers(0, 255))
    raw = enc.encode(stamp, t, phase, *arrays)
    msg = _state_msg(stamp, t, phase, coords, shafts, arrays, "")
    _assert_wire(raw, enc, msg, empty_float_seq=not (coords and shafts))
    _check_state(raw, msg)


def test_powertrain_state_takes_lists_and_refuses_bad_input() -> None:
    enc = PowertrainStateEncoder(["a", "b"], ["s"])
    good = ([1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0])
    first = enc.encode(5, 0.5, 2, *good)
    bad: list[tuple[Any, ...]] = [
        (5, 0.5, 2, [1.0], *good[1:]),  # one value short
        (5, 0.5, 2, *good[:3], 7.0),  # one number instead of a one-element array
        (5, 0.5, 2, *good[:3], [7.0, 8.0]),
        (5, 0.5, 256, *good),  # phase is a uint8
        (5, 0.5, -1, *good),
        (5, "0.5", 2, *good),
        (2**31 * NS, 0.5, 2, *good),  # beyond int32 seconds
        (-(2**31) * NS - 1, 0.5, 2, *good),
        (5.0, 0.5, 2, *good),  # the stamp is integer nanoseconds
    ]
    for args in bad:
        with pytest.raises(InputValidationError):
            enc.encode(*args)
    assert enc.encode(5, 0.5, 2, *good) == first  # a refused period changes nothing after it


@pytest.mark.parametrize(("args", "match"), [
    ((["a", "b\x00c"], []), "NUL"),
    (("ab", []), "not one string"),
    (([1], []), "must be a string"),
    (([], ["s"], "fr\x00me"), "NUL"),
])
def test_powertrain_state_bad_names_are_refused(args: tuple[Any, ...], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        PowertrainStateEncoder(*args)


# -- FrictionElementStates ----------------------------------------------------------------------

def _friction_msg(stamp: int, t: float, names: list[str], states: list[int],
                  values: np.ndarray, frame_id: str = "") -> FrictionElementStates:
    m = FrictionElementStates(sim_time=t)
    m.header.stamp = _time(stamp)
    m.header.frame_id = frame_id
    m.elements = [FrictionElementState(name=n, state=s,
                                       **dict(zip(FRICTION_FIELDS, row.tolist(), strict=True)))
                  for n, s, row in zip(names, states, values, strict=True)]
    return m


def _check_friction(raw: bytes, want: FrictionElementStates) -> None:
    got = deserialize_message(raw, FrictionElementStates)
    assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == (
        want.header.stamp.sec, want.header.stamp.nanosec, want.header.frame_id)
    assert _bits([got.sim_time]) == _bits([want.sim_time])
    assert len(got.elements) == len(want.elements)
    for g, w in zip(got.elements, want.elements, strict=True):
        assert (g.name, g.state) == (w.name, w.state)
        assert _bits([getattr(g, f) for f in FRICTION_FIELDS]) == _bits(
            [getattr(w, f) for f in FRICTION_FIELDS])


def test_friction_field_order_is_the_message_definition() -> None:
    # clutch_msgs/msg/FrictionElementState.msg: name, state, then these float64 in this order
    fields = list(FrictionElementState.get_fields_and_field_types().items())
    assert fields[:2] == [("name", "string"), ("state", "uint8")]
    assert fields[2:] == [(f, "double") for f in FRICTION_FIELDS]


@pytest.mark.parametrize(("names", "frame_id"), [
    ([], ""),
    (["C1"], ""),
    (["C1", "B1"], "f"),
    (["a", "bb", "C1", "dddd", "C", "eeeee", "ffffff", "ggggggg"], ""),  # every name padding
    ([LONG, "B1", "é"], "frame"),
    ([f"clutch_{i}" for i in range(13)], ""),
])
def test_friction_states_equal_rclpy(names: list[str], frame_id: str) -> None:
    enc = FrictionElementStatesEncoder(names, frame_id)
    rng = np.random.default_rng(len(names))
    k = len(FRICTION_FIELDS)
    for period in range(12):
        values = _values(rng, len(names) * k, period).reshape(len(names), k)
        states = [int(s) for s in rng.integers(0, 3, size=len(names))]
        if names and period == 5:
            states[0] = 255
        stamp = STAMPS[period % len(STAMPS)]
        t = float(rng.uniform(0, 3))
        raw = enc.encode(stamp, t, states, values)
        msg = _friction_msg(stamp, t, names, states, values, frame_id)
        _assert_wire(raw, enc, msg, empty_float_seq=False)
        _check_friction(raw, msg)
        # the same numbers as rows of Python floats (the way the sim has them per element)
        assert enc.encode(stamp, t, tuple(states), [tuple(r) for r in values.tolist()]) == raw


def test_friction_states_from_element_snapshots_equal_the_rows() -> None:
    """``encode_elements`` (the sim's path: snapshots, a code table and the areas) gives the bytes
    ``encode`` gives for the rows the sim used to build: the pressure force / area, NaN where
    the area is 0 or None, the state through the code table."""
    from clutch_rig.engine import ElementSnapshot
    from clutch_rig.state import ClutchState

    names = ["C1", "B1", "K3"]
    enc = FrictionElementStatesEncoder(names)
    codes = {ClutchState.STUCK: 0, ClutchState.SLIPPING: 1, ClutchState.OPEN: 2}
    areas: list[float | None] = [0.02, 0.0, None]
    rng = np.random.default_rng(3)
    for period, states in enumerate([(ClutchState.STUCK, ClutchState.SLIPPING, ClutchState.OPEN),
                                     (ClutchState.OPEN, ClutchState.STUCK, ClutchState.STUCK)]):
        v = rng.normal(size=(3, 6)) * 100.0
        v[0, 3] = math.nan  # tint while not stuck
        elements = [ElementSnapshot(name=n, state=s, slip=r[0], torque=r[1], tst=r[2], tint=r[3],
                                    normal_force=r[4], mu=r[5])
                    for n, s, r in zip(names, states, v.tolist(), strict=True)]
        rows = [(e.slip, e.torque, e.tst, e.tint, e.normal_force,
                 e.normal_force / a if a else math.nan, e.mu)
                for e, a in zip(elements, areas, strict=True)]
        stamp, t = STAMPS[period], 0.25 * period
        raw = enc.encode_elements(stamp, t, elements, codes, areas)
        assert raw == enc.encode(stamp, t, [codes[s] for s in states], rows)
        _check_friction(raw, _friction_msg(stamp, t, names, [codes[s] for s in states],
                                           np.array(rows), ""))
    with pytest.raises(InputValidationError):  # one snapshot short
        enc.encode_elements(7, 1.0, elements[:2], codes, areas)
    with pytest.raises(InputValidationError):  # a state the table does not know
        enc.encode_elements(7, 1.0, elements, {}, areas)


@settings(max_examples=60, deadline=None)
@given(names=st.lists(NAMES, max_size=8), data=st.data())
def test_friction_states_any_names_and_floats(names: list[str], data: st.DataObject) -> None:
    enc = FrictionElementStatesEncoder(names)
    floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
    n = len(names) * len(FRICTION_FIELDS)
    values = np.array(data.draw(st.lists(floats, min_size=n, max_size=n)),
                      dtype=np.float64).reshape(len(names), len(FRICTION_FIELDS))
    states = data.draw(st.lists(st.integers(0, 255), min_size=len(names), max_size=len(names)))
    stamp, t = data.draw(st.integers(-(2**31) * NS, 2**31 * NS - 1)), data.draw(floats)
    raw = enc.encode(stamp, t, states, values)
    msg = _friction_msg(stamp, t, names, states, values)
    _assert_wire(raw, enc, msg, empty_float_seq=False)
    _check_friction(raw, msg)


def test_friction_states_refuse_bad_input() -> None:
    enc = FrictionElementStatesEncoder(["C1", "B1"])
    values = np.arange(14.0).reshape(2, 7)
    first = enc.encode(7, 1.0, [0, 1], values)
    for states, vals in [([0, 1], values[:1]), ([0, 1], values.ravel()), ([0, 1], values[:, :6]),
                         ([0], values), ([0, 1, 2], values), ([0, 256], values),
                         ([0, -1], values), ([0, 1.5], values), ([0, 1], 3.0),
                         ([0, 1], [["x"] * 7] * 2), ([0, 1], [[1.0] * 7, [1.0] * 6])]:
        with pytest.raises(InputValidationError):
            enc.encode(7, 1.0, states, vals)
    with pytest.raises(InputValidationError, match="int32"):
        enc.encode(2**31 * NS, 1.0, [0, 1], values)
    assert enc.encode(7, 1.0, [0, 1], values) == first
    with pytest.raises(ConfigError, match="NUL"):
        FrictionElementStatesEncoder(["C\x001"])
    with pytest.raises(ConfigError, match="sequence of strings"):
        FrictionElementStatesEncoder("C1")


# -- JointState, Clock --------------------------------------------------------------------------

@pytest.mark.parametrize("names", [[], ["j"], AT13_LIKE, SHAFTS_22, [LONG, "a", "bc"]])
@pytest.mark.parametrize("present", [(True, True, True), (True, True, False),
                                     (True, False, False), (False, False, True)])
def test_joint_state_equals_rclpy(names: list[str], present: tuple[bool, bool, bool]) -> None:
    enc = JointStateEncoder(names, position=present[0], velocity=present[1], effort=present[2],
                            frame_id="joints" if len(names) % 2 else "")
    rng = np.random.default_rng(len(names))
    for period in range(8):
        arrays = [_values(rng, len(names), period + k) if p else None
                  for k, p in enumerate(present)]
        stamp = STAMPS[period % len(STAMPS)]
        raw = enc.encode(stamp, *arrays)
        msg = JointState(name=names)
        msg.header.stamp = _time(stamp)
        msg.header.frame_id = enc_frame = "joints" if len(names) % 2 else ""
        for f, a in zip(("position", "velocity", "effort"), arrays, strict=True):
            setattr(msg, f, [] if a is None else a.tolist())
        _assert_wire(raw, enc, msg, empty_float_seq=not (names and all(present)))
        got = deserialize_message(raw, JointState)
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (
            msg.header.stamp.sec, msg.header.stamp.nanosec)
        assert got.header.frame_id == enc_frame and list(got.name) == names
        for f in ("position", "velocity", "effort"):
            assert _bits(getattr(got, f)) == _bits(getattr(msg, f)), f


def test_joint_state_refuses_arrays_it_was_not_laid_out_for() -> None:
    enc = JointStateEncoder(["a", "b"], effort=False)
    with pytest.raises(InputValidationError, match="effort given"):
        enc.encode(0, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    with pytest.raises(InputValidationError, match="velocity missing"):
        enc.encode(0, [1.0, 2.0])
    with pytest.raises(InputValidationError, match="position has 3 values"):
        enc.encode(0, [1.0, 2.0, 3.0], [3.0, 4.0])
    with pytest.raises(ConfigError, match="NUL"):
        JointStateEncoder(["a\x00"])


@pytest.mark.parametrize("stamp", STAMPS)
def test_clock_equals_rclpy(stamp: int) -> None:
    raw = ClockEncoder().encode(stamp)
    assert raw == serialize_message(Clock(clock=_time(stamp)))  # no padding in a Clock
    got = deserialize_message(raw, Clock).clock
    assert got.sec * NS + got.nanosec == stamp


def test_clock_refuses_stamps_beyond_int32_seconds() -> None:
    for bad in (2**31 * NS, -(2**31) * NS - 1):
        with pytest.raises(InputValidationError, match="int32"):
            ClockEncoder().encode(bad)
    not_an_int: Any = 1.5
    with pytest.raises(InputValidationError, match="integer"):
        ClockEncoder().encode(not_an_int)


# -- commands (the shift controller's) ---------------------------------------------------------
@pytest.mark.parametrize("element", ["C1", "B1", "", "é", LONG])
@pytest.mark.parametrize("frame_id", ["", "odd"])
def test_pressure_command_equals_rclpy(element: str, frame_id: str) -> None:
    from clutch_rig.rig.commands import decode_pressure

    enc = CommandEncoder(element, frame_id)
    for k, (stamp, value) in enumerate(zip(STAMPS, (*SPECIAL, 1.5e6), strict=False)):
        raw = enc.encode(stamp, value)
        msg = ApplyPressureCommand(element=element, pressure=value)
        msg.header.stamp, msg.header.frame_id = _time(stamp), frame_id
        _assert_wire(raw, enc, msg, empty_float_seq=False)
        got = deserialize_message(raw, ApplyPressureCommand)
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == divmod(stamp, NS), k
        assert got.element == element and _bits([got.pressure]) == _bits([value])
        read = decode_pressure(raw)  # the sim's partial reader sees the same command
        assert read is not None and read.element == element
        assert _bits([read.pressure]) == _bits([value])


@pytest.mark.parametrize("frame_id", ["", "odd", "x" * 7])
def test_torque_command_equals_rclpy(frame_id: str) -> None:
    from clutch_rig.rig.commands import decode_torque

    enc = CommandEncoder(None, frame_id)
    for stamp, value in zip(STAMPS, (*SPECIAL, -250.0), strict=False):
        raw = enc.encode(stamp, value)
        msg = TurbineTorqueCommand(torque=value)
        msg.header.stamp, msg.header.frame_id = _time(stamp), frame_id
        _assert_wire(raw, enc, msg, empty_float_seq=False)
        read = decode_torque(raw)
        assert read is not None and _bits([read.torque]) == _bits([value])


def test_command_refuses_bad_input() -> None:
    enc = CommandEncoder("C1")
    not_a_float: Any = "1e5"
    with pytest.raises(InputValidationError, match="float64"):
        enc.encode(0, not_a_float)
    with pytest.raises(InputValidationError, match="int32"):
        enc.encode(2**31 * NS, 1.0)
    with pytest.raises(ConfigError, match="NUL"):
        CommandEncoder("C\x001")
    bad_name: Any = 1
    with pytest.raises(ConfigError, match="must be a string"):
        CommandEncoder(bad_name)


# -- RigDiagnostics (the sim's, at diagnostics_rate) -------------------------------------------
_DIAG_TYPES = {"d": "double", "Q": "uint64", "I": "uint32", "?": "boolean", "s": "string"}


def test_rig_diagnostics_field_order_is_the_message_definition() -> None:
    # clutch_msgs/msg/RigDiagnostics.msg: header, then these fields in this order
    fields = list(RigDiagnostics.get_fields_and_field_types().items())
    assert fields[0] == ("header", "std_msgs/Header")
    assert fields[1:] == [(n, _DIAG_TYPES[c]) for n, c in RIG_DIAGNOSTICS_FIELDS]


def _diag_values(k: int, texts: tuple[str, str, str]) -> dict[str, Any]:
    """Every field of RigDiagnostics: floats from SPECIAL, integers at their type's limits or
    around them, the three strings (each length moves the alignment of what follows)."""
    ints = {"Q": (0, 1, 2**64 - 1, 2**32, 12345)[k % 5], "I": (0, 1, 2**32 - 1, 7, 65536)[k % 5]}
    out: dict[str, Any] = {}
    strings = iter(texts)
    for i, (name, code) in enumerate(RIG_DIAGNOSTICS_FIELDS):
        out[name] = (SPECIAL[(k + i) % len(SPECIAL)] if code == "d" else
                     bool((k + i) % 2) if code == "?" else
                     next(strings) if code == "s" else ints[code] - (i % 2 if ints[code] else 0))
    return out


@pytest.mark.parametrize("texts", [
    ("", "", ""), ("running", "", ""), ("r", "ab", "abc"), ("é" * 5, LONG, "x" * 7),
    ("diverged: SolverDivergence: non-finite state at t = 1.000000 s",
     "/clutch_rig/shift_controller 01.0f.aa.bb.cc.dd.ee.ff.00.11.22.33.00.00.01.03", ""),
])
@pytest.mark.parametrize("frame_id", ["", "odd"])
def test_rig_diagnostics_equals_rclpy(texts: tuple[str, str, str], frame_id: str) -> None:
    enc = RigDiagnosticsEncoder(frame_id)
    for k, stamp in enumerate(STAMPS):
        values = _diag_values(k, texts)
        raw = enc.encode(stamp, **values)
        msg = RigDiagnostics(**{n: v for n, v in values.items()})
        msg.header.stamp, msg.header.frame_id = _time(stamp), frame_id
        _assert_wire(raw, enc, msg, empty_float_seq=False)
        got = deserialize_message(raw, RigDiagnostics)
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == divmod(stamp, NS), k
        for name, code in RIG_DIAGNOSTICS_FIELDS:
            if code == "d":
                assert _bits([getattr(got, name)]) == _bits([values[name]]), name
            else:
                assert getattr(got, name) == values[name], name


def test_rig_diagnostics_refuses_bad_input() -> None:
    enc = RigDiagnosticsEncoder()
    good = _diag_values(0, ("running", "", ""))
    with pytest.raises(InputValidationError, match=r"missing or unknown.*steps"):
        enc.encode(0, **{n: v for n, v in good.items() if n != "steps"})
    with pytest.raises(InputValidationError, match=r"missing or unknown.*stepz"):
        enc.encode(0, **{**{n: v for n, v in good.items() if n != "steps"}, "stepz": 1})
    with pytest.raises(InputValidationError, match="steps -1"):
        enc.encode(0, **{**good, "steps": -1})
    with pytest.raises(InputValidationError, match="state_subscribers 4294967296"):
        enc.encode(0, **{**good, "state_subscribers": 2**32})
    with pytest.raises(InputValidationError, match="status must be a string"):
        enc.encode(0, **{**good, "status": 3})
    with pytest.raises(InputValidationError, match="NUL"):
        enc.encode(0, **{**good, "torque_controller": "a\x00b"})
    with pytest.raises(InputValidationError, match="int32"):
        enc.encode(2**31 * NS, **good)
    assert deserialize_message(enc.encode(0, **good), RigDiagnostics).status == "running"


def test_stamp_ns_rounds_like_the_sim() -> None:
    # nodes/sim.py _time_msg: divmod(round(t * 1e9), 1e9); 0.1 s is not a binary fraction
    assert stamp_ns(0.1) == 100_000_000
    assert stamp_ns(2.0005) == 2_000_500_000
    assert stamp_ns(1e-10) == 0 and stamp_ns(6e-10) == 1
    assert struct.unpack("<iI", ClockEncoder().encode(stamp_ns(3.25))[4:]) == (3, 250_000_000)


# -- over DDS -----------------------------------------------------------------------------------

@pytest.fixture
def two_participants(monkeypatch: pytest.MonkeyPatch) -> Any:
    """Two rclpy contexts (two Fast DDS participants) of this process on a free localhost-only
    domain."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from tests.ros.conftest import free_domain_id

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    domain = free_domain_id()
    contexts = []
    try:
        for _ in range(2):
            c = rclpy.Context()
            rclpy.init(context=c, domain_id=domain,
                       signal_handler_options=SignalHandlerOptions.NO)
            contexts.append(c)
        yield contexts
    finally:
        for c in contexts:
            c.try_shutdown()


def test_published_bytes_are_the_message_on_the_wire(two_participants: Any) -> None:
    """``Publisher.publish(bytes)`` sends the encoder's bytes unchanged and a typed subscriber
    reads the values; a typed publish of the equal message puts the same bytes on the wire
    (padding aside), exactly as long: the wire has no size-estimate tail, empty arrays too."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL,
                     durability=DurabilityPolicy.VOLATILE)
    pub_ctx, sub_ctx = two_participants
    pub_node = rclpy.create_node("cdr_write_pub", context=pub_ctx)
    sub_node = rclpy.create_node("cdr_write_sub", context=sub_ctx)
    typed: list[PowertrainState] = []
    raw: list[bytes] = []
    sub_node.create_subscription(PowertrainState, "cdr_write_test", typed.append, qos)
    sub_node.create_subscription(PowertrainState, "cdr_write_test", raw.append, qos, raw=True)
    pub = pub_node.create_publisher(PowertrainState, "cdr_write_test", qos)
    executor = SingleThreadedExecutor(context=sub_ctx)
    executor.add_node(sub_node)

    def spin_until(cond: Any, what: str) -> None:
        deadline = time.monotonic() + 60.0  # discovery and delivery on a loaded machine
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            executor.spin_once(timeout_sec=0.05)

    spin_until(lambda: pub.get_subscription_count() == 2, "both subscriptions to match")
    rng = np.random.default_rng(7)
    cases = [([], []), (AT13_LIKE, []), (AT13_LIKE, SHAFTS_22), ([LONG, "é"], ["s"])]
    sent = []
    for k, (coords, shafts) in enumerate(cases):
        enc = PowertrainStateEncoder(coords, shafts)
        arrays = [_values(rng, len(coords), k + i) for i in range(3)]
        arrays.append(_values(rng, len(shafts), k))
        stamp, t, phase = STAMPS[k + 1], float(rng.normal()), k
        ours = enc.encode(stamp, t, phase, *arrays)
        msg = _state_msg(stamp, t, phase, coords, shafts, arrays, "")
        pub.publish(ours)
        pub.publish(msg)
        sent.append((enc, ours, msg))
    spin_until(lambda: len(raw) == len(typed) == 2 * len(cases), "every message")
    for k, (enc, ours, msg) in enumerate(sent):
        assert raw[2 * k] == ours
        _check_state(typed[2 * k], msg)
        _check_state(typed[2 * k + 1], msg)
        assert bytes(_padding_zeroed(raw[2 * k + 1], ours, enc)) == ours
    executor.shutdown()
    pub_node.destroy_node()
    # one participant after the other, the second once it has seen the first leave: destroying
    # a participant while a discovery callback is in flight can spin for ever in Fast DDS 3.2.3
    # (eProsima/Fast-DDS#6513; docs/realtime.md, a teardown that cannot hang the exit)
    deadline = time.monotonic() + 60.0
    while "cdr_write_pub" in sub_node.get_node_names() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    sub_node.destroy_node()
