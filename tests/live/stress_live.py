"""Stress runs of the ``live`` node (not a test: it loops until told to stop and depends on load).

    cd /work/main && source scripts/lib/env.sh && ros_env
    python -m tests.live.stress_live --runs 30 --seconds 20 --busy 2 --out /tmp/live_stress

Each run, on a fresh localhost-only ROS domain: the installed ``sim`` (paused) and ``live``
start together (as in the browser test); as soon as live serves, an *observer* client connects
and stays, and ``--clients`` churning clients connect, subscribe to every channel, unsubscribe,
advertise and publish (well-formed and malformed JSON commands), and disconnect, with or without
a close frame, over and over. ``--busy`` processes spin on the CPUs meanwhile.

A run passes when the observer sees the sim's ``/clutch_rig/state`` advertised and then keeps
receiving ``/diagnostics`` messages of both the sim and the live node (live's own report reaches
the observer through live's poll loop, so a stalled poll loop or a stalled executor both show)
until the run's end: never ``--stall`` s without one of each. A failing run's live process is
dumped with ``py-spy dump --native`` (every thread's stack) into ``--out`` with the logs.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from tests.live.conftest import free_domain
from tests.live.wsclient import DiagnosticsObserver, WsClient, WsError

REPO = Path(__file__).resolve().parents[2]
LIB = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig"
PY_SPY = REPO / ".venv" / "bin" / "py-spy"
NS = "/clutch_rig"


def churn(port: int, stop: threading.Event, seed: int, counts: dict[str, int]) -> None:
    """Connect, subscribe to everything, unsubscribe, publish, disconnect; repeat."""
    rnd = random.Random(seed)
    while not stop.is_set():
        try:
            ws = WsClient("127.0.0.1", port, timeout=0.3).connect()
        except (OSError, WsError):
            time.sleep(0.05)
            continue
        channels: dict[int, str] = {}
        sub_id = 1
        try:
            end = time.monotonic() + rnd.uniform(0.2, 2.0)
            subscribed: list[int] = []
            while time.monotonic() < end and not stop.is_set():
                try:
                    frame = ws.recv()
                except TimeoutError:
                    frame = None
                if frame is not None and frame.opcode == 1:
                    doc = frame.json()
                    if doc.get("op") == "advertise":
                        for ch in doc["channels"]:
                            channels[ch["id"]] = ch["topic"]
                r = rnd.random()
                if r < 0.3 and channels:
                    pairs = [(sub_id + i, c) for i, c in enumerate(channels)]
                    sub_id += len(pairs)
                    ws.subscribe(pairs)
                    subscribed += [s for s, _c in pairs]
                    counts["subscribe"] += 1
                elif r < 0.5 and subscribed:
                    ws.unsubscribe(subscribed)
                    subscribed = []
                    counts["unsubscribe"] += 1
                elif r < 0.6:
                    ws.advertise(7, f"{NS}/cmd/apply_pressure", "json",
                                 "clutch_msgs/msg/ApplyPressureCommand")
                    ws.publish(7, b'{"element": "C1", "pressure": 0.0}')
                    ws.publish(7, b'{"element": ')
                    ws.unadvertise(7)
                    counts["publish"] += 1
        except (OSError, WsError):
            pass
        finally:
            if rnd.random() < 0.5:
                ws.close()
            elif ws.sock is not None:  # vanish without a close frame
                ws.sock.close()
            counts["connections"] += 1


def dump(pid: int) -> str:
    try:
        out = subprocess.run([str(PY_SPY), "dump", "--native", "--pid", str(pid)],
                             capture_output=True, text=True, timeout=60)
        return out.stdout + out.stderr
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"py-spy failed: {exc}"


def served_port(live: subprocess.Popen[str], lines: list[str]) -> int | None:
    """The port of live's ``serving ws://HOST:PORT`` line (None if it ends first)."""
    assert live.stderr is not None
    for line in live.stderr:
        lines.append(line)
        if "serving ws://" in line:
            return int(line.split("serving ws://", 1)[1].split()[0].rsplit(":", 1)[1])
    return None


