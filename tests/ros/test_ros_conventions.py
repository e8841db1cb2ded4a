"""The rig as ROS tools see it (issue 13 acceptance): node names and namespaces, the sim's
subscriptions on the sim node, remapping to another namespace, live parameters with descriptors,
/diagnostics levels under faults, JointState equal to PowertrainState.

Real processes (the installed executables) on an isolated localhost domain; the test side looks
through rclpy's graph and parameter APIs (peers/conventions_probe.py). No timing is asserted:
the OK run is unpaced (real_time_factor 0, so no loop period can be late whatever the machine
does) and every wait is for a condition with a generous timeout.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

from .conftest import INSTALL, PEERS

pytestmark = pytest.mark.ros

LIB = INSTALL / "clutch_rig" / "lib" / "clutch_rig"
SIM, CONTROLLER, RECORD, REPLAY, LIVE = (LIB / n for n in (
    "sim", "shift_controller", "record", "replay", "live"))
PROBE = PEERS / "conventions_probe.py"
# clutch_msgs/PowertrainState phase codes (clutch_msgs/msg/PowertrainState.msg)
SECOND, TORQUE, INERTIA, THIRD = 0, 1, 2, 3


def probe(spawn: Any, python: str, out: Path, mode: str, timeout: float, *args: str,
          ns: str | None = None) -> dict[str, Any]:
    remap = ["--ros-args", "-r", f"__ns:={ns}"] if ns else []
    proc = spawn(python, PROBE, mode, out, str(timeout), *args, *remap)
    try:
        _o, err = proc.communicate(timeout=3 * timeout + 60)
    except subprocess.TimeoutExpired:
        proc.kill()
        _o, err = proc.communicate()
    assert proc.returncode == 0, err[-3000:]
    doc: dict[str, Any] = json.loads(out.read_text())
    return doc


def finish(proc: subprocess.Popen[str], timeout: float = 30) -> tuple[str, str]:
    if proc.poll() is None:
        proc.terminate()
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()


def levels(reports: list[dict[str, Any]]) -> list[str]:
    return [r["level"] for r in reports]


# -- names -----------------------------------------------------------------------------------------
def test_one_node_per_process_named_after_its_executable(spawn, python, tmp_path: Path) -> None:
    """sim, shift_controller, record, live (then replay) in /clutch_rig, nothing else; the sim's
    command subscriptions are listed on the sim node; every node reports on /diagnostics."""
    bag = tmp_path / "rig.mcap"
    spawn(SIM, "--ros-args", "-p", "auto_start:=false")
    spawn(CONTROLLER)
    rec = spawn(RECORD, "-o", bag)
    spawn(LIVE, "--port", "0")
    doc = probe(spawn, python, tmp_path / "graph.json", "graph", 60,
                "sim", "shift_controller", "record", "live")
    assert doc["found"], doc["nodes"]
    rig = sorted(tuple(x) for x in doc["nodes"] if x[0] != "conventions_probe")
    assert rig == [("live", "/clutch_rig"), ("record", "/clutch_rig"),
                   ("shift_controller", "/clutch_rig"), ("sim", "/clutch_rig")], doc["nodes"]
    assert doc["subscriptions"]["sim"] == ["/clutch_rig/cmd/apply_pressure",
                                           "/clutch_rig/cmd/turbine_torque"], doc
    assert {"/clutch_rig/state", "/clutch_rig/joint_states", "/clutch_rig/friction",
            "/clutch_rig/events", "/clutch_rig/diagnostics", "/clock",
            "/diagnostics"} <= set(doc["publishers"]["sim"]), doc["publishers"]["sim"]
    assert "/clock" in doc["subscriptions"]["shift_controller"]
    # /clock: the sim's writer reliable (a stalled recorder gets it resent), the controller's
    # reader best effort (nodes/shift_controller.py CLOCK_QOS, as rclpy's TimeSource)
    clock = {(side, node): rel for side, node, rel in doc["clock_endpoints"]}
    assert clock[("publisher", "sim")] == "RELIABLE", doc["clock_endpoints"]
    assert clock[("subscription", "shift_controller")] == "BEST_EFFORT", doc["clock_endpoints"]
    assert {"/clutch_rig/cmd/apply_pressure", "/diagnostics"} <= set(
        doc["publishers"]["shift_controller"])
    assert [tuple(x) for x in doc["diagnostics"]] == [
        ("clutch_rig/live: server", "/clutch_rig/live"),
        ("clutch_rig/record: bag", "/clutch_rig/record"),
        ("clutch_rig/shift_controller: commands", "/clutch_rig/shift_controller"),
        ("clutch_rig/sim: physics loop", "/clutch_rig/sim")]

    # replay: its node, from the bag just recorded
    _o, err = finish(rec)
    assert rec.returncode == 0, err[-2000:]
    replay = spawn(REPLAY, bag, "--loop")
    doc = probe(spawn, python, tmp_path / "graph2.json", "graph", 60, "replay")
    seen = [tuple(x) for x in doc["diagnostics"]]
    if not doc["found"] or ("clutch_rig/replay: playback", "/clutch_rig/replay") not in seen:
        # say what the replay process did (a CI run once saw no report of it in 60 s)
        _o, err = finish(replay)
        pytest.fail(f"replay not seen (graph {doc['nodes']}, reports {seen}, waits "
                    f"{doc['waits']}); replay exit {replay.returncode}: {err[-2000:]}")


def test_remapped_namespace_runs_a_shift_end_to_end(spawn, python, tmp_path: Path) -> None:
    """Every node under -r __ns:=/other: the controller drives the sim there (it holds control
    of /other/cmd/apply_pressure) and the shift runs 2nd -> torque -> inertia -> 3rd."""
    remap = ("--ros-args", "-r", "__ns:=/other")
    spawn(SIM, *remap, "-p", "auto_start:=false", "-p", "duration:=2.5")
    spawn(CONTROLLER, *remap)
    doc = probe(spawn, python, tmp_path / "run.json", "run", 60, "4.0", ns="/other")
    assert doc["started"]
    # the phases in the order of their first appearance (B1's break-away and lock may switch
    # torque and inertia phase back and forth for a few ms: the demo's analysis shows it too)
    phases = [p for p, _t in doc["phases"]]
    firsts = sorted(set(phases), key=phases.index)
    assert firsts == [SECOND, TORQUE, INERTIA, THIRD] and phases[-1] == THIRD, doc["phases"]
    assert doc["rig"]["pressure_controller"].startswith("/other/shift_controller "), doc["rig"]
    assert doc["rig"]["commands_accepted"] > 1000, doc["rig"]
    assert doc["reports"] and all(r["name"] == "other/sim: physics loop"
                                  for r in doc["reports"])


# -- joint states ----------------------------------------------------------------------------------
@pytest.mark.parametrize(("rate", "every_ns"), [
    (None, 10_000_000),  # the default joint_states_rate, 100 Hz (nodes/sim.py SIM_PARAMS)
    (500.0, 2_000_000),  # a configured one: every 2nd period of the 1 kHz loop
])
def test_joint_states_equal_the_state_of_the_same_stamp(spawn, python, tmp_path: Path,
                                                        rate: float | None,
                                                        every_ns: int) -> None:
    """Joint states at joint_states_rate: each one equals the state of its stamp, and they come
    on the rate's grid of sim time (every n-th loop period, from the first)."""
    extra = [] if rate is None else ["-p", f"joint_states_rate:={rate}"]
    spawn(SIM, "--ros-args", "-p", "auto_start:=false", "-p", "duration:=2.0", *extra)
    spawn(CONTROLLER)
    doc = probe(spawn, python, tmp_path / "run.json", "run", 60, "3.0")
    n_expected = 2_000_000_000 // every_ns  # 2 s of sim time (best effort: a few may be lost)
    assert doc["n_common"] >= n_expected // 2, (doc["n_state"], doc["n_joints"], doc["n_common"])
    assert doc["n_joints"] <= n_expected + 1  # at the rate, not every period (+ the stamp 0 s)
    assert all(k % every_ns == 0 for k in doc["joint_stamps_ns"]), doc["joint_stamps_ns"][:20]
    assert doc["mismatches"] == []
    assert doc["efforts_empty"]
    # the shaft angles move: the comparison means something
    assert doc["distinct_positions"] >= n_expected // 2
    ex = doc["example"]
    assert ex["joints"]["names"][:3] == ["turbine", "drum", "c1_hub"]  # the 13-DOF coordinates
    assert ex["joints"]["position"] == ex["state"]["angle"]


