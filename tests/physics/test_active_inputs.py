"""The step's products read only the active inputs (kernel.active_inputs): every source and the
friction torque of each sliding element. A stuck or open element's torque is exactly 0 at the
step's start, midpoint and end, so leaving its columns out of the step matrices and of z drops
only terms a * 0.0 from every sum: the run is the same bit for bit as with every input kept."""

from __future__ import annotations

import numpy as np
import pytest

from clutch_rig import engine
from clutch_rig.assembly import assemble, propagator
from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.physics import kernel as kn
from clutch_rig.physics.input_plan import InputPlan
from clutch_rig.physics.stepmats import fused, partial_fused
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.state import ClutchState
from clutch_rig.studies.fourdof import fig4_network

SLIP = int(ClutchState.SLIPPING)
STUCK, OPEN = int(ClutchState.STUCK), int(ClutchState.OPEN)


def test_sources_and_sliding_elements_are_active():
    assert kn.active_inputs(3, [OPEN, STUCK], SLIP) == (0, 1, 2)
    assert kn.active_inputs(3, [SLIP, STUCK], SLIP) == (0, 1, 2, 3)
    assert kn.active_inputs(3, [OPEN, SLIP], SLIP) == (0, 1, 2, 4)
    assert kn.active_inputs(1, [SLIP, SLIP], SLIP) == (0, 1, 2)
    assert kn.active_inputs(0, [], SLIP) == ()


@pytest.mark.parametrize("quad", [True, False])
def test_step_matrices_of_the_active_inputs_are_rows_of_the_whole(quad):
    # the reference: the whole matrices' rows picked by numpy (z = [qr; v; u0; um; u1; qb],
    # Fp's [qr; v; u0; qb]); the partial step's matrices the same as the propagator's
    shift = build_shift(ShiftOptions(t_end=0.1)).network
    for net, stuck, act in ((shift, frozenset({"B1"}), (0, 1, 2)),
                            (shift, frozenset(), (0, 1, 2, 4)),
                            (fig4_network(35.6), frozenset({"clutch"}), (0, 1))):
        asm = assemble(net)
        cfg = asm.configuration(stuck)
        rows = np.array([asm.n + r for r in InputPlan(asm).rows], dtype=np.intp)
        r2, m = 2 * cfg.dof, asm.m
        a = np.asarray(act)
        for h in (1e-4, 3.7e-5):
            prop = propagator(asm, cfg, h, cache=False)
            Fz, Fp = fused(asm, prop, cfg, quad, False, rows, m, None)
            Fz_a, Fp_a = fused(asm, prop, cfg, quad, False, rows, m, None, act)
            keep_z = np.r_[np.arange(r2), r2 + a, r2 + m + a, r2 + 2 * m + a,
                           np.arange(r2 + 3 * m, Fz.shape[0])]
            keep_p = np.r_[np.arange(r2), r2 + a, np.arange(r2 + m, Fp.shape[0])]
            assert Fz_a.flags.c_contiguous and Fp_a.flags.c_contiguous
            assert np.array_equal(Fz_a, Fz[keep_z]) and np.array_equal(Fp_a, Fp[keep_p])
            Pz, Pp = partial_fused(asm, cfg, h, quad, False, rows, m, act)
            assert np.array_equal(Pz, Fz_a) and np.array_equal(Pp, Fp_a)


def _run(net, t_end, opts, monkeypatch, every):
    if every:
        monkeypatch.setattr(engine.kn, "active_inputs",
                            lambda ns, modes, slip: tuple(range(ns + len(modes))))
    sim = Simulator(net, opts)
    sim.advance(t_end)
    monkeypatch.undo()
    return sim.result(energy=False)


@pytest.mark.parametrize("case", ["fig4", "fig4 paper linear", "shift"])
def test_a_run_on_the_active_inputs_is_the_run_on_all_of_them(case, monkeypatch):
    if case == "fig4":  # slides, locks and breaks away (Fig 4 conditions, 35.6 Hz)
        net, t_end, opts = fig4_network(35.6), 0.6, SolverOptions(dt=1e-3)
    elif case == "fig4 paper linear":  # the paper's Tint estimate and the linear input hold
        net, t_end, opts = fig4_network(35.6), 0.6, SolverOptions(
            dt=1e-3, tint_method="paper", input_hold="linear")
    else:  # the shift's four events: C1 closes, B1 breaks away and opens, C1 locks
        s = build_shift(ShiftOptions(t_end=1.3, record=True))
        net, t_end, opts = s.network, 1.3, s.solver
    mine = _run(net, t_end, opts, monkeypatch, every=False)
    every = _run(net, t_end, opts, monkeypatch, every=True)
    assert len(mine.events) >= 3
    assert [(e.time, e.element, e.kind) for e in mine.events] == [
        (e.time, e.element, e.kind) for e in every.events]
    for f in ("t", "q", "omega", "alpha", "element_torque", "tint", "tst"):
        assert np.array_equal(getattr(mine, f), getattr(every, f), equal_nan=True), f
