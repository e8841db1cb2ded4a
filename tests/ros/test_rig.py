"""The real-time rig over real ROS 2: the installed sim and shift-controller executables run as
separate processes on an isolated, localhost-only domain (issue 5 acceptance)."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from clutch_rig.bench.peer import start_peers, stop_peers

from .conftest import INSTALL, PEERS

pytestmark = pytest.mark.ros

LIB = INSTALL / "clutch_rig" / "lib" / "clutch_rig"
SIM = LIB / "sim"
CONTROLLER = LIB / "shift_controller"
CLI = LIB / "clutch-rig"

# clutch_msgs/PowertrainState phase codes and StickSlipEvent kinds
SECOND, TORQUE, INERTIA, THIRD = 0, 1, 2, 3
LOCK, BREAK_AWAY = 0, 1


def ros_args(**params: object) -> list[str]:
    args = ["--ros-args"]
    for k, v in params.items():
        val = str(v).lower() if isinstance(v, bool) else str(v)
        args += ["-p", f"{k}:={val}"]
    return args


def first_time(phases: list[list[float]], code: int) -> float | None:
    return next((t for p, t in phases if p == code), None)


def finish(proc: subprocess.Popen[str], timeout: float = 30) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()


def start_paused_sim(spawn, python, waits: dict[str, int], *args: str) -> subprocess.Popen[str]:
    """The sim waits for ~/start_shift; it is called once every topic in ``waits`` has the test's
    own subscribers (probes, controllers) connected, so none of them misses the start or a
    once-only message such as the final diagnostics."""
    sim = spawn(SIM, *args, "-p", "auto_start:=false")
    start_when_ready(spawn, python, waits)
    return sim


def start_when_ready(spawn, python, waits: dict[str, int]) -> None:
    """Call the waiting sim's ~/start_shift once every topic in ``waits`` has its subscribers."""
    starter = spawn(python, PEERS / "start_when_ready.py", "60",
                    *(f"/clutch_rig/{topic}:{n}" for topic, n in waits.items()))
    _o, err = finish(starter, 90)
    assert starter.returncode == 0, err


#: what tests/ros/peers/state_probe.py subscribes to
PROBE = {"state": 1, "friction": 1, "events": 1, "diagnostics": 1}


def test_installed_executables_are_where_ros2_run_looks() -> None:
    for exe in (SIM, CONTROLLER, LIB / "record", LIB / "replay"):
        assert exe.is_file() and exe.stat().st_mode & 0o111, exe


