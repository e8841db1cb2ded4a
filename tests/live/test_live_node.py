"""The ``live`` node without a browser: bad configuration is refused, a taken port is a clear
error, its parameters are read-only, and the JSON command decoding checks every field."""

from __future__ import annotations

import json
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from tests.streamlines import StreamLines, stall_past_lease

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
LIVE = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig" / "live"
SIM = LIVE.with_name("sim")
PEERS = Path(__file__).parent / "peers"
REMAP = ("--ros-args", "-r", "__ns:=/clutch_rig")
TIMEOUT = 120.0


@pytest.mark.parametrize("args, reason", [
    (("--port", "70000"), "port must be in 0..65535"),
    (("--ros-args", "-p", "poll_period:=0.0"), "poll_period must be in (0, 10] s"),
    (("--ros-args", "-p", "max_rate:=-1.0"), "max_rate must be >= 0 Hz"),
    (("--ros-args", "-p", "backlog:=0"), "backlog must be >= 1 message"),
])
def test_bad_configuration_is_refused(spawn, args, reason) -> None:
    proc = spawn(LIVE, "--port", "0", *args)
    _out, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("[live] error:")]
    assert len(lines) == 1 and reason in lines[0], err


def test_taken_port_is_a_clear_error(spawn) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = spawn(LIVE, "--port", str(port), *REMAP)
        _out, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 2, err
    assert f"[live] error: cannot serve on 127.0.0.1:{port}" in err, err


def test_parameters_are_described_and_read_only(spawn, python) -> None:
    live = spawn(LIVE, "--port", "0", *REMAP)
    names = ["host", "port", "poll_period", "discovery_period", "depth", "max_rate", "backlog",
             "topics"]
    probe = spawn(python, PEERS / "param_probe.py", "/clutch_rig/live", str(TIMEOUT), *names)
    out, err = probe.communicate(timeout=3 * TIMEOUT)
    assert probe.returncode == 0, err
    doc = json.loads(out)
    assert [d["name"] for d in doc["descriptors"]] == names
    assert all(d["read_only"] and d["description"] for d in doc["descriptors"]), doc
    assert not doc["set_port"]["successful"] and "read-only" in doc["set_port"]["reason"], doc
    assert live.poll() is None


def test_json_commands_are_checked_field_by_field() -> None:
    from clutch_msgs.msg import ApplyPressureCommand

    from clutch_rig.nodes.live import set_fields

    msg = ApplyPressureCommand()
    set_fields(msg, {"element": "C1", "pressure": 5, "header": {"stamp": {"sec": 3}}})
    assert (msg.element, msg.pressure, msg.header.stamp.sec) == ("C1", 5.0, 3)
    for bad in ({"pressure": "high"}, {"pressure": True}, {"elemnt": "C1"}, {"header": 7},
                [1, 2], {"element": 3}, {"header": {"stamp": {"sec": -1.5}}},
                {"header": {"stamp": {"nanosec": -1}}}, {"header": {"stamp": {"sec": 2**31}}}):
        with pytest.raises(ValueError):
            set_fields(ApplyPressureCommand(), bad)  # type: ignore[arg-type]


def test_names_follow_the_namespace_remapping(spawn) -> None:
    """Started in another namespace, live's node and its command topics move with it."""
    proc = spawn(LIVE, "--port", "0", "--ros-args", "-r", "__ns:=/rig2")
    line = ""
    for line in proc.stderr:  # type: ignore[union-attr]
        if "serving ws://" in line:
            break
    proc.terminate()
    proc.wait(timeout=TIMEOUT)
    assert "[rig2.live]" in line, line
    assert "viewers may publish /rig2/cmd/apply_pressure, /rig2/cmd/turbine_torque" in line, line


# -- foxglove-sdk's logging and the GIL (docs/live.md, Threads) ------------------------------------
@pytest.mark.parametrize("spec", ["debug", "foxglove=info", "warn,foxglove::websocket=trace",
                                  "loud", "", " , "])
def test_verbose_sdk_logging_is_refused(spec: str) -> None:
    from clutch_rig.errors import ConfigError
    from clutch_rig.nodes.live import check_sdk_log_level

    with pytest.raises(ConfigError, match="FOXGLOVE_LOG_LEVEL"):
        check_sdk_log_level({"FOXGLOVE_LOG_LEVEL": spec})


