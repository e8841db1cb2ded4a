"""The ROS 2 stack is real: two processes exchange a clutch_msgs message over Fast DDS."""

from __future__ import annotations

import json

import pytest

from .conftest import PEERS

pytestmark = pytest.mark.ros


def test_message_crosses_process_boundary(spawn, python) -> None:
    talker = spawn(python, PEERS / "talker.py", "/clutch_rig/test_events")
    # 120 s: two Python start-ups and discovery on a machine that may be loaded
    listener = spawn(python, PEERS / "listener.py", "/clutch_rig/test_events", "5", "120")
    out, err = listener.communicate(timeout=180)
    assert talker.poll() is None, f"talker died: {talker.stderr.read() if talker.stderr else ''}"
    assert listener.returncode == 0, f"no message arrived within 120 s; stderr: {err}"
    msgs = [json.loads(line) for line in out.splitlines() if line.strip()]
    assert len(msgs) >= 5
    # Field values survive CDR serialisation exactly (they are binary64 values set by the talker).
    assert all(m["element"] == "C1" for m in msgs)
    assert all(m["shearing_torque"] == 123.5 and m["holding_torque"] == 456.25 for m in msgs)


def test_wrong_topic_receives_nothing(spawn, python) -> None:
    """Control: the listener on another topic must time out, so the test above can fail."""
    spawn(python, PEERS / "talker.py", "/clutch_rig/test_events")
    listener = spawn(python, PEERS / "listener.py", "/clutch_rig/other_topic", "1", "4")
    _out, _err = listener.communicate(timeout=30)
    assert listener.returncode == 2
