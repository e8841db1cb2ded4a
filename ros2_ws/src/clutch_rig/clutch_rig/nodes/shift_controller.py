"""``ros2 run clutch_rig shift_controller``: drives the 2-3 upshift through the command topics.

On every state message it publishes the C1 and B1 apply pressures for that sim time (plus one
state period ahead, to cover the command's transit) from :class:`clutch_rig.rig.shift_law.ShiftLaw`
-- the same profiles ``clutch-rig shift`` runs offline -- and, with a turbine-torque oscillation,
the turbine torque. Following the sim's own time makes it work at any real-time factor. The node
runs on sim time (``use_sim_time`` is always true): each command is stamped with the sim time
at which it is issued, as ``/clock`` gives it.

Parameters: ``friction``, ``damping`` (must match the sim's), ``ramp_trigger`` (time | slip),
``slip_threshold`` (rad/s), ``ramp_at`` (s, 0 = the model's 1.28 s), ``pressure_oscillation``
("AMP_PCT@HZ" or ""), ``pressure_burst`` ("KPA@HZ:T0:DURATION" or ""),
``turbine_oscillation`` (% or 0), ``lookahead`` (s). The paper's section 3.3 cases ship as
parameter files in ``share/clutch_rig/params/``. A bad or unknown parameter, or a parameter file
that does not address this node, ends the process with one line and exit code 2.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable

import numpy as np
import rclpy
from clutch_msgs.msg import (
    ApplyPressureCommand,
    FrictionElementStates,
    PowertrainState,
    TurbineTorqueCommand,
)
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data

from ..errors import ConfigError
from ..powertrain.shift import ShiftOptions, parse_burst, parse_oscillation
from ..rig.shift_law import ShiftLaw
from .params import (
    Param,
    at_least,
    check_files_address_node,
    check_parameter_files,
    held_stderr,
    one_of,
    positive,
    rcl_error_line,
    read_parameters,
)
from .qos import RELIABLE
from .qos_events import QosEventLog

__all__ = ["CONTROLLER_PARAMS", "ShiftControllerNode", "main"]

PROG = "shift_controller"
EXIT_CONFIG = 2


def _spec(parse: Callable[[str], tuple[float, ...]], form: str) -> Callable[[str], str | None]:
    """Check of an optional "A@B..." text: empty, or parsed into finite numbers."""
    def check(text: str) -> str | None:
        if not text:
            return None
        try:
            values = parse(text)
        except ValueError:
            return f"must be {form} or empty"
        return None if all(math.isfinite(x) for x in values) else "must hold finite numbers"
    return check


#: the shift controller's parameters
CONTROLLER_PARAMS = (
    Param("friction", "positive", "C1 curve (must match the sim's)",
          one_of("positive", "negative")),
    Param("damping", True, "dampers (must match the sim's)"),
    Param("ramp_trigger", "time", "time | slip", one_of("time", "slip")),
    Param("slip_threshold", 10.0, "C1 slip that triggers the slip ramp [rad/s]", positive),
    Param("ramp_at", 0.0, "final C1 ramp time [s] (0: the model's 1.28 s)", at_least(0.0)),
    Param("pressure_oscillation", "", "AMP_PCT@HZ or ''",
          _spec(parse_oscillation, "AMP_PCT@HZ")),
    Param("pressure_burst", "", "KPA@HZ:T0:DURATION or ''",
          _spec(parse_burst, "KPA@HZ:T0:DURATION")),
    Param("turbine_oscillation", 0.0, "turbine torque oscillation [%] (0: none)", at_least(0.0)),
    Param("lookahead", 1e-3, "command lead over the state's sim time [s]", at_least(0.0)),
)


class ShiftControllerNode(Node):
    def __init__(self, argv: list[str] | None = None) -> None:
        # on sim time: the node's clock follows /clock, so a command's stamp is the sim time at
        # which it is issued (its /clock subscription is the node's first, taken first)
        super().__init__("shift_controller", namespace="/clutch_rig",
                         automatically_declare_parameters_from_overrides=True,
                         parameter_overrides=[Parameter("use_sim_time", value=True)])
        check_files_address_node(sys.argv if argv is None else argv,
                                 self.get_fully_qualified_name())
        v = read_parameters(self, CONTROLLER_PARAMS)
        osc, burst = v["pressure_oscillation"], v["pressure_burst"]
        options = ShiftOptions(
            friction=v["friction"],
            damping=v["damping"],
            pressure_oscillation=parse_oscillation(osc) if osc else None,
            pressure_burst=parse_burst(burst) if burst else None,
            ramp_at=v["ramp_at"] if v["ramp_at"] > 0 else None,
            turbine_oscillation=v["turbine_oscillation"] or None,
            record=False,
        )
        trigger = v["ramp_trigger"]
        self._law = ShiftLaw(options, trigger, v["slip_threshold"])
        self._lookahead: float = v["lookahead"]
        q = self._qos_log = QosEventLog(self.get_logger())
        self._pub_p = self.create_publisher(ApplyPressureCommand, "cmd/apply_pressure", RELIABLE,
                                            event_callbacks=q.publisher("cmd/apply_pressure"))
        self._pub_t = self.create_publisher(TurbineTorqueCommand, "cmd/turbine_torque", RELIABLE,
                                            event_callbacks=q.publisher("cmd/turbine_torque"))
        self.create_subscription(PowertrainState, "state", self._on_state,
                                 qos_profile_sensor_data, event_callbacks=q.subscription("state"))
        self.create_subscription(FrictionElementStates, "friction", self._on_friction,
                                 qos_profile_sensor_data,
                                 event_callbacks=q.subscription("friction"))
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
        stamp = self.get_clock().now().to_msg()  # sim time (use_sim_time): that of /clock
        for element, value in (("C1", cmd.c1_pressure), ("B1", cmd.b1_pressure)):
            m = ApplyPressureCommand(element=element, pressure=value)
            m.header.stamp = stamp
            self._pub_p.publish(m)
        if cmd.turbine_torque is not None:
            tm = TurbineTorqueCommand(torque=cmd.turbine_torque)
            tm.header.stamp = stamp
            self._pub_t.publish(tm)


def _error(text: str) -> int:
    print(f"{PROG}: error: {text}", file=sys.stderr, flush=True)
    return EXIT_CONFIG


def run(args: list[str] | None = None) -> int:
    """The controller process; returns its exit code."""
    argv = list(sys.argv if args is None else args)
    try:
        check_parameter_files(argv)
    except ConfigError as exc:
        return _error(str(exc))
    try:
        with held_stderr():
            rclpy.init(args=argv)
    except _rclpy.RCLError as exc:
        return _error(rcl_error_line(exc))
    try:
        try:
            node = ShiftControllerNode(argv)
        except ConfigError as exc:
            return _error(str(exc))
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


def main(args: list[str] | None = None) -> None:
    sys.exit(run(args))


if __name__ == "__main__":
    main()
