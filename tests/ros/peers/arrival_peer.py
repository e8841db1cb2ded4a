"""Peer process: clutch_rig.nodes.arrival.ArrivalFlags on a real subscription, messages sent by a
publisher of the same process over Fast DDS; writes what it saw as one JSON document.

Usage: arrival_peer.py OUT.json
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64

from clutch_rig.nodes.arrival import ArrivalFlags


def main() -> int:
    out: dict[str, object] = {}
    with rclpy.init():
        node = rclpy.create_node("arrival_peer")
        qos = QoSProfile(depth=50)
        sub = node.create_subscription(Float64, "arrival", lambda _m: None, qos)
        pub = node.create_publisher(Float64, "arrival", qos)
        flags = ArrivalFlags([sub])
        out["ok"], out["error"] = flags.ok, flags.error

        def take_all() -> list[float]:
            got = []
            with sub.handle:
                while (m := sub.handle.take_message(Float64, False)) is not None:
                    got.append(m[0].data)
            return got

        def wait_due(timeout: float = 10.0) -> bool:
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                if flags.take_due(0):
                    return True
                time.sleep(0.005)
            return False

        out["due_at_start"] = flags.take_due(0)  # every flag starts set
        out["taken_at_start"] = take_all()
        end = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            time.sleep(0.01)
        time.sleep(0.2)
        out["due_while_quiet"] = flags.take_due(0)
        for x in (1.0, 2.0, 3.0):
            pub.publish(Float64(data=x))
        out["due_after_three"] = wait_due()
        time.sleep(0.1)  # all three in the reader's history by now (one process, shared memory)
        out["taken_after_three"] = take_all()
        time.sleep(0.2)
        out["due_after_take"] = flags.take_due(0)
        pub.publish(Float64(data=4.0))
        out["due_after_one"] = wait_due()
        time.sleep(0.1)
        out["taken_after_one"] = take_all()
        flags.close()
        out["due_after_close"] = [flags.take_due(0), flags.take_due(0)]
        node.destroy_node()
    with open(sys.argv[1], "w") as fh:
        json.dump(out, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