def test_shift_sequence_matches_offline_run(spawn, python, tmp_path: Path, ros_domain_env) -> None:
    """The closed loop sim <-> shift controller against the offline run of the same inputs.

    The loop is only as punctual as its slowest process: while this VM's host deschedules the
    controller's vCPU (the null-loop peers of ``clutch_rig.bench.peer`` see stalls of 50-150 ms
    several times a minute), the sim keeps the last commanded pressure, and an event that falls
    in such a stall moves by its length. So the structure is asserted on every attempt and the
    event times get up to 3 attempts, each reported with the worst stall the peers saw."""
    offline = subprocess.run([str(CLI), "shift", "--json", "--quiet"], env=ros_domain_env,
                             capture_output=True, text=True, timeout=300, check=True)
    ref = json.loads(offline.stdout)
    report = []
    for attempt in range(3):
        run_dir = tmp_path / f"run{attempt}"
        run_dir.mkdir()
        peers = start_peers(run_dir, 120.0, env=ros_domain_env)
        out = run_dir / "probe.json"
        probe = spawn(python, PEERS / "state_probe.py", out, "60")
        controller = spawn(CONTROLLER)
        # the controller reads /clock only (its law is the time-triggered schedule); until its
        # first command arrives the sim runs the same schedule from its own profile
        sim = start_paused_sim(spawn, python, PROBE, *ros_args(duration=2.5))
        finish(probe, 90)
        worst_stall = max(float(t.late.max()) for t in stop_peers(peers))
        s = json.loads(out.read_text())
        sim.terminate()
        _o, sim_err = finish(sim)
        assert controller.poll() is None, "the shift controller died"
        controller.terminate()
        finish(controller)
        assert s["diagnostics"]["status"] == "finished", sim_err[-2000:]
        # the state stream shows 2nd -> torque phase -> inertia phase -> 3rd gear
        order = [p for p, _t in s["phases"]]
        assert order[0] == SECOND and order[-1] == THIRD, (s["phases"], s["n_state"],
                                                           sim_err[-3000:])
        firsts = [order.index(c) for c in (SECOND, TORQUE, INERTIA, THIRD)]
        assert firsts == sorted(firsts), order
        assert s["all_finite"]
        assert s["c1_lock_seen_in_state"] is not None
        # event times within +-0.05 s of the offline `clutch-rig shift` run of the same inputs
        online = {"torque_phase_start": first_time(s["phases"], TORQUE),
                  "inertia_phase_start": first_time(s["phases"], INERTIA),
                  "lockup": next(e["time"] for e in s["events"]
                                 if e["element"] == "C1" and e["kind"] == LOCK)}
        errors = {k: None if v is None else round(v - ref[k], 4) for k, v in online.items()}
        report.append({"errors_s": errors, "worst_stall_ms": round(1e3 * worst_stall, 1)})
        print(f"\nattempt {attempt}: online {online}\noffline { {k: ref[k] for k in online} }"
              f"\nworst stall the peers saw: {1e3 * worst_stall:.1f} ms")
        if all(e is not None and abs(e) <= 0.05 for e in errors.values()):
            return
    pytest.fail(f"event times off by more than 0.05 s on every attempt: {report}")


def test_hil_outside_controller_is_followed(spawn, python, tmp_path: Path) -> None:
    out = tmp_path / "hil.json"
    hil = spawn(python, PEERS / "hil_controller.py", out, "60")
    sim = start_paused_sim(spawn, python, {"friction": 1, "diagnostics": 1},
                           *ros_args(duration=2.0, command_timeout=0.0))
    finish(hil, 90)
    sim.terminate()
    finish(sim)
    r = json.loads(out.read_text())
    assert r["status"] == "finished"
    lat = np.array(r["latencies"])
    assert lat.size > 100, "no command was seen reflected in the state"
    # after the first command, the state shows the HIL controller's values, not the profile
    assert r["matched"] >= 0.95 * r["c1_samples"] - 50, (r["matched"], r["c1_samples"])
    # its law (B1 dumped at 0.35 s, C1 from 250 kPa at 1.2 MPa/s) moves the lock-up well away
    # from the nominal schedule's (paper section 3.3: about 1.22 s)
    assert r["c1_lock"] is not None and abs(r["c1_lock"] - 1.22) > 0.1, r["c1_lock"]
    print(f"\ncommand -> state latency over {lat.size} commands: median {1e3 * np.median(lat):.2f}"
          f" ms, p99 {1e3 * np.percentile(lat, 99):.2f} ms; C1 locked at {r['c1_lock']:.4f} s")


