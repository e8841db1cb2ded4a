"""Peer process: one controller stand-in sending apply-pressure commands on the sim's topic.

Usage: command_sender.py OUT.json [--count N] [--rate HZ] [--element NAME] [--element-size N]
                         [--pressure PA] [--best-effort] [--until FILE] [--timeout S]
                         [--name NODE] [--linger FILE]
Waits (reliable QoS) until the sim's subscription matches, then sends --count commands at
--rate (or, with --until, keeps sending until FILE exists), then waits until every command is
acknowledged. --element-size N sends an element name of N characters ('X' * N). --best-effort
offers a QoS the sim's reliable subscription cannot match: it then sends without waiting for a
match. With --linger it then stays (publisher alive, silent) until FILE exists. Writes
{"sent": n, "matched": bool} to OUT.json (before lingering).
"""

import argparse
import json
import os
import sys
import time

import rclpy
from clutch_msgs.msg import ApplyPressureCommand
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from clutch_rig.rig.teardown import exit_deadline

TOPIC = "/clutch_rig/cmd/apply_pressure"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--element", default="C1")
    ap.add_argument("--element-size", type=int, default=0)
    ap.add_argument("--pressure", type=float, default=1.0e5)
    ap.add_argument("--best-effort", action="store_true")
    ap.add_argument("--until", default=None)
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--name", default="command_sender", help="node name")
    ap.add_argument("--linger", default=None)
    a = ap.parse_args()
    reliability = ReliabilityPolicy.BEST_EFFORT if a.best_effort else ReliabilityPolicy.RELIABLE
    qos = QoSProfile(reliability=reliability, durability=DurabilityPolicy.VOLATILE,
                     history=HistoryPolicy.KEEP_ALL)
    element = "X" * a.element_size if a.element_size else a.element
    sent, matched = 0, False
    deadline = time.monotonic() + a.timeout
    with rclpy.init():
        node = rclpy.create_node(a.name)
        pub = node.create_publisher(ApplyPressureCommand, TOPIC, qos)
        if not a.best_effort:
            while pub.get_subscription_count() == 0:
                if time.monotonic() > deadline:
                    print("the sim's command subscription never matched", file=sys.stderr)
                    return 2
                time.sleep(0.02)
            matched = True
        t_next = time.monotonic()
        while time.monotonic() < deadline:
            if a.until is not None:
                if os.path.exists(a.until):
                    break
            elif sent >= a.count:
                break
            pub.publish(ApplyPressureCommand(element=element, pressure=a.pressure))
            sent += 1
            t_next += 1.0 / a.rate
            delay = t_next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        if not a.best_effort:
            pub.wait_for_all_acked(Duration(seconds=60))
        with open(a.out, "w") as fh:
            json.dump({"sent": sent, "matched": matched}, fh)
        while a.linger is not None and not os.path.exists(a.linger) \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        exit_deadline(0, "command_sender")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
