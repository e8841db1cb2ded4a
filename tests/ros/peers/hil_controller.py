"""Peer process: a stand-in for an outside controller (hardware-in-the-loop), NOT the shipped one.

Usage: hil_controller.py OUT.json TIMEOUT_S
Its own law, driven by the sim time it reads from the state stream: B1 servo pressure 1 MPa,
dropped to 0 at 0.35 s; C1 pressure 0 until 0.35 s, then 2.5e5 Pa + 1.2e6 Pa/s, capped at 1.2 MPa.
Each command value is quantised to 1 kPa and tagged with (count mod 1000) Pa, so the first
friction state that shows a value identifies the command: that gives the command-to-state latency.
"""

import json
import sys
import time

import rclpy
from clutch_msgs.msg import ApplyPressureCommand, FrictionElementStates, RigDiagnostics
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from clutch_rig.rig.teardown import exit_deadline

RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=1000)


def law(t: float) -> tuple[float, float]:
    if t < 0.35:
        return 0.0, 1.0e6
    return min(2.5e5 + 1.2e6 * (t - 0.35), 1.2e6), 0.0


def main() -> int:
    out_path, timeout = sys.argv[1], float(sys.argv[2])
    sent: dict[int, float] = {}  # tagged C1 value (Pa) -> wall time of publication
    latencies: list[float] = []
    seen: set[int] = set()
    trace: list[tuple[float, float, int]] = []  # (sim time, applied C1 pressure, state code)
    st = {"t_sim": 0.0, "count": 0, "status": "", "c1_lock": None, "matched": 0, "n": 0}
    with rclpy.init():
        node = rclpy.create_node("hil_controller")
        pub = node.create_publisher(ApplyPressureCommand, "/clutch_rig/cmd/apply_pressure",
                                    RELIABLE)

        def on_friction(m: FrictionElementStates) -> None:
            now = time.time()
            st["t_sim"] = m.sim_time
            for e in m.elements:
                if e.name != "C1":
                    continue
                tag = round(e.apply_pressure)
                st["n"] += 1
                if tag in sent:
                    st["matched"] += 1
                    if tag not in seen:
                        seen.add(tag)
                        latencies.append(now - sent[tag])
                trace.append((m.sim_time, e.apply_pressure, e.state))
                if e.state == e.STUCK and st["c1_lock"] is None:
                    st["c1_lock"] = m.sim_time

        def on_diag(m: RigDiagnostics) -> None:
            st["status"] = m.status

        def tick() -> None:
            p_c1, p_b1 = law(st["t_sim"])
            k = st["count"]
            st["count"] += 1
            tagged = round(p_c1 / 1000.0) * 1000 + (k % 1000)
            sent[tagged] = time.time()
            pub.publish(ApplyPressureCommand(element="C1", pressure=float(tagged)))
            pub.publish(ApplyPressureCommand(element="B1", pressure=p_b1))

        node.create_subscription(FrictionElementStates, "/clutch_rig/friction", on_friction,
                                 qos_profile_sensor_data)
        node.create_subscription(RigDiagnostics, "/clutch_rig/diagnostics", on_diag, RELIABLE)
        node.create_timer(0.002, tick)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and st["status"] != "finished":
            rclpy.spin_once(node, timeout_sec=0.01)
        with open(out_path, "w") as fh:
            json.dump({"latencies": latencies, "c1_lock": st["c1_lock"], "sent": st["count"],
                       "c1_samples": st["n"], "matched": st["matched"], "trace": trace[::10],
                       "status": st["status"]}, fh)
        exit_deadline(0, "hil_controller")  # the result is out: the teardown cannot hang
        node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
