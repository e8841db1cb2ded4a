"""Peer process: a command flood, back to back (no pacing), on both command topics.

Usage: flood_commands.py N GO_FILE NAME [FLOODS]
Publisher QoS reliable, KEEP_ALL: a sample the sim has not acknowledged is never overwritten, so
every publish that returns is a command the sim will take (a publish refused because the sim's
reader is full raises, and is counted apart). Once GO_FILE exists and both publishers match,
sends N commands: apply pressure ``i`` Pa for C1 / B1 alternately, and with every 4th a turbine
torque of ``i`` N m (above 1000 N m the sim rejects it). Then waits until all are acknowledged
and prints one JSON line: {"sent": n, "refused": n, "acked": bool}. With FLOODS > 1, it then
keeps its publishers until all FLOODS peers of the same GO_FILE have printed theirs (a
``GO_FILE.NAME.done`` file each): so every flood's commands reach the sim while the others'
publishers still exist, whatever the order the machine runs them in.
"""

import json
import sys
import time
from pathlib import Path

import rclpy
from clutch_msgs.msg import ApplyPressureCommand, TurbineTorqueCommand
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from clutch_rig.rig.teardown import exit_deadline

QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                 history=HistoryPolicy.KEEP_ALL)


def main() -> int:
    n, go, name = int(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
    floods = int(sys.argv[4]) if len(sys.argv) > 4 else 1
    sent = refused = 0
    with rclpy.init():
        node = rclpy.create_node(name)
        pub_p = node.create_publisher(ApplyPressureCommand, "/clutch_rig/cmd/apply_pressure", QOS)
        pub_t = node.create_publisher(TurbineTorqueCommand, "/clutch_rig/cmd/turbine_torque", QOS)
        deadline = time.monotonic() + 120
        while not go.exists() or pub_p.get_subscription_count() < 1 \
                or pub_t.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                print("not started", file=sys.stderr)
                return 2
            time.sleep(0.02)
        for i in range(n):
            msgs = [(pub_p, ApplyPressureCommand(element="C1" if i % 2 == 0 else "B1",
                                                 pressure=float(i)))]
            if i % 4 == 0:
                msgs.append((pub_t, TurbineTorqueCommand(torque=float(i))))
            for pub, m in msgs:
                try:
                    pub.publish(m)
                    sent += 1
                except _rclpy.RCLError:
                    refused += 1
        acked = all(p.wait_for_all_acked(Duration(seconds=30.0)) for p in (pub_p, pub_t))
        print(json.dumps({"sent": sent, "refused": refused, "acked": acked}), flush=True)
        go.with_name(f"{go.name}.{name}.done").touch()
        deadline = time.monotonic() + 120
        while len(list(go.parent.glob(f"{go.name}.*.done"))) < floods:
            if time.monotonic() > deadline:
                print("the other floods did not finish", file=sys.stderr)
                return 3
            time.sleep(0.02)
        exit_deadline(0, "flood_commands")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
