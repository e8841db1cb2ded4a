"""Fault behaviour of the installed sim and shift controller (issue 9, items 4-8): bad
configuration is refused in one line with exit code 2, oversized input leaves the log and the
memory bounded, a second sim or a second controller is refused and reported, a QoS-incompatible
peer is reported. Real processes over Fast DDS on an isolated, localhost-only domain.

Nothing here waits a fixed time for something to happen: each step waits for a condition (the
sim's own diagnostics, a process exit) with a generous timeout.
"""

from __future__ import annotations

import json
import os
import random
import re
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from .conftest import INSTALL, PEERS, _require_ros

pytestmark = pytest.mark.ros

LIB = INSTALL / "clutch_rig" / "lib" / "clutch_rig"
SIM = LIB / "sim"
CONTROLLER = LIB / "shift_controller"
PARAMS = INSTALL / "clutch_rig" / "share" / "clutch_rig" / "params"


@pytest.fixture
def ros_domain_env() -> dict[str, str]:
    """As tests/ros/conftest.py's, but on domains 215-232 (their ports lie above Linux's ephemeral
    range, 32768-60999, unlike those of 102-214): other test runs on this shared
    machine pick theirs in 1-100, and a process of another run on our domain would be exactly
    the second sim or second controller these tests are about."""
    _require_ros()
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(random.randint(215, 232))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def finish(proc: subprocess.Popen[str], timeout: float = 60) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()


def run(exe: Path, *args: object, env: dict[str, str], timeout: float = 120
        ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(exe), *map(str, args)], env=env, capture_output=True, text=True,
                          timeout=timeout)


#: Fast DDS 3.2's own report of a race in its XTypes type lookup: a getTypes reply whose nested
#: types are not all registered yet fails its consistency check
#: (TypeLookupReplyListener::check_get_types_reply, logged at Error). Fast DDS asks a remote
#: participant for the types of the endpoints it discovers; nothing of clutch_rig's reads those
#: types, and the commands are unaffected. First seen on CI on 2026-12-17, after some 50 runs
#: without it.
_FASTDDS_TYPELOOKUP_RACE = re.compile(
    r"\[TYPELOOKUP_SERVICE_REPLY_LISTENER Error\] Error registering remote type: "
    r"TypeIdentifier unknown to TypeObjectRegistry")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def own_lines(err: str) -> list[str]:
    """A process's non-blank stderr lines, less Fast DDS's type-lookup race line (only that)."""
    lines = [_ANSI.sub("", ln) for ln in err.splitlines()]
    return [ln for ln in lines if ln.strip() and not _FASTDDS_TYPELOOKUP_RACE.search(ln)]


def one_line(stderr: str) -> str:
    lines = own_lines(stderr)
    assert len(lines) == 1, stderr[-3000:]
    assert "Traceback" not in stderr
    return lines[0]


class Diagnostics:
    """The sim's diagnostics as tests/ros/peers/diag_log.py writes them (one JSON per line)."""

    def __init__(self, spawn: Callable[..., subprocess.Popen[str]], python: str,
                 tmp: Path) -> None:
        self.path, self.stop = tmp / "diag.jsonl", tmp / "diag.stop"
        self.proc = spawn(python, PEERS / "diag_log.py", self.path, "300", self.stop)

    def rows(self) -> list[dict[str, Any]]:
        if not self.path.exists():
            return []
        return [json.loads(ln) for ln in self.path.read_text().splitlines() if ln.endswith("}")]

    def wait(self, pred: Callable[[dict[str, Any]], bool], what: str,
             timeout: float = 90) -> dict[str, Any]:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            rows = self.rows()
            if rows and pred(rows[-1]):
                return rows[-1]
            time.sleep(0.1)
        last = self.rows()[-1:] or [None]
        pytest.fail(f"timed out waiting for {what}; last diagnostics: {last[0]}")

    def close(self) -> None:
        self.stop.touch()
        finish(self.proc, 30)


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def sender(spawn, python: str, out: Path, *args: object) -> subprocess.Popen[str]:
    return spawn(python, PEERS / "command_sender.py", out, *map(str, args))


