"""``ros2 run clutch_rig sim``: the 13-DOF powertrain (or any network) in real time.

A thin adapter over :class:`clutch_rig.rig.runtime.RigRuntime`. Publishers, subscriptions,
services and parameters are wired in ``__init__``; callbacks delegate. The physics loop runs in its
own thread with absolute deadlines (one loop period = ``1 / publish_rate`` simulated seconds,
integrated as ``physics_dt`` steps, paced at ``real_time_factor``; 0 = as fast as possible).

Topics (names relative to the node namespace; defaults under ``/clutch_rig``):

* ``state`` (clutch_msgs/PowertrainState, sensor-data QoS) every loop period;
* ``joint_states`` (sensor_msgs/JointState, sensor-data QoS) at ``joint_states_rate`` (default
  100 Hz of sim time: every 10th loop period), right after that period's ``state`` and with its
  stamp: one joint per coordinate (``name`` = the coordinate names of
  ``state``), ``position`` = its ``angle`` [rad], ``velocity`` = its ``angular_velocity``
  [rad/s], ``effort`` empty (the model has no per-coordinate effort; shaft torques are in
  ``state``);
* ``friction`` (clutch_msgs/FrictionElementStates, sensor-data QoS) every loop period;
* ``events`` (clutch_msgs/StickSlipEvent, reliable, transient local) on every transition;
* ``diagnostics`` (clutch_msgs/RigDiagnostics, reliable, transient local) at
  ``diagnostics_rate``;
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, reliable) at 1 Hz (steady clock): OK, WARN
  or ERROR from :func:`clutch_rig.rig.health.sim_health`;
* ``/clock`` (rosgraph_msgs/Clock) with the simulation time, every loop period;
* subscribed: ``cmd/apply_pressure`` (clutch_msgs/ApplyPressureCommand, reliable) and
  ``cmd/turbine_torque`` (clutch_msgs/TurbineTorqueCommand, reliable).

``/clock``, ``state``, ``joint_states`` and ``friction`` are written only while some subscription
matches them (the publishers' matched events, checked again with every ``diagnostics``): their
writers are volatile, so a subscription never receives what was written before it matched, and
one that matches gets them from the period after the sim has seen it (docs/realtime.md).

One timebase: every header stamp the sim writes is the simulation time of the loop period it
belongs to, the same value ``/clock`` carries for that period (docs/realtime.md says why).

Commands are taken by the physics thread itself at the start of every loop period
(:meth:`clutch_rig.nodes.intake.CommandIntake.drain`: every waiting message of the two command
subscriptions taken raw, admitted within the period's budget, read, and each publisher's batch
validated, counted and queued at once; a topic taken from only when a command has arrived on
it, rcl telling a compiled callback, see :mod:`.arrival`), and
applied before the period's first physics step. No other thread of the sim runs Python per
command: a command intake thread did, and the physics thread waited for the GIL behind it after
every compiled step and every publish (docs/realtime.md, GIL). Each command topic takes commands
from one publisher at a time (:mod:`clutch_rig.rig.control`).

With ``real_time_factor`` > 0 the node holds a PM QoS wake-up latency request
(``cpu_dma_latency`` us, default 0; -1: none) while it runs, see
:class:`clutch_rig.rig.realtime.WakeupLatency`; where it is not permitted the node says so and
runs without it. Its physics thread then runs under SCHED_FIFO at ``thread_priority`` (default 10;
0: the normal scheduler; where not permitted it warns, naming the parameter, and runs without;
the ``scheduler`` key of its /diagnostics report says which it got): on a machine shared
with the controller, the recorder and other work the normal scheduler left it runnable but not
running for up to ~1.5 ms of a period's work (docs/realtime.md, real-time priority).

Services: ``~/reset``, ``~/start_shift`` and ``~/release_control`` (std_srvs/Trigger). Before the
shift starts (with ``auto_start`` false, or after a reset) the model holds its initial steady
2nd-gear state and the state is still published, with ``sim_time`` frozen at 0.

Exit codes: 0 finished (``exit_on_finish``) or stopped by a signal; 1 the physics thread failed;
2 bad configuration (one line on stderr); 3 the model diverged; 4 another sim publishes on this
sim's topics.
"""

from __future__ import annotations

import gc
import math
import os
import sys
import threading
import time
from collections.abc import Callable
from contextlib import suppress
from dataclasses import replace
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from clutch_msgs.msg import (
    ApplyPressureCommand,
    FrictionElementState,
    FrictionElementStates,
    PowertrainState,
    RigDiagnostics,
    StickSlipEvent,
    TurbineTorqueCommand,
)
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.subscription import MessageInfo
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ..engine import Simulator, SolverOptions
from ..errors import ClutchRigError, ConfigError
from ..result import TransitionEvent
from ..rig.cdr_write import (
    ClockEncoder,
    RigDiagnosticsEncoder,
    stamp_ns,
)
from ..rig.commands import (
    CommandGate,
    CommandLimits,
    PressureCommand,
    Rejection,
    TorqueCommand,
    Verdict,
    decode_pressure,
    decode_torque,
    shorten,
)
from ..rig.control import Claim, ControlArbiter, Source
from ..rig.frame import FrameWriter
from ..rig.health import SimSample, sim_health
from ..rig.ingress import IngressBudget
from ..rig.model import build_rig_model
from ..rig.realtime import DeadlineClock, StepStats, WakeupLatency, sched_fifo
from ..rig.runtime import RigRuntime, RuntimeOptions, TimeoutBehaviour
from ..state import ClutchState, EventKind
from .diagnostics import DIAGNOSTICS_PERIOD, Diagnostics
from .intake import CommandIntake, bound_sample_memory
from .lifecycle import run_to_exit, spin_until_done
from .params import (
    DEFAULT_NAMESPACE,
    Param,
    at_least,
    check_files_address_node,
    check_parameter_files,
    finite,
    held_stderr,
    namespace_from_args,
    on_live_change,
    one_of,
    positive,
    rcl_error_line,
    read_parameters,
)
from .qos import COMMANDS, LATCHED, RELIABLE
from .qos_events import PolledEvents, QosEventLog, TakenElsewhere
from .transport import PUBLISHER_SEGMENT_BYTES

