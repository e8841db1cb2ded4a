"""Peer process: waits until the sim's state topic has N subscribers, then calls ~/start_shift.

Usage: start_when_ready.py N_SUBSCRIBERS TIMEOUT_S [TOPIC]   (default /clutch_rig/state)
So a test's probes and controllers are connected before the (paused) sim starts its run.
"""

import sys
import time

import rclpy
from std_srvs.srv import Trigger


def main() -> int:
    need, timeout = int(sys.argv[1]), float(sys.argv[2])
    topic = sys.argv[3] if len(sys.argv) > 3 else "/clutch_rig/state"
    with rclpy.init():
        node = rclpy.create_node("start_when_ready")
        client = node.create_client(Trigger, "/clutch_rig/clutch_rig_sim/start_shift")
        deadline = time.monotonic() + timeout
        if not client.wait_for_service(timeout_sec=timeout):
            print("start_shift service not found", file=sys.stderr)
            return 2
        while node.count_subscribers(topic) < need:
            if time.monotonic() > deadline:
                print(f"only {node.count_subscribers(topic)} subscribers of {topic}",
                      file=sys.stderr)
                return 2
            time.sleep(0.05)
        time.sleep(0.3)  # let the remaining endpoints (events, diagnostics) match too
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        ok = future.result() is not None and future.result().success
        node.destroy_node()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
