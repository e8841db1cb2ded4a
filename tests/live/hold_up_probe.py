"""How much of the state stream a viewer of ``live`` loses when live or the viewer is held up
(not a test: what it measures depends on the machine).

    cd /work/main && source scripts/lib/env.sh && ros_env
    python -m tests.live.hold_up_probe --hold live --seconds 0.5 --depth 200
    python -m tests.live.hold_up_probe --hold viewer --seconds 10 --backlog 1024

On a private localhost-only ROS domain: the installed ``sim`` runs ``--duration`` s of the
shift in real time (1 kHz state), ``live`` serves it with the given ``depth`` and ``backlog``, and
a viewer (:class:`tests.live.wsclient.WsClient`) subscribes to ``/clutch_rig/state`` and decodes
each message's sim time. Once the sim time passes 2 s, either live is stopped (SIGSTOP) for
``--seconds`` and continued, or the viewer stops reading for that long. Printed: the states
received, the largest step of sim time between two of them, and the sim time lost (the steps
beyond one publish period, summed). docs/live.md, "Messages lost while live was held up".
"""

from __future__ import annotations

import argparse
import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.live.wsclient import MESSAGE_DATA, WsClient

REPO = Path(__file__).resolve().parents[2]
LIB = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig"
NS = "/clutch_rig"
PERIOD = 1e-3  # s of sim time between two states (the sim's default publish_rate, 1 kHz)
HOLD_AT = 2.0  # s of sim time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hold", choices=("live", "viewer"), required=True)
    ap.add_argument("--seconds", type=float, required=True, help="how long (wall s)")
    ap.add_argument("--depth", type=int, default=1000, help="live's depth parameter")
    ap.add_argument("--backlog", type=int, default=8192, help="live's backlog parameter")
    ap.add_argument("--duration", type=float, default=8.0, help="simulated s of the run")
    ap.add_argument("--domain", type=int, default=91, help="ROS_DOMAIN_ID")
    args = ap.parse_args()
    if args.hold == "viewer" and args.duration < HOLD_AT + args.seconds + 2:
        ap.error(f"--duration must be >= {HOLD_AT + args.seconds + 2:g} s to hold the viewer "
                 f"{args.seconds:g} s")

    from clutch_msgs.msg import PowertrainState
    from rclpy.serialization import deserialize_message

    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    remap = ["--ros-args", "-r", f"__ns:={NS}"]
    live = subprocess.Popen([str(LIB / "live"), "--port", "0", *remap,
                             "-p", f"depth:={args.depth}", "-p", f"backlog:={args.backlog}"],
                            env=env, stderr=subprocess.PIPE, text=True)
    sim = None
    try:
        port = None
        for line in live.stderr:  # type: ignore[union-attr]
            if "serving ws://" in line:
                port = int(line.split("serving ws://", 1)[1].split()[0].rsplit(":", 1)[1])
                break
        if port is None:
            print(f"live ended (exit {live.wait()}) before serving", file=sys.stderr)
            return 2
        sim = subprocess.Popen([str(LIB / "sim"), *remap, "-p", f"duration:={args.duration}",
                                "-p", "exit_on_finish:=true"],
                               env=env, stderr=subprocess.DEVNULL)
        times = _watch(port, args, live, deserialize_message, PowertrainState)
    finally:
        for proc in (sim, live):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.terminate()
                proc.wait(timeout=30)
    run = [t for t in times if t > 0.0]
    steps = [b - a for a, b in itertools.pairwise(run)]
    lost = sum(s - PERIOD for s in steps if s > 1.5 * PERIOD)
    print(f"hold {args.hold} {args.seconds:g} s, depth {args.depth}, backlog {args.backlog}: "
          f"{len(run)} states received, largest step {max(steps, default=0.0) * 1e3:.0f} ms, "
          f"{lost * 1e3:.0f} ms of sim time lost")
    return 0


def _watch(port: int, args: argparse.Namespace, live: subprocess.Popen[str],
           deserialize: object, msg_type: object) -> list[float]:
    """The sim times of the states the viewer received, holding up live or the viewer once."""
    times: list[float] = []
    held = False
    channel = None
    end = time.monotonic() + args.duration + args.seconds + 60.0
    with WsClient("127.0.0.1", port, timeout=30.0).connect() as ws:
        while time.monotonic() < end:
            frame = ws.recv()
            if frame.opcode == 1:  # text: the server's JSON (advertisements)
                doc = frame.json()
                if doc.get("op") == "advertise" and channel is None:
                    for ch in doc["channels"]:
                        if ch["topic"] == f"{NS}/state":
                            channel = ch["id"]
                            ws.subscribe([(1, channel)])
                continue
            if frame.payload[0] != MESSAGE_DATA:
                continue
            # opcode, subscription id (uint32), log time (uint64), then the CDR message
            t = deserialize(frame.payload[13:], msg_type).sim_time  # type: ignore[operator]
            times.append(t)
            if not held and t > HOLD_AT:
                held = True
                if args.hold == "live":
                    live.send_signal(signal.SIGSTOP)
                    time.sleep(args.seconds)
                    live.send_signal(signal.SIGCONT)
                else:
                    time.sleep(args.seconds)
            if t >= args.duration - 0.01:
                break
    return times


if __name__ == "__main__":
    sys.exit(main())