__all__ = ["SIM_PARAMS", "SimConflictError", "SimNode", "main"]

PROG = NODE = "sim"
EXIT_FAILED, EXIT_CONFIG, EXIT_DIVERGED, EXIT_CONFLICT = 1, 2, 3, 4
#: the command topics, relative to the node's namespace (their readers' memory is bounded)
COMMAND_TOPICS = ("cmd/apply_pressure", "cmd/turbine_torque")

_STATE_CODE = {
    ClutchState.STUCK: FrictionElementState.STUCK,
    ClutchState.SLIPPING: FrictionElementState.SLIPPING,
    ClutchState.OPEN: FrictionElementState.OPEN,
}
_EVENT_CODE = {
    EventKind.LOCK: StickSlipEvent.LOCK,
    EventKind.BREAK_AWAY: StickSlipEvent.BREAK_AWAY,
    EventKind.OPEN: StickSlipEvent.OPEN,
    EventKind.CLOSE: StickSlipEvent.CLOSE,
    EventKind.REVERSAL: StickSlipEvent.REVERSAL,
}


def _model_check(v: str) -> str | None:
    if v in ("at13", "fourdof") or Path(v).is_file():
        return None
    return "must be at13, fourdof or the path of a network YAML file"


#: the sim's parameters (params/sim.yaml documents each). Read-only: what the model, the loop or
#: the middleware is built from at start. Live (``ros2 param set``, :meth:`SimNode._apply`): the
#: command limits and timeout, the run's end, the diagnostics rate, the loop's spin margin and
#: the GIL switch interval.
SIM_PARAMS = (
    Param("model", "at13", "at13 | fourdof | path of a network YAML", _model_check),
    Param("friction", "positive", "C1 curve of Fig 9: positive | negative",
          one_of("positive", "negative")),
    Param("damping", True, "false: every damper removed"),
    Param("physics_dt", 1e-4, "physics step [s]", positive, (1e-7, 1e-2)),
    Param("publish_rate", 1000.0, "state publication = loop rate [Hz]", positive, (0.1, 1e5)),
    Param("real_time_factor", 1.0, "pacing; 0 = as fast as possible", at_least(0.0),
          (0.0, 1000.0)),
    Param("event_tol", 1e-6, "event location tolerance [s]", positive, (1e-12, 1e-2)),
    Param("command_timeout", 0.5, "wall s without an accepted command before the fallback "
          "(0: never)", at_least(0.0), (0.0, 3600.0), live=True),
    Param("timeout_behaviour", "profile", "after a command timeout: profile | release | hold",
          one_of(*(b.value for b in TimeoutBehaviour)), live=True),
    Param("max_pressure", 2.0e6, "apply pressure limit [Pa]; commands above are rejected",
          positive, (0.0, 1e9), live=True),
    Param("min_turbine_torque", -1000.0, "turbine torque lower limit [N m]", finite,
          (-1e6, 1e6), live=True),
    Param("max_turbine_torque", 1000.0, "turbine torque upper limit [N m]", finite,
          (-1e6, 1e6), live=True),
    Param("auto_start", True, "false: wait for ~/start_shift (also after each ~/reset)",
          live=True),
    Param("duration", 0.0, "sim seconds, then stop advancing (0: forever)", at_least(0.0),
          (0.0, 1e9), live=True),
    Param("exit_on_finish", False, "exit once duration is reached", live=True),
    Param("diagnostics_rate", 10.0, "RigDiagnostics publication [Hz of sim time] (at most "
          "the loop rate)", positive, (1e-3, 1e5), live=True),
    Param("joint_states_rate", 100.0, "JointState publication [Hz of sim time]; the loop rate "
          "divided by a whole number (state carries the same numbers every period)", positive,
          (1e-3, 1e5), live=True),
    Param("spin_margin", 0.0, "spin this long before each deadline [s]", at_least(0.0),
          (0.0, 1.0), live=True),
    Param("cpu_dma_latency", 0, "PM QoS wake-up latency request [us] (-1: none)",
          lambda v: None if v >= -1 else "must be >= -1", (-1, 10**7)),
    Param("thread_priority", 10, "SCHED_FIFO priority of the physics thread while paced "
          "(1-99; 0: the normal scheduler)", lambda v: None if 0 <= v <= 99 else
          "must be within 0-99", (0, 99)),
    Param("command_budget", 50, "commands admitted per loop period from the publishers in "
          "control, and as many from all others; the rest dropped and counted",
          lambda v: None if v >= 1 else "must be >= 1", (1, 10**7)),
    Param("switch_interval", 1e-4, "the interpreter's GIL switch interval [s] (how long the "
          "physics thread can wait for another thread's Python work)", positive, (1e-6, 1.0),
          live=True),
    Param("peer_check_time", 2.0, "wall s from start-up to look for another sim before "
          "publishing (0: one look)", at_least(0.0), (0.0, 3600.0)),
    Param("period_trace", "", "write every loop period's start [s, monotonic], work [s] and "
          "miss to this .npz when the sim stops (the last 2^20 periods; empty: none)",
          lambda v: _writable_file(v)),
)

#: the periods a ``period_trace`` keeps (the last ones; ~17 min at 1 kHz, 17 MB)
TRACE_PERIODS = 1 << 20
#: the main thread's executor waits up to this long between polls of the command topics' QoS
#: events (services, timers and matched events wake it at once, and so does the exit request):
#: each slice rebuilds rclpy's wait sets, ~1.4 % of a core at 0.1 s (docs/realtime.md)
SPIN_SLICE_S = 0.5


