"""The rig's real-time runtime without ROS: commands in, physics steps, snapshots out.

:class:`RigRuntime` owns a :class:`~clutch_rig.engine.Simulator`. Commands arrive from any thread
(``submit_pressure`` / ``submit_turbine_torque``, or a batch of one publisher's at once:
``submit_pressures`` / ``submit_turbine_torques``), are validated by a
:class:`~clutch_rig.rig.commands.CommandGate` and, if accepted, take effect from the next physics
step on: one loop period is integrated as several physics steps, and pending commands are applied
before each of them. A rejected command never reaches the integrator.

Command timeout (safe behaviour). When commands have been received and none has arrived for
``command_timeout`` wall seconds, the runtime stops trusting the controller:

* ``profile`` (default): every commanded input falls back to the model's built-in profile (the
  validated production shift schedule and torque-converter model), so an interrupted shift still
  completes as designed and never stays half-applied;
* ``release``: commanded apply pressures go to zero (elements open) and the turbine torque to
  its built-in model;
* ``hold``: the last accepted commands stay in force.

The timeout is measured on the monotonic (wall) clock from the last *accepted* command: rejected
commands, and commands of a publisher that does not hold control, do not keep it alive. It is
checked before every loop period, so it acts at most one period late. The fallback is reported
once through ``on_timeout`` and is visible in ``timed_out`` until a new command is accepted.

With an ``arbiter`` (:class:`~clutch_rig.rig.control.ControlArbiter`), each channel
(``"pressure"``, ``"torque"``) takes commands from one publisher (``source``) at a time.

A non-finite state raises :class:`~clutch_rig.errors.SolverDivergence` (the engine also raises
it on an energy blow-up) so that nothing is published from a diverged model.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from ..engine import SimState, Simulator
from ..errors import ConfigError, SolverDivergence
from ..result import TransitionEvent
from .commands import BatchVerdict, CommandGate, Rejection, Verdict
from .control import ControlArbiter, Source

__all__ = ["RigRuntime", "RuntimeOptions", "StepOutput", "TimeoutBehaviour"]

#: np.add.reduce: what ndarray.sum calls, without the Python frame of numpy._core._methods._sum
_add_reduce = np.add.reduce


class TimeoutBehaviour(StrEnum):
    PROFILE = "profile"
    RELEASE = "release"
    HOLD = "hold"


@dataclass(frozen=True)
class RuntimeOptions:
    """period: simulated seconds per loop iteration (one state publication); physics_dt: the
    physics step (s); command_timeout: wall seconds without a command before the fallback
    (0 disables it).

    commands_between_steps: True (default), commands queued from any thread while a period is
    being integrated act from the next physics step: the engine is called once per physics step
    with the queue looked at before each. False: what is queued acts from the period's first
    step, and the period is integrated in one engine call (the same steps and arithmetic, bit
    for bit; ~33 us less per 1 ms period of ten steps, the Python and dispatch around nine
    kernel calls). For a caller that submits its commands between periods, from the stepping
    thread (the sim node takes them at the start of every period), for which nothing can arrive
    while a period is integrated, so both give the same run. A ``before_step`` hook given to
    the runtime keeps the per-step calls."""

    period: float = 1e-3
    physics_dt: float = 1e-4
    command_timeout: float = 0.5
    timeout_behaviour: TimeoutBehaviour = TimeoutBehaviour.PROFILE
    commands_between_steps: bool = True

    def __post_init__(self) -> None:
        if not (self.period > 0 and self.physics_dt > 0):
            raise ConfigError("period and physics_dt must be positive")
        ratio = self.period / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6:
            raise ConfigError("period must be a whole multiple of physics_dt")


@dataclass(frozen=True)
class StepOutput:
    state: SimState
    events: list[TransitionEvent]


class RigRuntime:
    """Real-time stepping of a simulator with validated command overrides.

    element_inputs maps command element names ("C1", "B1") to simulator input names;
    torque_input names the simulator input the turbine-torque command overrides (None: no such
    command).
    """

    def __init__(
        self,
        sim: Simulator,
        element_inputs: Mapping[str, str],
        torque_input: str | None,
        gate: CommandGate,
        options: RuntimeOptions | None = None,
        clock: Callable[[], float] = time.monotonic,
        on_timeout: Callable[[str], None] | None = None,
        before_step: Callable[[], None] | None = None,
        arbiter: ControlArbiter | None = None,
    ) -> None:
        self.sim = sim
        self.options = options or RuntimeOptions()
        self.gate = gate
        self._element_inputs = dict(element_inputs)
        self._torque_input = torque_input
        self._clock = clock
        self._on_timeout = on_timeout
        self._before_step = before_step
        self.arbiter = arbiter
        self._lock = threading.Lock()
        self._pending: dict[str, float] = {}
        self._commanded: set[str] = set()
        self._last_command: float | None = None
        self.timed_out = False

    # -- commands (any thread) ------------------------------------------------------------------
    def submit_pressure(self, element: str, pressure: float, source: Source = None) -> Verdict:
        if not self._in_control("pressure", source):
            return self.gate.reject(Rejection.NOT_IN_CONTROL, "apply pressure")
        verdict = self.gate.check_pressure(element, pressure)
        if verdict.accepted:
            self._queue(self._element_inputs[element], float(pressure))
        return verdict

    def submit_turbine_torque(self, torque: float, source: Source = None) -> Verdict:
        if self._torque_input is None:
            raise ConfigError("this model has no turbine-torque input")
        if not self._in_control("torque", source):
            return self.gate.reject(Rejection.NOT_IN_CONTROL, "turbine torque")
        verdict = self.gate.check_torque(torque)
        if verdict.accepted:
            self._queue(self._torque_input, float(torque))
        return verdict

    def submit_pressures(self, commands: Sequence[tuple[str, float]],
                         source: Source = None) -> BatchVerdict:
        """:meth:`submit_pressure` for a batch of ``source``'s (element, pressure) commands, in
        their order: control asked once, validated and counted in one pass, and only the newest
        accepted pressure of each element queued. The same counts and the same queue after it as
        the commands submitted one by one (a later command of an input replaces an earlier one
        in the queue), with one clock reading for the last command."""
        if not commands:
            return BatchVerdict(0, 0)
        if not self._in_control("pressure", source):
            return self._not_in_control("apply pressure", len(commands))
        newest, verdict = self.gate.check_pressures(commands)
        if newest:
            inputs = self._element_inputs
            self._queue_many([(inputs[element], value) for element, value in newest.items()])
        return verdict

    def submit_turbine_torques(self, torques: Sequence[float],
                               source: Source = None) -> BatchVerdict:
        """:meth:`submit_turbine_torque` for a batch of ``source``'s torques, as
        :meth:`submit_pressures`: the newest accepted one queued."""
        if self._torque_input is None:
            raise ConfigError("this model has no turbine-torque input")
        if not torques:
            return BatchVerdict(0, 0)
        if not self._in_control("torque", source):
            return self._not_in_control("turbine torque", len(torques))
        newest, verdict = self.gate.check_torques(torques)
        if newest is not None:
            self._queue_many([(self._torque_input, newest)])
        return verdict

    def _not_in_control(self, what: str, n: int) -> BatchVerdict:
        """A batch of ``n`` commands of a publisher that does not hold control: all refused."""
        return BatchVerdict(0, n, self.gate.reject(Rejection.NOT_IN_CONTROL, what, count=n), 0)

    def _in_control(self, channel: str, source: Source) -> bool:
        return self.arbiter is None or self.arbiter.admit(channel, source)

    def _queue(self, name: str, value: float) -> None:
        with self._lock:
            self._pending[name] = value
            self._last_command = self._clock()

    def _queue_many(self, values: list[tuple[str, float]]) -> None:
        with self._lock:
            pending = self._pending
            for name, value in values:
                pending[name] = value
            self._last_command = self._clock()

    # -- loop thread ----------------------------------------------------------------------------
    def reset(self) -> None:
        with self._lock:
            self._pending.clear()
            self._last_command = None
        self.sim.set_overrides(dict.fromkeys(self._commanded))
        self._commanded.clear()
        self.timed_out = False
        if self.arbiter is not None:
            self.arbiter.release()
        self.sim.reset()

    def _before_each(self) -> None:
        if self._before_step is not None:
            self._before_step()
        # the common case (nothing queued) costs this test only: an atomic dict read, no lock
        if self._pending:
            self._apply_pending()

    def _apply_pending(self) -> None:
        with self._lock:
            if not self._pending:
                return
            pending, self._pending = self._pending, {}
        self.sim.set_overrides(pending)  # one recomputation at the state for all of them
        self._commanded.update(pending)
        self.timed_out = False

    def _check_timeout(self) -> None:
        timeout = self.options.command_timeout
        if timeout <= 0 or self.timed_out or not self._commanded:
            return
        with self._lock:
            last = self._last_command
        if last is None or self._clock() - last <= timeout:
            return
        self.timed_out = True
        behaviour = self.options.timeout_behaviour
        if behaviour is TimeoutBehaviour.PROFILE:
            self.sim.set_overrides(dict.fromkeys(self._commanded))
            self._commanded.clear()
        elif behaviour is TimeoutBehaviour.RELEASE:
            self.sim.set_overrides({name: None if name == self._torque_input else 0.0
                                    for name in self._commanded})
        if self._on_timeout is not None:
            self._on_timeout(
                f"no command for {timeout:g} s: falling back to '{behaviour.value}' behaviour"
            )

    def advance_period(self) -> list[TransitionEvent]:
        """Integrate one loop period (several physics steps); return the transitions located in
        it. The new state is not looked at: for a caller that reads it as numbers
        (:class:`~clutch_rig.rig.frame.FrameWriter`, which refuses a non-finite one as
        :meth:`step` does); :meth:`step` returns it as a snapshot."""
        self._check_timeout()
        if self.options.commands_between_steps or self._before_step is not None:
            return self.sim.advance(self.options.period, before_step=self._before_each)
        if self._pending:
            self._apply_pending()
        return self.sim.advance(self.options.period)

    def step(self) -> StepOutput:
        """Integrate one loop period (several physics steps) and return the new state."""
        events = self.advance_period()
        state = self.sim.state
        # one finiteness test for all of them: a sum is finite iff every term is (it overflows
        # to inf only for terms ~1e308, a diverged model anyway). A snapshot's q, omega and alpha
        # are views of one copied block (with the source torques): one reduction over it
        q, omega, alpha = state.q, state.omega, state.alpha
        block = q.base
        if type(block) is np.ndarray and omega.base is block and alpha.base is block:
            total = float(_add_reduce(block, None))  # ndarray.sum without its Python wrapper
        else:
            total = float(q.sum()) + float(omega.sum()) + float(alpha.sum())
        for e in state.elements:
            total += e.torque
        if not math.isfinite(total):
            raise SolverDivergence(f"non-finite state at t = {state.t:.6f} s")
        return StepOutput(state, events)