def watch(observer: DiagnosticsObserver, args: argparse.Namespace) -> str:
    """'ok' after ``args.seconds`` of both nodes' reports reaching the observer, else why not."""
    t0 = time.monotonic()
    while time.monotonic() < t0 + args.seconds:
        time.sleep(0.5)
        now = time.monotonic()
        if observer.error:
            return observer.error
        if observer.advertised is None:
            if now - t0 > args.discover:
                return f"the sim's state not advertised in {args.discover:g} s"
            continue
        since = max(observer.advertised, t0)
        stale = [k.decode() for k, v in observer.last.items()
                 if now - max(v, since) > args.stall]
        if stale:
            return f"no /diagnostics of {', '.join(stale)} for {args.stall:g} s"
    return "ok"


def one_run(index: int, args: argparse.Namespace, out: Path) -> bool:
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
               PYTHONUNBUFFERED="1")
    logs = out / f"run{index:03d}"
    logs.mkdir(parents=True, exist_ok=True)
    sim_log, live_log = open(logs / "sim.log", "w"), open(logs / "live.log", "w")
    sim = subprocess.Popen([str(LIB / "sim"), "--ros-args", "-r", f"__ns:={NS}",
                            "-p", "auto_start:=false"], env=env, stdout=sim_log,
                           stderr=subprocess.STDOUT)
    live = subprocess.Popen([str(LIB / "live"), "--port", "0", "--ros-args", "-r",
                             f"__ns:={NS}"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    stop = threading.Event()
    threads: list[threading.Thread] = []
    verdict = "ok"
    counts = {"connections": 0, "subscribe": 0, "unsubscribe": 0, "publish": 0}
    try:
        port = served_port(live, lines)
        if port is None:
            verdict = "live ended before serving"
            return False

        def pump() -> None:
            assert live.stderr is not None
            for ln in live.stderr:
                lines.append(ln)

        threading.Thread(target=pump, daemon=True).start()
        observer = DiagnosticsObserver(port, f"{NS}/state")
        observer.start()
        for k in range(args.clients):
            t = threading.Thread(target=churn, args=(port, stop, index * 100 + k, counts),
                                 daemon=True)
            t.start()
            threads.append(t)
        verdict = watch(observer, args)
        return verdict == "ok"
    finally:
        if verdict != "ok" and live.poll() is None:
            (logs / "live.pyspy.txt").write_text(dump(live.pid))
            (logs / "sim.pyspy.txt").write_text(dump(sim.pid))
        stop.set()
        for t in threads:
            t.join(timeout=5)
        for proc in (live, sim):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in (live, sim):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        (logs / "live.log").write_text("".join(lines))
        sim_log.close()
        live_log.close()
        print(f"run {index}: {verdict} ({counts}); live exit {live.returncode}", flush=True)
        if verdict == "ok" and not args.keep:
            for f in logs.iterdir():
                f.unlink()
            logs.rmdir()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--seconds", type=float, default=20.0, help="length of each run")
    ap.add_argument("--clients", type=int, default=3, help="churning clients")
    ap.add_argument("--busy", type=int, default=2, help="busy-loop processes meanwhile")
    ap.add_argument("--nice", type=int, default=0, help="niceness of the busy loops")
    ap.add_argument("--discover", type=float, default=90.0,
                    help="s allowed for the sim's state to be advertised")
    ap.add_argument("--stall", type=float, default=20.0,
                    help="s without a node's /diagnostics that count as a stall")
    ap.add_argument("--out", type=Path, default=Path("/tmp/live_stress"))
    ap.add_argument("--keep", action="store_true", help="keep the logs of passing runs")
    ap.add_argument("--stop-on-failure", action="store_true")
    args = ap.parse_args()
    return repeat(lambda i: one_run(i, args, args.out), args.runs, args.busy, args.nice,
                  args.stop_on_failure)


def repeat(run: Callable[[int], bool], runs: int, busy: int, nice: int = 0,
           stop_on_failure: bool = False) -> int:
    """``run(i)`` for i < ``runs`` (True: it passed) beside ``busy`` busy-loop processes at
    ``nice``; prints how many failed and how long it took; the exit code (1 if any failed)."""
    loops = [subprocess.Popen(["nice", "-n", str(nice), sys.executable, "-c", "while 1: pass"])
             for _ in range(busy)]
    failures = done = 0
    t0 = time.monotonic()
    try:
        for i in range(runs):
            done += 1
            if not run(i):
                failures += 1
                if stop_on_failure:
                    break
    finally:
        for proc in loops:
            proc.kill()
            proc.wait()
    print(f"{failures} of {done} runs failed ({time.monotonic() - t0:.0f} s)", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
