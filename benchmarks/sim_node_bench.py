"""Sim-node real-time benchmark: the installed sim publishing at 1 kHz for 60 s (issue 5).

Starts ``lib/clutch_rig/sim`` (the 13-DOF 2-3 shift, then 3rd gear) on an isolated localhost-only
domain with a separate subscriber process, and prints: physics-loop deadline misses, step (loop
work) time p50/p99 from the node's own diagnostics, the publication rate the subscriber achieved
against the nominal rate, and the node's CPU share (user + system time from /proc over wall time).
Not a test: the numbers depend on the machine and on what else runs on it.

    scripts/bench sim [--duration 60] [--rate 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SIM = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig" / "sim"
COUNTER = r'''
import json, sys, time, rclpy
from clutch_msgs.msg import PowertrainState, RigDiagnostics
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy, DurabilityPolicy
out, window = sys.argv[1], float(sys.argv[2])
rclpy.init()
n = rclpy.create_node("bench_counter")
st = {"first": None, "count": 0, "diag": None}
def on_state(m):
    now = time.monotonic()
    if st["first"] is None:
        st["first"] = now
    if now - st["first"] <= window:
        st["count"] += 1
def on_diag(m):
    st["diag"] = dict(steps=m.steps, misses=m.deadline_misses, p50=m.step_time_p50,
                      p99=m.step_time_p99, sim_time=m.sim_time, status=m.status)
n.create_subscription(PowertrainState, "/clutch_rig/state", on_state, qos_profile_sensor_data)
qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
n.create_subscription(RigDiagnostics, "/clutch_rig/diagnostics", on_diag, qos)
while st["first"] is None or time.monotonic() - st["first"] < window + 0.5:
    rclpy.spin_once(n, timeout_sec=0.05)
json.dump(st, open(out, "w"))
'''


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="measured window, s")
    ap.add_argument("--rate", type=float, default=1000.0, help="publication rate, Hz")
    ap.add_argument("--spin-margin", type=float, default=0.0,
                    help="sim parameter spin_margin (s): spin the last part of each wait")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp, "count.json")
        counter = subprocess.Popen([sys.executable, "-c", COUNTER, str(out), str(args.duration)],
                                   env=env)
        time.sleep(1.0)
        sim = subprocess.Popen([str(SIM), "--ros-args", "-p", f"publish_rate:={args.rate}",
                                "-p", f"duration:={args.duration + 30}",
                                "-p", f"spin_margin:={args.spin_margin}"], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(2.0)  # start-up (imports, model assembly) is not part of the window
        cpu0, wall0 = cpu_seconds(sim.pid), time.monotonic()
        counter.wait(timeout=args.duration + 60)
        cpu1, wall1 = cpu_seconds(sim.pid), time.monotonic()
        sim.terminate()
        sim.wait(timeout=10)
        st = json.loads(out.read_text())
    d = st["diag"] or {}
    result = {
        "window_s": args.duration,
        "nominal_rate_hz": args.rate,
        "achieved_rate_hz": st["count"] / args.duration,
        "achieved_rate_pct": 100.0 * st["count"] / (args.duration * args.rate),
        "deadline_misses": d.get("misses"),
        "loop_iterations": d.get("steps"),
        "step_time_p50_ms": 1e3 * d["p50"] if d else None,
        "step_time_p99_ms": 1e3 * d["p99"] if d else None,
        "node_cpu_share_pct": 100.0 * (cpu1 - cpu0) / (wall1 - wall0),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print("sim node, 13-DOF powertrain, physics dt 1e-4 s")
        for k, v in result.items():
            print(f"  {k:22s} {v:.3f}" if isinstance(v, float) else f"  {k:22s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