# -- 5: bad configuration ------------------------------------------------------------------------
SIM_FILE = "/clutch_rig/sim:\n  ros__parameters:\n"
CONTROLLER_FILE = "/clutch_rig/shift_controller:\n  ros__parameters:\n"

#: (id, executable, parameter file text or None, extra arguments, expected text in the line)
BAD = [
    ("sim-missing-file", SIM, None, ["--params-file", "/nonexistent/sim.yaml"],
     "No such file"),
    ("sim-malformed-file", SIM, "a: [\n", [], "not valid YAML"),
    ("sim-file-for-other-node", SIM, "/clutch_rig/sim2:\n  ros__parameters:\n    duration: 1.0\n",
     [], "does not address node /clutch_rig/sim"),
    ("sim-misspelt-in-file", SIM, SIM_FILE + "    phyiscs_dt: 1.0e-4\n", [],
     "did you mean physics_dt"),
    ("sim-misspelt-p", SIM, None, ["-p", "publish_rat:=1000.0"], "did you mean publish_rate"),
    ("sim-negative-dt", SIM, SIM_FILE + "    physics_dt: -1.0e-4\n", [], "physics_dt"),
    ("sim-zero-dt", SIM, None, ["-p", "physics_dt:=0.0"], "physics_dt"),
    ("sim-unknown-model", SIM, None, ["-p", "model:=at14"], "parameter model"),
    ("sim-zero-publish-rate", SIM, None, ["-p", "publish_rate:=0.0"], "publish_rate"),
    ("sim-zero-diagnostics-rate", SIM, None, ["-p", "diagnostics_rate:=0"],
     "diagnostics_rate"),
    ("sim-bad-timeout-behaviour", SIM, None, ["-p", "timeout_behaviour:=freeze"],
     "timeout_behaviour must be one of profile, release, hold"),
    ("sim-string-for-float", SIM, SIM_FILE + "    physics_dt: \"0.0001\"\n", [],
     "expected a float, got a string"),
    ("sim-bool-for-float", SIM, None, ["-p", "duration:=true"], "expected a float, got a bool"),
    ("sim-float-for-int", SIM, None, ["-p", "cpu_dma_latency:=0.5"], "expected an integer"),
    ("sim-malformed-p", SIM, None, ["-p", "duration:=["], "parameter override"),
    ("sim-period-not-whole-steps", SIM, None, ["-p", "publish_rate:=300.0"],
     "whole number of physics steps"),
    ("sim-joint-rate-not-a-divisor", SIM, None, ["-p", "joint_states_rate:=300.0"],
     "joint_states_rate must be publish_rate (1000 Hz) divided by a whole number, got 300 Hz"),
    ("sim-joint-rate-above-loop", SIM, None, ["-p", "joint_states_rate:=2000.0"],
     "joint_states_rate must be publish_rate"),
    ("sim-priority-out-of-range", SIM, None, ["-p", "thread_priority:=100"],
     "thread_priority"),
    ("sim-trace-in-no-directory", SIM, None, ["-p", "period_trace:=/nonexistent/dir/p.npz"],
     "period_trace must be a file in an existing directory"),
    ("controller-bad-case-file", CONTROLLER,
     CONTROLLER_FILE + "    ramp_trigger: pressure\n", [], "ramp_trigger"),
    ("controller-bad-burst", CONTROLLER, CONTROLLER_FILE + '    pressure_burst: "200@80"\n', [],
     "pressure_burst"),
    ("controller-misspelt", CONTROLLER, CONTROLLER_FILE + "    ramp_att: 1.58\n", [],
     "did you mean ramp_at"),
    ("controller-sim-file", CONTROLLER, None, ["--params-file", PARAMS / "sim.yaml"],
     "does not address node /clutch_rig/shift_controller"),
    ("controller-missing-file", CONTROLLER, None, ["--params-file", "/nonexistent/c.yaml"],
     "No such file"),
    ("controller-unknown-friction", CONTROLLER, None, ["-p", "friction:=sticky"], "friction"),
]


