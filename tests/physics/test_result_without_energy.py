"""``Simulator.result(energy=False)`` (the atlas' result): every array but the energy terms is the
full result's, bit for bit; the energy terms are NaN (not computed), never a stale number."""

from __future__ import annotations

import dataclasses

import numpy as np

from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.state import EventKind
from clutch_rig.studies.fourdof import fig4_network

_ENERGY = ("kinetic", "potential", "input_work", "viscous_dissipation", "friction_dissipation",
           "lock_loss")


def _check(sim: Simulator) -> None:
    full, lite = sim.result(), sim.result(energy=False)
    for f in dataclasses.fields(full):
        a, b = getattr(full, f.name), getattr(lite, f.name)
        if f.name == "energy":
            for k in _ENERGY:
                assert np.isnan(getattr(b, k)).all(), k
                assert getattr(b, k).shape == full.t.shape, k
                assert np.isfinite(getattr(a, k)).all(), k
        elif isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape, f.name
            assert np.array_equal(a, b, equal_nan=True), f.name
        else:
            assert a == b, f.name


def test_fig4_run_arrays_equal_without_energy() -> None:
    # Fig 4 at 88.5 Hz, mu_static 0.13: stick-slip, so several lock configurations (the
    # accelerations are grouped by configuration) -- paper section 2.3
    sim = Simulator(fig4_network(88.5, mu_static=0.13), SolverOptions(dt=2e-3))
    sim.advance(0.6)
    assert len({e.kind for e in sim.events}) >= 2
    _check(sim)


def test_shift_arrays_equal_without_energy() -> None:
    # the nominal 2-3 shift to past the C1 lock-up (1.6 s: configs/at13.yaml), coarse dt for speed
    setup = build_shift(ShiftOptions(t_end=1.8, dt=5e-4, event_tol=1e-6))
    sim = Simulator(setup.network, setup.solver)
    sim.advance(setup.t_end)
    assert any(e.element == "C1" and e.kind is EventKind.LOCK for e in sim.events)
    _check(sim)
