"""Peer process: watches one node of the graph and the /diagnostics reports, printing one line per
change on stdout, as a ROS tool on the domain would see them:

    node present | node absent     (NODE in NAMESPACE, from get_node_names_and_namespaces)
    report NAME                     (each /diagnostics status, as it arrives)

Usage: graph_watch.py NAMESPACE NODE; runs until terminated.
"""

from __future__ import annotations

import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray

from clutch_rig.rig.teardown import exit_deadline


def main() -> int:
    ns, name = sys.argv[1], sys.argv[2]
    with rclpy.init():
        node = rclpy.create_node("graph_watch")

        def on_diag(msg: DiagnosticArray) -> None:
            for status in msg.status:
                print(f"report {status.name}", flush=True)

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
        present: bool | None = None
        next_look = 0.0
        try:
            while True:
                rclpy.spin_once(node, timeout_sec=0.05)
                now = time.monotonic()
                if now >= next_look:
                    next_look = now + 0.2
                    here = (name, ns) in node.get_node_names_and_namespaces()
                    if here != present:
                        present = here
                        print(f"node {'present' if here else 'absent'}", flush=True)
        except KeyboardInterrupt:
            pass
        exit_deadline(0, "graph_watch")
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
