"""Peer process: watches the rig's topics and writes a JSON summary when the sim says 'finished'.

Usage: state_probe.py OUT.json TIMEOUT_S [STOP_FILE]
With STOP_FILE it keeps listening after 'finished' until that file exists.
Summary: phase sequence (first sim time of each phase), events, message counts, whether every
numeric state field was finite, the last diagnostics.
"""

import json
import math
import os
import sys
import time

import rclpy
from clutch_msgs.msg import FrictionElementStates, PowertrainState, RigDiagnostics, StickSlipEvent
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from clutch_rig.rig.teardown import exit_deadline

RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST, depth=1000)


def main() -> int:
    out_path, timeout = sys.argv[1], float(sys.argv[2])
    stop_file = sys.argv[3] if len(sys.argv) > 3 else None
    summary: dict = {"phases": [], "events": [], "n_state": 0, "n_friction": 0,
                     "all_finite": True, "nonfinite_examples": [], "diagnostics": None,
                     "c1_lock_seen_in_state": None, "max_sim_time": 0.0}
    with rclpy.init():
        node = rclpy.create_node("state_probe")

        def finite(values) -> bool:
            return all(math.isfinite(v) for v in values)

        def on_state(m: PowertrainState) -> None:
            summary["n_state"] += 1
            summary["max_sim_time"] = max(summary["max_sim_time"], m.sim_time)
            if not summary["phases"] or summary["phases"][-1][0] != m.phase:
                summary["phases"].append([m.phase, m.sim_time])
            ok = (math.isfinite(m.sim_time) and finite(m.angle) and finite(m.angular_velocity)
                  and finite(m.angular_acceleration) and finite(m.shaft_torque))
            if not ok:
                summary["all_finite"] = False
                if len(summary["nonfinite_examples"]) < 5:
                    summary["nonfinite_examples"].append(m.sim_time)

        def on_friction(m: FrictionElementStates) -> None:
            summary["n_friction"] += 1
            for e in m.elements:
                vals = [e.slip_speed, e.transmitted_torque, e.holding_torque, e.normal_force,
                        e.friction_coefficient]
                if not finite(vals):
                    summary["all_finite"] = False
                if (e.name == "C1" and e.state == e.STUCK
                        and summary["c1_lock_seen_in_state"] is None):
                    summary["c1_lock_seen_in_state"] = m.sim_time

        def on_event(m: StickSlipEvent) -> None:
            summary["events"].append({"element": m.element, "kind": m.kind, "time": m.sim_time,
                                      "tint": m.shearing_torque, "tst": m.holding_torque})

        def on_diag(m: RigDiagnostics) -> None:
            summary["diagnostics"] = {
                "status": m.status, "steps": m.steps, "deadline_misses": m.deadline_misses,
                "step_time_p50": m.step_time_p50, "step_time_p99": m.step_time_p99,
                "commands_accepted": m.commands_accepted,
                "commands_rejected": m.commands_rejected, "command_timeout": m.command_timeout,
                "sim_time": m.sim_time}

        node.create_subscription(PowertrainState, "/clutch_rig/state", on_state,
                                 qos_profile_sensor_data)
        node.create_subscription(FrictionElementStates, "/clutch_rig/friction", on_friction,
                                 qos_profile_sensor_data)
        node.create_subscription(StickSlipEvent, "/clutch_rig/events", on_event, RELIABLE)
        node.create_subscription(RigDiagnostics, "/clutch_rig/diagnostics", on_diag, RELIABLE)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            d = summary["diagnostics"]
            done = d and (d["status"] == "finished" or d["status"].startswith("diverged"))
            if done and (stop_file is None or os.path.exists(stop_file)):
                end = time.monotonic() + 0.5  # drain what is still in flight
                while time.monotonic() < end:
                    rclpy.spin_once(node, timeout_sec=0.02)
                break
        with open(out_path, "w") as fh:
            json.dump(summary, fh)
        exit_deadline(0, "state_probe")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