@pytest.mark.parametrize(("exe", "text", "extra", "expect"), [b[1:] for b in BAD],
                         ids=[b[0] for b in BAD])
def test_bad_configuration_is_one_line_and_exit_2(exe: Path, text: str | None, extra: list,
                                                  expect: str, tmp_path: Path,
                                                  ros_domain_env) -> None:
    args: list[object] = ["--ros-args"]
    if text is not None:
        path = tmp_path / "params.yaml"
        path.write_text(text)
        args += ["--params-file", path]
    r = run(exe, *args, *extra, env=ros_domain_env)
    line = one_line(r.stderr)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert line.startswith(f"{exe.name}: error: ") and expect in line, line


def test_real_time_factor_minus_one_exits_nonzero(tmp_path: Path, ros_domain_env) -> None:
    """Issue 9 item 4: the parameter file of the report, ``real_time_factor: -1`` (an integer
    literal, too), used to kill the physics thread while the process stayed up."""
    path = tmp_path / "sim.yaml"
    path.write_text(SIM_FILE + "    real_time_factor: -1\n")
    r = run(SIM, "--ros-args", "--params-file", path, env=ros_domain_env)
    line = one_line(r.stderr)
    assert r.returncode != 0
    assert "real_time_factor must be a number >= 0" in line


