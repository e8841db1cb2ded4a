"""Recorder benchmark (issue 6): throughput and CPU share of the installed ``record`` executable
on loopback at the rig's rates.

A synthetic rig process (tests/ros/peers/rig_publisher.py) publishes, like the sim node, at
1 kHz PowertrainState + 1 kHz FrictionElementStates + 1 kHz /clock (sensor-data / default QoS),
10 Hz RigDiagnostics and the StickSlipEvents (reliable), on an isolated localhost-only domain;
the recorder records all rig topics.  Printed: messages/s and MB/s recorded (payload and file),
the share of published messages recorded, and the recorder's CPU share (user + system time over
the publishing window, as a fraction of one core).

    python benchmarks/recorder_bench.py [--duration 20] [--rate 1000] [--source synthetic|sim]

``--source sim`` records the real sim node (installed ``lib/clutch_rig/sim``, 13-DOF model, its
own rates) instead; the published count is then not known, the rest is measured the same way.

Run in the built ROS environment (``source scripts/lib/env.sh && ros_env``).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import select
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
RECORD = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig" / "record"
PUBLISHER = REPO / "tests" / "ros" / "peers" / "rig_publisher.py"
SIM = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig" / "sim"


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = int(fields[11]) + int(fields[12])  # utime + stime
    return ticks / os.sysconf("SC_CLK_TCK")


def _wait_line(proc: subprocess.Popen[str], needle: str, timeout: float) -> None:
    assert proc.stdout is not None
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        ready, _, _ = select.select([proc.stdout], [], [], 0.1)
        if ready:
            line = proc.stdout.readline()
            if needle in line:
                return
            if not line:
                break
        elif proc.poll() is not None:
            break
    raise RuntimeError(f"publisher did not start ({needle!r} not seen)")


def run(duration: float = 20.0, rate: float = 1000.0) -> dict[str, Any]:
    sys.path.insert(0, str(REPO / "ros2_ws" / "src" / "clutch_rig"))
    from clutch_rig.bag.reader import BagReadResult, iter_raw, read_summary

    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(random.randint(101, 200))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    with tempfile.TemporaryDirectory(prefix="recorder_bench_") as tmp:
        bag = Path(tmp) / "bench.mcap"
        rec = subprocess.Popen([str(RECORD), "-o", str(bag), "--quiet"], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        pub = subprocess.Popen(
            [sys.executable, str(PUBLISHER), "--duration", str(duration), "--rate", str(rate),
             "--wait-subs", "1", "--clock", "--wait-on", "state,friction,events,clock"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        try:
            _wait_line(pub, "PUBLISHING", 60.0)
            cpu0, t0 = _cpu_seconds(rec.pid), time.monotonic()
            out, err = pub.communicate(timeout=duration + 60)
            cpu1, t1 = _cpu_seconds(rec.pid), time.monotonic()
            if pub.returncode != 0:
                raise RuntimeError(f"publisher failed: {err}")
            sent = json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])
            rec.send_signal(signal.SIGINT)
            _o, rec_err = rec.communicate(timeout=60)
            if rec.returncode != 0:
                raise RuntimeError(f"recorder failed ({rec.returncode}): {rec_err}")
        finally:
            for p in (pub, rec):
                if p.poll() is None:
                    p.kill()
                    p.wait()
        summary = read_summary(bag)
        res = BagReadResult()
        payload = sum(len(m.data) for _s, _c, m in iter_raw(bag, result=res))
        n_rec = summary.statistics.message_count
        file_bytes = bag.stat().st_size
    wall = (sent["end_ns"] - sent["start_ns"]) / 1e9
    n_sent = sum(sent["counts"].values())
    return {
        "duration_s": wall,
        "published": n_sent,
        "recorded": n_rec,
        "recorded_share": n_rec / n_sent if n_sent else 0.0,
        "per_topic": {"published": sent["counts"], "recorded": dict(res.counts)},
        "msgs_per_s": n_rec / wall,
        "payload_mb_per_s": payload / wall / 1e6,
        "file_mb_per_s": file_bytes / wall / 1e6,
        "compression_ratio": payload / file_bytes if file_bytes else 0.0,
        "recorder_cpu_share": (cpu1 - cpu0) / (t1 - t0),
    }


def run_sim(duration: float = 20.0) -> dict[str, Any]:
    """The recorder against the real sim node for ``duration`` simulated (= wall) seconds."""
    sys.path.insert(0, str(REPO / "ros2_ws" / "src" / "clutch_rig"))
    from clutch_rig.bag.reader import BagReadResult, iter_raw

    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(random.randint(101, 200))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    with tempfile.TemporaryDirectory(prefix="recorder_bench_") as tmp:
        bag = Path(tmp) / "bench.mcap"
        rec = subprocess.Popen([str(RECORD), "-o", str(bag), "--quiet"], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        sim = subprocess.Popen(
            [str(SIM), "--ros-args", "-p", f"duration:={duration}", "-p", "exit_on_finish:=true"],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            t_end = time.monotonic() + 60
            while time.monotonic() < t_end and (not bag.exists() or bag.stat().st_size < 4096):
                time.sleep(0.05)  # the first closed chunk: the recorder is receiving
            cpu0, t0 = _cpu_seconds(rec.pid), time.monotonic()
            sim.communicate(timeout=duration + 120)
            cpu1, t1 = _cpu_seconds(rec.pid), time.monotonic()
            rec.send_signal(signal.SIGINT)
            _o, rec_err = rec.communicate(timeout=60)
            if rec.returncode != 0:
                raise RuntimeError(f"recorder failed ({rec.returncode}): {rec_err}")
        finally:
            for p in (sim, rec):
                if p.poll() is None:
                    p.kill()
                    p.wait()
        res = BagReadResult()
        times = []
        payload = 0
        for _s, _c, m in iter_raw(bag, result=res):
            times.append(m.log_time)
            payload += len(m.data)
        file_bytes = bag.stat().st_size
    wall = (max(times) - min(times)) / 1e9 if times else 0.0
    return {
        "duration_s": wall,
        "published": None,
        "recorded": len(times),
        "recorded_share": None,
        "per_topic": {"recorded": dict(res.counts)},
        "msgs_per_s": len(times) / wall if wall else 0.0,
        "payload_mb_per_s": payload / wall / 1e6 if wall else 0.0,
        "file_mb_per_s": file_bytes / wall / 1e6 if wall else 0.0,
        "compression_ratio": payload / file_bytes if file_bytes else 0.0,
        "recorder_cpu_share": (cpu1 - cpu0) / (t1 - t0),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--source", choices=("synthetic", "sim"), default="synthetic",
                    help="what publishes: the synthetic rig at --rate (default) or the sim node")
    ap.add_argument("--json", action="store_true", help="print the result as JSON only")
    args = ap.parse_args(argv)
    r = run(args.duration, args.rate) if args.source == "synthetic" else run_sim(args.duration)
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    if args.source == "sim":
        print(f"recorder benchmark: {r['duration_s']:.1f} s of the sim node "
              f"({r['per_topic']['recorded']})")
        print(f"  recorded        {r['recorded']} messages")
    else:
        print(f"recorder benchmark: {r['duration_s']:.1f} s at {args.rate:g} Hz "
              "(state + friction + /clock, 10 Hz diagnostics, events)")
        print(f"  recorded        {r['recorded']} of {r['published']} published messages "
              f"({100 * r['recorded_share']:.2f} %)")
    print(f"  throughput      {r['msgs_per_s']:.0f} msgs/s, {r['payload_mb_per_s']:.2f} MB/s "
          f"payload, {r['file_mb_per_s']:.2f} MB/s to disk "
          f"(zstd ratio {r['compression_ratio']:.1f})")
    print(f"  recorder CPU    {100 * r['recorder_cpu_share']:.1f} % of one core")
    return 0 if r["recorded_share"] is None or r["recorded_share"] >= 0.995 else 1


if __name__ == "__main__":
    sys.exit(main())
