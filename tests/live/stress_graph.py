"""Stress runs of the conventions test's process set (not a test: it loops and depends on load).

    cd /work/main && source scripts/lib/env.sh && ros_env
    python -m tests.live.stress_graph --runs 20 --busy 2 --out /tmp/graph_stress

Each run repeats ``tests/ros/test_ros_conventions.py::test_one_node_per_process_named_after_its_
executable`` on a fresh localhost-only domain, with its probe (tests/ros/peers/
conventions_probe.py): sim (paused), shift_controller, record and live; the probe's first look
(all four nodes and their /diagnostics reports); then the recorder stops, replay starts, and
the probe's second look, which must see the reports of replay *and* of live (the CI25 failure:
neither was seen, while the sim's and the controller's were). A failing run's live and replay
processes are dumped with ``py-spy dump --native`` into ``--out`` with the probe documents.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.live.conftest import free_domain
from tests.live.stress_live import dump, repeat

REPO = Path(__file__).resolve().parents[2]
LIB = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig"
PROBE = REPO / "tests" / "ros" / "peers" / "conventions_probe.py"
WANTED = ("clutch_rig/live: server", "clutch_rig/replay: playback")
#: a third, fresh /diagnostics reader started after a failing second look: whose reports it
#: gets in 20 s, and who publishes /diagnostics in its graph (GUIDs)
LISTENER = r"""
import sys, time, rclpy
from diagnostic_msgs.msg import DiagnosticArray
rclpy.init(); n = rclpy.create_node("listener3")
seen = {}
n.create_subscription(DiagnosticArray, "/diagnostics",
                      lambda m: [seen.__setitem__(s.name, seen.get(s.name, 0) + 1)
                                 for s in m.status], 100)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.05)
print("seen", sorted(seen.items()))
for i in n.get_publishers_info_by_topic("/diagnostics"):
    print("publisher", i.node_name, bytes(i.endpoint_gid).hex())
for i in n.get_subscriptions_info_by_topic("/diagnostics"):
    print("subscription", i.node_name, bytes(i.endpoint_gid).hex())
"""


def shm_ports(domain: int) -> str:
    """The domain's Fast DDS shared-memory port files (RTPS ports PB + DG x domain ..)."""
    lo = 7400 + 250 * domain
    rows = []
    for f in sorted(Path("/dev/shm").glob("fastdds_port*")):
        digits = f.name.removeprefix("fastdds_port").removesuffix("_el")
        if digits.isdigit() and lo <= int(digits) < lo + 250:
            st = f.stat()
            rows.append(f"{f.name} {st.st_size} {time.ctime(st.st_mtime)}")
    return "\n".join(rows)


def one_run(index: int, args: argparse.Namespace) -> bool:
    domain = free_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
               PYTHONUNBUFFERED="1")
    logs = args.out / f"run{index:03d}"
    logs.mkdir(parents=True, exist_ok=True)
    procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(name: str, *argv: str | Path) -> subprocess.Popen[bytes]:
        log = open(logs / f"{name}.log", "wb")
        proc = subprocess.Popen([str(a) for a in argv], env=env, stdout=log,
                                stderr=subprocess.STDOUT)
        log.close()
        procs[name] = proc
        return proc

    def probe(name: str, *nodes: str) -> dict:
        out = logs / f"{name}.json"
        proc = start(name, sys.executable, PROBE, "graph", out, "60", *nodes)
        proc.wait(timeout=300)
        return json.loads(out.read_text()) if out.exists() else {}

    verdict = "ok"
    try:
        start("sim", LIB / "sim", "--ros-args", "-p", "auto_start:=false")
        start("controller", LIB / "shift_controller")
        rec = start("record", LIB / "record", "-o", logs / "rig.mcap")
        start("live", LIB / "live", "--port", "0")
        first = probe("probe1", "sim", "shift_controller", "record", "live")
        seen1 = {r[0] for r in first.get("diagnostics", [])}
        if not first.get("found") or "clutch_rig/live: server" not in seen1:
            verdict = f"first look: found {first.get('found')}, reports {sorted(seen1)}"
            return False
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=60)
        start("replay", LIB / "replay", logs / "rig.mcap", "--loop")
        second = probe("probe2", "replay")
        seen2 = {r[0] for r in second.get("diagnostics", [])}
        missing = [w for w in WANTED if w not in seen2]
        if missing:
            verdict = (f"second look: missing {missing}; seen {sorted(seen2)}; "
                       f"waits {second.get('waits')}")
            return False
        return True
    finally:
        if verdict != "ok":
            (logs / "shm_ports.txt").write_text(shm_ports(domain))
            third = subprocess.run([sys.executable, "-c", LISTENER, "20"], env=env,
                                   capture_output=True, text=True, timeout=120)
            (logs / "listener3.txt").write_text(third.stdout + third.stderr)
            print(f"  listener3: {third.stdout.splitlines()[:1]}", flush=True)
            for name in ("live", "replay", "sim"):
                proc = procs.get(name)
                if proc is not None and proc.poll() is None:
                    (logs / f"{name}.pyspy.txt").write_text(dump(proc.pid))
        for proc in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in procs.values():
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        print(f"run {index}: {verdict}", flush=True)
        if verdict == "ok":
            for f in logs.iterdir():
                f.unlink()
            logs.rmdir()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--busy", type=int, default=2, help="busy-loop processes meanwhile")
    ap.add_argument("--out", type=Path, default=Path("/tmp/graph_stress"))
    args = ap.parse_args()
    return repeat(lambda i: one_run(i, args), args.runs, args.busy)


if __name__ == "__main__":
    sys.exit(main())
