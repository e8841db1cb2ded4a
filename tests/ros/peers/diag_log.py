"""Peer process: writes every clutch_rig diagnostics message as one JSON line, until STOP_FILE.

Usage: diag_log.py OUT.jsonl TIMEOUT_S STOP_FILE
Each line holds every field of clutch_msgs/RigDiagnostics but the header. The file is flushed
after each line, so a test can wait for a condition on the sim's own counters.
"""

import json
import os
import sys
import time

import rclpy
from clutch_msgs.msg import RigDiagnostics
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from clutch_rig.rig.teardown import exit_deadline

LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=1000)


def main() -> int:
    out_path, timeout, stop_file = sys.argv[1], float(sys.argv[2]), sys.argv[3]
    with rclpy.init(), open(out_path, "w") as out:
        node = rclpy.create_node("diag_log")

        def on_diag(m: RigDiagnostics) -> None:
            row = {k: getattr(m, k) for k in m.get_fields_and_field_types() if k != "header"}
            out.write(json.dumps(row) + "\n")
            out.flush()

        node.create_subscription(RigDiagnostics, "/clutch_rig/diagnostics", on_diag, LATCHED)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not os.path.exists(stop_file):
            rclpy.spin_once(node, timeout_sec=0.05)
        exit_deadline(0, "diag_log")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
