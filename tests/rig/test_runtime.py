"""The real-time runtime without ROS: a command takes effect from the next physics step, a
rejected one never reaches the integrator, the timeout falls back, divergence stops the run.

The reference for each case is the bare engine driven the same way (closed form of what the
runtime promises: same steps, same override at the same step), so equality is exact."""

from __future__ import annotations

import math
import os
import struct
from pathlib import Path

import numpy as np
import pytest
import yaml

from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.errors import SolverDivergence
from clutch_rig.network import network_from_dict, packaged_config
from clutch_rig.rig.commands import CommandGate, CommandLimits, Rejection
from clutch_rig.rig.control import ControlArbiter
from clutch_rig.rig.model import build_rig_model
from clutch_rig.rig.realtime import WakeupLatency
from clutch_rig.rig.runtime import RigRuntime, RuntimeOptions, TimeoutBehaviour

DT = 1e-4
PERIOD = 1e-3


def _runtime(clock=None, timeout=0.0, behaviour=TimeoutBehaviour.PROFILE, before_step=None,
             network=None, between_steps=True):
    model = build_rig_model("fourdof", physics_dt=DT)
    sim = Simulator(network or model.network, SolverOptions(dt=DT, record=False))
    kw = {} if clock is None else {"clock": clock}
    rt = RigRuntime(sim, model.element_inputs, model.torque_input,
                    CommandGate(frozenset(model.element_inputs), CommandLimits(max_pressure=1e5)),
                    RuntimeOptions(period=PERIOD, physics_dt=DT, command_timeout=timeout,
                                   timeout_behaviour=behaviour,
                                   commands_between_steps=between_steps),
                    before_step=before_step, **kw)
    return rt


def _reference() -> Simulator:
    return Simulator(build_rig_model("fourdof", physics_dt=DT).network,
                     SolverOptions(dt=DT, record=False))


def test_period_is_ten_physics_steps_of_the_bare_engine() -> None:
    rt, ref = _runtime(), _reference()
    for _ in range(50):
        rt.step()
        for _ in range(10):
            ref.advance(DT)
    assert rt.sim.t == pytest.approx(ref.t, abs=1e-12)
    np.testing.assert_array_equal(rt.sim.state.omega, ref.state.omega)


def test_command_from_the_next_physics_step_on() -> None:
    """A command arriving while physics step j of a period is due (delivered by the before-step
    hook, as the intake thread's queue is) acts from step j on, not from the next period."""
    rt: RigRuntime
    calls = {"n": 0}

    def deliver() -> None:
        calls["n"] += 1
        if calls["n"] == 104:  # step 4 (0-based 3) of the 11th period
            assert rt.submit_pressure("clutch", 2500.0).accepted

    rt = _runtime(before_step=deliver)
    ref = _reference()
    for _ in range(20):
        rt.step()
    for _ in range(103):
        ref.advance(DT)
    ref.set_override("clutch", 2500.0)
    for _ in range(97):
        ref.advance(DT)
    np.testing.assert_array_equal(rt.sim.state.omega, ref.state.omega)
    # and it made a difference: the unperturbed run differs
    plain = _reference()
    plain.advance(200 * DT)
    assert not np.array_equal(plain.state.omega, ref.state.omega)


