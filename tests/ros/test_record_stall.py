"""Recorder under a stall (issue 11): the installed ``record`` executable, SIGSTOPped for a while
as a loaded machine does to it; and SIGINT finalizes the bag while the rig goes on publishing.

That the rig loses nothing through a 1 s stall of the recorder is tested on the real rig
(tests/ros/test_record_rig.py::test_a_stalled_recorder_loses_no_period). An earlier test of that
here lost 831 consecutive states on 2 of 4 clean-clone CI runs: the recorder had opened a
512-deep port left by an earlier process (a port keeps the depth of whoever created it, see
nodes/transport.py). The control below (Fast DDS's 512 loses a run of states) stands.

Why messages were lost: everything another process on the host sends the recorder passes through
its participant's one shared-memory listening port, a ring of descriptors whose Fast DDS default
depth is 512 (``port_queue_capacity``, Fast DDS SharedMemTransportDescriptor documentation). At
the rig's rates (state, friction, /clock: 3 kHz here) that is ~0.17 s; a recorder stalled longer
lost every message pushed after the ring was full, whatever its readers' history depth. The
sender's shared-memory segment (Fast DDS default 512 KiB, the same documentation) is the second
bound: the publisher here gets the 8 MiB segment the sim needs for the same reason (see
``benchmarks/rig_bench.py --sim-shm-segment-mb``).

The recorder's own side is what it sets itself (``record --shm-port-queue``, default 65536); the
control run with Fast DDS's 512 shows the test can fail.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest

from clutch_rig.bag.reader import BagReadResult, iter_decoded, read_summary
from clutch_rig.bench.domain import port_depths
from tests.streamlines import StreamLines, stall_past_lease

from ._bag_helpers import PUBLISHER, RECORD, StderrLines, publisher_result, wait_line

pytestmark = pytest.mark.ros

#: the publisher's participant: a shared-memory segment of 8 MiB (Fast DDS default 512 KiB)
SEGMENT_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>test_shm</transport_id>
      <type>SHM</type>
      <segment_size>8388608</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>test_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="test_publisher" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>test_shm</transport_id>
        <transport_id>test_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""

RATE = 1000.0  # Hz: state, friction and /clock each, like the sim
#: SIGSTOP length: 3 kHz x 1 s = 3000 messages, far beyond Fast DDS's 512-descriptor port and
#: within both the recorder's 65536 and its readers' 1000-deep histories (1000 per topic)
STALL_S = 1.0


def _sim_times(bag: Path, topic: str) -> np.ndarray:
    res = BagReadResult()
    return np.asarray([d.sim_time for ch, _m, d in iter_decoded(bag, result=res)
                       if ch.topic == topic])


def _longest_gap(times: np.ndarray) -> int:
    steps = np.rint(np.diff(np.unique(times)) * RATE).astype(np.int64)
    return int(steps.max()) - 1 if steps.size else 0


#: the publisher's run (s): a recorder slow to report its first state (a loaded machine) still
#: stalls well inside it; the premise is checked below
PUBLISH_S = 10.0


def _stalled_run(spawn, python, ros_domain_env, tmp_path: Path, *record_args: str,
                 ports: dict[int, int] | None = None) -> tuple[Path, dict[str, int]]:
    """The stalled recording's bag, and the wall times (time.time_ns) of the publisher's run
    and of the stall."""
    profile = tmp_path / "publisher.xml"
    profile.write_text(SEGMENT_PROFILE)
    bag = tmp_path / "stall.mcap"
    rec = spawn(RECORD, "-o", bag, *record_args)
    rec_err = StderrLines(rec)
    pub = spawn(python, PUBLISHER, "--duration", str(PUBLISH_S), "--rate", str(RATE),
                "--wait-subs", "1",
                "--clock", "--wait-on", "state,friction,clock",
                env=dict(ros_domain_env, FASTDDS_DEFAULT_PROFILES_FILE=str(profile)))
    wait_line(pub, "PUBLISHING", timeout=90)
    rec_err.wait("first message on /clutch_rig/state", timeout=60)
    stall_ns = time.time_ns()
    rec.send_signal(signal.SIGSTOP)
    if ports is not None:  # what the publisher pushes into during the stall
        ports.update(port_depths(int(ros_domain_env["ROS_DOMAIN_ID"])))
    time.sleep(STALL_S)
    rec.send_signal(signal.SIGCONT)
    cont_ns = time.time_ns()
    out, err = pub.communicate(timeout=120)
    assert pub.returncode == 0, err
    result = publisher_result(out)
    assert result["counts"]["state"] > 0
    log = rec_err.stop(signal.SIGINT, timeout=60)
    assert rec.returncode == 0, log
    return bag, {"start_ns": result["start_ns"], "end_ns": result["end_ns"],
                 "stall_ns": stall_ns, "cont_ns": cont_ns}


def test_fast_dds_default_port_loses_them(spawn, python, ros_domain_env,
                                          tmp_path: Path) -> None:
    """The control: the same stall with Fast DDS's 512-descriptor port loses a run of states
    (3000 pushed into 512 places; the recorder's readers never see the rest)."""
    ports: dict[int, int] = {}
    bag, wall = _stalled_run(spawn, python, ros_domain_env, tmp_path, "--shm-port-queue", "512",
                             ports=ports)
    times = _sim_times(bag, "/clutch_rig/state")
    # the premises: the recorder listens on a 512-deep port, not one of another depth that an
    # earlier process left with its id (nodes/transport.py); the publisher's is Fast DDS's 512
    # too; and the whole stall fell inside the publisher's run (a fresh-clone CI run on 18 Dec
    # 2026 kept all 6000 states of a 6 s run: whether the stall came after the run was not
    # recorded then)
    assert len(ports) >= 2 and set(ports.values()) == {512}, (
        f"the domain's ports during the stall are not all 512 deep: {ports}")
    assert wall["start_ns"] < wall["stall_ns"] and wall["cont_ns"] < wall["end_ns"], (
        f"the stall was not inside the publisher's run (time.time_ns): {wall}")
    assert _longest_gap(times) > 100, f"ports {ports}, wall times {wall}"


def test_sigint_while_the_rig_publishes_finalizes(spawn, python, tmp_path: Path) -> None:
    """A publisher that never pauses leaves the subscriptions never idle: the recorder still
    finalizes after a SIGINT (bounded final drain) with a complete file."""
    bag = tmp_path / "busy.mcap"
    rec = spawn(RECORD, "-o", bag)
    rec_err = StderrLines(rec)
    pub = spawn(python, PUBLISHER, "--duration", "300", "--wait-subs", "1")
    wait_line(pub, "PUBLISHING", timeout=90)
    rec_err.wait("first message on /clutch_rig/state", timeout=60)
    log = rec_err.stop(signal.SIGINT, timeout=60)  # well before the publisher's 300 s end
    assert rec.returncode == 0, log
    assert pub.poll() is None  # it was still publishing
    summary = read_summary(bag)
    assert summary.statistics.message_count > 0


@pytest.mark.parametrize(("extra", "needle"), [
    (["--shm-port-queue", "0"], "--shm-port-queue"),
    (["--shm-port-queue", "many"], "--shm-port-queue"),
    (["--lease", "0"], "--lease"),
    (["--lease", "inf"], "--lease"),
])
def test_bad_transport_options_are_refused(spawn, tmp_path: Path, extra: list[str],
                                           needle: str) -> None:
    proc = spawn(RECORD, "-o", tmp_path / "x.mcap", *extra)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "x.mcap").exists()


