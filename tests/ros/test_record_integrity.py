"""Recorder and replay integrity (issue 9, items 2, 5 and 8), with the installed executables.

* every command a publisher sends once the recorder reports its topics matched is in the bag,
  from the first one (the recorder subscribes the rig's known topics at start);
* a publisher or subscription with an incompatible QoS is logged and counted, by the recorder
  (its subscriptions) and by the replay (its publishers);
* bad arguments: one line and exit code 2, no file written.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from clutch_rig.bag.reader import BagReadResult, iter_raw
from tests.bag.bagmaker import synthetic_stream, write_bag

from ._bag_helpers import LISTENER, RECORD, REPLAY, StderrLines, publisher_result
from .conftest import PEERS

pytestmark = pytest.mark.ros

COMMANDS = PEERS / "command_publisher.py"
APPLY, TURBINE = "/clutch_rig/cmd/apply_pressure", "/clutch_rig/cmd/turbine_torque"


def _custom_data(bag: Path) -> dict[str, str]:
    res = BagReadResult()
    for _ in iter_raw(bag, result=res):
        pass
    doc = yaml.safe_load(res.metadata["rosbag2"]["serialized_metadata"])
    return dict(doc["rosbag2_bagfile_information"]["custom_data"])


def test_bag_holds_every_command_from_the_first(spawn, python, tmp_path: Path) -> None:
    """Issue 9 acceptance: the bag's command count equals what a test publisher sent, from the
    first one. The publisher starts when the recorder says both command topics are matched
    (and its own publishers see a subscription); 3000 apply-pressure commands at 2 kHz, like the
    shift controller's, and 750 turbine-torque commands."""
    bag, go = tmp_path / "cmds.mcap", tmp_path / "go"
    rec = spawn(RECORD, "-o", bag)
    rec_err = StderrLines(rec)
    pub = spawn(python, COMMANDS, "3000", go, "--rate", "2000", "--turbine-every", "4")
    rec_err.wait(f"matched {APPLY}: 1 publisher(s)")
    rec_err.wait(f"matched {TURBINE}: 1 publisher(s)")
    go.touch()
    out, err = pub.communicate(timeout=120)
    assert pub.returncode == 0, err
    sent = publisher_result(out)
    assert sent["acked"], sent
    log = rec_err.stop(signal.SIGINT)
    assert rec.returncode == 0, log

    pressures: list[float] = []
    elements: list[str] = []
    torques: list[float] = []
    with open(bag, "rb") as f:  # the independent reader and decoder
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, channel, _m, msg in reader.iter_decoded_messages(log_time_order=True):
            if channel.topic == APPLY:
                pressures.append(msg.pressure)
                elements.append(msg.element)
            elif channel.topic == TURBINE:
                torques.append(msg.torque)
    print(f"\nsent {sent['counts']}; recorded {len(pressures)} apply-pressure, "
          f"{len(torques)} turbine-torque commands")
    assert len(pressures) == sent["counts"]["apply_pressure"] == 3000
    assert pressures == [float(i) for i in range(3000)]  # from the first one, none missing
    assert elements == ["C1" if i % 2 == 0 else "B1" for i in range(3000)]
    assert len(torques) == sent["counts"]["turbine_torque"] == 750
    assert torques == [float(i) for i in range(0, 3000, 4)]
    assert _custom_data(bag)["clutch_rig.incompatible_endpoints"] == "{}"


def test_recorder_reports_an_incompatible_publisher(spawn, python, tmp_path: Path) -> None:
    """Issue 8: a best-effort command publisher matches no reliable reader. The recorder (whose
    command subscriptions are reliable, as the sim's) says so in one line and counts it, in its
    log and in the bag's custom_data; a compatible publisher on the other topics still works."""
    bag, go = tmp_path / "qos.mcap", tmp_path / "go"
    rec = spawn(RECORD, "-o", bag)
    rec_err = StderrLines(rec)
    pub = spawn(python, COMMANDS, "200", go, "--best-effort", "--wait-subs", "0")
    line = rec_err.wait(f"incompatible QoS on {APPLY}")
    assert "RELIABILITY" in line and len(line) < 300, line
    rec_err.wait(f"incompatible QoS on {TURBINE}")
    go.touch()
    pub.communicate(timeout=60)
    log = rec_err.stop(signal.SIGINT)
    assert rec.returncode == 0, log
    counts = json.loads(_custom_data(bag)["clutch_rig.incompatible_endpoints"])
    assert counts == {f"{APPLY} qos": 1, f"{TURBINE} qos": 1}, counts
    assert "incompatible endpoints seen" in log
    # nothing of the best-effort publisher could be recorded
    assert not any(ch.topic in (APPLY, TURBINE) for _s, ch, _m in iter_raw(bag))