# -- parameters ------------------------------------------------------------------------------------
def test_parameters_are_described_and_live_ones_take_effect(spawn, python,
                                                            tmp_path: Path) -> None:
    """Descriptors for every parameter; a valid live change (max_pressure down to 1 Pa) takes
    effect -- the controller's pressures are rejected from then on, which RigDiagnostics counts
    and /diagnostics reports as WARN -- and invalid ones are refused with their reason."""
    spawn(SIM, "--ros-args", "-p", "real_time_factor:=0.0")
    spawn(CONTROLLER)
    doc = probe(spawn, python, tmp_path / "params.json", "params", 60,
                "min_turbine_torque=5000.0", "timeout_behaviour=\"sideways\"",
                "max_pressure=0.0", "physics_dt=0.001", "joint_states_rate=300.0",
                "thread_priority=20", "joint_states_rate=500.0", "max_pressure=1.0")
    sim = doc["descriptors"]["sim"]
    assert sim["physics_dt"]["read_only"] and sim["physics_dt"]["float_range"] == [[1e-7, 1e-2]]
    assert not sim["max_pressure"]["read_only"] and sim["max_pressure"]["float_range"]
    assert sim["command_budget"]["int_range"] == [[1, 10**7]]
    assert not sim["timeout_behaviour"]["read_only"]
    assert not sim["joint_states_rate"]["read_only"] and sim["thread_priority"]["read_only"]
    assert sim["thread_priority"]["int_range"] == [[0, 99]]
    for node, ds in doc["descriptors"].items():
        for name, d in ds.items():
            if name not in ("use_sim_time", "start_type_description_service"):
                assert d["description"], (node, name)
    ctl = doc["descriptors"]["shift_controller"]
    assert ctl["friction"]["read_only"] and not ctl["command_rate"]["read_only"]

    results = {(s["name"], json.dumps(s["value"])): s for s in doc["set"]}
    bad = results[("min_turbine_torque", "5000.0")]
    assert not bad["successful"]
    assert bad["reason"] == ("parameter min_turbine_torque must be below max_turbine_torque, "
                             "got 5000 >= 1000")
    bad = results[("timeout_behaviour", '"sideways"')]
    assert not bad["successful"] and "must be one of profile, release, hold" in bad["reason"]
    bad = results[("max_pressure", "0.0")]
    assert not bad["successful"] and "must be a positive number" in bad["reason"]
    bad = results[("physics_dt", "0.001")]
    assert not bad["successful"] and "read-only" in bad["reason"]
    bad = results[("joint_states_rate", "300.0")]  # 1000 Hz / 300 Hz is not a whole number
    assert not bad["successful"] and bad["reason"] == (
        "parameter joint_states_rate must be publish_rate (1000 Hz) divided by a whole number, "
        "got 300 Hz")
    bad = results[("thread_priority", "20")]
    assert not bad["successful"] and "read-only" in bad["reason"]
    assert results[("joint_states_rate", "500.0")]["successful"]
    assert results[("max_pressure", "1.0")]["successful"]
    assert doc["values"] == {"max_pressure": 1.0, "min_turbine_torque": -1000.0,
                             "physics_dt": 1e-4, "timeout_behaviour": "profile",
                             "joint_states_rate": 500.0, "thread_priority": 10}
    # in effect: rejections now (none before), and the sim's /diagnostics says WARN about them
    assert doc["before"]["rejected"] == 0, doc["before"]
    assert doc["after"]["rejected"] > 100, doc["after"]
    warn = [r for r in doc["reports_after"] if r["level"] == "WARN"]
    assert warn and "commands rejected" in warn[-1]["message"], doc["reports_after"]


