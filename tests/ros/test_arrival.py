"""ArrivalFlags (nodes/arrival.py): rcl's new-message callback, compiled, flags a subscription
when a message arrives over Fast DDS; a reader that clears the flag and takes misses nothing
(a real publisher and subscription in a peer process on an isolated domain)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import clutch_rig

from .conftest import PEERS


def test_a_message_sets_the_flag_and_a_quiet_topic_does_not(spawn, python, ros_domain_env,
                                                              tmp_path: Path) -> None:
    out = tmp_path / "arrival.json"
    src = str(Path(clutch_rig.__file__).resolve().parents[1])  # the package under test
    env = {**ros_domain_env, "PYTHONPATH": os.pathsep.join(
        [src, *filter(None, [ros_domain_env.get("PYTHONPATH")])])}
    proc = spawn(python, PEERS / "arrival_peer.py", out, env=env)
    _o, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-3000:]
    doc = json.loads(out.read_text())
    assert doc["ok"], doc["error"]
    assert doc["due_at_start"] is True and doc["taken_at_start"] == []
    assert doc["due_while_quiet"] is False  # nothing sent: nothing to take
    assert doc["due_after_three"] is True
    assert doc["taken_after_three"] == [1.0, 2.0, 3.0]
    assert doc["due_after_take"] is False
    assert doc["due_after_one"] is True and doc["taken_after_one"] == [4.0]
    assert doc["due_after_close"] == [True, True]  # without the callbacks: take every time