#: a writer of the recorder's kind of topic that prints its matched-reader count on every change
COUNTING_WRITER = r'''
import sys, time, rclpy
from clutch_msgs.msg import PowertrainState
from rclpy.qos import qos_profile_sensor_data
rclpy.init()
node = rclpy.create_node("counting_writer")
pub = node.create_publisher(PowertrainState, "/clutch_rig/state", qos_profile_sensor_data)
last, end = -1, time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    n = pub.get_subscription_count()
    if n != last:
        print("COUNT", n, time.monotonic(), flush=True)
        last = n
    pub.publish(PowertrainState())
    time.sleep(0.01)
'''


def _dropped_after_kill(spawn, python, tmp_path: Path, *record_args: str) -> float:
    """Seconds from SIGKILLing the recorder until a writer it was matched with drops it."""
    writer = spawn(python, "-c", COUNTING_WRITER, "120")
    rec = spawn(RECORD, "-o", tmp_path / "killed.mcap", *record_args)
    rec_err = StderrLines(rec)
    wait_line(writer, "COUNT 1", timeout=90)
    rec_err.wait("first message on /clutch_rig/state", timeout=60)
    killed = time.monotonic()
    rec.kill()
    line = wait_line(writer, "COUNT 0", timeout=90)[-1]
    return float(line.split()[2]) - killed


