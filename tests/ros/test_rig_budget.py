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

import numpy as np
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
    # the control refusals below need each flood's commands to arrive while the other's publisher
    # exists: each keeps its publishers until both have sent and been acknowledged (the last
    # argument; without it a loaded CI machine once had one flood's process gone before the
    # other's commands arrived, and the second took over control instead of being refused)
    floods = [spawn(python, PEERS / "flood_commands.py", 5000, go, f"flood_{k}", 2)
              for k in (0, 1)]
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
    # the intake's final counts (nodes/sim.py, at exit): every command taken (or lost in the
    # middleware) counted once, and with the floods' KEEP_ALL writers waiting for their match
    # nothing was lost or sent unseen
    m = re.search(r"command intake: (\d+) taken, (\d+) accepted, (\d+) rejected, (\d+) dropped "
                  r"\(of them (\d+) lost in the middleware\), (\d+) published before", err)
    assert m, err[-2000:]
    taken, accepted, rejected, dropped, lost, unseen = map(int, m.groups())
    assert taken == sent and lost == 0 and unseen == 0, m.group(0)
    assert accepted + rejected + dropped == taken + lost == counted, m.group(0)


#: one process, one reliable KEEP_ALL publisher and one subscription: the first two messages
#: taken by rclpy's take_message (its message-info dict), the next two by the sim's intake take
#: (nodes/rcl_take.py, read at the offsets of rmw_message_info_t); prints what each saw
_TAKE_PROBE = """
import json, time
import rclpy
from rclpy.serialization import deserialize_message
from clutch_msgs.msg import ApplyPressureCommand
from clutch_rig.nodes.qos import COMMANDS
from clutch_rig.nodes.rcl_take import GID, PUBLICATION_SEQUENCE, TAKE_FAILED, DirectTake
rclpy.init()
node = rclpy.create_node("take_probe")
pub = node.create_publisher(ApplyPressureCommand, "/probe_cmd", COMMANDS)
sub = node.create_subscription(ApplyPressureCommand, "/probe_cmd", lambda m: None, COMMANDS)
end = time.monotonic() + 60
while pub.get_subscription_count() < 1 and time.monotonic() < end:
    time.sleep(0.01)
msgs = [ApplyPressureCommand(element="C1", pressure=float(i)) for i in range(4)]
for m in msgs:
    pub.publish(m)
seen, end = [], time.monotonic() + 60
d = DirectTake()
while len(seen) < 4 and time.monotonic() < end:
    with sub.handle:
        if len(seen) < 2:
            taken = sub.handle.take_message(sub.msg_type, True)
            if taken is not None:
                raw, info = taken
                seen.append(("rclpy", deserialize_message(raw, ApplyPressureCommand).pressure,
                             bytes(info["publisher_gid"]["data"]).hex(),
                             info["publication_sequence_number"]))
        else:
            rc = d.take(d.pointer(sub.handle.pointer), d.message_ref, d.info_ref, None)
            if rc == 0:
                raw = d.string_at(d.message.buffer, d.message.buffer_length)
                seen.append(("direct", deserialize_message(raw, ApplyPressureCommand).pressure,
                             bytes(d.info_bytes[GID]).hex(),
                             d.info[PUBLICATION_SEQUENCE]))
            elif rc != TAKE_FAILED:
                raise SystemExit(f"take failed: rcl {rc}")
    time.sleep(0.001)
print(json.dumps({"seen": seen, "sent": [m.pressure for m in msgs]}))
d.close()
"""


