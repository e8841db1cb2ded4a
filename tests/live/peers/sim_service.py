"""Peer process: calls one of the sim's std_srvs/Trigger services, optionally once the sim sees
N subscribers of its state topic.

Usage: sim_service.py NAMESPACE SERVICE TIMEOUT_S [N]
e.g. ``sim_service.py /clutch_rig release_control 60`` or
``sim_service.py /clutch_rig start_shift 60 2``.

The service is found in the graph (``<NAMESPACE>/<node>/<SERVICE>`` of type std_srvs/srv/Trigger),
so the peer does not depend on the sim node's name. The subscriber count is the sim's own view
(``state_subscribers`` in its RigDiagnostics): a reader this process sees in the graph may not be
matched by the sim's writer yet.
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
    ns, wanted, timeout = sys.argv[1].rstrip("/"), sys.argv[2], float(sys.argv[3])
    need = int(sys.argv[4]) if len(sys.argv) > 4 else 0
    deadline = time.monotonic() + timeout
    last: list[RigDiagnostics] = []
    with rclpy.init():
        node = rclpy.create_node("sim_service_peer")
        node.create_subscription(RigDiagnostics, f"{ns}/diagnostics", last.append, LATCHED)
        service = None
        while service is None or (need and (not last or last[-1].state_subscribers < need)):
            if time.monotonic() > deadline:
                seen = last[-1].state_subscribers if last else None
                print(f"{wanted}: service {service}, sim sees {seen} state subscribers",
                      file=sys.stderr)
                return 2
            if service is None:
                for name, types in node.get_service_names_and_types():
                    if (name.startswith(ns + "/") and name.endswith("/" + wanted)
                            and "std_srvs/srv/Trigger" in types):
                        service = name
            rclpy.spin_once(node, timeout_sec=0.05)
        client = node.create_client(Trigger, service)
        if not client.wait_for_service(timeout_sec=max(1.0, deadline - time.monotonic())):
            print(f"{wanted}: {service} not available", file=sys.stderr)
            return 2
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        response = future.result()
        print(f"{service}: {response.message if response else 'no response'}", flush=True)
        node.destroy_node()
    return 0 if response is not None and response.success else 1


if __name__ == "__main__":
    sys.exit(main())