def test_killed_recorder_is_dropped_within_its_lease(spawn, python, tmp_path: Path) -> None:
    """The rig's writers stop serving a SIGKILLed recorder after its 3 s lease, not after Fast
    DDS's default 20 s (ConstantDiscoverySettings.leaseDuration, Fast DDS API reference)."""
    assert _dropped_after_kill(spawn, python, tmp_path) < 12.0


def test_default_lease_keeps_a_dead_recorder_matched(spawn, python, tmp_path: Path) -> None:
    """The control: with Fast DDS's 20 s lease the dead recorder stays matched far longer."""
    assert _dropped_after_kill(spawn, python, tmp_path, "--lease", "20") >= 12.0


GRAPH_WATCH = Path(__file__).resolve().parents[1] / "live" / "peers" / "graph_watch.py"
LAPSE_TIMEOUT = 120.0  # s for each wait: generous, the machine is shared and may be loaded


def test_recorder_is_listed_again_after_a_stall_beyond_its_lease(spawn, python,
                                                                 tmp_path: Path) -> None:
    """A stall of the recorder longer than its 3 s lease: SIGSTOP until a peer has dropped it
    from its graph (so the lease did lapse, whatever the machine's speed), then SIGCONT. Peers
    find the participant again by themselves, but without the recorder's re-announcement
    (nodes/reannounce.Reannounce) they would not list its node again: eProsima/Fast-DDS#155,
    unequal leases, the live node's case (tests/live/test_live_node.py). Required: the recorder
    says it re-announces, the peer lists ``record`` again and hears its /diagnostics, the
    recorder records messages received after the stall, and SIGINT closes a complete bag."""
    bag = tmp_path / "lapse.mcap"
    rec = spawn(RECORD, "-o", bag)
    said = StreamLines(rec.stderr)
    pub = spawn(python, PUBLISHER, "--duration", "600", "--rate", "100", "--wait-subs", "1")
    wait_line(pub, "PUBLISHING", timeout=90)
    said.wait_for("first message on /clutch_rig/state", LAPSE_TIMEOUT)
    watch = spawn(python, GRAPH_WATCH, "/clutch_rig", "record")
    seen = StreamLines(watch.stdout)
    listed = seen.wait_for("node present", LAPSE_TIMEOUT)
    seen.wait_for("report clutch_rig/record: bag", LAPSE_TIMEOUT, listed)

    gone = stall_past_lease(rec, seen, said, LAPSE_TIMEOUT)
    resumed_ns = time.time_ns()
    back = seen.wait_for("node present", LAPSE_TIMEOUT, gone)
    seen.wait_for("report clutch_rig/record: bag", LAPSE_TIMEOUT, back)

    rec.send_signal(signal.SIGINT)
    rec.wait(timeout=60)
    assert rec.returncode == 0, said.lines[-30:]
    summary = read_summary(bag)  # a complete file: summary and footer written
    assert summary.statistics.message_count > 0
    after = sum(1 for ch, msg, _d in iter_decoded(bag, result=BagReadResult())
                if ch.topic == "/clutch_rig/state" and msg.log_time > resumed_ns)
    assert after > 0, said.lines[-30:]