def test_integer_for_float_is_accepted(tmp_path: Path, ros_domain_env) -> None:
    """``publish_rate: 500`` and ``duration: 1`` (integers) are the floats 500.0 and 1.0: the run
    goes ahead and finishes at 1.0 s (unpaced, so it needs no start call and no wall time)."""
    path = tmp_path / "sim.yaml"
    path.write_text(SIM_FILE + "    publish_rate: 500\n    duration: 1\n    exit_on_finish: true\n"
                    "    real_time_factor: 0\n    peer_check_time: 0\n")
    r = run(SIM, "--ros-args", "--params-file", path, env=ros_domain_env, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "publishing at 500 Hz" in r.stderr and "finished at sim time 1.0000 s" in r.stderr


# -- 6: bounded logging and memory ----------------------------------------------------------------
def test_huge_element_names_leave_log_and_memory_bounded(spawn, python, tmp_path: Path) -> None:
    """Ten commands naming a 10 MB element: every log line stays under 1 kB and the sim's RSS
    grows by less than 5 MB (issue 9 item 6: it went from 123 to 302 MB and stayed there)."""
    sim = spawn(SIM, "--ros-args", "-p", "auto_start:=false")
    diag = Diagnostics(spawn, python, tmp_path)
    # warm-up: a few 1 kB names take every code path once (claim, rejection, warning)
    warm = sender(spawn, python, tmp_path / "warm.json", "--count", 5, "--element-size", 1000)
    assert own_lines(finish(warm)[1]) == [] and warm.returncode == 0
    diag.wait(lambda d: d["commands_rejected"] >= 5, "the warm-up rejections")
    before = rss_kb(sim.pid)
    big = sender(spawn, python, tmp_path / "big.json", "--count", 10, "--rate", 5,
                 "--element-size", 10_000_000)
    _o, err = finish(big, 180)
    assert big.returncode == 0, err[-2000:]
    diag.wait(lambda d: d["commands_rejected"] >= 15, "the ten 10 MB rejections", timeout=180)
    after = rss_kb(sim.pid)
    diag.close()
    sim.terminate()
    _o, sim_err = finish(sim)
    growth_mb = (after - before) / 1024
    print(f"\nsim RSS {before / 1024:.1f} MB before, {after / 1024:.1f} MB after ten 10 MB "
          f"element names: {growth_mb:+.2f} MB; longest log line "
          f"{max(len(ln) for ln in sim_err.splitlines())} characters")
    assert growth_mb < 5.0
    assert "unknown element" in sim_err and "(10000000 characters)" in sim_err
    assert all(len(ln.encode()) < 1024 for ln in sim_err.splitlines())
    assert len(sim_err) < 50_000


# -- 7: control ownership -------------------------------------------------------------------------
@pytest.mark.parametrize("look", [None, 0.0], ids=["startup-look", "no-startup-look"])
def test_second_sim_is_refused_or_reported(spawn, python, tmp_path: Path,
                                           look: float | None) -> None:
    """A second sim on the domain: it looks for a state publisher before it creates its own
    (``peer_check_time``, 2 s from start-up by default) and refuses to start, in one line, exit
    code 4, the first one unharmed. When discovery is slower than that look (forced here with
    peer_check_time 0, which still looks once), both find two state publishers within 0.5 s
    and stop, each with exit code 4 and the reason in its log and its last diagnostics."""
    first = spawn(SIM, "--ros-args", "-p", "auto_start:=false")
    diag = Diagnostics(spawn, python, tmp_path)
    diag.wait(lambda d: d["status"] == "waiting for start_shift", "the first sim")
    extra = [] if look is None else ["-p", f"peer_check_time:={look}"]
    second = spawn(SIM, "--ros-args", "-p", "auto_start:=false", *extra)
    _o, err2 = finish(second, 120)
    assert second.returncode == 4, err2[-2000:]
    if "refusing to start" in err2:
        line = one_line(err2)
        assert "another publisher is on /clutch_rig/state" in line, line
        n = len(diag.rows())  # the first one goes on as if nothing happened
        diag.wait(lambda d: len(diag.rows()) > n + 5, "more diagnostics of the first sim")
        assert first.poll() is None and diag.rows()[-1]["status"] == "waiting for start_shift"
        print("\nthe second sim refused to start")
    else:
        assert "another publisher appeared on /clutch_rig/state" in err2, err2[-2000:]
        _o, err1 = finish(first, 120)
        assert first.returncode == 4 and "another publisher appeared" in err1, err1[-2000:]
        final = diag.wait(lambda d: d["status"].startswith("error"), "an error status")
        assert "two sims on one domain" in final["status"]
        print("\nboth sims found each other late and stopped")
    diag.close()


def test_second_controller_is_rejected_and_counted(spawn, python, tmp_path: Path) -> None:
    # arbitration, not the ingress budget: a budget no burst reaches (a loaded machine delivers
    # a stalled period's commands together), so that every command is accepted or refused
    sim = spawn(SIM, "--ros-args", "-p", "auto_start:=false", "-p", "command_timeout:=0.0",
                "-p", "command_budget:=1000000")
    diag = Diagnostics(spawn, python, tmp_path)
    stop_a = tmp_path / "stop_a"
    a = sender(spawn, python, tmp_path / "a.json", "--name", "controller_a", "--until", stop_a,
               "--rate", 100, "--timeout", 240)
    diag.wait(lambda d: d["pressure_controller"].startswith("/controller_a "),
              "controller_a to hold control")
    b = sender(spawn, python, tmp_path / "b.json", "--name", "controller_b", "--count", 300,
               "--rate", 200)
    _o, err = finish(b, 120)
    assert b.returncode == 0, err[-2000:]
    assert json.loads((tmp_path / "b.json").read_text())["sent"] == 300
    d = diag.wait(lambda d: d["commands_not_in_control"] >= 300, "300 foreign commands counted")
    # every one of B's commands and none of A's (all valid) was refused; A still in control
    assert d["commands_not_in_control"] == 300 and d["commands_rejected"] == 300, d
    assert d["commands_dropped"] == 0, d
    assert d["pressure_controller"].startswith("/controller_a "), d
    accepted_with_a = d["commands_accepted"]
    assert accepted_with_a > 0
    # hand-over: A goes away, the next publisher takes control
    stop_a.touch()
    _o, err = finish(a, 120)
    assert a.returncode == 0, err[-2000:]
    c = sender(spawn, python, tmp_path / "c.json", "--name", "controller_c", "--count", 200,
               "--rate", 100)
    assert own_lines(finish(c, 120)[1]) == [] and c.returncode == 0
    sent_a = json.loads((tmp_path / "a.json").read_text())["sent"]
    d = diag.wait(lambda d: d["pressure_controller"].startswith("/controller_c ")
                  and d["commands_accepted"] + d["commands_not_in_control"] >= sent_a + 500,
                  "controller_c to take over")
    # C's commands that arrived before the sim saw A leave may be refused; the rest count
    assert d["commands_accepted"] == sent_a + 200 - (d["commands_not_in_control"] - 300), d
    diag.close()
    sim.terminate()
    _o, sim_err = finish(sim)
    assert "rejected apply-pressure command for 'C1' from another publisher" in sim_err
    assert "control taken over: the previous owner is gone by publisher" in sim_err


def test_release_control_hands_over_while_the_owner_is_still_there(spawn, python,
                                                                   tmp_path: Path,
                                                                   ros_domain_env) -> None:
    """~/release_control frees the command topic although its owner's publisher still exists:
    the next publisher that sends takes control (docs/realtime.md, handing over control)."""
    sim = spawn(SIM, "--ros-args", "-p", "auto_start:=false", "-p", "command_timeout:=0.0")
    diag = Diagnostics(spawn, python, tmp_path)
    linger = tmp_path / "linger"
    a = sender(spawn, python, tmp_path / "a.json", "--name", "controller_a", "--count", 20,
               "--linger", linger, "--timeout", 240)
    diag.wait(lambda d: d["pressure_controller"].startswith("/controller_a ")
              and d["commands_accepted"] == 20, "controller_a's 20 commands")
    code = (
        "import rclpy\n"
        "from std_srvs.srv import Trigger\n"
        "rclpy.init(); n = rclpy.create_node('releaser')\n"
        "c = n.create_client(Trigger, '/clutch_rig/sim/release_control')\n"
        "assert c.wait_for_service(timeout_sec=60)\n"
        "f = c.call_async(Trigger.Request()); rclpy.spin_until_future_complete(n, f, "
        "timeout_sec=60)\n"
        "print(f.result().message); rclpy.shutdown()\n"
    )
    r = subprocess.run([python, "-c", code], env=ros_domain_env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and "released /clutch_rig/cmd/apply_pressure" in r.stdout, r.stderr
    assert a.poll() is None  # A's publisher is still there
    b = sender(spawn, python, tmp_path / "b.json", "--name", "controller_b", "--count", 30)
    assert own_lines(finish(b, 120)[1]) == [] and b.returncode == 0
    d = diag.wait(lambda d: d["commands_accepted"] == 50, "controller_b's 30 commands")
    assert d["pressure_controller"].startswith("/controller_b "), d
    assert d["commands_not_in_control"] == 0, d
    linger.touch()
    finish(a)
    diag.close()
    sim.terminate()
    _o, err = finish(sim)
    assert "cmd/apply_pressure: control released" in err
    assert "control claimed by publisher" in err


# -- 8: QoS incompatibility ---------------------------------------------------------------------
def test_best_effort_command_publisher_is_reported(spawn, python, tmp_path: Path) -> None:
    sim = spawn(SIM, "--ros-args", "-p", "auto_start:=false")
    diag = Diagnostics(spawn, python, tmp_path)
    diag.wait(lambda d: d["status"] == "waiting for start_shift", "the sim")
    be = sender(spawn, python, tmp_path / "be.json", "--best-effort", "--until",
                tmp_path / "be.stop", "--rate", 20, "--timeout", 120)
    d = diag.wait(lambda d: d["qos_incompatible"] >= 1, "the QoS mismatch in the diagnostics")
    (tmp_path / "be.stop").touch()
    finish(be)
    assert d["commands_accepted"] == 0 and d["commands_rejected"] == 0  # nothing got through
    diag.close()
    sim.terminate()
    _o, err = finish(sim)
    assert ("QoS mismatch on cmd/apply_pressure: a publisher offers an incompatible RELIABILITY "
            "policy") in err


def test_controller_reports_an_incompatible_subscriber(spawn, python) -> None:
    """The controller's command publishers are volatile; a transient-local reader of them can
    never match, and the controller says so (in its log, as it happens)."""
    controller = spawn(CONTROLLER)
    code = (
        "import rclpy\n"
        "from clutch_msgs.msg import ApplyPressureCommand\n"
        "from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy\n"
        "rclpy.init(); n = rclpy.create_node('latched_reader')\n"
        "q = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,\n"
        "               durability=DurabilityPolicy.TRANSIENT_LOCAL)\n"
        "n.create_subscription(ApplyPressureCommand, '/clutch_rig/cmd/apply_pressure',\n"
        "                      lambda m: None, q)\n"
        "rclpy.spin(n)\n"
    )
    reader = spawn(python, "-c", code)
    lines: list[str] = []
    assert controller.stderr is not None

    def read() -> None:
        for ln in controller.stderr:  # type: ignore[union-attr]
            lines.append(ln)

    pump = threading.Thread(target=read, daemon=True)
    pump.start()
    want = "QoS mismatch on cmd/apply_pressure: a subscription requests a DURABILITY policy"
    end = time.monotonic() + 90
    while time.monotonic() < end and not any(want in ln for ln in lines):
        time.sleep(0.1)
    reader.terminate()
    controller.terminate()
    pump.join(30)
    assert any(want in ln for ln in lines), "".join(lines)[-3000:]


# -- 3: one timebase -----------------------------------------------------------------------------
def test_stamps_are_sim_time_and_agree_with_clock(spawn, python, tmp_path: Path) -> None:
    """Every header stamp the sim writes is the sim time of its loop period, the value /clock
    carries for that period (issue 9 item 3: the stamps were wall time, /clock sim time)."""
    out = tmp_path / "stamps.json"
    # until both state and /clock reached 0.45 s of the 0.5 s run: the probe decodes three 1 kHz
    # streams in one Python thread and, on a loaded machine, drops best-effort states while it
    # starts (a CI run got 3 of the first 250, then every one) and falls behind on the reliable
    # /clock (a CI run had decoded 87 when the 0.45 s state came)
    probe = spawn(python, PEERS / "stamp_probe.py", out, "120", "0.45")
    sim = spawn(SIM, "--ros-args", "-p", "auto_start:=false", "-p", "duration:=0.5")
    starter = spawn(python, PEERS / "start_when_ready.py", "90", "/clutch_rig/state:1",
                    "/clutch_rig/diagnostics:1", "/clock:1")
    _o, err = finish(starter, 120)
    assert starter.returncode == 0, err[-2000:]
    _o, err = finish(probe, 150)
    assert probe.returncode == 0, err[-2000:]
    sim.terminate()
    finish(sim)
    s = json.loads(out.read_text())
    clock = set(s["clock"])
    assert len(s["state"]) > 100 and len(clock) > 100
    for topic in ("state", "friction", "diagnostics"):
        for stamp, sim_time in s[topic]:
            assert stamp == round(sim_time * 1e9), (topic, stamp, sim_time)
    # /clock and the stamps are the same grid of loop periods (1 ms) in the same timebase: every
    # value a period end, /clock never goes back, and the two share their values (either stream
    # may skip some for a slow reader: state is best effort, /clock's writer keeps the last 10)
    assert all(c % 1_000_000 == 0 for c in s["clock"])
    assert all(stamp % 1_000_000 == 0 for stamp, _t in s["state"])
    assert s["clock"] == sorted(s["clock"])
    shared = clock & {stamp for stamp, _t in s["state"]}
    assert len(shared) > 50
    assert max(clock) >= 200_000_000  # the probe stops once state and /clock reached 0.45 s
