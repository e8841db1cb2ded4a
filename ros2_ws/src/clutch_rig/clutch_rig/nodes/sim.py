"""``ros2 run clutch_rig sim``: the 13-DOF powertrain (or any network) in real time.

A thin adapter over :class:`clutch_rig.rig.runtime.RigRuntime`. Publishers, subscriptions,
services and parameters are wired in ``__init__``; callbacks delegate. The physics loop runs in its
own thread with absolute deadlines (one loop period = ``1 / publish_rate`` simulated seconds,
integrated as ``physics_dt`` steps, paced at ``real_time_factor``; 0 = as fast as possible).

Topics (names relative to the node namespace; defaults under ``/clutch_rig``):

* ``state`` (clutch_msgs/PowertrainState, sensor-data QoS) every loop period;
* ``friction`` (clutch_msgs/FrictionElementStates, sensor-data QoS) every loop period;
* ``events`` (clutch_msgs/StickSlipEvent, reliable, transient local) on every transition;
* ``diagnostics`` (clutch_msgs/RigDiagnostics, reliable, transient local) at
  ``diagnostics_rate``;
* ``/clock`` (rosgraph_msgs/Clock) with the simulation time, every loop period while anything
  subscribes to it (looked up every 100 periods);
* subscribed: ``cmd/apply_pressure`` (clutch_msgs/ApplyPressureCommand, reliable) and
  ``cmd/turbine_torque`` (clutch_msgs/TurbineTorqueCommand, reliable).

Commands are taken by a :class:`~clutch_rig.nodes.intake.CommandIntake` thread blocked on a wait
set of the two command subscriptions: it validates each command as it arrives and queues the
accepted ones, and the physics thread applies what is queued before every physics step.

With ``real_time_factor`` > 0 the node holds a PM QoS wake-up latency request
(``cpu_dma_latency`` us, default 0; -1: none) while it runs, see
:class:`clutch_rig.rig.realtime.WakeupLatency`; where it is not permitted the node says so and
runs without it.

Services: ``~/reset`` and ``~/start_shift`` (std_srvs/Trigger). Before the shift starts (with
``auto_start`` false, or after a reset) the model holds its initial steady 2nd-gear state and the
state is still published, with ``sim_time`` frozen at 0.
"""

from __future__ import annotations

import gc
import math
import sys
import threading
import time
from collections.abc import Callable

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
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from ..engine import SimState, Simulator, SolverOptions
from ..errors import ClutchRigError
from ..result import TransitionEvent
from ..rig.commands import CommandGate, CommandLimits, Verdict
from ..rig.model import build_rig_model
from ..rig.realtime import DeadlineClock, StepStats, WakeupLatency
from ..rig.runtime import RigRuntime, RuntimeOptions, TimeoutBehaviour
from ..state import ClutchState, EventKind
from .intake import CommandIntake
from .qos import COMMANDS, LATCHED