def _writable_file(path: str) -> str | None:
    """None for "" or a path whose directory exists and is writable, else why not."""
    if not path:
        return None
    parent = Path(path).expanduser().parent
    if not parent.is_dir():
        return f"must be a file in an existing directory, got {path!r} ({parent} is not one)"
    if not os.access(parent, os.W_OK):
        return f"must be a file in a writable directory, got {path!r} ({parent} is not)"
    return None


class SimConflictError(ClutchRigError):
    """Another sim (another publisher) is on this sim's topics."""


def _gid_text(gid: Source) -> str:
    return "?" if gid is None else gid.hex(".", 1)


def _joint_states_every(publish_rate: float, rate: float) -> tuple[int, str | None]:
    """(every how many loop periods joint states go out, None) or (1, why the rate is refused):
    the loop rate must be a whole multiple of ``joint_states_rate``."""
    every = publish_rate / rate
    if round(every) < 1 or abs(every - round(every)) > 1e-6:
        return 1, (f"parameter joint_states_rate must be publish_rate ({publish_rate:g} Hz) "
                   f"divided by a whole number, got {rate:g} Hz")
    return round(every), None


def _time_msg(t: float) -> TimeMsg:
    sec, nsec = divmod(round(t * 1e9), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nsec)


class SimNode(Node):
    def __init__(self, argv: list[str] | None = None) -> None:
        super().__init__(NODE, namespace=DEFAULT_NAMESPACE,
                         automatically_declare_parameters_from_overrides=True)
        created = time.monotonic()  # discovery runs from here on, while the model is built
        check_files_address_node(sys.argv if argv is None else argv,
                                 self.get_fully_qualified_name())
        v = read_parameters(self, SIM_PARAMS)
        if v["min_turbine_torque"] >= v["max_turbine_torque"]:
            raise ConfigError("parameter min_turbine_torque must be below max_turbine_torque, "
                              f"got {v['min_turbine_torque']} >= {v['max_turbine_torque']}")
        if (why := _joint_states_every(v["publish_rate"], v["joint_states_rate"])[1]) is not None:
            raise ConfigError(why)
        steps = 1.0 / (v["publish_rate"] * v["physics_dt"])
        if round(steps) < 1 or abs(steps - round(steps)) > 1e-6:
            raise ConfigError(
                f"parameters publish_rate {v['publish_rate']:g} Hz and physics_dt "
                f"{v['physics_dt']:g} s: a loop period (1/publish_rate) must be a whole number of "
                f"physics steps, got {steps:.4g}")
        self._model_name: str = v["model"]
        self._friction: str = v["friction"]
        self._damping: bool = v["damping"]
        physics_dt: float = v["physics_dt"]
        publish_rate: float = v["publish_rate"]
        self._rtf: float = v["real_time_factor"]
        limits = CommandLimits(max_pressure=v["max_pressure"],
                               min_turbine_torque=v["min_turbine_torque"],
                               max_turbine_torque=v["max_turbine_torque"])
        self._auto_start: bool = v["auto_start"]
        self._duration: float = v["duration"]
        self._exit_on_finish: bool = v["exit_on_finish"]
        dma_latency: int = v["cpu_dma_latency"]
        self._priority: int = v["thread_priority"]
        #: the physics thread's scheduler, for /diagnostics (set by the thread when it asks)
        self._scheduler = ("normal (real_time_factor 0)" if self._rtf <= 0.0 else
                           "normal (thread_priority 0)" if self._priority == 0 else
                           "normal (SCHED_FIFO not asked for yet)")
        # a thread that wants the GIL waits up to this long for the one holding it: the physics
        # thread takes the GIL back after every compiled step (docs/realtime.md, GIL)
        sys.setswitchinterval(v["switch_interval"])

        model = build_rig_model(self._model_name, self._friction, self._damping, physics_dt)
        self._phase = model.phase
        self._period = 1.0 / publish_rate
        sim = Simulator(model.network, SolverOptions(dt=physics_dt, event_tol=v["event_tol"],
                                                     record=False))
        self._gate = CommandGate(frozenset(model.element_inputs), limits)
        self._topics = {"pressure": self.resolve_topic_name("cmd/apply_pressure"),
                        "torque": self.resolve_topic_name("cmd/turbine_torque")}
        self._arbiter = ControlArbiter(self._owner_present, self._on_control_change)
        self._controllers: dict[str, tuple[Source, str | None]] = {}  # channel -> (gid, name)
        self._runtime = RigRuntime(
            sim, model.element_inputs, model.torque_input, self._gate,
            RuntimeOptions(period=self._period, physics_dt=physics_dt,
                           command_timeout=v["command_timeout"],
                           timeout_behaviour=TimeoutBehaviour(v["timeout_behaviour"]),
                           # commands are taken on the physics thread between periods (below):
                           # one engine call per period
                           commands_between_steps=False),
            on_timeout=self._timeout_warning, arbiter=self._arbiter,
        )
        self._deadline = DeadlineClock(self._period, self._rtf, spin_margin=v["spin_margin"])
        self._has_torque_cmd = model.torque_input is not None
        self._publish_rate = publish_rate
        self._diag_every = max(1, round(publish_rate / v["diagnostics_rate"]))
        self._joints_every = _joint_states_every(publish_rate, v["joint_states_rate"])[0]
        self._trace_path: str = str(Path(v["period_trace"]).expanduser()) if v[
            "period_trace"] else ""
        self._stats = StepStats(trace=TRACE_PERIODS if self._trace_path else 0)
        self._running = self._auto_start
        self._finished = False
        self._status = "running" if self._running else "waiting for start_shift"
        self._exit_code = 0
        self._stop = threading.Event()
        self.exit_requested = threading.Event()  #: set when the node has finished: exit
        # wakes the executor when exit_requested is set (it waits SPIN_SLICE_S otherwise)
        self._exit_wake = self.create_guard_condition(lambda: None)
        self._last_warning: dict[str, float] = {}
        self._state_lock = threading.Lock()
        self._last_t = 0.0

        # nothing of this sim is on the rig's topics yet: is another sim already there?
        self._state_topic = self.resolve_topic_name("state")
        self._refuse_if_another_sim(created + v["peer_check_time"])

        self._qos_log = QosEventLog(self.get_logger())
        q = self._qos_log
        # the subscriptions each 1 kHz topic reaches (/clock, state, joint_states, friction), kept
        # by the publishers' matched events and looked at again with every RigDiagnostics: a
        # topic nobody subscribes is not encoded nor written (docs/realtime.md)
        self._readers = [0, 0, 0, 0]
        self._pub_state = self.create_publisher(
            PowertrainState, "state", qos_profile_sensor_data,
            event_callbacks=q.publisher("state", self._matched(1)))
        self._pub_joints = self.create_publisher(
            JointState, "joint_states", qos_profile_sensor_data,
            event_callbacks=q.publisher("joint_states", self._matched(2)))
        self._pub_friction = self.create_publisher(
            FrictionElementStates, "friction", qos_profile_sensor_data,
            event_callbacks=q.publisher("friction", self._matched(3)))
        self._pub_events = self.create_publisher(StickSlipEvent, "events", LATCHED,
                                                 event_callbacks=q.publisher("events"))
        self._pub_diag = self.create_publisher(RigDiagnostics, "diagnostics", LATCHED,
                                               event_callbacks=q.publisher("diagnostics"))
        # reliable and 1 s deep: a reader the machine stalls gets every period's /clock resent
        self._pub_clock = self.create_publisher(Clock, "/clock", RELIABLE,
                                                event_callbacks=q.publisher("/clock",
                                                                            self._matched(0)))
        self._health = Diagnostics(self, "physics loop")  # /diagnostics, at 1 Hz
        self._health_before: SimSample | None = None
        self._health_lock = threading.Lock()
        # The command subscriptions are the sim node's own (introspection lists them here), in a
        # callback group no executor runs: the physics thread takes them at the start of every
        # period (a rclpy executor manages about 1 kHz of callbacks here, too slow for a 10 kHz
        # command flood; a direct take costs ~2 us, and no second thread runs Python per
        # command). Their QoS events are polled by the main thread: an executor waiting on them
        # would be woken by every command (docs/realtime.md)
        taken = TakenElsewhere()
        self._command_subs = [
            self.create_subscription(
                ApplyPressureCommand, "cmd/apply_pressure", self._on_pressure, COMMANDS,
                callback_group=taken, event_callbacks=q.subscription("cmd/apply_pressure")),
            self.create_subscription(
                TurbineTorqueCommand, "cmd/turbine_torque", self._on_torque, COMMANDS,
                callback_group=taken, event_callbacks=q.subscription("cmd/turbine_torque")),
        ]
        self._events = PolledEvents(self.context)
        for sub in self._command_subs:
            self._events.adopt(sub)
        self._periods = 0  # loop periods so far: the ingress budget's clock
        self._budget = IngressBudget(v["command_budget"], lambda: self._periods,
                                     topics=len(self._command_subs))
        self._intake = CommandIntake(self.context, self._command_subs, owner=self._owner,
                                     budget=self._budget,
                                     decoders=(decode_pressure, decode_torque),
                                     lost=self._budget.lost, refuse=self._refuse_foreign,
                                     batches=(self._on_pressures, self._on_torques),
                                     skip_unmatched=True, arrivals=True)
        if self._intake.take_error is not None:
            self.get_logger().warning(
                f"commands taken through rclpy's take_message ({self._intake.take_error})")
        if self._intake.arrival_error is not None:
            self.get_logger().warning(
                "command topics taken from every period, not only when a command arrived "
                f"({self._intake.arrival_error})")
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(Trigger, "~/start_shift", self._on_start)
        self.create_service(Trigger, "~/release_control", self._on_release)
        self.create_timer(0.5, self._watch_for_another_sim)
        self.create_timer(DIAGNOSTICS_PERIOD, self._report_health,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))

        # The 1 kHz messages are published as serialized CDR bytes laid out once
        # (rig/cdr_write.py): building rclpy messages and having them serialized cost ~36 us a
        # period. State, joint states and friction states are written straight from the kernel
        # state by one compiled pass into those layouts (rig/frame.py: the encoders' bytes,
        # without a snapshot object; ~20 us less per period warm than the encoders fed from
        # Simulator.state). Joint states: one joint per coordinate; effort left empty (allowed
        # by JointState: the net torque on a coordinate is not a quantity of the model's state;
        # shaft torques are in PowertrainState)
        self._enc_clock = ClockEncoder()
        self._frame = FrameWriter.of(
            sim, _STATE_CODE, [e.area for e in model.network.frictions],
            lambda: self._phase(self._runtime.sim.state))  # the phase: at a change of modes
        self._enc_diag = RigDiagnosticsEncoder()
        # the four 1 kHz publishers' rcl handles: _publish sends the messages' bytes through them
        self._raw_pubs = (self._pub_clock.handle, self._pub_state.handle,
                          self._pub_joints.handle, self._pub_friction.handle)
        self._count_readers()
        self.get_logger().info(
            f"model {self._model_name} ({self._friction} C1 curve, damping "
            f"{'on' if self._damping else 'off'}), physics dt {physics_dt:g} s, publishing at "
            f"{publish_rate:g} Hz, real-time factor {self._rtf:g}, command topics taken from "
            f"{'when a command arrived' if self._intake.takes_on_arrival else 'every period'}")
        self._wakeup: WakeupLatency | None = None
        if self._rtf > 0.0 and dma_latency >= 0:
            try:
                self._wakeup = WakeupLatency.request(dma_latency)
                self.get_logger().info(
                    f"holding a {dma_latency} us CPU wake-up latency request (PM QoS)")
            except OSError as exc:
                self.get_logger().info(
                    f"no CPU wake-up latency request ({WakeupLatency.DEVICE}: {exc.strerror}); "
                    "deadlines depend on the kernel's idle states")
        # everything built so far (modules, model, matrices: ~10^5 objects) lives as long as the
        # node: keep it out of the cyclic collector, whose full passes over it would stall the
        # physics loop for milliseconds
        on_live_change(self, SIM_PARAMS, self._apply)
        gc.freeze()
        self._thread = threading.Thread(target=self._loop, name="physics", daemon=True)
        self._thread.start()

    # -- live parameters ------------------------------------------------------------------------
    def _apply(self, changes: dict[str, Any]) -> str | None:
        """A ``ros2 param set`` of live parameters (already checked one by one): refuse with the
        reason, or make them take effect (the loop reads each of them every period)."""
        limits = self._gate.limits
        lo = changes.get("min_turbine_torque", limits.min_turbine_torque)
        hi = changes.get("max_turbine_torque", limits.max_turbine_torque)
        if lo >= hi:
            return ("parameter min_turbine_torque must be below max_turbine_torque, got "
                    f"{lo:g} >= {hi:g}")
        joints_every, why = _joint_states_every(
            self._publish_rate, changes.get("joint_states_rate",
                                            self._publish_rate / self._joints_every))
        if why is not None:
            return why
        self._gate.limits = CommandLimits(
            max_pressure=changes.get("max_pressure", limits.max_pressure),
            min_turbine_torque=lo, max_turbine_torque=hi)
        options = self._runtime.options
        self._runtime.options = replace(
            options, command_timeout=changes.get("command_timeout", options.command_timeout),
            timeout_behaviour=TimeoutBehaviour(changes.get("timeout_behaviour",
                                                           options.timeout_behaviour.value)))
        self._auto_start = changes.get("auto_start", self._auto_start)
        self._duration = changes.get("duration", self._duration)
        self._exit_on_finish = changes.get("exit_on_finish", self._exit_on_finish)
        self._joints_every = joints_every
        if "diagnostics_rate" in changes:
            self._diag_every = max(1, round(self._publish_rate / changes["diagnostics_rate"]))
        self._deadline.spin_margin = changes.get("spin_margin", self._deadline.spin_margin)
        if "switch_interval" in changes:
            sys.setswitchinterval(changes["switch_interval"])
        self.get_logger().info("parameters set: " + ", ".join(
            f"{k} = {v!r}" for k, v in sorted(changes.items())))
        return None

    # -- another sim ----------------------------------------------------------------------------
    def _other_state_publishers(self, own: int) -> list[str]:
        infos = self.get_publishers_info_by_topic(self._state_topic)
        if len(infos) <= own:
            return []
        return [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos]

    def _refuse_if_another_sim(self, end: float) -> None:
        """Before this sim has any endpoint on the rig's topics: look (until ``end`` on the
        monotonic clock, giving discovery time) for a publisher of the state topic; if there is
        one, refuse to start."""
        while True:
            others = self._other_state_publishers(own=0)
            if others:
                raise SimConflictError(
                    f"another publisher is on {self._state_topic} (node {', '.join(others)}): "
                    "refusing to start a second sim on this domain")
            if time.monotonic() >= end:
                return
            time.sleep(0.05)

    def _watch_for_another_sim(self) -> None:
        """Timer: a second state publisher appeared (discovery was slower than the start-up
        look): the state topic now interleaves two sources, so this sim stops and says so."""
        if self._status.startswith(("error", "diverged")) or not self.context.ok():
            return
        try:
            publishers = self._other_state_publishers(own=1)
        except _rclpy.RCLError:  # the context went down meanwhile (shutdown)
            if self.context.ok():
                raise
            return
        if publishers:
            self._fail(f"another publisher appeared on {self._state_topic} (nodes "
                       f"{', '.join(publishers)}): two sims on one domain; stopping this one",
                       EXIT_CONFLICT)

    # -- control ownership ----------------------------------------------------------------------
    def _owner_present(self, channel: str, gid: Source) -> bool:
        infos = self.get_publishers_info_by_topic(self._topics[channel])
        if gid is None:
            return bool(infos)
        return any(bytes(i.endpoint_gid) == gid for i in infos)

    def _node_of(self, channel: str, gid: Source) -> str | None:
        """The node of a publisher, once discovery knows it (the endpoint is often known first)."""
        for i in self.get_publishers_info_by_topic(self._topics[channel]):
            if gid is not None and bytes(i.endpoint_gid) == gid and "_UNKNOWN_" not in (
                    i.node_name + i.node_namespace):
                return f"{i.node_namespace.rstrip('/')}/{i.node_name}"
        return None

    def _controller(self, channel: str) -> str:
        """'node GID' of the publisher in control of ``channel`` ('' = none)."""
        held = self._controllers.get(channel)
        if held is None:
            return ""
        gid, name = held
        if name is None:
            name = self._node_of(channel, gid)
            if name is not None:
                self._controllers[channel] = (gid, name)
        return f"{name or '?'} {_gid_text(gid)}"

    def _on_control_change(self, claim: Claim) -> None:
        topic = self._topics[claim.channel]
        if claim.owner is None:
            self._controllers.pop(claim.channel, None)
            self.get_logger().info(f"{topic}: control released")
            return
        self._controllers[claim.channel] = (claim.owner, None)
        self.get_logger().info(
            f"{topic}: control {claim.why} by publisher {self._controller(claim.channel)}")

    def _owner(self, index: int) -> Source:
        """Intake: the publisher in control of command topic ``index`` (its budget's kinds)."""
        return self._arbiter.owner("pressure" if index == 0 else "torque")

    def _refuse_foreign(self, index: int, raw: bytes, gid: Source, n: int) -> bool:
        """Intake: ``n`` commands of command topic ``index`` from publishers other than the one in
        control (``raw``, ``gid``: the first of them): refused at once, unread, when the owner
        still holds the topic (what each would be told one by one: not in control); False
        (deliver them one by one) when ``gid`` takes control over from an owner that is gone, or
        the model has no such command. The warning (throttled) names the first one's element."""
        if index == 0:
            channel = "pressure"
        elif self._has_torque_cmd:
            channel = "torque"
        else:
            return False
        if self._arbiter.admit(channel, gid):
            return False
        verdict = self._gate.reject(Rejection.NOT_IN_CONTROL, count=n)
        if channel == "torque":
            self._warn_rejected(channel, verdict, lambda: "turbine-torque command")
            return True

        def what() -> str:
            cmd = decode_pressure(raw)
            return ("apply-pressure command" if cmd is None
                    else f"apply-pressure command for {shorten(cmd.element)}")

        self._warn_rejected(channel, verdict, what)
        return True

    def _matched(self, index: int) -> Callable[[int], None]:
        """A publisher's matched event: the subscriptions it reaches now."""

        def matched(count: int) -> None:
            self._readers[index] = count

        return matched

    def _count_readers(self) -> None:
        """The subscriptions of the four 1 kHz topics, asked of the middleware (besides the
        matched events: what a missed or late event would leave wrong lasts one diagnostics
        period at most)."""
        for i, handle in enumerate(self._raw_pubs):
            with handle:
                self._readers[i] = handle.get_subscription_count()

    def poll_events(self) -> None:
        self._events.poll()

    @staticmethod
    def _source(info: MessageInfo) -> Source:
        gid = info.get("publisher_gid")
        return bytes(gid["data"]) if gid else None

    # -- callbacks: delegate --------------------------------------------------------------------
    def _on_pressure(self, msg: PressureCommand | ApplyPressureCommand,
                    info: MessageInfo) -> None:
        verdict = self._runtime.submit_pressure(msg.element, msg.pressure, self._source(info))
        if not verdict.accepted:
            self._warn_rejected("pressure", verdict, lambda: (
                "apply-pressure command" if verdict.reason is Rejection.UNKNOWN_ELEMENT
                else f"apply-pressure command for {shorten(msg.element)}"))

    def _on_torque(self, msg: TorqueCommand | TurbineTorqueCommand, info: MessageInfo) -> None:
        if not self._has_torque_cmd:
            self._throttled_warning("no torque input",
                                    lambda: "this model takes no turbine-torque command", 5.0)
            return
        verdict = self._runtime.submit_turbine_torque(msg.torque, self._source(info))
        if not verdict.accepted:
            self._warn_rejected("torque", verdict, lambda: "turbine-torque command")

    def _on_pressures(self, msgs: list[PressureCommand | ApplyPressureCommand],
                      gid: Source) -> None:
        """Intake: a batch of one publisher's apply-pressure commands, validated, counted and
        queued at once (:meth:`RigRuntime.submit_pressures`); the warning as for one command."""
        cmds = [m if type(m) is PressureCommand else PressureCommand(m.element, m.pressure)
                for m in msgs]
        verdict = self._runtime.submit_pressures(cmds, gid)
        first = verdict.first_rejection
        if first is not None:
            element = cmds[verdict.first_index].element
            self._warn_rejected("pressure", first, lambda: (
                "apply-pressure command" if first.reason is Rejection.UNKNOWN_ELEMENT
                else f"apply-pressure command for {shorten(element)}"))

    def _on_torques(self, msgs: list[TorqueCommand | TurbineTorqueCommand], gid: Source) -> None:
        """Intake: a batch of one publisher's turbine-torque commands, as :meth:`_on_pressures`."""
        if not self._has_torque_cmd:
            self._throttled_warning("no torque input",
                                    lambda: "this model takes no turbine-torque command", 5.0)
            return
        verdict = self._runtime.submit_turbine_torques([m.torque for m in msgs], gid)
        if verdict.first_rejection is not None:
            self._warn_rejected("torque", verdict.first_rejection,
                                lambda: "turbine-torque command")

    def _warn_rejected(self, key: str, verdict: Verdict, what: Callable[[], str]) -> None:
        reason = verdict.reason
        assert reason is not None
        if reason is Rejection.NOT_IN_CONTROL:
            channel = "pressure" if key == "pressure" else "torque"
            self._throttled_warning(f"control {key}", lambda: (
                f"rejected {what()} from another publisher: {self._topics[channel]} is "
                f"controlled by {self._controller(channel)}; "
                f"{self._gate.reasons[reason]} such so far"), 1.0)
            return
        self._throttled_warning(key, lambda: (
            f"rejected {what()}: {reason.value} ({verdict.detail}); "
            f"{self._gate.rejected} rejected so far"), 1.0)

    def _throttled_warning(self, key: str, text: Callable[[], str], period: float) -> None:
        """At most one warning per ``key`` and ``period`` (s). Checked here, before the logger:
        rclpy's own throttle looks the caller up (inspect, ~0.1 ms) on every call, which a
        10 kHz flood of bad commands cannot afford."""
        now = time.monotonic()
        if now - self._last_warning.get(key, -math.inf) >= period:
            self._last_warning[key] = now
            self.get_logger().warning(text())

    def _on_reset(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._state_lock:
            if not self._loop_alive():
                resp.success, resp.message = False, self._status
                return resp
            self._runtime.reset()
            self._running = self._auto_start
            self._finished = False
            self._status = "running" if self._running else "waiting for start_shift"
        resp.success, resp.message = True, "reset to the initial state"
        return resp

    def _on_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._state_lock:
            if not self._loop_alive():
                resp.success, resp.message = False, f"the physics loop is not running: " \
                                                    f"{self._status}"
                return resp
            self._running = True
            self._status = "running"
        resp.success, resp.message = True, "shift started"
        return resp

    def _on_release(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        released = self._arbiter.release()
        resp.success = True
        resp.message = (f"released {', '.join(self._topics[c.channel] for c in released)}"
                        if released else "no publisher held control")
        return resp

    def _loop_alive(self) -> bool:
        return (self._thread.is_alive() and not self._stop.is_set()
                and not self._status.startswith(("error", "diverged")))

    def _timeout_warning(self, text: str) -> None:
        self.get_logger().warning(text)

    # -- the real-time loop ---------------------------------------------------------------------
    def _loop(self) -> None:
        if self._rtf > 0.0 and self._priority > 0:
            self._take_fifo()
        try:
            self._run_loop()
        except ClutchRigError as exc:  # SolverDivergence and engine errors
            if self.context.ok():
                self._fail(f"{type(exc).__name__}: {exc}", EXIT_DIVERGED, "diverged")
        except Exception as exc:  # any fault ends the process, in one line
            if self.context.ok():  # (publishing after shutdown started: leave quietly)
                self._fail(f"physics thread failed: {type(exc).__name__}: "
                           f"{shorten(str(exc), 300)}", EXIT_FAILED)

    def _take_fifo(self) -> None:
        """SCHED_FIFO at ``thread_priority`` for this thread only (Linux: pid 0 is the calling
        thread); refused: a warning naming the parameter, and /diagnostics says so."""
        reason = sched_fifo(self._priority)
        if reason is not None:
            self._scheduler = f"normal (SCHED_FIFO refused: {reason})"
            self.get_logger().warning(
                f"physics thread on the normal scheduler: SCHED_FIFO at thread_priority "
                f"{self._priority} refused ({reason}); run the sim with CAP_SYS_NICE or an "
                f"RLIMIT_RTPRIO of at least {self._priority}, or set thread_priority:=0 to "
                f"run on the normal scheduler without this warning")
            return
        self._scheduler = f"SCHED_FIFO {self._priority}"
        self.get_logger().info(f"physics thread at SCHED_FIFO priority {self._priority}")

    def _run_loop(self) -> None:
        """One loop period per iteration: drain, step, publish, then the period's bookkeeping
        (its work and whether it overran recorded, the diagnostics when due) *before* the sleep
        to the deadline, in the period's slack: after the wake-up the next period's drain starts
        at once (the diagnostics, ~0.1-0.3 ms every ``diagnostics_rate``, used to delay it).
        Whether the context is still up is asked with the diagnostics, not every period (rclpy's
        ``Context.ok`` takes two locks, ~3-5 us after a sleep): a publish after a shutdown raises,
        and :meth:`_loop` leaves quietly then."""
        clock = self._deadline
        clock.restart()
        k = 0
        drain, advance, publish = self._intake.drain, self._runtime.advance_period, self._publish
        write = self._frame.write  # the state's messages; refuses a non-finite state
        record, perf, stopped = self._stats.record, time.perf_counter, self._stop.is_set
        lock = self._state_lock
        while not stopped():
            t0 = perf()
            drain()  # the commands that arrived since the last period: queued for its first step
            just_finished = False
            with lock:
                if self._running and not self._finished:
                    events = advance()
                    t, ns = write()
                    if self._duration > 0 and t >= self._duration - 1e-9:
                        self._finished = True
                        self._status = "finished"
                        just_finished = True
                    idle = False
                else:
                    (t, ns), events, idle = write(), [], True
            self._last_t = t
            publish(t, ns, events)
            if not idle:
                record(perf() - t0, clock.overdue(), t0)  # perf_counter: CLOCK_MONOTONIC
            k += 1
            self._periods = k
            last = self._finished and self._exit_on_finish
            if k % self._diag_every == 0 or last:
                if not self.context.ok():
                    return
                self._publish_diagnostics(t)
            if just_finished:  # the counters of the final diagnostics, in the log too
                p50, p99 = self._stats.percentiles()
                self.get_logger().info(
                    f"finished at sim time {t:.4f} s: {self._stats.misses} of "
                    f"{self._stats.steps} loop periods late, loop work p50 {1e3 * p50:.3f} ms, "
                    f"p99 {1e3 * p99:.3f} ms")
            if last:
                self._request_exit(0)
                return
            if idle:  # waiting or finished: publish at the nominal rate, nothing to keep up
                time.sleep(self._period)
                clock.restart()
            else:
                clock.wait()

    def _request_exit(self, code: int) -> None:
        self._exit_code = code
        self._report_health()  # the last /diagnostics: "finished" (OK) or "diverged: ..." (ERROR)
        # the last events and diagnostics (status "finished" / "diverged: ...") are reliable:
        # let the subscribers acknowledge them before the process, and its writers, go away
        for pub in (self._pub_events, self._pub_diag):
            pub.wait_for_all_acked(Duration(seconds=1.0))
        self._health.wait_for_all_acked(1.0)
        # the main thread ends the process: a shutdown from here would destroy the node's
        # entities under its executor (rclpy raises InvalidHandle while it builds its wait set)
        self.exit_requested.set()
        with suppress(_rclpy.InvalidHandle):  # the node already destroyed (a late failure)
            self._exit_wake.trigger()  # at once, not at the end of the executor's slice

    def _fail(self, why: str, code: int, status: str = "error") -> None:
        """Stop: nothing more is published but a last diagnostics with the reason, one error line,
        then the process exits with ``code``."""
        why = why.replace("\x00", "\\0")  # a ROS string holds no NUL (RigDiagnostics' status)
        with self._state_lock:
            self._status = f"{status}: {why}"
            self._running = False
        self._stop.set()
        self.get_logger().error(f"simulation stopped, nothing more is published: {why}")
        self._publish_diagnostics(float("nan"))
        self._request_exit(code)

    def _publish(self, t: float, ns: int, events: list[TransitionEvent]) -> None:
        """The period's messages at sim time ``t`` (stamp ``ns``), the state's as the frame
        writer last wrote them."""
        frame = self._frame
        clock, power, joints, friction = self._raw_pubs
        to_clock, to_state, to_joints, to_friction = self._readers
        # /clock first: whatever else this period publishes, stamped the same, comes after it.
        # publish_raw sends serialized CDR as it is (what rclpy's Publisher.publish does with
        # bytes, without its Python wrapper), under the handle as Publisher.publish holds it.
        # A topic without subscriptions is skipped (its volatile writer would deliver it to
        # nobody: a reader that matches later never gets what was written before)
        if to_clock:
            with clock:
                clock.publish_raw(self._enc_clock.encode(ns))
        if to_state:
            with power:
                power.publish_raw(frame.state())
        # at joint_states_rate: every n-th period of sim time (0, n, 2n, ... periods)
        if to_joints and round(t * self._publish_rate) % self._joints_every == 0:
            with joints:
                joints.publish_raw(frame.joints())
        if to_friction:
            with friction:
                friction.publish_raw(frame.friction())
        if events:
            stamp = _time_msg(t)
            for ev in events:
                em = StickSlipEvent()
                em.header.stamp = stamp
                em.element = ev.element
                em.kind = _EVENT_CODE[ev.kind]
                em.sim_time = float(ev.time)
                em.shearing_torque = float(ev.tint)
                em.holding_torque = float(ev.tst)
                self._pub_events.publish(em)
                self.get_logger().info(
                    f"{ev.kind.value} {ev.element} at {ev.time:.6f} s "
                    f"(Tint {ev.tint:.1f} N m, Tst {ev.tst:.1f} N m)")


    def _publish_diagnostics(self, sim_time: float) -> None:
        """RigDiagnostics, encoded field by field (:class:`RigDiagnosticsEncoder`, ~10 us
        against ~0.2 ms for an rclpy message and its serialization on the physics thread) and
        published as bytes."""
        self._count_readers()
        p50, p99 = self._stats.percentiles()
        gate = self._gate
        raw = self._enc_diag.encode(
            stamp_ns(self._last_t), sim_time=sim_time, real_time_factor=self._rtf,
            steps=self._stats.steps, deadline_misses=self._stats.misses, step_time_p50=p50,
            step_time_p99=p99, commands_accepted=gate.accepted, commands_rejected=gate.rejected,
            command_timeout=self._runtime.timed_out, status=self._status,
            state_subscribers=self._readers[1],
            event_subscribers=self._pub_events.get_subscription_count(),
            diagnostics_subscribers=self._pub_diag.get_subscription_count(),
            commands_not_in_control=gate.reasons[Rejection.NOT_IN_CONTROL],
            pressure_controller=self._controller("pressure"),
            torque_controller=self._controller("torque"),
            qos_incompatible=self._qos_log.incompatible, commands_dropped=self._budget.dropped,
            commands_admitted_peak=self._budget.peak, commands_waiting_peak=self._intake.peak)
        self._pub_diag.publish(raw)

    def _log_intake(self) -> None:
        """The intake's final counts, one line on stderr (the bench's exact accounting reads
        it: every command a publisher sent is taken and counted, or never reached the sim)."""
        i, b, g = self._intake, self._budget, self._gate
        print(f"[{PROG}] command intake: {i.taken} taken, {g.accepted} accepted, {g.rejected} "
              f"rejected, {b.dropped} dropped (of them {b.lost_in_middleware} lost in the "
              f"middleware), {i.unseen} published before their publisher's first taken",
              file=sys.stderr, flush=True)

    def _report_health(self) -> None:
        """/diagnostics: the level and key/values from :func:`clutch_rig.rig.health.sim_health`
        over the counters of the last report period."""
        if not self.context.ok():
            return
        _p50, p99 = self._stats.percentiles()
        now = SimSample(
            status=self._status, sim_time=self._last_t, periods=self._stats.steps,
            late=self._stats.misses, step_p99=p99, accepted=self._gate.accepted,
            rejected=self._gate.rejected, dropped=self._budget.dropped,
            timed_out=self._runtime.timed_out, qos_incompatible=self._qos_log.incompatible,
            scheduler=self._scheduler)
        with self._health_lock:
            report = sim_health(now, self._health_before)
            self._health_before = now
        self._health.publish(report, _time_msg(self._last_t))

    def stop(self) -> None:
        self._stop.set()
        self._intake.stop()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self._log_intake()
        if self._trace_path:
            try:
                self._stats.save_trace(self._trace_path)
            except OSError as exc:
                print(f"{PROG}: error: period_trace not written to {self._trace_path}: {exc}",
                      file=sys.stderr, flush=True)
        if self._wakeup is not None:
            self._wakeup.release()


def _error(text: str, code: int) -> int:
    print(f"{PROG}: error: {text}", file=sys.stderr, flush=True)
    return code


def run(args: list[str] | None = None) -> int:
    """The sim process; returns its exit code."""
    argv = list(sys.argv if args is None else args)
    try:
        check_parameter_files(argv)
    except ConfigError as exc:
        return _error(str(exc), EXIT_CONFIG)
    ns = namespace_from_args(argv, NODE).rstrip("/")
    # the middleware reads it until the process ends
    cleanup = bound_sample_memory([f"{ns}/{t}" for t in COMMAND_TOPICS],
                                  segment=PUBLISHER_SEGMENT_BYTES)
    try:
        with held_stderr():
            rclpy.init(args=argv)
    except _rclpy.RCLError as exc:
        cleanup()
        return _error(rcl_error_line(exc), EXIT_CONFIG)
    return run_to_exit(lambda: _serve(argv), PROG, cleanup)


def _serve(argv: list[str]) -> int:
    """Make the node, serve it until a signal or its exit request, stop its threads; the exit
    code. The executor runs services, timers and QoS events, not the commands."""
    try:
        node = SimNode(argv)
    except ConfigError as exc:
        return _error(str(exc), EXIT_CONFIG)
    except SimConflictError as exc:
        return _error(str(exc), EXIT_CONFLICT)
    spin_until_done(node, SPIN_SLICE_S, node.exit_requested.is_set)
    return node._exit_code


def main(args: list[str] | None = None) -> None:
    sys.exit(run(args))


if __name__ == "__main__":
    main()
