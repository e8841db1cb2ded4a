"""Peer process: waits until the sim's topics have their subscribers, then calls ~/start_shift.

Usage: start_when_ready.py TIMEOUT_S TOPIC:N [TOPIC:N ...]
Waits until every TOPIC has at least N subscribers, so a test's probes and controllers are
connected on all the topics they read (state, events, diagnostics, ...) before the paused sim
starts its run and publishes something that only happens once.
"""

import sys
import time

import rclpy
from std_srvs.srv import Trigger


def main() -> int:
    timeout = float(sys.argv[1])
    wanted = [(t, int(n)) for t, n in (a.rsplit(":", 1) for a in sys.argv[2:])]
    with rclpy.init():
        node = rclpy.create_node("start_when_ready")
        client = node.create_client(Trigger, "/clutch_rig/clutch_rig_sim/start_shift")
        deadline = time.monotonic() + timeout
        if not client.wait_for_service(timeout_sec=timeout):
            print("start_shift service not found", file=sys.stderr)
            return 2
        for topic, need in wanted:
            while node.count_subscribers(topic) < need:
                if time.monotonic() > deadline:
                    print(f"only {node.count_subscribers(topic)} subscribers of {topic}",
                          file=sys.stderr)
                    return 2
                time.sleep(0.05)
        time.sleep(0.2)  # discovery seen here; give the sim's own endpoints the same chance
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        ok = future.result() is not None and future.result().success
        node.destroy_node()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