# -- /diagnostics ----------------------------------------------------------------------------------
def test_diagnostics_ok_in_a_normal_run(spawn, python, tmp_path: Path) -> None:
    spawn(SIM, "--ros-args", "-p", "auto_start:=false", "-p", "real_time_factor:=0.0",
          "-p", "command_timeout:=60.0")
    spawn(CONTROLLER)
    doc = probe(spawn, python, tmp_path / "run.json", "run", 60, "3.5")
    assert doc["reports_before_start"][-1]["message"] == "waiting for start_shift"
    assert len(doc["reports"]) >= 2, doc["reports"]
    assert set(levels(doc["reports"])) == {"OK"}, doc["reports"]
    values = doc["reports"][-1]["values"]
    assert values["command timeout fallback"] == "inactive"
    assert int(values["commands accepted [count]"]) > 0
    assert values["late periods in the last report period [%]"] == "0.00"
    ctl = [r for r in doc["all_reports"] if r["name"] == "clutch_rig/shift_controller: commands"]
    assert ctl and ctl[-1]["level"] == "OK", ctl


def test_diagnostics_warn_on_command_timeout(spawn, python, tmp_path: Path) -> None:
    """The controller stops (SIGTERM) while the sim runs: after command_timeout the fallback is
    in force and the sim's report is WARN, saying so."""
    spawn(SIM, "--ros-args", "-p", "auto_start:=false", "-p", "real_time_factor:=0.0",
          "-p", "command_timeout:=0.3")
    controller = spawn(CONTROLLER)
    sender = spawn(python, "-c", _STOP_AFTER_COMMANDS, str(controller.pid))
    doc = probe(spawn, python, tmp_path / "run.json", "run", 60, "6.0")
    _o, err = finish(sender, 60)
    assert sender.returncode == 0, err
    warn = [r for r in doc["reports"] if r["level"] == "WARN"]
    assert warn, doc["reports"]
    assert "command timeout" in warn[-1]["message"]
    assert warn[-1]["values"]["command timeout fallback"] == "active"
    assert doc["rig"]["command_timeout"] is True


