"""``Simulator.state`` (built by :class:`clutch_rig.physics.snapshot.Snapshotter` from the kernel
state in one pass) against the definitions of its fields, worked out here from the network and
the snapshot's own arrays.

Reference: the 13-DOF 2-3 upshift (paper section 3.3, :func:`build_shift` defaults): B1 holds
in 2nd gear (STUCK) before the inertia phase (~0.69 s, paper 3.3), C1 slides while it fills; by
1.0 s C1 has locked and the band has released. The definitions: shaft torque = k * twist + c *
twist rate (eq 1 of the paper's shaft model, ``Shaft.k`` / ``Shaft.c``); slip = omega_a -
omega_b (omega_b = 0 for a grounded element); mu = the element's friction model at |slip|;
torque = the constraint torque while STUCK, the sliding torque ``direction * capacity`` while
SLIPPING, 0 while OPEN."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.friction import LinearMu, TabulatedMu
from clutch_rig.network import replace_friction
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.state import ClutchState
from clutch_rig.studies.fourdof import fig4_network


@pytest.fixture(scope="module")
def run():
    net = build_shift(ShiftOptions()).network
    sim = Simulator(net, SolverOptions(dt=1e-4, record=False))
    states = []
    for t in (0.3, 0.6, 0.9, 1.0):
        sim.advance(t - sim.t)
        states.append(sim.state)
    return net, sim, states


def test_fields_follow_their_definitions(run) -> None:
    net, sim, states = run
    names = sim.asm.names
    seen = set()
    for st in states:
        w = dict(zip(names, st.omega.tolist(), strict=True))
        q = dict(zip(names, st.q.tolist(), strict=True))
        for i, sh in enumerate(net.shafts):
            tw = q[sh.a] - (q[sh.b] if sh.b is not None else 0.0)
            rate = w[sh.a] - (w[sh.b] if sh.b is not None else 0.0)
            assert st.shaft_torque[i] == pytest.approx(sh.k * tw + sh.c * rate, rel=1e-12,
                                                       abs=1e-9)
        for e, el in zip(net.frictions, st.elements, strict=True):
            assert el.name == e.name
            slip = w[e.a] - (w[e.b] if e.b is not None else 0.0)
            assert el.slip == slip
            assert el.mu == e.friction(abs(slip))
            seen.add(el.state)
            if el.state == ClutchState.STUCK:
                assert el.torque == el.tint and math.isfinite(el.tint) and el.direction == 0
                assert abs(el.tint) <= el.tst
            elif el.state == ClutchState.SLIPPING:
                assert el.direction in (1, -1) and math.isnan(el.tint)
                assert el.torque != 0.0 and np.sign(el.torque) == el.direction
            else:
                assert el.torque == 0.0 and el.direction == 0
        assert st.stuck == frozenset(el.name for el in st.elements
                                     if el.state == ClutchState.STUCK)
    assert ClutchState.STUCK in seen and ClutchState.SLIPPING in seen


def test_arrays_are_copies(run) -> None:
    _, sim, _ = run
    a, b = sim.state, sim.state
    assert a is not b
    for f in ("q", "omega", "alpha", "shaft_torque", "source_torque"):
        x, y = getattr(a, f), getattr(b, f)
        assert np.array_equal(x, y)
        x += 1.0  # writing into one snapshot changes neither the next one nor the simulator
        assert not np.array_equal(x, getattr(sim.state, f))
    assert repr(a.elements) == repr(b.elements) and a.t == b.t == sim.t  # (tint NaN != NaN)


@pytest.mark.parametrize("law", [
    LinearMu(0.13, -2e-4),  # falling (clamped at 0 beyond 650 rad/s)
    LinearMu(0.12, 3e-4),  # rising
    TabulatedMu((0.0, 5.0, 20.0, 60.0), (0.16, 0.14, 0.13, 0.125)),  # Fig 5's shape
], ids=["falling", "rising", "table"])
def test_mu_is_the_friction_law_at_the_slip(law) -> None:
    """The snapshot's mu (worked out by the compiled snapshot, physics/ksnap.py) is the element's
    friction model at |slip|, exactly, for each law the kernel knows, through stick-slip (the
    Fig 4 network: +-10 % apply pressure at 35.6 Hz, Table 1 otherwise)."""
    net = replace_friction(fig4_network(35.6), "clutch", friction=law)
    sim = Simulator(net, SolverOptions(dt=1e-3, record=False))
    e = net.frictions[0]
    seen = set()
    for _ in range(600):
        sim.advance(1e-3)
        st = sim.state
        el = st.elements[0]
        w = dict(zip(sim.asm.names, st.omega.tolist(), strict=True))
        slip = w[e.a] - (w[e.b] if e.b is not None else 0.0)
        assert el.slip == slip
        assert el.mu == law(abs(slip))
        seen.add(el.state)
    assert ClutchState.SLIPPING in seen
