"""The small one-job modules the Simulator delegates to: the input overrides
(physics/overrides.py), the same-instant transition count (physics/transitions.SameInstant), the
initial modes (physics/initial.initial_modes) and the divergence guard (physics/guard.py).

Reference values: the 4-DOF system of section 2 (configs/fourdof.yaml, Table 1: one friction
element; its input name is read from the network); the limits are the documented ones
(Simulator.set_override: values finite, an element's normal force >= 0; the speed bound
DEFAULT_SPEED_LIMIT = 1e5 rad/s of clutch_rig.divergence; SameInstant's limit: more than
``limit`` transitions at one instant is Zeno chatter); the slips are omega_a - omega_b of the
given speeds, worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_rig.engine import Simulator
from clutch_rig.errors import InputValidationError, SolverDivergence, UnknownElementError
from clutch_rig.physics.initial import initial_modes, slips
from clutch_rig.physics.transitions import SameInstant
from clutch_rig.state import ClutchState
from clutch_rig.studies.fourdof import fourdof_network


def test_overrides_checked_and_kept() -> None:
    net = fourdof_network()
    sim = Simulator(net)
    el = net.frictions[0].input_name
    for bad, why in ((math.nan, "finite"), (math.inf, "finite"), ("x", "not a number"),
                     (-1.0, ">= 0")):
        with pytest.raises(InputValidationError, match=why):
            sim.set_override(el, bad)  # type: ignore[arg-type]
    with pytest.raises(UnknownElementError, match="unknown input 'nope'"):
        sim.set_override("nope", 1.0)
    assert sim.overrides() == {}                       # nothing half-applied
    sim.set_override(el, 123.0)
    assert sim.overrides() == {el: 123.0}
    assert sim.state.element(net.frictions[0].name).normal_force == 123.0
    ov = sim.overrides()
    ov[el] = 5.0                                       # a copy
    assert sim.overrides() == {el: 123.0}
    sim.set_override(el, None)
    assert sim.overrides() == {}
    assert sim.state.element(net.frictions[0].name).normal_force == sim._force(0, sim.t)


def test_same_instant_counts_retries_and_stops_chatter() -> None:
    g = SameInstant(limit=3)
    g.note(0.5)
    assert not g.retry(0.5)            # the first transition at 0.5 is no retry
    g.note(0.5)
    assert g.retry(0.5) and not g.retry(0.6)
    g.note(0.5)
    g.note(0.5)                        # 3 repeats: the limit
    with pytest.raises(SolverDivergence, match=r"more than 3 transitions at t=0\.5 s"):
        g.note(0.5)
    g.note(0.7)                        # a new instant starts a new count
    assert g.count == 0 and not g.retry(0.7)
    g.clear()
    assert math.isnan(g.t) and g.count == 0


def test_initial_modes() -> None:
    w = np.array([630.0, 210.0, 100.0])
    side = [(0, 1), (1, 0), (2, -1), (0, 1)]
    s = slips(side, w)
    assert s == [420.0, -420.0, 100.0, 420.0]
    modes, dirs = initial_modes(("a", "b", "c", "d"), {"d"}, s, [1.0, 1.0, 0.0, 1.0])
    assert modes == [int(ClutchState.SLIPPING), int(ClutchState.SLIPPING),
                     int(ClutchState.OPEN), int(ClutchState.STUCK)]
    assert dirs == [1.0, -1.0, 1.0, 1.0]


def test_divergence_guard_names_the_reason() -> None:
    sim = Simulator(fourdof_network())
    guard, X = sim._guard, sim._k.X.copy()
    guard.check(X, 0.0)                 # the initial state is valid
    X[len(X) // 2] = 1e7                # beyond the 1e5 rad/s speed bound
    with pytest.raises(SolverDivergence, match=r"diverged at t=0.25 s: .*(energy|velocity)"):
        guard.check(X, 0.25)
    assert guard.energy(sim._k.X) > 0.0
