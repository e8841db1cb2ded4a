"""Replay timing benchmark (issue 6): the installed ``replay`` at rate R against its bag's timing.

Writes a synthetic rig bag (1 kHz state + friction with 0-400 us reception jitter, 10 Hz
diagnostics, events; ``tests/bag/bagmaker.py``), replays it with the installed ``replay`` to a
separate raw listener process (``tests/ros/peers/raw_listener.py``) on an isolated localhost-only
domain, and prints the timing error of every replayed message -- its arrival against the
recorded ``log_time`` scaled by 1/R, the constant offset removed (median) -- p50 / p99 / max, over
all messages and over the messages that arrived while the null-loop peers
(``clutch_rig.bench.peer``, one pinned to each CPU, run alongside) were all on time, plus the peers'
own lateness.
Both the replay and the listener run as the replay tests run them (``--rt-priority 10``).

    scripts/bench replay [--duration 30] [--rate 1]
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from clutch_rig.bench.peer import load_peer, quiet, start_peers, summary

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from clutch_rig.bag.reader import iter_raw  # noqa: E402
from tests.bag.bagmaker import synthetic_stream, write_bag  # noqa: E402

REPLAY = REPO / "ros2_ws" / "install" / "clutch_rig" / "lib" / "clutch_rig" / "replay"
LISTENER = REPO / "tests" / "ros" / "peers" / "raw_listener.py"
TOPICS = ["/clutch_rig/state=clutch_msgs/msg/PowertrainState",
          "/clutch_rig/friction=clutch_msgs/msg/FrictionElementStates",
          "/clutch_rig/events=clutch_msgs/msg/StickSlipEvent:reliable",
          "/clutch_rig/diagnostics=clutch_msgs/msg/RigDiagnostics:reliable"]


def stats(ms: np.ndarray) -> dict[str, float]:
    if ms.size == 0:
        return {"n": 0}
    p50, p99 = np.percentile(ms, [50, 99])
    return {"n": int(ms.size), "p50_ms": round(float(p50), 3), "p99_ms": round(float(p99), 3),
            "max_ms": round(float(ms.max()), 3)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0, help="bag length, s")
    ap.add_argument("--rate", type=float, default=1.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(101, 200)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        bag, seen = Path(tmp, "in.mcap"), Path(tmp, "seen.pkl")
        write_bag(bag, synthetic_stream(args.duration, jitter_ns=400_000))
        window = args.duration / args.rate
        lst = subprocess.Popen([sys.executable, str(LISTENER), str(seen), *TOPICS, "--idle", "1.5",
                                "--max", str(window + 60), "--rt-priority", "10"], env=env)
        peers = start_peers(Path(tmp), window + 3.0, env=env)
        rep = subprocess.run([str(REPLAY), str(bag), "--rate", str(args.rate),
                              "--wait-subscribers", "1", "--rt-priority", "10", "--quiet"],
                             env=env, capture_output=True, text=True, timeout=window + 120)
        lst.wait(timeout=60)
        for proc, _path in peers:
            proc.wait(timeout=window + 60)
        if rep.returncode != 0:
            print(rep.stderr, file=sys.stderr)
            return 1
        with open(seen, "rb") as f:
            got = pickle.load(f)
        timelines = [load_peer(path) for _proc, path in peers]
        recorded = {(ch.topic, bytes(m.data)): m.log_time for _s, ch, m in iter_raw(bag)}
    # listener stamps are the system clock; the peer's the monotonic clock: one offset apart
    mono_minus_real = time.monotonic() - time.time()
    rx = np.array([g[1] for g in got], dtype=float) / 1e9
    err = np.array([g[1] - recorded[(g[0], bytes(g[3]))] / args.rate for g in got], dtype=float)
    err_ms = np.abs(err - np.median(err)) / 1e6
    calm = quiet(rx + mono_minus_real, timelines)
    result = {
        "bag_s": args.duration, "rate": args.rate,
        "messages_recorded": len(recorded), "messages_received": len(got),
        "timing_error_all": stats(err_ms),
        "timing_error_while_peers_on_time": stats(err_ms[calm]),
        **summary(timelines),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"replay of a {args.duration:g} s synthetic rig bag at rate {args.rate:g}")
        for k, v in result.items():
            print(f"  {k:34s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
