"""The shift controller's partial decoding (clutch_rig/rig/cdr.py) against rclpy's own
serialization of the messages the sim publishes."""

from __future__ import annotations

import math

import pytest

from .conftest import _require_ros

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("names", [["C1"], ["B1", "C1", "C2"], ["a", "bb", "C1", "dddd", "C"]])
def test_friction_slip_matches_the_serialized_message(names: list[str]) -> None:
    _require_ros()
    from clutch_msgs.msg import FrictionElementState, FrictionElementStates
    from rclpy.serialization import serialize_message

    from clutch_rig.rig.cdr import friction_slip

    m = FrictionElementStates(sim_time=1.2345)
    m.header.frame_id = "odd-length"
    for k, n in enumerate(names):
        m.elements.append(FrictionElementState(
            name=n, state=k % 3, slip_speed=10.0 * k + 0.5, transmitted_torque=-1.0,
            holding_torque=2.0, shearing_torque=math.nan, normal_force=3.0,
            apply_pressure=4.0, friction_coefficient=0.1))
    raw = serialize_message(m)
    t, slip = friction_slip(raw, b"C1")
    assert t == 1.2345
    assert slip == 10.0 * names.index("C1") + 0.5
    assert friction_slip(raw, b"X9") == (1.2345, None)


def test_clock_and_bad_bytes() -> None:
    _require_ros()
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from clutch_rig.rig.cdr import CdrError, clock_time, friction_slip

    c = Clock()
    c.clock.sec, c.clock.nanosec = 12, 345_000_000
    assert clock_time(serialize_message(c)) == (12, 345_000_000)
    with pytest.raises(CdrError):
        friction_slip(b"\x00\x01\x00\x00\x01", b"C1")
    with pytest.raises(CdrError):
        clock_time(b"\x00")
