"""Peer process: a synthetic rig publishing like the sim node (issue 5) will.

    rig_publisher.py [--duration S] [--rate HZ] [--wait-subs N] [--prefix /clutch_rig]

Publishes at ``--rate`` with absolute deadlines: ``<prefix>/state`` (PowertrainState) and
``<prefix>/friction`` (FrictionElementStates) with sensor-data QoS, ``<prefix>/diagnostics``
(RigDiagnostics, reliable, transient local, 10 Hz) and ``<prefix>/events`` (StickSlipEvent,
reliable, transient local, at the event times of tests/bag/synthetic.py) -- the sim's QoS
(nodes/qos.py LATCHED).  Message ``i`` is ``synthetic.powertrain_state(i)``
etc., so receivers can regenerate what was sent.  Before publishing it waits until every
publisher has ``--wait-subs`` matched subscriptions; it prints ``PUBLISHING`` when it starts
and one JSON line with the counts at the end.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

import rclpy
from clutch_msgs.msg import (
    FrictionElementState,
    FrictionElementStates,
    PowertrainState,
    RigDiagnostics,
    StickSlipEvent,
)
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from clutch_rig.rig.teardown import exit_deadline
from tests.bag import synthetic


def fill(msg: Any, values: dict[str, Any]) -> Any:
    for key, value in values.items():
        if key == "header":
            msg.header.stamp.sec = value["stamp"]["sec"]
            msg.header.stamp.nanosec = value["stamp"]["nanosec"]
            msg.header.frame_id = value["frame_id"]
        elif key == "elements":
            msg.elements = [fill(FrictionElementState(), e) for e in value]
        else:
            setattr(msg, key, value)
    return msg


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--wait-subs", type=int, default=0)
    ap.add_argument("--wait-timeout", type=float, default=120.0)
    ap.add_argument("--prefix", default="/clutch_rig")
    ap.add_argument("--no-friction", action="store_true")
    ap.add_argument("--clock", action="store_true", help="also publish /clock every tick")
    ap.add_argument("--wait-on", default="", help="comma list of streams to wait on (default all)")
    args = ap.parse_args()

    rclpy.init()
    node = rclpy.create_node("synthetic_rig")
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pubs = {
        "state": node.create_publisher(PowertrainState, f"{args.prefix}/state",
                                       qos_profile_sensor_data),
        "events": node.create_publisher(StickSlipEvent, f"{args.prefix}/events", reliable),
        "diagnostics": node.create_publisher(RigDiagnostics, f"{args.prefix}/diagnostics",
                                             reliable),
    }
    if not args.no_friction:
        pubs["friction"] = node.create_publisher(
            FrictionElementStates, f"{args.prefix}/friction", qos_profile_sensor_data
        )
    if args.clock:
        from rosgraph_msgs.msg import Clock

        pubs["clock"] = node.create_publisher(Clock, "/clock", 10)
    t_wait = time.monotonic() + args.wait_timeout
    wait_on = [pubs[k] for k in args.wait_on.split(",")] if args.wait_on else list(pubs.values())
    while args.wait_subs and time.monotonic() < t_wait:
        if all(p.get_subscription_count() >= args.wait_subs for p in wait_on):
            break
        time.sleep(0.05)
    else:
        if args.wait_subs:
            print("subscribers did not appear", file=sys.stderr)
            return 2
    time.sleep(0.3)  # let the matched readers settle

    counts = dict.fromkeys(pubs, 0)
    period = 1.0 / args.rate
    n = round(args.duration * args.rate)
    ev_k = 0
    print("PUBLISHING", flush=True)
    t0 = time.monotonic()
    start_ns = time.time_ns()
    for i in range(n):
        target = t0 + i * period
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        t = i * synthetic.DT
        pubs["state"].publish(fill(PowertrainState(), synthetic.powertrain_state(i)))
        counts["state"] += 1
        if "friction" in pubs:
            pubs["friction"].publish(
                fill(FrictionElementStates(), synthetic.friction_states(i))
            )
            counts["friction"] += 1
        if i % 100 == 0:
            pubs["diagnostics"].publish(fill(RigDiagnostics(), synthetic.diagnostics(i // 100)))
            counts["diagnostics"] += 1
        if "clock" in pubs:
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(round(t * 1e9), 10**9)
            pubs["clock"].publish(c)
            counts["clock"] += 1
        while synthetic.event(ev_k)["sim_time"] <= t:
            pubs["events"].publish(fill(StickSlipEvent(), synthetic.event(ev_k)))
            counts["events"] += 1
            ev_k += 1
    end_ns = time.time_ns()
    time.sleep(0.5)  # reliable data still in flight
    print(json.dumps({"counts": counts, "start_ns": start_ns, "end_ns": end_ns}), flush=True)
    exit_deadline(0, "rig_publisher")  # the result is out: the teardown cannot hang
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
