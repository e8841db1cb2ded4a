"""``ros2 run clutch_rig shift_controller``: drives the 2-3 upshift through the command topics.

It costs what its law costs. A timer at ``command_rate`` (Hz, steady clock) publishes the C1 and
B1 apply pressures for the latest sim time plus ``lookahead`` (to cover the command's transit)
from :class:`clutch_rig.rig.shift_law.ShiftLaw` -- the same profiles ``clutch-rig shift`` runs
offline -- and, with a turbine-torque oscillation, the turbine torque. It subscribes only to what
the law reads: ``/clock`` (the node runs on sim time, ``use_sim_time`` is always true, so each
command is stamped with the sim time at which it is issued); with ``ramp_trigger: slip`` the
``friction`` stream, raw, of which it decodes the C1 slip speed alone
(:func:`clutch_rig.rig.cdr.friction_slip`); with a turbine-torque oscillation the ``state`` stream
(the law reads the turbine's angle and speed). Following the sim's own time makes it work at any
real-time factor. One command thread does all of it (paced by a
:class:`~clutch_rig.rig.realtime.DeadlineClock`); the executor serves only parameters, QoS events
and the 1 Hz ``/diagnostics``. ``/clock`` is subscribed best effort and 1 deep, as rclpy's own
``use_sim_time`` time source does: the law reads the latest sim time only, and the sim's reliable
``/clock`` writer then keeps no acknowledgement state for this reader. The commands are written
straight into prebuilt CDR buffers (:class:`clutch_rig.rig.cdr_write.CommandEncoder`) and
published as bytes.

Parameters: ``friction``, ``damping`` (must match the sim's), ``ramp_trigger`` (time | slip),
``slip_threshold`` (rad/s), ``ramp_at`` (s, 0 = the model's 1.28 s), ``pressure_oscillation``
("AMP_PCT@HZ" or ""), ``pressure_burst`` ("KPA@HZ:T0:DURATION" or ""),
``turbine_oscillation`` (% or 0), ``lookahead`` (s), ``command_rate`` (Hz, default 1000). The
paper's section 3.3 cases ship as parameter files in ``share/clutch_rig/params/``. A bad or
unknown parameter, or a parameter file that does not address this node, ends the process with
one line and exit code 2.
"""

from __future__ import annotations

import math
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from clutch_msgs.msg import (
    ApplyPressureCommand,
    FrictionElementStates,
    PowertrainState,
    TurbineTorqueCommand,
)
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock

from ..errors import ConfigError
from ..powertrain.shift import ShiftOptions, parse_burst, parse_oscillation
from ..rig.cdr import CdrError, clock_time, friction_slip
from ..rig.cdr_write import CommandEncoder
from ..rig.health import ControllerSample, controller_health
from ..rig.realtime import DeadlineClock
from ..rig.shift_law import ShiftLaw
from .diagnostics import DIAGNOSTICS_PERIOD, Diagnostics
from .lifecycle import run_to_exit, spin_until_done
from .params import (
    DEFAULT_NAMESPACE,
    Param,
    at_least,
    check_files_address_node,
    check_parameter_files,
    held_stderr,
    on_live_change,
    one_of,
    positive,
    rcl_error_line,
    read_parameters,
)
from .qos import RELIABLE
from .qos_events import PolledEvents, QosEventLog, TakenElsewhere
from .transport import PUBLISHER_SEGMENT_BYTES, rig_transport

__all__ = ["CLOCK_QOS", "CONTROLLER_PARAMS", "ShiftControllerNode", "main"]

PROG = "shift_controller"
EXIT_CONFIG = 2
#: ``/clock`` as rclpy's TimeSource subscribes it: the latest sim time is all the law reads
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT)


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


#: the shift controller's parameters: the law is built from them at start (read-only), except the
#: command lead and rate, which take effect at the next command (live)
CONTROLLER_PARAMS = (
    Param("friction", "positive", "C1 curve (must match the sim's)",
          one_of("positive", "negative")),
    Param("damping", True, "dampers (must match the sim's)"),
    Param("ramp_trigger", "time", "time | slip", one_of("time", "slip")),
    Param("slip_threshold", 10.0, "C1 slip that triggers the slip ramp [rad/s]", positive,
          (0.0, 1e4)),
    Param("ramp_at", 0.0, "final C1 ramp time [s] (0: the model's 1.28 s)", at_least(0.0),
          (0.0, 1e6)),
    Param("pressure_oscillation", "", "AMP_PCT@HZ or ''",
          _spec(parse_oscillation, "AMP_PCT@HZ")),
    Param("pressure_burst", "", "KPA@HZ:T0:DURATION or ''",
          _spec(parse_burst, "KPA@HZ:T0:DURATION")),
    Param("turbine_oscillation", 0.0, "turbine torque oscillation [%] (0: none)", at_least(0.0),
          (0.0, 100.0)),
    Param("lookahead", 1e-3, "command lead over the latest /clock [s]", at_least(0.0),
          (0.0, 10.0), live=True),
    Param("command_rate", 1000.0, "command publication rate [Hz] (steady-clock timer)", positive,
          (0.0, 1e5), live=True),
)


