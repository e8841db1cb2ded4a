"""``ros2 run clutch_rig shift_controller``: drives the 2-3 upshift through the command topics.

On every state message it publishes the C1 and B1 apply pressures for that sim time (plus one
state period ahead, to cover the command's transit) from :class:`clutch_rig.rig.shift_law.ShiftLaw`
-- the same profiles ``clutch-rig shift`` runs offline -- and, with a turbine-torque oscillation,
the turbine torque. Following the sim's own time makes it work at any real-time factor.

Parameters: ``friction``, ``damping`` (must match the sim's), ``ramp_trigger`` (time | slip),
``slip_threshold`` (rad/s), ``ramp_at`` (s, 0 = the model's 1.28 s), ``pressure_oscillation``
("AMP_PCT@HZ" or ""), ``pressure_burst`` ("KPA@HZ:T0:DURATION" or ""),
``turbine_oscillation`` (% or 0), ``lookahead`` (s). The paper's section 3.3 cases ship as
parameter files in ``share/clutch_rig/params/``.
"""

from __future__ import annotations

import numpy as np
import rclpy
from clutch_msgs.msg import (
    ApplyPressureCommand,
    FrictionElementStates,
    PowertrainState,
    TurbineTorqueCommand,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from ..powertrain.shift import ShiftOptions, parse_burst, parse_oscillation
from ..rig.shift_law import ShiftLaw
from .qos import RELIABLE

__all__ = ["ShiftControllerNode", "main"]

class ShiftControllerNode(Node):
    def __init__(self) -> None:
        super().__init__("shift_controller", namespace="/clutch_rig")
        p = self.declare_parameter
        osc = str(p("pressure_oscillation", "").value)
        burst = str(p("pressure_burst", "").value)
        ramp_at = float(p("ramp_at", 0.0).value)
        turb = float(p("turbine_oscillation", 0.0).value)
        options = ShiftOptions(
            friction=str(p("friction", "positive").value),  # type: ignore[arg-type]
            damping=bool(p("damping", True).value),
            pressure_oscillation=parse_oscillation(osc) if osc else None,
            pressure_burst=parse_burst(burst) if burst else None,
            ramp_at=ramp_at if ramp_at > 0 else None,
            turbine_oscillation=turb if turb > 0 else None,
            record=False,
        )
        trigger = str(p("ramp_trigger", "time").value)
        self._law = ShiftLaw(options, trigger, float(p("slip_threshold", 10.0).value))  # type: ignore[arg-type]
        self._lookahead = float(p("lookahead", 1e-3).value)
        self._pub_p = self.create_publisher(ApplyPressureCommand, "cmd/apply_pressure", RELIABLE)
        self._pub_t = self.create_publisher(TurbineTorqueCommand, "cmd/turbine_torque", RELIABLE)
        self.create_subscription(PowertrainState, "state", self._on_state,
                                 qos_profile_sensor_data)
        self.create_subscription(FrictionElementStates, "friction", self._on_friction,
                                 qos_profile_sensor_data)
        self._triggered_logged = False
        self.get_logger().info(
            f"2-3 shift controller: ramp trigger {trigger}, options {options}")

    def _on_friction(self, msg: FrictionElementStates) -> None:
        for e in msg.elements:
            if e.name == "C1":
                self._law.observe_slip(msg.sim_time, e.slip_speed)
        if self._law.triggered_at is not None and not self._triggered_logged:
            self._triggered_logged = True
            t_trig = self._law.triggered_at
            self.get_logger().info(f"C1 final ramp triggered by slip at {t_trig:.4f} s")

    def _on_state(self, msg: PowertrainState) -> None:
        t = msg.sim_time + self._lookahead
        cmd = self._law.commands(t, np.asarray(msg.angle), np.asarray(msg.angular_velocity))
        stamp = self.get_clock().now().to_msg()
        for element, value in (("C1", cmd.c1_pressure), ("B1", cmd.b1_pressure)):
            m = ApplyPressureCommand(element=element, pressure=value)
            m.header.stamp = stamp
            self._pub_p.publish(m)
        if cmd.turbine_torque is not None:
            tm = TurbineTorqueCommand(torque=cmd.turbine_torque)
            tm.header.stamp = stamp
            self._pub_t.publish(tm)


def main(args: list[str] | None = None) -> None:
    try:
        with rclpy.init(args=args):
            rclpy.spin(ShiftControllerNode())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == "__main__":
    main()
