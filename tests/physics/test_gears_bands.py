"""Gear constraints and band brakes inside the engine (what the 13-DOF powertrain relies on)."""

from __future__ import annotations

import math

import pytest

from clutch_rig.engine import Simulator, SolverOptions, simulate
from clutch_rig.network import network_from_dict
from clutch_rig.state import ClutchState, EventKind


def _geared():
    # A drives B through a fixed ratio omega_A = 3 omega_B (constraint omega_A - 3 omega_B = 0);
    # clutch B -> C engages a slower inertia
    return network_from_dict({
        "inertias": [{"name": "A", "J": 0.2}, {"name": "B", "J": 0.5}, {"name": "C", "J": 1.0}],
        "gears": [{"name": "g", "terms": [["A", 1.0], ["B", -3.0]]}],
        "frictions": [{"name": "cl", "kind": "clutch", "a": "B", "b": "C",
                       "geometry": {"ro": 0.1, "ri": 0.08, "surfaces": 2},
                       "friction": 0.12, "mu_static": 0.14, "normal_force": 4000.0}],
        "sources": [{"name": "TA", "node": "A", "torque": 30.0}],
        "initial": {"omega": {"A": 300.0, "B": 100.0, "C": 0.0}}})


def test_gear_constraint_sliding_and_locked():
    res = simulate(_geared(), 1.5, SolverOptions(dt=1e-3))
    w = res.omega
    assert w[:, 0] == pytest.approx(3 * w[:, 1], abs=1e-9)  # holonomic gear kept exactly
    assert [e.kind for e in res.events] == [EventKind.LOCK]
    Ts = 2 * (2 * (0.1**3 - 0.08**3) / (3 * (0.1**2 - 0.08**2))) * 0.12 * 4000  # eq 8
    k = 10  # sliding: the A-B pair has reflected inertia J_B + 9 J_A on B, torque 3 T_A - Ts
    assert res.alpha[k, 1] == pytest.approx((3 * 30.0 - Ts) / (0.5 + 9 * 0.2), rel=1e-9)
    assert res.alpha[k, 2] == pytest.approx(Ts / 1.0, rel=1e-9)
    # locked: one body J_B + 9 J_A + J_C on B under 3 T_A; the clutch carries J_C * alpha
    a_lock = 3 * 30.0 / (0.5 + 1.8 + 1.0)
    assert res.tint[-1, 0] == pytest.approx(1.0 * a_lock, rel=1e-9)
    assert res.alpha[-1, 0] == pytest.approx(3 * a_lock, rel=1e-9)
    assert res.energy.relative_error < 1e-8  # gear reactions do no work


def _band(direction: float, torque: float):
    return network_from_dict({
        "inertias": [{"name": "drum", "J": 0.05}],
        "frictions": [{"name": "B1", "kind": "band", "a": "drum", "b": "ground",
                       "geometry": {"radius": 0.0725, "wrap_angle_deg": 320,
                                    "energizing_direction": direction},
                       "friction": 0.12, "mu_static": 0.12, "normal_force": 100.0}],
        "sources": [{"name": "T", "node": "drum", "torque": torque}],
        "initial": {"omega": {"drum": 0.0}}})


BETA = math.radians(320.0)
T_EN = 0.0725 * 100 * (math.exp(0.12 * BETA) - 1)  # eq 28: 6.71 Nm
T_DE = 0.0725 * 100 * (1 - math.exp(-0.12 * BETA))  # eq 29: 3.53 Nm


@pytest.mark.parametrize(("torque", "holds"), [(6.0, True), (-6.0, False), (-3.0, True)])
def test_band_energized_and_de_energized(torque, holds):
    # the drum starts at rest on a held band; a positive torque is resisted in the energizing
    # direction (capacity eq 28), a negative one in the de-energizing direction (eq 29)
    sim = Simulator(_band(+1.0, torque), SolverOptions(dt=1e-3))
    sim.reset()
    sim.advance(0.2)
    st = sim.state.element("B1")
    if holds:
        assert st.state is ClutchState.STUCK
        assert st.tint == pytest.approx(torque, rel=1e-9)  # drum -> ground torque = applied
        assert st.tst == pytest.approx(T_EN if torque > 0 else T_DE, rel=1e-9)
    else:
        assert st.state is ClutchState.SLIPPING
        # slides the de-energizing way (negative): band torque -T_DE on the drum opposes it
        assert sim.state.alpha[0] == pytest.approx((torque + T_DE) / 0.05, rel=1e-9)


def test_band_starting_stuck_breaks_away_on_ramp():
    net = network_from_dict({
        "inertias": [{"name": "drum", "J": 0.05}],
        "frictions": [{"name": "B1", "kind": "band", "a": "drum", "b": None,
                       "geometry": {"radius": 0.0725, "wrap_angle_deg": 320},
                       "friction": 0.12, "mu_static": 0.12,
                       "normal_force": {"type": "ramp", "t0": 0.1, "t1": 0.3, "v0": 100.0,
                                        "v1": 0.0}}],
        "sources": [{"name": "T", "node": "drum", "torque": 5.0}],
        "initial": {"omega": {"drum": 0.0}, "stuck": ["B1"]}})
    res = simulate(net, 0.5, SolverOptions(dt=1e-3))
    kinds = [(e.kind, e.element) for e in res.events]
    assert kinds[0] == (EventKind.BREAK_AWAY, "B1")
    # energized capacity falls linearly with F: 5 Nm = T_EN * F/100 at F = 74.5 N
    t_break = 0.1 + 0.2 * (1 - 5.0 / T_EN)
    assert res.events[0].time == pytest.approx(t_break, abs=1e-8)
    assert res.events[-1].kind is EventKind.OPEN
    assert res.events[-1].time == pytest.approx(0.3, abs=1e-8)