def test_one_engine_call_per_period_is_ten_bare_steps_with_commands_at_its_start() -> None:
    """commands_between_steps=False (the sim node's mode): a period integrated in one engine call
    gives the same run, bit for bit, as ten single bare steps, with a command queued between two
    periods acting from the next period's first step, and its events at the same times; the
    shift's C1 engagement at 1.28 s is inside the 1.5 s (at13: events of several elements)."""
    model = build_rig_model("at13", physics_dt=DT)
    inputs = model.element_inputs

    def make() -> Simulator:
        return Simulator(model.network, SolverOptions(dt=DT, record=False))

    rt = RigRuntime(make(), inputs, model.torque_input,
                    CommandGate(frozenset(inputs), CommandLimits(max_pressure=2e6)),
                    RuntimeOptions(period=PERIOD, physics_dt=DT, command_timeout=0.0,
                                   commands_between_steps=False))
    ref = make()
    events_rt, events_ref = [], []
    for k in range(1500):
        if k == 1100:  # between periods 1099 and 1100: acts from step 11000 on
            assert rt.submit_pressure("B1", 3.0e5).accepted
            ref.set_override(inputs["B1"], 3.0e5)
        events_rt += rt.step().events
        for _ in range(10):
            events_ref += ref.advance(DT)
    assert rt.sim.t == ref.t
    np.testing.assert_array_equal(rt.sim.state.omega, ref.state.omega)
    np.testing.assert_array_equal(rt.sim.state.q, ref.state.q)
    assert [(e.element, e.kind, e.time) for e in events_rt] == [
        (e.element, e.kind, e.time) for e in events_ref]
    assert events_ref  # the run crosses transitions (else the event comparison proves nothing)
    # and the command made a difference
    plain = make()
    plain.advance(1500 * PERIOD)
    assert not np.array_equal(plain.state.omega, ref.state.omega)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -1.0, 2e5])
def test_rejected_command_never_reaches_the_integrator(bad: float) -> None:
    rt, ref = _runtime(), _reference()
    for _ in range(5):
        assert not rt.submit_pressure("clutch", bad).accepted
        assert not rt.submit_pressure("no_such_element", 100.0).accepted
        rt.step()
    ref.advance(5 * PERIOD)
    np.testing.assert_array_equal(rt.sim.state.omega, ref.state.omega)
    assert rt.gate.rejected == 10 and rt.gate.accepted == 0


def test_timeout_falls_back_to_the_profile_and_says_so() -> None:
    now = {"t": 0.0}
    said: list[str] = []
    rt = _runtime(clock=lambda: now["t"], timeout=0.5)
    rt._on_timeout = said.append  # the node passes its logger here
    assert rt.submit_pressure("clutch", 2500.0).accepted
    rt.step()
    now["t"] = 0.4
    rt.step()
    assert not rt.timed_out
    now["t"] = 0.61
    rt.step()
    assert rt.timed_out and len(said) == 1 and "falling back to 'profile'" in said[0]
    # the fallback (profile) restored the element's built-in normal force ...
    assert rt.sim.state.elements[0].normal_force == pytest.approx(
        _reference().state.elements[0].normal_force)
    # ... and a new command ends it
    assert rt.submit_pressure("clutch", 3000.0).accepted
    rt.step()
    assert not rt.timed_out


def test_divergence_raises() -> None:
    cfg = yaml.safe_load(packaged_config("fourdof").read_text())
    cfg["sources"][0] = {"name": "T1", "node": "engine",
                         "speed_table": {"speed": [0.0, 1e12], "torque": [0.0, 1e15]}}
    rt = _runtime(network=network_from_dict(cfg))
    with pytest.raises(SolverDivergence):
        for _ in range(5000):
            rt.step()


def test_wakeup_latency_request_writes_the_bound_and_releases(tmp_path: Path) -> None:
    dev = tmp_path / "cpu_dma_latency"  # the PM QoS device takes a native int32
    dev.write_bytes(b"")
    req = WakeupLatency.request(7, device=str(dev))
    assert req.held
    assert struct.unpack("i", dev.read_bytes()) == (7,)
    fd = req._fd
    req.release()
    assert not req.held
    with pytest.raises(OSError):
        os.fstat(fd)  # type: ignore[arg-type]
    req.release()  # idempotent
    with pytest.raises(ValueError):
        WakeupLatency.request(-1, device=str(dev))
    with pytest.raises(OSError):
        WakeupLatency.request(0, device=str(tmp_path / "missing"))


def test_rig_phase_is_the_shift_phase_of_every_state() -> None:
    """The at13 rig model's phase (asked once per combination of C1's and B1's states) is
    ``phase_of`` of each state of the nominal 2-3 shift, through every phase it passes."""
    from clutch_rig.powertrain.shift import phase_of

    model = build_rig_model("at13", physics_dt=DT)
    sim = Simulator(model.network, SolverOptions(dt=DT, record=False))
    seen = set()
    for _ in range(300):  # 3 s of the shift, a state every 10 ms
        sim.advance(0.01)
        state = sim.state
        assert model.phase(state) == int(phase_of(state))
        seen.add(model.phase(state))
    assert len(seen) >= 3, seen  # second gear, the shift's phases, third gear


