"""The sim's per-period output written from the kernel state (clutch_rig/rig/frame.py) against the
encoders (clutch_rig/rig/cdr_write.py, themselves checked byte for byte against rclpy's
serialization in test_cdr_write.py) fed from a snapshot of the same state.

Reference: the encoders' bytes for ``Simulator.state`` at the same instant -- the same numbers
copied, so the bytes must be equal, every byte, through a whole 2-3 shift of the 13-DOF model
(every element state on the way: the nominal shift of PAPER_DATA.md, C1 open, then slipping
and locked, B1 stuck, then breaking away) and the 4-DOF model of Table 1."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_rig.engine import SimState, Simulator
from clutch_rig.errors import ConfigError, InputValidationError, SolverDivergence
from clutch_rig.physics.options import SolverOptions
from clutch_rig.rig.cdr_write import (
    FrictionElementStatesEncoder,
    JointStateEncoder,
    PowertrainStateEncoder,
    stamp_ns,
)
from clutch_rig.rig.commands import CommandGate, CommandLimits
from clutch_rig.rig.frame import FrameWriter
from clutch_rig.rig.model import build_rig_model
from clutch_rig.rig.runtime import RigRuntime, RuntimeOptions
from clutch_rig.state import ClutchState, ElementStateCode

CODES = {c: int(ElementStateCode[c.name]) for c in ClutchState}


class Rig:
    def __init__(self, model: str, areas: list[float | None] | None = None) -> None:
        self.model = build_rig_model(model)
        self.sim = Simulator(self.model.network, SolverOptions(dt=1e-4, record=False))
        gate = CommandGate(frozenset(self.model.element_inputs), CommandLimits())
        self.runtime = RigRuntime(self.sim, self.model.element_inputs, self.model.torque_input,
                                  gate, RuntimeOptions(commands_between_steps=False))
        s = self.sim.state
        self.enc_state = PowertrainStateEncoder(s.coordinate_names, s.shaft_names)
        self.enc_friction = FrictionElementStatesEncoder([e.name for e in s.elements])
        self.enc_joints = JointStateEncoder(s.coordinate_names, effort=False)
        self.areas = ([e.area for e in self.model.network.frictions] if areas is None
                      else areas)
        self.phase_asked = 0
        self.frame = FrameWriter(self.sim.live_values(), self.enc_state.slots,
                                 self.enc_friction.slots, self.enc_joints.slots, CODES,
                                 self.areas, self._phase)

    def _phase(self) -> int:
        self.phase_asked += 1
        return self.model.phase(self.sim.state)

    def expected(self, s: SimState) -> tuple[bytes, bytes, bytes]:
        ns = stamp_ns(s.t)
        return (self.enc_state.encode(ns, s.t, self.model.phase(s), s.q, s.omega, s.alpha,
                                      s.shaft_torque),
                self.enc_friction.encode_elements(ns, s.t, s.elements, CODES, self.areas),
                self.enc_joints.encode(ns, s.q, s.omega))


def _run_and_compare(rig: Rig, periods: int) -> set[ClutchState]:
    seen: set[ClutchState] = set()
    for k in range(periods):
        if k:
            rig.runtime.advance_period()
        t, ns = rig.frame.write()
        s = rig.sim.state
        assert t == s.t and ns == stamp_ns(s.t)
        want = rig.expected(s)
        assert (rig.frame.state(), rig.frame.friction(), rig.frame.joints()) == want, k
        seen.update(e.state for e in s.elements)
    return seen


def test_the_bytes_of_a_whole_shift_are_the_encoders():
    rig = Rig("at13")
    seen = _run_and_compare(rig, 2501)  # 0 ... 2.5 s: C1 closes and locks, B1 breaks away
    assert seen == set(ClutchState)
    # the phase is asked once at the start and once per change of the elements' modes only
    assert 2 <= rig.phase_asked <= 6


def test_the_bytes_of_the_fourdof_model_and_an_element_without_area():
    rig = Rig("fourdof", areas=[None])
    _run_and_compare(rig, 800)
    pressure = np.frombuffer(rig.frame.friction()[-16:-8], dtype="<f8")[0]
    assert math.isnan(pressure)  # F / area without an area: NaN, as the encoder writes


def test_a_network_without_friction_elements(tmp_path):
    """No element: no mode ever changes, and the phase is still asked once (the model's
    PHASE_UNKNOWN for a network file, 255: clutch_msgs/PowertrainState)."""
    path = tmp_path / "shaft.yaml"
    path.write_text(
        "name: shaft\n"
        "inertias:\n  - {name: a, J: 0.2}\n  - {name: b, J: 0.1}\n"
        "shafts:\n  - {name: k, a: a, b: b, k: 1000.0, c: 0.5}\n"
        "frictions: []\n"
        "sources:\n  - {name: T, node: a, torque: 10.0}\n"
        "initial:\n  omega: {a: 10.0, b: 0.0}\n")
    rig = Rig(str(path))
    _run_and_compare(rig, 20)
    assert rig.phase_asked == 1 and rig.frame.phase == 255


def test_open_elements_after_a_release():
    rig = Rig("at13")
    _run_and_compare(rig, 300)
    rig.runtime.submit_pressure("C1", 0.0)
    rig.runtime.submit_pressure("B1", 0.0)
    seen = _run_and_compare(rig, 50)
    assert ClutchState.OPEN in seen


def test_a_non_finite_state_is_refused():
    rig = Rig("at13")
    rig.frame.write()
    before = rig.frame.state()
    rig.sim._k.X[3] = math.inf  # what a diverged step would leave (the kernel refuses it)
    with pytest.raises(SolverDivergence, match="non-finite state"):
        rig.frame.write()
    rig.sim._k.X[3] = math.nan
    with pytest.raises(SolverDivergence):
        rig.frame.write()
    assert len(rig.frame.state()) == len(before)


def test_bad_configuration_is_refused():
    rig = Rig("at13")
    live = rig.sim.live_values()
    with pytest.raises(ConfigError, match="piston areas"):
        FrameWriter(live, rig.enc_state.slots, rig.enc_friction.slots, rig.enc_joints.slots,
                    CODES, rig.areas[:1], lambda: 0)
    other = PowertrainStateEncoder(["a", "b"], ["s"])
    with pytest.raises(ConfigError, match="holds 2 values"):
        FrameWriter(live, other.slots, rig.enc_friction.slots, rig.enc_joints.slots, CODES,
                    rig.areas, lambda: 0)


def test_a_phase_beyond_uint8_is_refused():
    rig = Rig("at13")
    bad = FrameWriter(rig.sim.live_values(), rig.enc_state.slots, rig.enc_friction.slots,
                      rig.enc_joints.slots, CODES, rig.areas, lambda: 256)
    with pytest.raises(InputValidationError, match="uint8"):
        bad.write()


def test_live_values_are_read_only():
    live = Rig("at13").sim.live_values()
    with pytest.raises(ValueError):
        live.x_u_alpha[0] = 1.0