def test_fuzzed_commands_are_rejected_and_counted(spawn, python, tmp_path: Path) -> None:
    """The fuzzer's 10 000 commands all reach the sim while it waits for its start (the intake
    takes and judges commands then as while running), and the 8 s run follows with no command:
    the counts are final before the run, and the command timeout must fall back during it,
    however slowly the machine ran the fuzzer (with the fuzzer sent during the run, a fuzzer
    that started late could end within 0.5 s of the run's end, and no timeout would fire)."""
    fuzz_out, probe_out = tmp_path / "fuzz.json", tmp_path / "probe.json"
    probe = spawn(python, PEERS / "state_probe.py", probe_out, "180")
    # a budget far above the fuzzer's bursts of 100: this test counts verdicts, not drops
    sim = spawn(SIM, *ros_args(duration=8.0, command_timeout=0.5, command_budget=100000),
                "-p", "auto_start:=false")
    fuzz = spawn(python, PEERS / "fuzz_commands.py", "10000", fuzz_out)
    _fo, fuzz_err = finish(fuzz, 180)
    assert fuzz.returncode == 0, fuzz_err[-2000:]
    start_when_ready(spawn, python, PROBE)
    finish(probe, 180)
    alive = sim.poll() is None
    sim.terminate()
    _o, err = finish(sim)
    sent = json.loads(fuzz_out.read_text())
    s = json.loads(probe_out.read_text())
    d = s["diagnostics"]
    assert alive, err[-2000:]
    assert sent["bad"] + sent["good"] == 10000
    assert d["status"] == "finished"
    assert d["commands_rejected"] == sent["bad"], (d, sent)
    assert d["commands_accepted"] == sent["good"], (d, sent)
    assert s["all_finite"], s["nonfinite_examples"]
    # no command during the 8 s run: the command timeout fell back, and said so
    assert d["command_timeout"] is True
    assert "falling back" in err
    assert "rejected apply-pressure command" in err


def test_divergence_stops_with_clear_error(spawn, python, tmp_path: Path) -> None:
    import yaml

    from clutch_rig.network import packaged_config

    cfg = yaml.safe_load(packaged_config("fourdof").read_text())
    # engine torque = 1000 N m s/rad x speed: runaway positive feedback, energy blows up in ms
    cfg["sources"][0] = {"name": "T1", "node": "engine",
                         "speed_table": {"speed": [0.0, 1e12], "torque": [0.0, 1e15]}}
    path = tmp_path / "unstable.yaml"
    path.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "probe.json"
    probe = spawn(python, PEERS / "state_probe.py", out, "40")
    sim = start_paused_sim(spawn, python, PROBE, *ros_args(model=str(path), duration=5.0))
    _o, err = finish(sim, 60)
    finish(probe, 60)
    s = json.loads(out.read_text())
    assert sim.returncode == 3, err[-2000:]
    assert "simulation stopped" in err and "SolverDivergence" in err
    assert s["diagnostics"]["status"].startswith("diverged")
    assert s["all_finite"]
    assert math.isfinite(s["max_sim_time"]) and s["max_sim_time"] < 5.0


def test_faster_than_real_time_publishes_clock(spawn, python) -> None:
    """real_time_factor 0 runs unpaced; a use_sim_time node's clock follows /clock."""
    follower = spawn(python, PEERS / "clock_follower.py", "60")
    sim = spawn(SIM, *ros_args(real_time_factor=0.0, duration=1.0))  # follower needs no start
    out, err = finish(follower, 90)
    sim.terminate()
    finish(sim)
    st = json.loads(out)
    assert st["status"] == "finished", err[-2000:]
    assert st["clock_msgs"] > 100 and st["monotonic"]
    # the sim stops advancing at duration = 1.0 s but keeps publishing its (frozen) clock
    assert st["last_clock"] == pytest.approx(1.0, abs=2e-3)
    assert st["node_time_at_end"] == pytest.approx(st["last_clock"], abs=2e-3)


