"""Sim-node real-time benchmark: the installed sim publishing at 1 kHz for 60 s (issue 5).

Starts ``lib/clutch_rig/sim`` (the 13-DOF 2-3 shift, then 3rd gear) on an isolated localhost-only
domain with a separate subscriber process, and prints:

* physics-loop deadline misses and step (loop work) time p50/p99, from the node's diagnostics;
* the publication rate a subscriber achieved against the nominal rate;
* the node's CPU share (user + system time from /proc over wall time), its busiest threads, and
  the whole machine's busy share (/proc/stat) over the same window;
* the lateness of every state message at the subscriber (arrival against the wall time its
  sim time is due at), and which runs of late states lie entirely in time when every peer was on
  time (the node's own) rather than containing a stall some peer saw (the machine's);
* **loop work** p50/p99 over every period of the window from the sim's period trace (its
  ``period_trace`` parameter: each period's start and work, written when it stops), over all
  periods and over those in quiet time (no peer stall near the period's start:
  :func:`clutch_rig.bench.periods.loop_work`), with issue 10's targets (node CPU <= 15 % of a
  core, the peers' sleeping cost beside it; loop work p99 <= 0.15 ms in quiet time);
* the **peers**: null loops, one pinned to each CPU -- the same absolute-deadline pacing
  (``DeadlineClock``, same period, same wake-up latency request) doing no work at all -- each in
  its own process over the same window. Their misses are what this machine does to any 1 kHz
  loop (timer slack, vCPU preemption by the host); the node's misses are printed as a ratio
  against the worst of them. Their CPU share is what
  merely sleeping and waking 1000 times a second costs here (on the project's VM ~8-12 % of a
  core: each wake-up is charged ~100 us), a floor inside the node's share too. See
  ``clutch_rig.bench.peer``.

The subscriber takes every message with one wait-set wake-up per burst (not an executor round per
message) so that it disturbs the node as little as a subscriber can, and keeps 1000 samples of
best-effort history so that a burst published after a stall is counted, not overwritten.
Not a test: the numbers depend on the machine and on what else runs on it.

    scripts/bench sim [--duration 60] [--rate 1000] [--spin-margin 0] [--cpu-dma-latency 0]
                      [--sim-env NAME=VALUE ...] [--sim-probe]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from clutch_rig.bench.peer import load_peer, quiet, start_peers, summary
from clutch_rig.bench.periods import loop_work
from clutch_rig.bench.rigprobe import SIM_PROBE, sim_probe_report

REPO = Path(__file__).resolve().parents[1]
SIM = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig" / "sim"
#: issue 10: the node at 1 kHz publication, physics at 1e-4 s, in % of a core, and its loop work
#: p99 in quiet time [ms]
TARGET_CPU_PCT = 15.0
TARGET_P99_MS = 0.15

COUNTER = r'''
import json, sys, time, rclpy
from clutch_msgs.msg import PowertrainState, RigDiagnostics
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from clutch_rig.nodes.intake import CommandIntake
out, window = sys.argv[1], float(sys.argv[2])
rclpy.init()
n = rclpy.create_node("bench_counter")
st = {"first": None, "count": 0, "diag": None, "rx": [], "sim": []}
def on_state(m, _info=None):  # CommandIntake passes the message info too
    now = time.monotonic()
    if st["first"] is None:
        st["first"] = now
    if now - st["first"] <= window:
        st["count"] += 1
        st["rx"].append(now)
        st["sim"].append(m.sim_time)
def on_diag(m, _info=None):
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
    ap.add_argument("--sim-env", action="append", default=[], metavar="NAME=VALUE",
                    help="environment of the sim only (e.g. PYTHONPATH=<a copy of the package>: "
                         "an A/B of node code against the same engine)")
    ap.add_argument("--sim-probe", action="store_true",
                    help="run the sim under clutch_rig.bench.rigprobe.SIM_PROBE (~10 us a period "
                         "of its own) and print where its loop period goes")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    sim_env = dict(env)
    for item in args.sim_env:
        name, eq, value = item.partition("=")
        if not eq or not name:
            ap.error(f"--sim-env takes NAME=VALUE, got {item!r}")
        sim_env[name] = value
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp, "count.json")
        counter = subprocess.Popen([sys.executable, "-c", COUNTER, str(out), str(args.duration)],
                                   env=env)
        time.sleep(1.0)
        probe_out = Path(tmp, "sim_probe.npz")
        sim_exe = ([sys.executable, "-c", SIM_PROBE, str(probe_out)] if args.sim_probe
                   else [str(SIM)])
        trace = Path(tmp, "periods.npz")
        sim = subprocess.Popen([*sim_exe, "--ros-args", "-p", f"publish_rate:={args.rate}",
                                "-p", f"duration:={args.duration + 30}",
                                "-p", f"period_trace:={trace}",
                                "-p", f"spin_margin:={args.spin_margin}",
                                "-p", f"cpu_dma_latency:={args.cpu_dma_latency}"], env=sim_env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(2.0)  # start-up (imports, model assembly) is not part of the window
        peers = start_peers(Path(tmp), args.duration, 1.0 / args.rate, args.spin_margin,
                            args.cpu_dma_latency, env)
        cpu0, wall0, thr0, mach0 = cpu_seconds(sim.pid), time.monotonic(), \
            thread_cpu(sim.pid), machine_busy()
        counter.wait(timeout=args.duration + 60)
        cpu1, wall1, thr1, mach1 = cpu_seconds(sim.pid), time.monotonic(), \
            thread_cpu(sim.pid), machine_busy()
        for proc, _path in peers:
            proc.wait(timeout=30)
        # the probe's record and the period trace are written when the node stops (SIGINT)
        sim.send_signal(signal.SIGINT)
        _o, err = sim.communicate(timeout=30)
        st = json.loads(out.read_text())
        timelines = [load_peer(path) for _proc, path in peers]
        probe = (sim_probe_report(str(probe_out), timelines, wall0, wall1) if args.sim_probe
                 else {})
        work = loop_work(trace, timelines, wall0, wall1) if trace.exists() else None
    wall = wall1 - wall0
    d = st["diag"] or {}
    threads = sorted(((thr1[k] - thr0.get(k, 0.0)) / wall, k) for k in thr1)[::-1][:3]
    wakeup = "holding a" in err
    # Publication lateness of every state message: arrival minus the wall time its sim time is
    # due at (sim time runs 1:1 from the start; the constant offset is the median)
    rx, sim_t = np.asarray(st["rx"]), np.asarray(st["sim"])
    lateness = (rx - sim_t) - np.median(rx - sim_t) if rx.size else np.zeros(0)
    calm = quiet(rx, timelines)
    late_all = lateness > 1e-3
    # a stall leaves a run of late states behind it while the loop catches up (back to back
    # periods); a run of late states that contains an instant some peer was stalled is the
    # machine's, a run entirely inside quiet time is the node's own
    own = np.zeros_like(late_all)
    edges = np.flatnonzero(np.diff(np.r_[0, late_all.astype(np.int8), 0]))
    own_runs = 0
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if calm[a:b].all():
            own[a:b] = True
            own_runs += 1
    result = {
        "window_s": args.duration,
        "nominal_rate_hz": args.rate,
        "achieved_rate_hz": st["count"] / args.duration,
        "achieved_rate_pct": 100.0 * st["count"] / (args.duration * args.rate),
        "deadline_misses": d.get("misses"),
        "loop_iterations": d.get("steps"),
        "step_time_p50_ms": 1e3 * d["p50"] if d else None,
        "step_time_p99_ms": 1e3 * d["p99"] if d else None,
        "state_lateness_p50_ms": 1e3 * float(np.percentile(lateness, 50)) if rx.size else None,
        "state_lateness_p99_ms": 1e3 * float(np.percentile(lateness, 99)) if rx.size else None,
        "states_over_1ms_late": int(late_all.sum()),
        "states_while_peers_on_time": int(calm.sum()),
        "late_runs": int(edges.size // 2),
        "late_runs_entirely_while_peers_on_time": own_runs,
        "states_in_those_runs": int(own.sum()),
        "worst_lateness_in_those_runs_ms": 1e3 * float(lateness[own].max()) if own.any() else 0.0,
        "node_cpu_share_pct": 100.0 * (cpu1 - cpu0) / wall,
        "node_threads_pct": {k: round(100.0 * v, 1) for v, k in threads},
        "machine_busy_pct": 100.0 * (mach1[0] - mach0[0]) / max(1, mach1[1] - mach0[1]),
        "wakeup_latency_request": wakeup,
        **(work.report() if work else {"trace_periods": "no period trace written"}),
        **summary(timelines),
        "misses_ratio_node_to_peers": (d["misses"] / max(p.misses for p in timelines))
        if d and max(p.misses for p in timelines) else None,
        **probe,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print("sim node, 13-DOF powertrain, physics dt 1e-4 s "
              f"(machine busy share is of all {os.cpu_count()} CPUs)")
        for k, v in result.items():
            print(f"  {k:34s} {v:.3f}" if isinstance(v, float) else f"  {k:34s} {v}")
        worst_peer = max(p.misses for p in timelines)
        print("targets (issue 5):")
        print(f"  0 missed 1 ms deadlines     {'met' if d.get('misses') == 0 else 'NOT met'}"
              f" ({d.get('misses')}; a null loop on this machine missed {worst_peer})")
        print(f"  publication >= 99.5 %       "
              f"{'met' if result['achieved_rate_pct'] >= 99.5 else 'NOT met'}"
              f" ({result['achieved_rate_pct']:.3f} %)")
        print(f"  node CPU under half a core  "
              f"{'met' if result['node_cpu_share_pct'] < 50.0 else 'NOT met'}"
              f" ({result['node_cpu_share_pct']:.1f} %)")
        cpu = result["node_cpu_share_pct"]
        sleep = max(p.cpu_share for p in timelines)
        q99 = work.quiet_p99_ms if work else None
        print("targets (issue 10):")
        print(f"  node CPU <= {TARGET_CPU_PCT:g} % of a core       "
              f"{'met' if cpu <= TARGET_CPU_PCT else 'NOT met'} ({cpu:.1f} %; a null loop's "
              f"sleeping and waking at the same rate costs {100.0 * sleep:.1f} %)")
        print(f"  loop work p99 <= {TARGET_P99_MS:g} ms, quiet time "
              f"{'n/a' if q99 is None else 'met' if q99 <= TARGET_P99_MS else 'NOT met'} "
              f"({q99} ms over {work.quiet_periods if work else 0} quiet periods; all periods "
              f"{work.p99_ms if work else None} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
