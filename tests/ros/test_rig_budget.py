"""The rig under its own load (issue 11), with real processes over Fast DDS on an isolated,
localhost-only domain: bounded command ingress under a flood, no false command timeout after a
subscriber is SIGKILLed, and the demo bag's diagnostics carrying the sim's own late count.

Nothing here is timed: each check is on counters (the sim's diagnostics, the peers' counts, the
bag's messages), and each wait is for a condition with a generous timeout.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from .conftest import PEERS
from .test_faults import CONTROLLER, LIB, SIM, Diagnostics, finish

pytestmark = pytest.mark.ros

RECORD = LIB / "record"


def _json_line(proc: subprocess.Popen[str], timeout: float = 180) -> dict:
    out, err = finish(proc, timeout)
    assert proc.returncode == 0, err[-2000:]
    return json.loads(out.strip().splitlines()[-1])


def test_flood_beyond_the_budget_is_dropped_and_counted(spawn, python, tmp_path: Path) -> None:
    """Two publishers send back to back (~10^4 commands/s each, far above a budget of 1 command
    per 1 ms period per kind): every command taken is accepted, rejected or dropped, once."""
    sim = spawn(SIM, "--ros-args", "-p", "auto_start:=false", "-p", "command_timeout:=0.0",
                "-p", "command_budget:=1")
    diag = Diagnostics(spawn, python, tmp_path)
    diag.wait(lambda d: d["status"].startswith("waiting"), "the sim's first diagnostics")
    go = tmp_path / "go"
    floods = [spawn(python, PEERS / "flood_commands.py", 2000, go, f"flood_{k}") for k in (0, 1)]
    go.touch()
    results = [_json_line(p) for p in floods]
    assert all(r["acked"] for r in results), results
    sent = sum(r["sent"] for r in results)
    assert sent > 0
    d = diag.wait(lambda d: d["commands_accepted"] + d["commands_rejected"]
                  + d["commands_dropped"] >= sent, f"{sent} commands counted")
    time.sleep(0)  # (the counters are final: every command was acknowledged, i.e. taken)
    counted = d["commands_accepted"] + d["commands_rejected"] + d["commands_dropped"]
    assert counted == sent, (d, results)
    # a budget of 1: at most 1 command of the topic's holder and 1 of all others per period
    assert d["commands_dropped"] > 0, d
    assert 1 <= d["commands_admitted_peak"] <= 2, d
    # of what was admitted, the second flood's commands were refused (control: the first
    # sender holds each topic) and torques above 1000 N m by their limit
    assert d["commands_rejected"] >= d["commands_not_in_control"] > 0, d
    assert sim.poll() is None
    diag.close()
    sim.terminate()
    _o, err = finish(sim)
    assert "Traceback" not in err, err[-2000:]


def test_killed_subscriber_fakes_no_command_timeout(spawn, python, tmp_path: Path) -> None:
    """The controller keeps sending; the recorder (a reliable, transient-local subscriber of the
    events and diagnostics) is SIGKILLed; the sim's command_timeout stays false for the next 5000
    loop periods (5 s at real time), and the sim keeps running."""
    sim = spawn(SIM)
    ctl = spawn(CONTROLLER)
    rec = spawn(RECORD, "-o", tmp_path / "rig.mcap")
    diag = Diagnostics(spawn, python, tmp_path)
    d = diag.wait(lambda d: d["pressure_controller"].startswith("/clutch_rig/shift_controller ")
                  and d["state_subscribers"] >= 1 and d["event_subscribers"] >= 1
                  and not d["command_timeout"],
                  "the controller in control and the recorder subscribed")
    steps_at_kill = d["steps"]
    rec.send_signal(signal.SIGKILL)
    rec.wait(timeout=30)
    d = diag.wait(lambda d: d["steps"] >= steps_at_kill + 5000, "5000 periods after the kill",
                  timeout=240)
    after = [r for r in diag.rows() if r["steps"] > steps_at_kill]
    assert len(after) >= 10, after[-3:]
    timed_out = [r["steps"] for r in after if r["command_timeout"]]
    assert not timed_out, f"command timeout after the kill at periods {timed_out[:10]}"
    assert ctl.poll() is None and sim.poll() is None
    diag.close()
    sim.terminate()
    _o, err = finish(sim)
    assert "falling back" not in err, err[-3000:]


def test_demo_bag_diagnostics_carry_the_sims_late_count(spawn, python, tmp_path: Path) -> None:
    """A demo-style run (recorder, sim waiting for ~/start_shift, controller; 1 s of shift, exit
    on finish): the bag's last RigDiagnostics is the sim's final one -- status finished, the
    1000 loop periods run (1 s / 1 ms period), and the deadline misses and loop work the sim
    logged when it finished."""
    from mcap_ros2.reader import read_ros2_messages

    bag = tmp_path / "rig.mcap"
    rec = spawn(RECORD, "-o", bag)
    sim = spawn(SIM, "--ros-args", "-p", "auto_start:=false", "-p", "duration:=1.0",
                "-p", "exit_on_finish:=true")
    ctl = spawn(CONTROLLER)
    start = spawn(python, PEERS / "start_when_ready.py", "90", "/clutch_rig/state:1",
                  "/clutch_rig/events:1", "/clutch_rig/diagnostics:1")
    _o, err = finish(start, 150)
    assert start.returncode == 0, err[-2000:]
    _o, sim_err = finish(sim, 300)
    assert sim.returncode == 0, sim_err[-3000:]
    ctl.send_signal(signal.SIGINT)
    finish(ctl, 30)
    rec.send_signal(signal.SIGINT)
    _o, rec_err = finish(rec, 60)
    assert rec.returncode == 0, rec_err[-2000:]
    m = re.search(r"finished at sim time [\d.]+ s: (\d+) of (\d+) loop periods late", sim_err)
    assert m, sim_err[-3000:]
    misses, periods = int(m.group(1)), int(m.group(2))
    diags = [msg.ros_msg for msg in read_ros2_messages(str(bag),
                                                       topics=["/clutch_rig/diagnostics"])]
    assert diags, "no diagnostics in the bag"
    last = diags[-1]
    assert last.status == "finished", last.status
    # one loop period per 1 ms of sim time (publish_rate 1000 Hz, params/sim.yaml): 1000 run
    assert last.steps == periods == 1000, (last.steps, periods)
    assert last.deadline_misses == misses <= last.steps, (last.deadline_misses, misses)