__all__ = ["SimNode", "main"]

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


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__("clutch_rig_sim", namespace="/clutch_rig")
        p = self.declare_parameter
        self._model_name: str = p("model", "at13").value
        self._friction: str = p("friction", "positive").value
        self._damping = bool(p("damping", True).value)
        physics_dt = float(p("physics_dt", 1e-4).value)
        publish_rate = float(p("publish_rate", 1000.0).value)
        self._rtf = float(p("real_time_factor", 1.0).value)
        event_tol = float(p("event_tol", 1e-6).value)
        timeout = float(p("command_timeout", 0.5).value)
        behaviour = TimeoutBehaviour(p("timeout_behaviour", "profile").value)
        limits = CommandLimits(
            max_pressure=float(p("max_pressure", 2.0e6).value),
            min_turbine_torque=float(p("min_turbine_torque", -1000.0).value),
            max_turbine_torque=float(p("max_turbine_torque", 1000.0).value),
        )
        self._auto_start = bool(p("auto_start", True).value)
        self._duration = float(p("duration", 0.0).value)
        self._exit_on_finish = bool(p("exit_on_finish", False).value)
        diag_rate = float(p("diagnostics_rate", 10.0).value)
        self._spin_margin = float(p("spin_margin", 0.0).value)
        dma_latency = int(p("cpu_dma_latency", 0).value)

        model = build_rig_model(self._model_name, self._friction, self._damping, physics_dt)
        self._phase = model.phase
        self._period = 1.0 / publish_rate
        sim = Simulator(model.network, SolverOptions(dt=physics_dt, event_tol=event_tol,
                                                     record=False))
        self._gate = CommandGate(frozenset(model.element_inputs), limits)
        self._runtime = RigRuntime(
            sim, model.element_inputs, model.torque_input, self._gate,
            RuntimeOptions(period=self._period, physics_dt=physics_dt, command_timeout=timeout,
                           timeout_behaviour=behaviour),
            on_timeout=self._timeout_warning,
        )
        self._has_torque_cmd = model.torque_input is not None
        self._diag_every = max(1, round(publish_rate / diag_rate))
        self._stats = StepStats()
        self._running = self._auto_start
        self._finished = False
        self._status = "running" if self._running else "waiting for start_shift"
        self._exit_code = 0
        self._stop = threading.Event()
        self._last_warning: dict[str, float] = {}
        self._state_lock = threading.Lock()

        self._pub_state = self.create_publisher(PowertrainState, "state", qos_profile_sensor_data)
        self._pub_friction = self.create_publisher(
            FrictionElementStates, "friction", qos_profile_sensor_data)
        self._pub_events = self.create_publisher(StickSlipEvent, "events", LATCHED)
        self._pub_diag = self.create_publisher(RigDiagnostics, "diagnostics", LATCHED)
        self._pub_clock = self.create_publisher(Clock, "/clock", 10)
        self._msg_clock = Clock()
        self._clock_check, self._clock_wanted = 0, False
        # stamps: the system clock read directly unless the node runs on simulated time
        self._wall_stamps = not self.get_parameter("use_sim_time").value
        # Command subscriptions live on an intake node that no executor spins: the intake thread
        # takes them (a rclpy executor manages about 1 kHz of callbacks here, too slow for a
        # 10 kHz command flood; a direct take costs ~2 us).
        self._intake_node = rclpy.create_node("clutch_rig_sim_commands", namespace="/clutch_rig",
                                         context=self.context)
        self._command_subs = [
            self._intake_node.create_subscription(ApplyPressureCommand, "cmd/apply_pressure",
                                                  self._on_pressure, COMMANDS),
            self._intake_node.create_subscription(TurbineTorqueCommand, "cmd/turbine_torque",
                                                  self._on_torque, COMMANDS),
        ]
        self._intake = CommandIntake(self.context, self._command_subs)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(Trigger, "~/start_shift", self._on_start)

        self._msg_state = PowertrainState()
        self._msg_state.coordinate_names = list(sim.state.coordinate_names)
        self._msg_state.shaft_names = list(sim.state.shaft_names)
        self._msg_friction = FrictionElementStates()
        self._msg_friction.elements = [FrictionElementState(name=e.name)
                                       for e in sim.state.elements]
        self._areas = [e.area for e in model.network.frictions]
        self.get_logger().info(
            f"model {self._model_name} ({self._friction} C1 curve, damping "
            f"{'on' if self._damping else 'off'}), physics dt {physics_dt:g} s, publishing at "
            f"{publish_rate:g} Hz, real-time factor {self._rtf:g}")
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
        gc.freeze()
        self._intake.start()
        self._thread = threading.Thread(target=self._loop, name="physics", daemon=True)
        self._thread.start()

    # -- callbacks: delegate --------------------------------------------------------------------
    def _on_pressure(self, msg: ApplyPressureCommand) -> None:
        verdict = self._runtime.submit_pressure(msg.element, msg.pressure)
        if not verdict.accepted:
            self._warn_rejected("pressure", f"apply-pressure command for {msg.element!r}",
                                verdict)

    def _on_torque(self, msg: TurbineTorqueCommand) -> None:
        if not self._has_torque_cmd:
            self._throttled_warning("no torque input",
                                    lambda: "this model takes no turbine-torque command", 5.0)
            return
        verdict = self._runtime.submit_turbine_torque(msg.torque)
        if not verdict.accepted:
            self._warn_rejected("torque", "turbine-torque command", verdict)

    def _warn_rejected(self, key: str, what: str, verdict: Verdict) -> None:
        reason = verdict.reason
        assert reason is not None
        self._throttled_warning(key, lambda: (
            f"rejected {what}: {reason.value} ({verdict.detail}); "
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
            self._runtime.reset()
            self._running = self._auto_start
            self._finished = False
            self._status = "running" if self._running else "waiting for start_shift"
        resp.success, resp.message = True, "reset to the initial state"
        return resp

    def _on_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._state_lock:
            if self._status.startswith("diverged"):
                resp.success, resp.message = False, self._status
                return resp
            self._running = True
            self._status = "running"
        resp.success, resp.message = True, "shift started"
        return resp

    def _timeout_warning(self, text: str) -> None:
        self.get_logger().warning(text)

    # -- the real-time loop ---------------------------------------------------------------------
    def _loop(self) -> None:
        clock = DeadlineClock(self._period, self._rtf, spin_margin=self._spin_margin)
        k = 0
        state = self._runtime.sim.state
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                with self._state_lock:
                    if self._running and not self._finished:
                        out = self._runtime.step()
                        state, events = out.state, out.events
                        if self._duration > 0 and state.t >= self._duration - 1e-9:
                            self._finished = True
                            self._status = "finished"
                            self.get_logger().info(f"finished at sim time {state.t:.4f} s")
                        idle = False
                    else:
                        state, events, idle = self._runtime.sim.state, [], True
                if not self.context.ok():
                    return
                self._publish(state, events)
                work = time.perf_counter() - t0
                if idle:  # waiting or finished: publish at the nominal rate, nothing to keep up
                    time.sleep(self._period)
                    clock.restart()
                else:
                    self._stats.record(work, clock.wait())
                k += 1
                if k % self._diag_every == 0 or (self._finished and self._exit_on_finish):
                    self._publish_diagnostics(state.t)
            except ClutchRigError as exc:  # SolverDivergence and engine errors
                self._diverged(f"{type(exc).__name__}: {exc}")
                return
            except Exception:  # publishing after shutdown started: leave quietly
                if not self.context.ok():
                    return
                raise
            if self._finished and self._exit_on_finish:
                self._request_exit(0)
                return

    def _request_exit(self, code: int) -> None:
        self._exit_code = code
        # the last events and diagnostics (status "finished" / "diverged: ...") are reliable:
        # let the subscribers acknowledge them before the process, and its writers, go away
        for pub in (self._pub_events, self._pub_diag):
            pub.wait_for_all_acked(Duration(seconds=1.0))
        ctx = self.context
        if ctx.ok():
            ctx.try_shutdown()

    def _diverged(self, why: str) -> None:
        with self._state_lock:
            self._status = f"diverged: {why}"
            self._running = False
        self.get_logger().error(f"simulation stopped, nothing more is published: {why}")
        self._publish_diagnostics(float("nan"))
        self._request_exit(3)

    def _stamp(self) -> TimeMsg:
        if self._wall_stamps:  # the node's clock is the system clock: read it directly
            sec, nsec = divmod(time.time_ns(), 1_000_000_000)
            return TimeMsg(sec=sec, nanosec=nsec)
        return self.get_clock().now().to_msg()

    def _publish(self, state: SimState, events: list[TransitionEvent]) -> None:
        stamp = self._stamp()
        m = self._msg_state
        m.header.stamp = stamp
        m.sim_time = state.t
        m.phase = self._phase(state)
        m.angle = state.q.tolist()
        m.angular_velocity = state.omega.tolist()
        m.angular_acceleration = state.alpha.tolist()
        m.shaft_torque = state.shaft_torque.tolist()
        self._pub_state.publish(m)

        fm = self._msg_friction
        fm.header.stamp = stamp
        fm.sim_time = state.t
        for em_, e, area in zip(fm.elements, state.elements, self._areas, strict=True):
            em_.state = _STATE_CODE[e.state]
            em_.slip_speed = e.slip
            em_.transmitted_torque = e.torque
            em_.holding_torque = e.tst
            em_.shearing_torque = e.tint
            em_.normal_force = e.normal_force
            em_.apply_pressure = e.normal_force / area if area else float("nan")
            em_.friction_coefficient = e.mu
        self._pub_friction.publish(fm)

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

        self._clock_check -= 1
        if self._clock_check <= 0:  # who listens to /clock is looked up every 100 periods
            self._clock_check = 100
            self._clock_wanted = self._pub_clock.get_subscription_count() > 0
        if self._clock_wanted:
            clk = self._msg_clock
            clk.clock.sec, clk.clock.nanosec = divmod(round(state.t * 1e9), 1_000_000_000)
            self._pub_clock.publish(clk)

    def _publish_diagnostics(self, sim_time: float) -> None:
        p50, p99 = self._stats.percentiles()
        d = RigDiagnostics()
        d.header.stamp = self.get_clock().now().to_msg()
        d.sim_time = sim_time
        d.real_time_factor = self._rtf
        d.steps = self._stats.steps
        d.deadline_misses = self._stats.misses
        d.step_time_p50 = p50
        d.step_time_p99 = p99
        d.commands_accepted = self._gate.accepted
        d.commands_rejected = self._gate.rejected
        d.command_timeout = self._runtime.timed_out
        d.status = self._status
        d.state_subscribers = self._pub_state.get_subscription_count()
        d.event_subscribers = self._pub_events.get_subscription_count()
        d.diagnostics_subscribers = self._pub_diag.get_subscription_count()
        self._pub_diag.publish(d)

    def stop(self) -> None:
        self._stop.set()
        self._intake.stop()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        if self._wakeup is not None:
            self._wakeup.release()


def main(args: list[str] | None = None) -> None:
    code = 0
    try:
        with rclpy.init(args=args):
            node = SimNode()
            executor = SingleThreadedExecutor()  # services only; commands: CommandIntake
            executor.add_node(node)
            try:
                while node.context.ok():  # in slices, so a shutdown from the loop ends it
                    executor.spin_once(timeout_sec=0.1)
            finally:
                node.stop()
                code = node._exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    sys.exit(code)


if __name__ == "__main__":
    main()
