"""The sliding direction in the element snapshot (``ElementSnapshot.direction``): +1 / -1 while
SLIPPING, 0 while STUCK or OPEN; the existing fields are unchanged.

Reference values: the 4-DOF system of section 2 (configs/fourdof.yaml, Table 1 and section 2.3:
drum and engine start at 630 rad/s, hub and driveline at 210 rad/s) slides with
omega_drum - omega_hub > 0 until it locks (Fig 3: the slip falls monotonically to 0), so the
direction is +1 before the lock and 0 after it; with the initial speeds swapped the slip starts
at 210 - 630 < 0 and, being continuous, keeps that sign until its first zero (the lock event), so
the direction is -1 there. Open: a step normal force 0 before 0.05 s (the element is OPEN)."""

from __future__ import annotations

import dataclasses

from clutch_rig.engine import ElementSnapshot, Simulator, SolverOptions
from clutch_rig.network import replace_friction
from clutch_rig.profiles import Step
from clutch_rig.state import ClutchState, EventKind
from clutch_rig.studies.fourdof import fourdof_network


def _swapped():
    net = fourdof_network()
    ini = dict(net.initial.omega)
    ini.update(engine=210.0, drum=210.0, hub=630.0, driveline=630.0)
    return dataclasses.replace(net, initial=dataclasses.replace(
        net.initial, omega=tuple(ini.items())))


def _run(net, t_end: float, dt: float = 1e-3):
    sim = Simulator(net, SolverOptions(dt=dt))
    snaps = []
    while sim.t < t_end - 1e-12:
        sim.advance(dt)
        snaps.append(sim.state.element("clutch"))
    return sim, snaps


def test_existing_fields_unchanged_and_direction_added():
    names = [f.name for f in dataclasses.fields(ElementSnapshot)]
    assert names == ["name", "state", "slip", "torque", "tst", "tint", "normal_force", "mu",
                     "direction"]


def test_direction_follows_the_slip_and_is_zero_when_stuck():
    sim, snaps = _run(fourdof_network(), 1.2)
    lock = [e for e in sim.events if e.kind is EventKind.LOCK]
    assert lock, "the Fig 3 run locks"
    before = [s for s in snaps if s.state is ClutchState.SLIPPING]
    after = [s for s in snaps if s.state is ClutchState.STUCK]
    assert len(before) > 100 and len(after) > 10
    for s in before:
        assert s.direction == 1 and s.slip > 0.0 and s.torque > 0.0
    for s in after:
        assert s.direction == 0


def test_direction_negative_when_the_hub_is_faster():
    sim, snaps = _run(_swapped(), 0.3)
    first = min((e.time for e in sim.events), default=float("inf"))
    sliding = [s for s in snaps if s.state is ClutchState.SLIPPING]
    assert len(sliding) > 100
    for s in sliding[: int(min(first, 0.3) / 1e-3) - 1]:
        assert s.direction == -1 and s.slip < 0.0 and s.torque < 0.0


def test_direction_zero_while_open():
    net = replace_friction(fourdof_network(), "clutch", normal_force=Step(0.05, 0.0, 6000.0))
    sim, snaps = _run(net, 0.1)
    opened = snaps[:40]  # t = 0.001 .. 0.040 s, before the step at 0.05 s
    assert all(s.state is ClutchState.OPEN and s.direction == 0 for s in opened)
    assert [e.kind for e in sim.events][:1] == [EventKind.CLOSE]
    assert all(s.direction == 1 for s in snaps[55:])  # closed at 0.05 s, sliding 630 -> 210
