"""Peer process: publishes numbered rig commands once told to (issue 9: bags lose commands).

    command_publisher.py N GO_FILE [--rate HZ] [--turbine-every K] [--best-effort]
                         [--wait-subs N] [--timeout S]

Creates the two command publishers with the shift controller's QoS (reliable, 1000 deep; or best
effort with ``--best-effort``) and prints ``READY``.  Once GO_FILE exists it waits until each
publisher has ``--wait-subs`` matched subscriptions (its own, writer-side view), then publishes
N apply-pressure commands at ``--rate`` (command ``i``: element C1 for even i, B1 for odd i,
pressure ``i`` Pa) and a turbine-torque command (torque ``i`` N m) with every K-th of them, waits
until the reliable ones are acknowledged and prints one JSON line with the counts.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import rclpy
from clutch_msgs.msg import ApplyPressureCommand, TurbineTorqueCommand
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from clutch_rig.rig.teardown import exit_deadline


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("go")
    ap.add_argument("--rate", type=float, default=2000.0)
    ap.add_argument("--turbine-every", type=int, default=4)
    ap.add_argument("--best-effort", action="store_true")
    ap.add_argument("--wait-subs", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()
    rel = ReliabilityPolicy.BEST_EFFORT if args.best_effort else ReliabilityPolicy.RELIABLE
    qos = QoSProfile(reliability=rel, durability=DurabilityPolicy.VOLATILE,
                     history=HistoryPolicy.KEEP_LAST, depth=1000)
    go = Path(args.go)
    with rclpy.init():
        node = rclpy.create_node("command_publisher")
        pub_p = node.create_publisher(ApplyPressureCommand, "/clutch_rig/cmd/apply_pressure", qos)
        pub_t = node.create_publisher(TurbineTorqueCommand, "/clutch_rig/cmd/turbine_torque", qos)
        print("READY", flush=True)
        deadline = time.monotonic() + args.timeout
        while not go.exists() or any(p.get_subscription_count() < args.wait_subs
                                     for p in (pub_p, pub_t)):
            if time.monotonic() > deadline:
                print(f"not started: go file {go.exists()}, subscriptions "
                      f"{pub_p.get_subscription_count()}, {pub_t.get_subscription_count()}",
                      file=sys.stderr)
                return 2
            time.sleep(0.02)
        counts = {"apply_pressure": 0, "turbine_torque": 0}
        t0 = time.monotonic()
        for i in range(args.n):
            delay = t0 + i / args.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            m = ApplyPressureCommand(element="C1" if i % 2 == 0 else "B1", pressure=float(i))
            m.header.stamp = node.get_clock().now().to_msg()
            pub_p.publish(m)
            counts["apply_pressure"] += 1
            if i % args.turbine_every == 0:
                tm = TurbineTorqueCommand(torque=float(i))
                tm.header.stamp = m.header.stamp
                pub_t.publish(tm)
                counts["turbine_torque"] += 1
        acked = all(p.wait_for_all_acked(Duration(seconds=10.0)) for p in (pub_p, pub_t))
        print(json.dumps({"counts": counts, "acked": acked}), flush=True)
        exit_deadline(0, "command_publisher")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
