"""Peer process: waits for clutch_msgs/StickSlipEvent messages and prints them as JSON lines.

Exits 0 after receiving the requested count, 2 on timeout.
"""

import json
import sys
import time

import rclpy
from clutch_msgs.msg import StickSlipEvent

from clutch_rig.rig.teardown import exit_deadline


def main() -> int:
    topic, count, timeout = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    received: list[dict[str, object]] = []
    with rclpy.init():
        node = rclpy.create_node("test_listener")

        def on_msg(msg: StickSlipEvent) -> None:
            received.append(
                {
                    "element": msg.element,
                    "kind": msg.kind,
                    "sim_time": msg.sim_time,
                    "shearing_torque": msg.shearing_torque,
                    "holding_torque": msg.holding_torque,
                }
            )

        node.create_subscription(StickSlipEvent, topic, on_msg, 10)
        deadline = time.monotonic() + timeout
        while len(received) < count and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        for item in received:
            print(json.dumps(item), flush=True)
        code = 0 if len(received) >= count else 2
        exit_deadline(code, "listener")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return code


if __name__ == "__main__":
    sys.exit(main())
