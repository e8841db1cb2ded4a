"""Peer process: a use_sim_time node that follows /clock; prints what its clock saw as JSON.

Usage: clock_follower.py TIMEOUT_S
Exits when the sim's diagnostics say 'finished' (or on timeout).
"""

import json
import sys
import time

import rclpy
from clutch_msgs.msg import RigDiagnostics
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from clutch_rig.rig.teardown import exit_deadline

LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=10)


def main() -> int:
    timeout = float(sys.argv[1])
    st = {"clock_msgs": 0, "monotonic": True, "last_clock": None, "status": "",
          "node_time_at_end": None, "sim_time_at_end": None}
    with rclpy.init():
        node = rclpy.create_node(
            "clock_follower", parameter_overrides=[Parameter("use_sim_time", value=True)])

        def on_clock(m: Clock) -> None:
            t = m.clock.sec + 1e-9 * m.clock.nanosec
            if st["last_clock"] is not None and t < st["last_clock"]:
                st["monotonic"] = False
            st["last_clock"] = t
            st["clock_msgs"] += 1

        def on_diag(m: RigDiagnostics) -> None:
            st["status"] = m.status
            st["sim_time_at_end"] = m.sim_time

        node.create_subscription(Clock, "/clock", on_clock, 10)
        node.create_subscription(RigDiagnostics, "/clutch_rig/diagnostics", on_diag, LATCHED)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and st["status"] != "finished":
            rclpy.spin_once(node, timeout_sec=0.05)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.02)
        st["node_time_at_end"] = node.get_clock().now().nanoseconds * 1e-9
        print(json.dumps(st), flush=True)
        exit_deadline(0, "clock_follower")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