@pytest.mark.parametrize("spec", ["warn", "error", "off", "foxglove=warn,error", "WARN/regex"])
def test_quiet_sdk_logging_is_accepted(spec: str) -> None:
    from clutch_rig.nodes.live import check_sdk_log_level

    check_sdk_log_level({"FOXGLOVE_LOG_LEVEL": spec})
    check_sdk_log_level({})


def test_live_refuses_verbose_sdk_logging(spawn, ros_domain_env) -> None:
    proc = spawn(LIVE, "--port", "0", *REMAP, env=dict(ros_domain_env, FOXGLOVE_LOG_LEVEL="debug"))
    _out, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("[live] error:")]
    assert len(lines) == 1 and "FOXGLOVE_LOG_LEVEL='debug'" in lines[0], err


def test_sdk_logging_cannot_freeze_the_poll_loop(python) -> None:
    """The hang foxglove-sdk 0.30.3 has without the node's guard: a thread logging on a channel
    (the poll loop) while a client's duplicate subscriptions make a server thread log under the
    lock ``Channel.log`` waits for with the GIL held. With the guard the SDK asks for no GIL under
    that lock, so the logging thread goes on, whatever the timing; without it the probe process
    deadlocks (10 of 10 unguarded runs here never printed; 13 of 13 guarded ones passed)."""
    proc = subprocess.run([python, str(PEERS / "sdk_lock_probe.py"), "guarded", "200",
                           str(TIMEOUT)], capture_output=True, text=True, timeout=2 * TIMEOUT)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
    doc = json.loads(proc.stdout.splitlines()[-1])
    assert doc["answered"] == 200 and doc["after"] > doc["before"], doc


# -- a stall beyond the participant lease (LEASE_S, 3 s) ------------------------------------------
def _until(condition: Any, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.1)
    return bool(condition())


def test_live_recovers_from_a_stall_beyond_its_lease(spawn, python) -> None:
    """Hypothesis (b) of the silent live node: its 3 s lease lapses on a loaded machine. The
    live process is stopped (SIGSTOP) until a peer has dropped it from its graph -- so the lease
    did lapse, whatever the machine's speed -- and then continued. The peer finds the
    participant again by itself, and its messages flow again, but without live's
    re-announcement (nodes/reannounce.Reannounce) the peer did not list the node again (not
    within 120 s, before that was added: eProsima/Fast-DDS#155, unequal leases). Required: the
    peer lists live again and hears its /diagnostics, and a viewer connected all along gets the
    sim's and live's reports through the server again (live's subscription matched again)."""
    from tests.live.wsclient import LIVE_REPORT, SIM_REPORT, DiagnosticsObserver

    spawn(SIM, *REMAP, "-p", "auto_start:=false")
    live = spawn(LIVE, "--port", "0", *REMAP)
    port = None
    for line in live.stderr:  # type: ignore[union-attr]
        if "serving ws://" in line:
            port = int(line.split("serving ws://", 1)[1].split()[0].rsplit(":", 1)[1])
            break
    assert port is not None
    said = StreamLines(live.stderr)
    watch = spawn(python, PEERS / "graph_watch.py", "/clutch_rig", "live")
    seen = StreamLines(watch.stdout)
    observer = DiagnosticsObserver(port, "/clutch_rig/state")
    observer.start()
    seen.wait_for("node present", TIMEOUT)
    seen.wait_for("report clutch_rig/live: server", TIMEOUT)
    assert _until(lambda: observer.last[SIM_REPORT] and observer.last[LIVE_REPORT], TIMEOUT), (
        observer.last, observer.error)

    gone = stall_past_lease(live, seen, said, TIMEOUT)  # the peer dropped live: lease lapsed
    resumed = time.monotonic()
    seen.wait_for("node present", TIMEOUT, gone)
    seen.wait_for("report clutch_rig/live: server", TIMEOUT, gone)
    assert _until(lambda: min(observer.last.values()) > resumed, TIMEOUT), (
        observer.last, resumed, observer.error)
    assert live.poll() is None
