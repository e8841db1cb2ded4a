"""``stepmats.partial_fused`` (the step matrices of an event-location partial step, built without
a Propagator) equals ``fused(propagator(..., cache=False))`` bit for bit: the engine's partial
steps, and so every located event time, are unchanged by it."""

from __future__ import annotations

import numpy as np
import pytest

from clutch_rig.assembly import assemble, propagator
from clutch_rig.physics.input_plan import InputPlan
from clutch_rig.physics.stepmats import fused, partial_fused
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.studies.fourdof import fig4_network


def _cases():
    yield "fig4 free", fig4_network(35.6), frozenset()
    yield "fig4 locked", fig4_network(35.6), frozenset({"clutch"})
    shift = build_shift(ShiftOptions(t_end=0.1)).network
    yield "shift B1 stuck", shift, frozenset({"B1"})
    yield "shift free", shift, frozenset()


@pytest.mark.parametrize("quad", [True, False])
@pytest.mark.parametrize("paper", [False, True])
def test_partial_fused_is_fused_of_the_uncached_propagator(quad, paper):
    rng = np.random.default_rng(7)
    for name, net, stuck in _cases():
        asm = assemble(net)
        cfg = asm.configuration(stuck)
        rows = np.array([asm.n + r for r in InputPlan(asm).rows], dtype=np.intp)
        for h in (*rng.uniform(1e-7, 2e-3, 5), 0.0):
            a = partial_fused(asm, cfg, float(h), quad, paper, rows, asm.m)
            b = fused(asm, propagator(asm, cfg, float(h), cache=False), cfg, quad, paper, rows,
                      asm.m, None)
            for x, y in zip(a, b, strict=True):
                assert x.shape == y.shape and x.flags.c_contiguous, name
                assert np.array_equal(x, y), (name, h)
