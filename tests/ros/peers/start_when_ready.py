"""Peer process: waits until the sim's topics have their subscribers, then calls ~/start_shift.

Usage: start_when_ready.py TIMEOUT_S TOPIC:N [TOPIC:N ...] [--ros-args -r __ns:=/other]
Waits until every TOPIC has at least N subscribers, so a test's probes and controllers are
connected on all the topics they read before the paused sim starts its run and publishes
something that only happens once. For the sim's state, events and diagnostics topics the count is
the sim's own (the matched subscriptions its diagnostics report: a reader this process sees in
the graph may not be matched by the sim's writer yet); for other topics it is the graph's.
Relative TOPICs and the sim's names resolve in this node's namespace (/clutch_rig unless
remapped).
"""

import sys
import time

import rclpy
from clutch_msgs.msg import RigDiagnostics
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from std_srvs.srv import Trigger

from clutch_rig.rig.teardown import exit_deadline

LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=10)
SIM_VIEW = {"state": "state_subscribers", "events": "event_subscribers",
            "diagnostics": "diagnostics_subscribers"}


def main() -> int:
    args = remove_ros_args(sys.argv)
    timeout = float(args[1])
    wanted = [(t, int(n)) for t, n in (a.rsplit(":", 1) for a in args[2:])]
    last: list[RigDiagnostics] = []
    with rclpy.init():
        node = rclpy.create_node("start_when_ready", namespace="/clutch_rig")
        sim_view = {node.resolve_topic_name(t): f for t, f in SIM_VIEW.items()}
        wanted = [(node.resolve_topic_name(t), n) for t, n in wanted]
        node.create_subscription(RigDiagnostics, "diagnostics",
                                 lambda m: last.append(m), LATCHED)
        client = node.create_client(Trigger, "sim/start_shift")
        deadline = time.monotonic() + timeout
        if not client.wait_for_service(timeout_sec=timeout):
            print("start_shift service not found", file=sys.stderr)
            return 2

        def count(topic: str) -> int:
            field = sim_view.get(topic)
            if field is None:
                return node.count_subscribers(topic)
            if not last:
                return 0
            # this process's own diagnostics subscription is one of the sim's matches
            return getattr(last[-1], field) - (field == "diagnostics_subscribers")

        for topic, need in wanted:
            while count(topic) < need:
                if time.monotonic() > deadline:
                    print(f"only {count(topic)} subscribers of {topic}", file=sys.stderr)
                    return 2
                rclpy.spin_once(node, timeout_sec=0.05)
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        ok = future.result() is not None and future.result().success
        exit_deadline(0 if ok else 1, "start_when_ready")  # done: the teardown cannot hang
        node.destroy_node()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