def test_parameter_file_and_services(spawn, python, ros_domain_env) -> None:
    """The shipped params/sim.yaml loads; ~/start_shift starts the run and ~/reset restores the
    initial state (sim time 0, waiting for start_shift)."""
    params = INSTALL / "clutch_rig" / "share" / "clutch_rig" / "params" / "sim.yaml"
    assert params.is_file()
    sim = spawn(SIM, "--ros-args", "--params-file", params, "-p", "auto_start:=false")
    code = r'''
import json, time, rclpy
from std_srvs.srv import Trigger
from clutch_msgs.msg import PowertrainState
from rclpy.qos import qos_profile_sensor_data
rclpy.init(); n = rclpy.create_node("service_caller")
last = {}
n.create_subscription(PowertrainState, "/clutch_rig/state",
                      lambda m: last.update(t=m.sim_time, phase=m.phase), qos_profile_sensor_data)
def call(name):
    c = n.create_client(Trigger, f"/clutch_rig/sim/{name}")
    assert c.wait_for_service(timeout_sec=60)
    f = c.call_async(Trigger.Request()); rclpy.spin_until_future_complete(n, f, timeout_sec=60)
    return f.result().success
def watch(seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(n, timeout_sec=0.02)
    return dict(last)
end = time.monotonic() + 120
while "t" not in last and time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.05)
assert "t" in last, "no state from the sim in 120 s"
out = {"before": watch(1.0)}
out["start_ok"] = call("start_shift"); out["running"] = watch(1.0)
out["reset_ok"] = call("reset"); out["after_reset"] = watch(1.0)
print(json.dumps(out)); rclpy.shutdown()
'''
    r = subprocess.run([python, "-c", code], env=ros_domain_env, capture_output=True, text=True,
                       timeout=300)
    sim.terminate()
    finish(sim)
    assert r.returncode == 0, r.stderr[-2000:]
    st = json.loads(r.stdout)
    assert st["before"]["t"] == 0.0  # waiting for start_shift: frozen at the initial state
    assert st["start_ok"] and st["running"]["t"] > 0.2
    assert st["reset_ok"] and st["after_reset"]["t"] == 0.0 and st["after_reset"]["phase"] == 0


def test_a_topic_subscribed_late_is_published_from_then_on(spawn, python,
                                                           tmp_path: Path) -> None:
    """The sim writes its 1 kHz topics only while a subscription matches them
    (docs/realtime.md): a friction and /clock subscriber that arrives while the sim already
    runs with only a state subscriber receives them from then on, /clock (reliable) without a
    gap."""
    import pickle

    from clutch_msgs.msg import FrictionElementStates
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    listener = PEERS / "raw_listener.py"
    first = spawn(python, listener, tmp_path / "state.pkl",
                  "/clutch_rig/state=clutch_msgs/msg/PowertrainState", "--max", "300")
    assert first.stdout is not None and first.stdout.readline().strip() == "READY"
    sim = spawn(SIM, *ros_args(duration=300.0))
    assert sim.stderr is not None
    for line in sim.stderr:  # the sim's start-up line: its loop starts right after it
        if "publishing at" in line:
            break
    else:
        pytest.fail(f"the sim ended before it started (exit code {sim.wait()})")
    # listens for 20 s from its READY on
    late = spawn(python, listener, tmp_path / "late.pkl",
                 "/clutch_rig/friction=clutch_msgs/msg/FrictionElementStates",
                 "/clock=rosgraph_msgs/msg/Clock:reliable", "--idle", "30", "--max", "20")
    _o, err = finish(late, 120)
    assert late.returncode == 0, err[-2000:]
    got = pickle.loads((tmp_path / "late.pkl").read_bytes())
    fric = [deserialize_message(raw, FrictionElementStates).sim_time
            for topic, _r, _s, raw in got if topic == "/clutch_rig/friction"]
    clock = [c.clock.sec + 1e-9 * c.clock.nanosec
             for c in (deserialize_message(raw, Clock)
                       for topic, _r, _s, raw in got if topic == "/clock")]
    assert len(fric) > 100 and len(clock) > 100, (len(fric), len(clock))
    assert clock[0] > 0.0  # the sim ran (unsubscribed) before this subscriber came
    assert np.all(np.diff(fric) > 0)  # best effort: in order
    steps = np.diff(np.round(np.asarray(clock) * 1e3))  # one /clock per 1 ms period
    assert np.all(steps == 1), np.unique(steps, return_counts=True)
    for proc in (first, sim):
        proc.terminate()
        finish(proc)