def test_runtime_refuses_a_non_finite_state_in_any_array() -> None:
    """The runtime's finiteness check covers q, omega, alpha and the element torques, whether or
    not the arrays share one block."""
    import dataclasses

    from clutch_rig.engine import SimState

    rt = _runtime()
    good = rt.sim.state
    assert good.q.base is not None and good.q.base is good.alpha.base  # one block: the fast path
    cases: list[SimState] = []
    for field in ("q", "omega", "alpha"):
        arr = getattr(good, field).copy()  # a separate array: the other path
        arr[0] = math.nan
        cases.append(dataclasses.replace(good, **{field: arr}))
        shared = rt.sim.state
        getattr(shared, field)[-1] = math.inf  # inside the shared block
        cases.append(shared)
    e = good.elements[0]
    cases.append(dataclasses.replace(
        good, elements=(dataclasses.replace(e, torque=math.nan), *good.elements[1:])))

    class Frozen:
        def __init__(self, state: SimState) -> None:
            self.state = state

        def advance(self, _duration: float, before_step=None) -> list:
            return []

    for bad in cases:
        rt.sim = Frozen(bad)  # type: ignore[assignment]
        with pytest.raises(SolverDivergence):
            rt.step()
    rt.sim = Frozen(good)  # type: ignore[assignment]
    assert rt.step().state is good


def test_a_batch_of_commands_runs_as_the_commands_one_by_one() -> None:
    """``submit_pressures`` / ``submit_turbine_torques`` (the sim's batch of one publisher's
    commands between periods): the same counts and the same run, bit for bit, as each command
    submitted alone (the queue keeps the newest per input either way); a publisher not in
    control has its whole batch refused and counted, as one by one."""
    model = build_rig_model("at13", physics_dt=DT)
    inputs = model.element_inputs
    assert model.torque_input is not None

    def make() -> RigRuntime:
        arbiter = ControlArbiter(lambda _channel, _source: True)
        return RigRuntime(Simulator(model.network, SolverOptions(dt=DT, record=False)), inputs,
                          model.torque_input,
                          CommandGate(frozenset(inputs), CommandLimits(max_pressure=2e6)),
                          RuntimeOptions(period=PERIOD, physics_dt=DT, command_timeout=0.0,
                                         commands_between_steps=False), arbiter=arbiter)

    one, many = make(), make()
    owner, other = b"owner", b"other"
    for k in range(300):
        if k % 50 == 10:  # a burst: two elements, bad values among them, the torque too
            pressures = [("B1", 1.0e5 + k), ("C1", -1.0), ("B1", 2.0e5 + k), ("X9", 1.0),
                         ("C1", 3.0e5 + k), ("B1", math.nan), ("C1", 5.0e6)]
            torques = [40.0 + k, math.inf, 50.0 + k]
            for e, v in pressures:
                one.submit_pressure(e, v, owner)
                one.submit_pressure(e, v, other)
            for t in torques:
                one.submit_turbine_torque(t, owner)
                one.submit_turbine_torque(t, other)
            assert many.submit_pressures(pressures, owner).accepted == 3
            assert many.submit_pressures(pressures, other).rejected == len(pressures)
            assert many.submit_turbine_torques(torques, owner).accepted == 2
            assert many.submit_turbine_torques(torques, other).rejected == len(torques)
        one.step()
        many.step()
    assert (many.gate.accepted, many.gate.rejected, many.gate.reasons) == (
        one.gate.accepted, one.gate.rejected, one.gate.reasons)
    assert many.gate.reasons[Rejection.NOT_IN_CONTROL] == 6 * 10  # six bursts of ten
    np.testing.assert_array_equal(many.sim.state.omega, one.sim.state.omega)
    np.testing.assert_array_equal(many.sim.state.q, one.sim.state.q)
    # and the commands made a difference
    plain = make()
    for _ in range(300):
        plain.step()
    assert not np.array_equal(plain.sim.state.omega, one.sim.state.omega)
