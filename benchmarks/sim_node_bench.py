"""Sim-node real-time benchmark: the installed sim publishing at 1 kHz for 60 s (issue 5).

Starts ``lib/clutch_rig/sim`` (the 13-DOF 2-3 shift, then 3rd gear) on an isolated localhost-only
domain with a separate subscriber process, and prints:

* physics-loop deadline misses and step (loop work) time p50/p99, from the node's diagnostics;
* the publication rate a subscriber achieved against the nominal rate;
* the node's CPU share (user + system time from /proc over wall time), its busiest threads, and
  the whole machine's busy share (/proc/stat) over the same window;
* the **peer**: a null loop -- the same absolute-deadline pacing (``DeadlineClock``, same period,
  same wake-up latency request) doing no work at all -- run in its own process over the same
  window. Its misses are what this machine does to any 1 kHz loop (timer slack, vCPU preemption
  by the host); the node's misses are printed as a ratio against it. Its CPU share is what
  merely sleeping and waking 1000 times a second costs here (on the project's VM ~8-12 % of a
  core: each wake-up is charged ~100 us), a floor inside the node's share too.

The subscriber takes every message with one wait-set wake-up per burst (not an executor round per
message) so that it disturbs the node as little as a subscriber can, and keeps 1000 samples of
best-effort history so that a burst published after a stall is counted, not overwritten.
Not a test: the numbers depend on the machine and on what else runs on it.

    scripts/bench sim [--duration 60] [--rate 1000] [--spin-margin 0] [--cpu-dma-latency 0]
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
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from clutch_rig.nodes.intake import CommandIntake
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
deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                  durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
subs = [n.create_subscription(PowertrainState, "/clutch_rig/state", on_state, deep),
        n.create_subscription(RigDiagnostics, "/clutch_rig/diagnostics", on_diag, latched)]
intake = CommandIntake(n.context, subs, name="counter")
intake.start()
while st["first"] is None or time.monotonic() - st["first"] < window + 0.5:
    time.sleep(0.05)
intake.stop()
json.dump(st, open(out, "w"))
'''

NULL_LOOP = r'''
import json, sys, time
from clutch_rig.rig.realtime import DeadlineClock, WakeupLatency
out, window, period, margin, dma = (sys.argv[1], float(sys.argv[2]), float(sys.argv[3]),
                                    float(sys.argv[4]), int(sys.argv[5]))
hold = None
if dma >= 0:
    try:
        hold = WakeupLatency.request(dma)
    except OSError:
        pass
clock = DeadlineClock(period, 1.0, spin_margin=margin)
misses = n = 0
worst = 0.0
t_end = time.monotonic() + window
cpu0 = time.process_time()
while time.monotonic() < t_end:
    late = time.monotonic() - clock.next_deadline()
    worst = max(worst, late)
    misses += clock.wait()
    n += 1
json.dump({"periods": n, "misses": misses, "worst_lateness_s": worst,
           "cpu_share": (time.process_time() - cpu0) / window,
           "wakeup_request": hold is not None}, open(out, "w"))
'''


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def thread_cpu(pid: int) -> dict[str, float]:
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            comm = (task / "comm").read_text().strip()
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        ticks = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        out[f"{comm}/{task.name}"] = ticks
    return out


def machine_busy() -> tuple[float, float]:
    """(busy, total) jiffies of all CPUs from /proc/stat (idle + iowait count as not busy)."""
    v = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    total = sum(v[:8])
    return total - v[3] - v[4], total


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="measured window, s")
    ap.add_argument("--rate", type=float, default=1000.0, help="publication rate, Hz")
    ap.add_argument("--spin-margin", type=float, default=0.0,
                    help="sim parameter spin_margin (s): spin the last part of each wait")
    ap.add_argument("--cpu-dma-latency", type=int, default=0,
                    help="sim parameter cpu_dma_latency (us; -1: no wake-up latency request)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        out, peer_out = Path(tmp, "count.json"), Path(tmp, "peer.json")
        counter = subprocess.Popen([sys.executable, "-c", COUNTER, str(out), str(args.duration)],
                                   env=env)
        time.sleep(1.0)
        sim = subprocess.Popen([str(SIM), "--ros-args", "-p", f"publish_rate:={args.rate}",
                                "-p", f"duration:={args.duration + 30}",
                                "-p", f"spin_margin:={args.spin_margin}",
                                "-p", f"cpu_dma_latency:={args.cpu_dma_latency}"], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(2.0)  # start-up (imports, model assembly) is not part of the window
        peer = subprocess.Popen([sys.executable, "-c", NULL_LOOP, str(peer_out),
                                 str(args.duration), str(1.0 / args.rate),
                                 str(args.spin_margin), str(args.cpu_dma_latency)], env=env)
        cpu0, wall0, thr0, mach0 = cpu_seconds(sim.pid), time.monotonic(), \
            thread_cpu(sim.pid), machine_busy()
        counter.wait(timeout=args.duration + 60)
        cpu1, wall1, thr1, mach1 = cpu_seconds(sim.pid), time.monotonic(), \
            thread_cpu(sim.pid), machine_busy()
        peer.wait(timeout=30)
        sim.terminate()
        _o, err = sim.communicate(timeout=10)
        st = json.loads(out.read_text())
        nl = json.loads(peer_out.read_text())
    wall = wall1 - wall0
    d = st["diag"] or {}
    threads = sorted(((thr1[k] - thr0.get(k, 0.0)) / wall, k) for k in thr1)[::-1][:3]
    wakeup = "holding a" in err
    result = {
        "window_s": args.duration,
        "nominal_rate_hz": args.rate,
        "achieved_rate_hz": st["count"] / args.duration,
        "achieved_rate_pct": 100.0 * st["count"] / (args.duration * args.rate),
        "deadline_misses": d.get("misses"),
        "loop_iterations": d.get("steps"),
        "step_time_p50_ms": 1e3 * d["p50"] if d else None,
        "step_time_p99_ms": 1e3 * d["p99"] if d else None,
        "node_cpu_share_pct": 100.0 * (cpu1 - cpu0) / wall,
        "node_threads_pct": {k: round(100.0 * v, 1) for v, k in threads},
        "machine_busy_pct": 100.0 * (mach1[0] - mach0[0]) / max(1, mach1[1] - mach0[1]),
        "wakeup_latency_request": wakeup,
        "peer_null_loop_periods": nl["periods"],
        "peer_null_loop_misses": nl["misses"],
        "peer_null_loop_cpu_share_pct": 100.0 * nl["cpu_share"],
        "peer_null_loop_worst_lateness_ms": 1e3 * nl["worst_lateness_s"],
        "misses_ratio_node_to_peer": (d["misses"] / nl["misses"]) if d and nl["misses"]
        else None,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print("sim node, 13-DOF powertrain, physics dt 1e-4 s "
              f"(machine busy share is of all {os.cpu_count()} CPUs)")
        for k, v in result.items():
            print(f"  {k:34s} {v:.3f}" if isinstance(v, float) else f"  {k:34s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
