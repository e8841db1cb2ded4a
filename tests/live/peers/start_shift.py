"""Peer process: once the sim sees N subscribers of its state topic, call its ~/start_shift.

Usage: start_shift.py NAMESPACE N TIMEOUT_S

The service is found in the graph (any ``<NAMESPACE>/<node>/start_shift`` of type
std_srvs/srv/Trigger), so the peer does not depend on the sim node's name. The subscriber count is
the sim's own view (``state_subscribers`` in its RigDiagnostics): a reader this process sees in
the graph may not be matched by the sim's writer yet.
"""

import sys
import time

import rclpy
from clutch_msgs.msg import RigDiagnostics
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=10)


def main() -> int:
    ns, need, timeout = sys.argv[1].rstrip("/"), int(sys.argv[2]), float(sys.argv[3])
    deadline = time.monotonic() + timeout
    last: list[RigDiagnostics] = []
    with rclpy.init():
        node = rclpy.create_node("start_shift_peer")
        node.create_subscription(RigDiagnostics, f"{ns}/diagnostics", last.append, LATCHED)
        service = None
        while service is None or not last or last[-1].state_subscribers < need:
            if time.monotonic() > deadline:
                seen = last[-1].state_subscribers if last else None
                print(f"start_shift: service {service}, sim sees {seen} state subscribers",
                      file=sys.stderr)
                return 2
            if service is None:
                for name, types in node.get_service_names_and_types():
                    if (name.startswith(ns + "/") and name.endswith("/start_shift")
                            and "std_srvs/srv/Trigger" in types):
                        service = name
            rclpy.spin_once(node, timeout_sec=0.05)
        client = node.create_client(Trigger, service)
        if not client.wait_for_service(timeout_sec=max(1.0, deadline - time.monotonic())):
            print(f"start_shift: {service} not available", file=sys.stderr)
            return 2
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        response = future.result()
        print(f"{service}: {response.message if response else 'no response'}", flush=True)
        node.destroy_node()
    return 0 if response is not None and response.success else 1


if __name__ == "__main__":
    sys.exit(main())