class ShiftControllerNode(Node):
    """Subscriptions in a callback group no executor runs: the command thread takes them itself,
    raw, once per command period (the latest /clock, the C1 slip of each friction message, the last
    state). The executor serves only parameters and QoS events."""

    def __init__(self, argv: list[str] | None = None) -> None:
        super().__init__(PROG, namespace=DEFAULT_NAMESPACE,
                         automatically_declare_parameters_from_overrides=True)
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
        self._rate: float = v["command_rate"]
        q = self._qos_log = QosEventLog(self.get_logger())
        self._pub_p = self.create_publisher(ApplyPressureCommand, "cmd/apply_pressure", RELIABLE,
                                            event_callbacks=q.publisher("cmd/apply_pressure"))
        self._pub_t = self.create_publisher(TurbineTorqueCommand, "cmd/turbine_torque", RELIABLE,
                                            event_callbacks=q.publisher("cmd/turbine_torque"))
        # only what the law reads: /clock always; C1's slip for the slip trigger; the turbine's
        # angle and speed for the turbine oscillation
        # (in a callback group no executor runs: the command thread takes them itself)
        taken = TakenElsewhere()
        self._sub_clock = self.create_subscription(
            Clock, "/clock", _unused, CLOCK_QOS, raw=True, callback_group=taken,
            event_callbacks=q.subscription("/clock"))
        subs = [self._sub_clock]
        self._sub_friction = self._sub_state = None
        if trigger == "slip":
            self._sub_friction = self.create_subscription(
                FrictionElementStates, "friction", _unused, qos_profile_sensor_data, raw=True,
                callback_group=taken, event_callbacks=q.subscription("friction"))
            subs.append(self._sub_friction)
        if options.turbine_oscillation:
            self._sub_state = self.create_subscription(
                PowertrainState, "state", _unused, qos_profile_sensor_data, raw=True,
                callback_group=taken, event_callbacks=q.subscription("state"))
            subs.append(self._sub_state)
        # their QoS events polled, not waited on: a wait would wake on every message
        self._events = PolledEvents(self.context)
        for sub in subs:
            self._events.adopt(sub)
        self._stamp = TimeMsg()
        self._stamp_ns = 0  # the same, in ns: what the command encoders take
        self._angle: np.ndarray | None = None
        self._omega: np.ndarray | None = None
        self._enc_c1 = CommandEncoder("C1")
        self._enc_b1 = CommandEncoder("B1")
        self._enc_t = CommandEncoder(None)
        self._bad_input_logged = False
        self._triggered_logged = False
        self._stop = threading.Event()
        self._clocks = 0  # /clock messages taken
        self._commands = 0  # command messages published
        self._health = Diagnostics(self, "commands")  # /diagnostics at 1 Hz (steady clock)
        self._health_before: ControllerSample | None = None
        self.create_timer(DIAGNOSTICS_PERIOD, self._report_health,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"2-3 shift controller: ramp trigger {trigger}, commands at {self._rate:g} Hz, "
            f"options {options}")
        on_live_change(self, CONTROLLER_PARAMS, self._apply)
        self._thread = threading.Thread(target=self._loop, name="commands", daemon=True)
        self._thread.start()

    def _apply(self, changes: dict[str, Any]) -> str | None:
        """Live parameters (checked already): the command thread reads them every period."""
        self._lookahead = changes.get("lookahead", self._lookahead)
        self._rate = changes.get("command_rate", self._rate)
        self.get_logger().info("parameters set: " + ", ".join(
            f"{k} = {v!r}" for k, v in sorted(changes.items())))
        return None

    # -- the command thread ---------------------------------------------------------------------
    def _loop(self) -> None:
        rate = self._rate
        clock = DeadlineClock(1.0 / rate, skip_missed=True)  # no catch-up bursts
        try:
            while not self._stop.is_set() and self.context.ok():
                self._tick()
                if self._rate != rate:  # command_rate set: the next period at the new rate
                    rate = self._rate
                    clock = DeadlineClock(1.0 / rate, skip_missed=True)
                clock.wait()
        except Exception as exc:  # the context went down under the thread (shutdown)
            if self.context.ok() and not self._stop.is_set():
                self.get_logger().error(f"command thread failed: {type(exc).__name__}: {exc}")
                self.context.try_shutdown()

    def _tick(self) -> None:
        for raw in _take_all(self._sub_clock):
            sec, nanosec = clock_time(raw)
            self._stamp.sec, self._stamp.nanosec = sec, nanosec
            self._stamp_ns = sec * 1_000_000_000 + nanosec
            self._clocks += 1
        if self._sub_friction is not None:
            for raw in _take_all(self._sub_friction):
                self._observe(raw)
        if self._sub_state is not None:
            last = None
            for raw in _take_all(self._sub_state):
                last = raw
            if last is not None:  # the law reads the latest state only: decode that one
                msg = deserialize_message(last, PowertrainState)
                self._angle = np.asarray(msg.angle)
                self._omega = np.asarray(msg.angular_velocity)
        stamp, ns = self._stamp, self._stamp_ns  # sim time: the latest /clock
        t = stamp.sec + stamp.nanosec * 1e-9 + self._lookahead
        cmd = self._law.commands(t, self._angle, self._omega)
        # serialized bytes: rclpy's publish sends them as they are
        # counted one by one: a publish that raises (the context shut down) sent nothing
        self._pub_p.publish(self._enc_c1.encode(ns, cmd.c1_pressure))
        self._commands += 1
        self._pub_p.publish(self._enc_b1.encode(ns, cmd.b1_pressure))
        self._commands += 1
        if cmd.turbine_torque is not None:
            self._pub_t.publish(self._enc_t.encode(ns, cmd.turbine_torque))
            self._commands += 1

    def _observe(self, raw: bytes) -> None:
        try:
            t, slip = friction_slip(raw, b"C1")
        except CdrError as exc:
            if not self._bad_input_logged:
                self._bad_input_logged = True
                self.get_logger().error(f"friction message not understood: {exc}")
            return
        if slip is None:
            return
        self._law.observe_slip(t, slip)
        if self._law.triggered_at is not None and not self._triggered_logged:
            self._triggered_logged = True
            t_trig = self._law.triggered_at
            self.get_logger().info(f"C1 final ramp triggered by slip at {t_trig:.4f} s")

    def poll_events(self) -> None:
        self._events.poll()

    def _report_health(self) -> None:
        stamp = self._stamp
        now = ControllerSample(
            clocks=self._clocks, commands=self._commands,
            sim_time=stamp.sec + stamp.nanosec * 1e-9 if self._clocks else math.nan,
            qos_incompatible=self._qos_log.incompatible)
        report = controller_health(now, self._health_before)
        self._health_before = now
        self._health.publish(report, self.get_clock().now().to_msg())  # sim time

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        # the final count, once the command thread is done (the rig bench's accounting reads it)
        print(f"[{PROG}] published {self._commands} commands", file=sys.stderr, flush=True)


def _unused(_msg: object) -> None:  # the command thread takes these subscriptions itself
    raise AssertionError("an executor took a subscription of the command thread")


def _take_all(sub: Subscription[Any]) -> Iterator[bytes]:
    while True:
        with sub.handle:
            taken = sub.handle.take_message(sub.msg_type, True)
        if taken is None:
            return
        yield taken[0]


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
    # the middleware reads it until the process ends; commands every period: a publisher's segment
    _profile, cleanup = rig_transport(segment=PUBLISHER_SEGMENT_BYTES)
    try:
        with held_stderr():
            rclpy.init(args=argv)
    except _rclpy.RCLError as exc:
        cleanup()
        return _error(rcl_error_line(exc))
    return run_to_exit(lambda: _serve(argv), PROG, cleanup)


def _serve(argv: list[str]) -> int:
    """Make the node and serve it until the context ends (the executor: parameters and QoS
    events; the node's thread does the rest); the exit code."""
    try:
        node = ShiftControllerNode(argv)
    except ConfigError as exc:
        return _error(str(exc))
    spin_until_done(node, 0.2)
    return 0


def main(args: list[str] | None = None) -> None:
    sys.exit(run(args))


if __name__ == "__main__":
    main()
