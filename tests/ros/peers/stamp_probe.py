"""Peer process: the timebase of the sim's messages -- header stamps against /clock.

Usage: stamp_probe.py OUT.json TIMEOUT_S SIM_TIME_S
Listens to /clock, state, friction and diagnostics until both a state message and a /clock value
at SIM_TIME_S or later arrived (or TIMEOUT_S passed); writes every stamp (ns) with its message's
sim_time and the /clock values (ns). Both, not the first state only: /clock is reliable and
queued for this reader, the states best effort and fresh, so on a loaded machine the state at
SIM_TIME_S can arrive while this one thread still has a backlog of /clock to decode (a CI run had
87 /clock values decoded when it stopped on the state).
"""

import json
import sys
import time

import rclpy
from clutch_msgs.msg import FrictionElementStates, PowertrainState, RigDiagnostics
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rosgraph_msgs.msg import Clock

from clutch_rig.rig.teardown import exit_deadline

KEEP_ALL = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_ALL)
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=1000)


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def main() -> int:
    out_path, timeout, until = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    out: dict = {"clock": [], "state": [], "friction": [], "diagnostics": []}
    with rclpy.init():
        node = rclpy.create_node("stamp_probe")
        node.create_subscription(Clock, "/clock", lambda m: out["clock"].append(ns(m.clock)),
                                 KEEP_ALL)
        node.create_subscription(
            PowertrainState, "/clutch_rig/state",
            lambda m: out["state"].append([ns(m.header.stamp), m.sim_time]),
            qos_profile_sensor_data)
        node.create_subscription(
            FrictionElementStates, "/clutch_rig/friction",
            lambda m: out["friction"].append([ns(m.header.stamp), m.sim_time]),
            qos_profile_sensor_data)
        node.create_subscription(
            RigDiagnostics, "/clutch_rig/diagnostics",
            lambda m: out["diagnostics"].append([ns(m.header.stamp), m.sim_time]), LATCHED)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            if (out["state"] and out["state"][-1][1] >= until and out["clock"]
                    and out["clock"][-1] >= round(until * 1e9)):
                break
        with open(out_path, "w") as fh:
            json.dump(out, fh)
        exit_deadline(0, "stamp_probe")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
