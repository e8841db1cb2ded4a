"""Peer process: the rig's message mix as the recorder receives it, from one role's process.

    rec_rig_mix.py --role sim|controller [--duration S] [--joint-rate HZ] [--wait-subs N]
                   [--prefix /clutch_rig]

``--role sim`` publishes what the sim node publishes, with its QoS (nodes/sim.py, nodes/qos.py)
and its transport (nodes/transport.py): every 1 ms loop period ``/clock`` (reliable, 1000 deep),
``state``, ``joint_states`` (at ``--joint-rate``, default the loop's 1 kHz) and ``friction``
(sensor data), as pre-encoded CDR of the 13-DOF model's names (rig/cdr_write.py, the sim's own
encoders, so every message has the sim's size); ``diagnostics`` (RigDiagnostics, latched) at
10 Hz; a ``StickSlipEvent`` (latched) every 0.5 s; ``/diagnostics`` at 1 Hz.
``--role controller`` publishes what the shift controller does: two ``cmd/apply_pressure``
commands (C1 and B1, reliable) every 1 ms, ``/diagnostics`` at 1 Hz; it has a
``cmd/turbine_torque`` publisher too, which the controller uses only with a turbine-torque
oscillation.

The numbers change every period (smooth functions of time, like a shift), so a chunk compresses
as a real one does, not like repeated bytes. Periods are paced with absolute deadlines and never
skipped (a late period is published late, as the sim does). Before publishing it waits until every
publisher of the role's 1 kHz topics has ``--wait-subs`` matched subscriptions; it prints
``PUBLISHING`` when it starts and one JSON line ``{"counts": ..., "start_ns", "end_ns"}`` at the
end (per topic, the messages published).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

import numpy as np

#: loop period of the sim and the controller's command timer (params: publish_rate,
#: command_rate, both 1000 Hz)
PERIOD = 1e-3


def _sim_publishers(node: Any, prefix: str) -> dict[str, Any]:
    from clutch_msgs.msg import (
        FrictionElementStates,
        PowertrainState,
        RigDiagnostics,
        StickSlipEvent,
    )
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from clutch_rig.nodes.qos import LATCHED, RELIABLE

    return {
        "clock": node.create_publisher(Clock, "/clock", RELIABLE),
        "state": node.create_publisher(PowertrainState, f"{prefix}/state",
                                       qos_profile_sensor_data),
        "joint_states": node.create_publisher(JointState, f"{prefix}/joint_states",
                                              qos_profile_sensor_data),
        "friction": node.create_publisher(FrictionElementStates, f"{prefix}/friction",
                                          qos_profile_sensor_data),
        "diagnostics": node.create_publisher(RigDiagnostics, f"{prefix}/diagnostics", LATCHED),
        "events": node.create_publisher(StickSlipEvent, f"{prefix}/events", LATCHED),
    }


def _diagnostic_array(name: str, k: int) -> Any:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp.sec = k
    msg.status = [DiagnosticStatus(
        level=b"\x00", name=name, message="ok", hardware_id="/" + name.split(":")[0],
        values=[KeyValue(key="late periods in the last report period [%]", value="0.0"),
                KeyValue(key="loop work p99 [ms]", value=f"{0.3 + 0.01 * k:.3f}")])]
    return msg


class SimMix:
    """The sim's messages of period ``i`` (encoded with the sim's own encoders)."""

    def __init__(self, joint_every: int) -> None:
        from clutch_rig.rig.cdr_write import (
            ClockEncoder,
            FrictionElementStatesEncoder,
            JointStateEncoder,
            PowertrainStateEncoder,
        )
        from clutch_rig.rig.model import build_rig_model

        net = build_rig_model("at13").network
        names = list(net.coordinate_names)
        self.n = len(names)
        self.elements = [e.name for e in net.frictions]
        self.clock = ClockEncoder()
        self.state = PowertrainStateEncoder(names, [s.name for s in net.shafts])
        self.nshaft = len(net.shafts)
        self.joints = JointStateEncoder(names, effort=False)
        self.friction = FrictionElementStatesEncoder(self.elements)
        self.joint_every = joint_every
        self.w = 1.0 + 0.37 * np.arange(max(self.n, self.nshaft))

    def period(self, i: int) -> list[tuple[str, bytes]]:
        t = i * PERIOD
        ns = round(t * 1e9)
        ph = self.w * t
        q = (100.0 * t + np.sin(ph))[: self.n]
        omega = (100.0 + np.cos(ph))[: self.n]
        alpha = -np.sin(ph)[: self.n]
        shaft = (250.0 * np.cos(0.5 * ph))[: self.nshaft]
        out = [("clock", self.clock.encode(ns)),
               ("state", self.state.encode(ns, t, i // 500 % 4, q, omega, alpha, shaft))]
        if i % self.joint_every == 0:
            out.append(("joint_states", self.joints.encode(ns, q, omega)))
        rows = [(math.sin(t + k), 95.0 * math.cos(t + k), 120.0, 110.0, 4000.0 + k, 2.0e5, 0.12)
                for k in range(len(self.elements))]
        out.append(("friction", self.friction.encode(ns, t, [1] * len(self.elements), rows)))
        return out


def _rig_diagnostics(k: int) -> Any:
    from clutch_msgs.msg import RigDiagnostics

    m = RigDiagnostics()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 100_000_000, 10**9)
    m.sim_time = k * 0.1
    m.real_time_factor = 1.0
    m.steps = k * 100
    m.step_time_p50 = 3e-4
    m.step_time_p99 = 9e-4
    m.commands_accepted = 200 * k
    m.status = "running"
    m.state_subscribers = 2
    return m


def _event(k: int) -> Any:
    from clutch_msgs.msg import StickSlipEvent

    m = StickSlipEvent()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 500_000_000, 10**9)
    m.element = "C1" if k % 2 else "B1"
    m.kind = k % 2
    m.sim_time = k * 0.5
    m.shearing_torque = 90.0
    m.holding_torque = 120.0
    return m


def _commands(n: int) -> list[tuple[bytes, bytes]]:
    """``n`` periods of the controller's (C1, B1) apply-pressure commands, serialized."""
    from clutch_msgs.msg import ApplyPressureCommand
    from rclpy.serialization import serialize_message

    out = []
    for i in range(n):
        pair = []
        for element, p in (("C1", 2.0e5 + 5e4 * math.sin(i * 0.01)), ("B1", 1.0e5 * (i % 7))):
            m = ApplyPressureCommand()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(i * 1_000_000, 10**9)
            m.element = element
            m.pressure = p
            pair.append(serialize_message(m))
        out.append((pair[0], pair[1]))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--role", choices=("sim", "controller"), required=True)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--joint-rate", type=float, default=1000.0,
                    help="joint_states rate [Hz], a divisor of the 1 kHz loop rate")
    ap.add_argument("--wait-subs", type=int, default=0)
    ap.add_argument("--wait-timeout", type=float, default=60.0)
    ap.add_argument("--prefix", default="/clutch_rig")
    args = ap.parse_args()
    joint_every = round(1.0 / (args.joint_rate * PERIOD))
    if joint_every < 1 or abs(joint_every * args.joint_rate * PERIOD - 1.0) > 1e-9:
        print(f"--joint-rate must divide 1000 Hz, got {args.joint_rate:g}", file=sys.stderr)
        return 2

    from clutch_rig.nodes.transport import rig_transport
    from clutch_rig.rig.teardown import exit_deadline

    _profile, cleanup = rig_transport()
    import rclpy

    rclpy.init()
    node = rclpy.create_node("rec_mix_" + args.role)
    from diagnostic_msgs.msg import DiagnosticArray

    from clutch_rig.nodes.diagnostics import DIAGNOSTICS_QOS

    diag_pub = node.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    if args.role == "sim":
        pubs = _sim_publishers(node, args.prefix)
        mix = SimMix(joint_every)
        wait_on = [pubs[k] for k in ("clock", "state", "joint_states", "friction")]
        cmds: list[tuple[bytes, bytes]] = []
    else:
        from clutch_msgs.msg import ApplyPressureCommand, TurbineTorqueCommand

        from clutch_rig.nodes.qos import RELIABLE

        pubs = {"cmd/apply_pressure": node.create_publisher(
            ApplyPressureCommand, f"{args.prefix}/cmd/apply_pressure", RELIABLE)}
        wait_on = list(pubs.values())
        # created like the controller creates it, used only with a turbine-torque oscillation
        torque = node.create_publisher(TurbineTorqueCommand, f"{args.prefix}/cmd/turbine_torque",
                                       RELIABLE)
        wait_on.append(torque)
        cmds = _commands(1000)
    wait_on.append(diag_pub)
    t_wait = time.monotonic() + args.wait_timeout
    while args.wait_subs and not all(p.get_subscription_count() >= args.wait_subs
                                     for p in wait_on):
        if time.monotonic() > t_wait:
            print("subscribers did not appear", file=sys.stderr)
            return 2
        time.sleep(0.05)
    time.sleep(0.3)  # let the matched readers settle

    counts = dict.fromkeys([*pubs, "/diagnostics"], 0)
    n = round(args.duration / PERIOD)
    print("PUBLISHING", flush=True)
    t0 = time.monotonic()
    start_ns = time.time_ns()
    for i in range(n):
        delay = t0 + i * PERIOD - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        if args.role == "sim":
            for key, data in mix.period(i):
                pubs[key].publish(data)
                counts[key] += 1
            if i % 100 == 0:
                pubs["diagnostics"].publish(_rig_diagnostics(i // 100))
                counts["diagnostics"] += 1
            if i % 500 == 250:
                pubs["events"].publish(_event(i // 500))
                counts["events"] += 1
        else:
            c1, b1 = cmds[i % len(cmds)]
            pubs["cmd/apply_pressure"].publish(c1)
            pubs["cmd/apply_pressure"].publish(b1)
            counts["cmd/apply_pressure"] += 2
        if i % 1000 == 500:
            diag_pub.publish(_diagnostic_array(f"clutch_rig/{args.role}: mix", i // 1000))
            counts["/diagnostics"] += 1
    end_ns = time.time_ns()
    time.sleep(0.5)  # reliable data still in flight
    print(json.dumps({"counts": counts, "start_ns": start_ns, "end_ns": end_ns}), flush=True)
    exit_deadline(0, "rec_rig_mix")  # the result is out: the teardown cannot hang
    node.destroy_node()
    rclpy.shutdown()
    cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