#: stops the controller (its pid in argv[1]) once the sim has accepted commands
_STOP_AFTER_COMMANDS = r'''
import os, signal, sys, time, rclpy
from clutch_msgs.msg import RigDiagnostics
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
rclpy.init(); n = rclpy.create_node("stopper")
last = []
n.create_subscription(RigDiagnostics, "/clutch_rig/diagnostics", last.append, qos)
end = time.monotonic() + 60
while time.monotonic() < end and not (last and last[-1].commands_accepted > 200):
    rclpy.spin_once(n, timeout_sec=0.05)
if not last or last[-1].commands_accepted <= 200:
    sys.exit("no commands accepted")
os.kill(int(sys.argv[1]), signal.SIGTERM)
'''


def test_diagnostics_error_on_divergence(spawn, python, tmp_path: Path) -> None:
    """The runaway 4-DOF network of test_rig.py's divergence test: the sim's last report is
    ERROR with the reason, then it exits 3."""
    from clutch_rig.network import packaged_config

    cfg = yaml.safe_load(packaged_config("fourdof").read_text())
    # engine torque = 1000 N m s/rad x speed: runaway positive feedback, energy blows up in ms
    cfg["sources"][0] = {"name": "T1", "node": "engine",
                         "speed_table": {"speed": [0.0, 1e12], "torque": [0.0, 1e15]}}
    path = tmp_path / "unstable.yaml"
    path.write_text(yaml.safe_dump(cfg))
    sim = spawn(SIM, "--ros-args", "-p", f"model:={path}", "-p", "auto_start:=false",
                "-p", "duration:=5.0")
    doc = probe(spawn, python, tmp_path / "run.json", "run", 60, "10.0")
    # the sim ends by itself after its last report (no signal: one would race its exit code)
    try:
        _o, err = sim.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        _o, err = finish(sim, 30)
    assert sim.returncode == 3, err[-2000:]
    assert levels(doc["reports_before_start"])[-1] == "OK"
    assert doc["reports"], err[-2000:]
    last = doc["reports"][-1]
    assert last["level"] == "ERROR", doc["reports"]
    assert last["message"].startswith("diverged: SolverDivergence"), last
    assert last["values"]["status"].startswith("diverged")