def test_intake_take_reads_the_publisher_and_sequence_number(python, ros_domain_env) -> None:
    """The sim's ctypes take reads the publisher's GID and the publication sequence number
    from rmw_message_info_t at fixed offsets (nodes/rcl_take.py): they agree with what rclpy's
    own take reports for the same publisher, the sequence goes on 1, 2, 3, 4 (RTPS numbers a
    writer's samples from 1), and the bytes read back as the published messages."""
    proc = subprocess.run([python, "-c", _TAKE_PROBE], env=ros_domain_env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    seen = out["seen"]
    assert [s[0] for s in seen] == ["rclpy", "rclpy", "direct", "direct"], seen
    assert [s[1] for s in seen] == out["sent"]
    gids = {s[2] for s in seen}
    assert len(gids) == 1 and gids != {"00" * 16}, gids
    assert [s[3] for s in seen] == [1, 2, 3, 4], seen


def test_publisher_sequences_count_gaps_and_unseen() -> None:
    """rig/ingress.PublisherSequences: a publisher's first message at sequence 5 means 4 were
    sent before (unseen); 7 after 5 is one gap; numbers from another publisher are its own;
    rmw's "unsupported" (-1) counts nothing; beyond the bound the oldest publisher is forgotten."""
    from clutch_rig.rig.ingress import PublisherSequences

    s = PublisherSequences(max_publishers=2)
    assert s.see(b"a", 5) == 0 and s.unseen == 4
    assert s.see(b"a", 6) == 0 and s.see(b"a", 7) == 0 and s.gaps == 0
    assert s.see(b"a", 9) == 1 and s.gaps == 1
    assert s.see(b"b", 1) == 0 and s.unseen == 4
    assert s.see(b"b", -1) == 0 and s.gaps == 1
    assert s.see(b"c", 3) == 0 and s.unseen == 6  # "a" is forgotten now
    assert s.see(b"a", 10) == 0 and s.unseen == 15 and s.gaps == 1


def test_budget_grant_is_per_topic_and_kind_and_counts_losses() -> None:
    """rig/ingress.IngressBudget.grant: per topic, up to the budget of each kind this period, the
    rest dropped; lost() adds the middleware's losses to dropped; a new period starts afresh."""
    from clutch_rig.rig.ingress import IngressBudget

    period = [0]
    b = IngressBudget(3, lambda: period[0], topics=2)
    assert b.grant(0, 5, 2) == (3, 2) and b.dropped == 2
    assert b.grant(0, 1, 4) == (0, 1) and b.dropped == 2 + 1 + 3
    assert b.grant(1, 4, 4) == (3, 3) and b.dropped == 6 + 2  # the other topic: its own budget
    assert b.peak == 6
    b.lost(5)
    assert b.dropped == 13 and b.lost_in_middleware == 5
    period[0] = 1
    assert b.grant(0, 3, 3) == (3, 3) and b.dropped == 13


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
    logged when it finished; its period trace (``period_trace``, what the benchmarks split by
    the machine's stalls) holds those periods, their misses and the logged loop work p99."""
    from mcap_ros2.reader import read_ros2_messages

    bag = tmp_path / "rig.mcap"
    trace = tmp_path / "periods.npz"
    rec = spawn(RECORD, "-o", bag)
    sim = spawn(SIM, "--ros-args", "-p", "auto_start:=false", "-p", "duration:=1.0",
                "-p", "exit_on_finish:=true", "-p", f"period_trace:={trace}")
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
    m = re.search(r"finished at sim time [\d.]+ s: (\d+) of (\d+) loop periods late, loop "
                  r"work p50 ([\d.]+) ms, p99 ([\d.]+) ms", sim_err)
    assert m, sim_err[-3000:]
    misses, periods = int(m.group(1)), int(m.group(2))
    z = np.load(trace)
    assert int(z["steps"]) == z["start"].size == periods and int(z["misses"]) == misses
    assert int(z["missed"].sum()) == misses
    assert np.all(np.diff(z["start"]) > 0) and np.all(z["work"] > 0)
    # the logged p99 is StepStats' over a window holding all 1000 periods: numpy's percentile
    assert abs(1e3 * np.percentile(z["work"], 99) - float(m.group(4))) <= 0.0005 + 1e-9
    diags = [msg.ros_msg for msg in read_ros2_messages(str(bag),
                                                       topics=["/clutch_rig/diagnostics"])]
    assert diags, "no diagnostics in the bag"
    last = diags[-1]
    assert last.status == "finished", last.status
    # one loop period per 1 ms of sim time (publish_rate 1000 Hz, params/sim.yaml): 1000 run
    assert last.steps == periods == 1000, (last.steps, periods)
    assert last.deadline_misses == misses <= last.steps, (last.deadline_misses, misses)


_SKIP_PROBE = r"""
import json, os, sys, time
import rclpy
from clutch_msgs.msg import ApplyPressureCommand
from clutch_rig.nodes.intake import SWEEP_EVERY, CommandIntake
from clutch_rig.nodes.qos import COMMANDS
from clutch_rig.rig.commands import decode_pressure
from clutch_rig.rig.ingress import IngressBudget
go = sys.argv[1]
rclpy.init()
node = rclpy.create_node("skip_probe")
sub = node.create_subscription(ApplyPressureCommand, "/clutch_rig/cmd/apply_pressure",
                               lambda m: None, COMMANDS)
period = {"k": 0}
budget = IngressBudget(1000, lambda: period["k"], topics=1)
got = []
def deliver(msgs, gid):
    got.append((intake._drains, [m.pressure for m in msgs], gid.hex() if gid else None))
intake = CommandIntake(node.context, [sub], owner=lambda i: None, budget=budget,
                       decoders=[decode_pressure], lost=budget.lost, batches=[deliver],
                       skip_unmatched=True)
def drain():
    period["k"] += 1
    intake.drain()
    time.sleep(0.001)
for _ in range(SWEEP_EVERY + SWEEP_EVERY // 2):  # no publisher yet
    drain()
print("READY", intake._drains, flush=True)
end = time.monotonic() + 120
while not os.path.exists(go) and time.monotonic() < end:
    time.sleep(0.02)
while sub.handle.get_publisher_count() and time.monotonic() < end:  # the sender is gone
    time.sleep(0.02)
resumed = intake._drains + 1
while not got and intake._drains < resumed + 2 * SWEEP_EVERY:
    drain()
print(json.dumps({"got": got, "resumed": resumed, "sweep": SWEEP_EVERY, "taken": intake.taken,
                  "dropped": budget.dropped, "unseen": intake.unseen}))
node.destroy_node()
rclpy.try_shutdown()
"""


def test_a_topic_without_publishers_is_swept(spawn, python, tmp_path: Path,
                                             ros_domain_env) -> None:
    """The sim's intake does not take from a command topic with no matched publisher
    (``skip_unmatched``), but every ``SWEEP_EVERY`` drains it does: a publisher that matched,
    sent and went while the intake was not draining (here: it paused until the sender had
    exited and the subscription counted no publisher) has its commands taken by the sweep,
    each once, none lost. The drains before the sweep found the topic without a publisher and
    took nothing (the commands arrive at the sweep's drain, not earlier)."""
    go = tmp_path / "go"
    probe = subprocess.Popen([python, "-c", _SKIP_PROBE, str(go)], env=ros_domain_env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert probe.stdout is not None
        line = probe.stdout.readline()  # the probe drained with no publisher matched
        assert line.startswith("READY"), (line, probe.stderr.read() if probe.poll() else "")
        out = tmp_path / "sender.json"
        sender = spawn(python, PEERS / "command_sender.py", out, "--count", "20", "--rate",
                       "1000", "--pressure", "123456.0")
        _o, err = finish(sender, 120)
        assert sender.returncode == 0, err[-2000:]
        assert json.loads(out.read_text()) == {"sent": 20, "matched": True}
        go.touch()
        rest, err = probe.communicate(timeout=180)
    finally:
        if probe.poll() is None:
            probe.kill()
            probe.communicate()
    assert probe.returncode == 0, err[-2000:]
    r = json.loads(rest.strip().splitlines()[-1])
    assert len(r["got"]) == 1, r  # one batch, of the one publisher
    drain_no, pressures, gid = r["got"][0]
    assert pressures == [123456.0] * 20 and gid, r
    assert drain_no % r["sweep"] == 0 and drain_no >= r["resumed"], r  # taken by the sweep
    assert (r["taken"], r["dropped"], r["unseen"]) == (20, 0, 0), r
