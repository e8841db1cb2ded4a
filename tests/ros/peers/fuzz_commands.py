"""Peer process: floods the sim's command topics with fuzzed commands at about 10 kHz.

Usage: fuzz_commands.py COUNT OUT.json
Sends COUNT commands in bursts of 100: NaN, +-inf, negative, huge, wrong element names, and a
share of valid ones (0 Pa: see below); writes how many of each it sent.
"""

import json
import math
import random
import sys
import time

import rclpy
from clutch_msgs.msg import ApplyPressureCommand, TurbineTorqueCommand
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from clutch_rig.rig.teardown import exit_deadline

RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_ALL)
BAD_PRESSURES = [math.nan, math.inf, -math.inf, -1.0, -1e9, 1e12, 2.0e6 + 1.0, 1e308]
BAD_TORQUES = [math.nan, math.inf, -math.inf, 1e9, -1e9]


def main() -> int:
    count, out_path = int(sys.argv[1]), sys.argv[2]
    rng = random.Random(1234)
    sent = {"bad": 0, "good": 0}
    with rclpy.init():
        node = rclpy.create_node("fuzzer")
        pub_p = node.create_publisher(ApplyPressureCommand, "/clutch_rig/cmd/apply_pressure",
                                      RELIABLE)
        pub_t = node.create_publisher(TurbineTorqueCommand, "/clutch_rig/cmd/turbine_torque",
                                      RELIABLE)
        # wait for the sim's subscriptions to match
        end = time.monotonic() + 120
        while pub_p.get_subscription_count() == 0 or pub_t.get_subscription_count() == 0:
            if time.monotonic() > end:
                print("the sim's command subscriptions did not match", file=sys.stderr)
                return 2
            time.sleep(0.05)
        t_next = time.monotonic()
        for i in range(count):
            r = rng.random()
            if r < 0.55:
                m = ApplyPressureCommand(element=rng.choice(["C1", "B1"]),
                                         pressure=rng.choice(BAD_PRESSURES))
                pub_p.publish(m)
                sent["bad"] += 1
            elif r < 0.7:
                m = ApplyPressureCommand(element=rng.choice(["C2", "", "c1", "B1 ", "X" * 300]),
                                         pressure=3.0e5)
                pub_p.publish(m)
                sent["bad"] += 1
            elif r < 0.8:
                pub_t.publish(TurbineTorqueCommand(torque=rng.choice(BAD_TORQUES)))
                sent["bad"] += 1
            else:
                # valid: 0 Pa, which opens the element. Random valid pressures on both C1 and B1
                # can tie the gearset up (both elements holding against each other), whose
                # lock / break-away chatter the engine stops with its Zeno guard (seen in CI and
                # in 4 of 10 local runs); what the sim does with a valid command is not what the
                # fuzz tests, its verdict is
                el = rng.choice(["C1", "B1"])
                pub_p.publish(ApplyPressureCommand(element=el, pressure=0.0))
                sent["good"] += 1
            if i % 100 == 99:  # a burst of 100, then pace to 10 kHz on average
                t_next += 100 * 1e-4
                delay = t_next - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
        # reliable delivery: every command must reach the sim before this process goes away
        for pub in (pub_p, pub_t):
            if not pub.wait_for_all_acked(Duration(seconds=60)):
                print("the sim did not acknowledge every command", file=sys.stderr)
                return 3
        with open(out_path, "w") as fh:
            json.dump(sent, fh)
        exit_deadline(0, "fuzz_commands")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