def test_replay_reports_an_incompatible_subscription(spawn, python, tmp_path: Path) -> None:
    """Issue 8, replay side: the bag's state topic was offered best effort, so the replay
    publishes it best effort; a reliable subscriber of it receives nothing, and the replay says
    so and counts it."""
    bag = tmp_path / "in.mcap"
    write_bag(bag, synthetic_stream(0.3))
    lst = spawn(python, LISTENER, tmp_path / "got.pkl",
                "/clutch_rig/state=clutch_msgs/msg/PowertrainState:reliable", "--max", "60")
    rep = spawn(REPLAY, bag, "--loop", "--topics", "/clutch_rig/state")
    rep_err = StderrLines(rep)
    line = rep_err.wait("incompatible QoS on /clutch_rig/state")
    assert "RELIABILITY" in line, line
    log = rep_err.stop(signal.SIGINT)
    assert rep.returncode == 0, log
    assert "incompatible endpoints seen: {'/clutch_rig/state qos': 1}" in log, log
    lst.send_signal(signal.SIGINT)
    lst.communicate(timeout=30)
    assert lst.returncode == 1  # it received nothing


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ([], "required: -o/--output"),
        (["-o", "{tmp}/x.mcap", "--chunk-interval", "0"], "must be > 0"),
        (["-o", "{tmp}/x.mcap", "--chunk-interval", "nan"], "must be finite"),
        (["-o", "{tmp}/x.mcap", "--depth", "0"], "must be > 0"),
        (["-o", "{tmp}/x.mcap", "--depth", "many"], "not an integer"),
        (["-o", "{tmp}/x.mcap", "--poll-period", "-1"], "must be > 0"),
        (["-o", "{tmp}/x.mcap", "--min-free-mb", "-5"], "must be >= 0"),
        (["-o", "{tmp}/x.mcap", "--bogus"], "unrecognized arguments: --bogus"),
        (["-o", "{tmp}/x.mcap", "/clutch_rig/bad topic"], "invalid topic name"),
        (["-o", "{tmp}/x.mcap", "--ros-args", "-p"], "bad ROS arguments"),
    ],
)
def test_record_bad_arguments_one_line_exit_2(spawn, tmp_path: Path, args: list[str],
                                               needle: str) -> None:
    proc = spawn(RECORD, *(a.format(tmp=tmp_path) for a in args))
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("[record] error:") and needle in lines[0], err
    assert not (tmp_path / "x.mcap").exists()  # nothing written


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ([], "required: bag"),
        (["{tmp}/missing.mcap"], "No such file"),
        (["{tmp}"], "Is a directory"),
        (["{tmp}/text.mcap"], "not"),
        (["{tmp}/empty.mcap"], "not"),
        (["{tmp}/ok.mcap", "--rate", "0"], "must be > 0"),
        (["{tmp}/ok.mcap", "--rate", "inf"], "must be finite"),
        (["{tmp}/ok.mcap", "--rate", "fast"], "not a number"),
        (["{tmp}/ok.mcap", "--delay", "-1"], "must be >= 0"),
        (["{tmp}/ok.mcap", "--wait-subscribers", "-1"], "must be >= 0"),
        (["{tmp}/ok.mcap", "--rt-priority", "100"], "<= 99"),
        (["{tmp}/ok.mcap", "--topics", "/nope"], "no messages"),
        (["{tmp}/ok.mcap", "--ros-args", "-p"], "bad ROS arguments"),
    ],
)
def test_replay_bad_arguments_one_line_exit_2(spawn, tmp_path: Path, args: list[str],
                                              needle: str) -> None:
    (tmp_path / "text.mcap").write_text("not a bag\n")
    (tmp_path / "empty.mcap").write_bytes(b"")
    write_bag(tmp_path / "ok.mcap", synthetic_stream(0.05))
    proc = spawn(REPLAY, *(a.format(tmp=tmp_path) for a in args))
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("[replay] error:") and needle in lines[0], err
