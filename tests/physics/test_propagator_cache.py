"""The per-process configuration and propagator caches (clutch_rig.assembly) are keyed by content:
equal networks share them, a change of any matrix does not, the caches are bounded, and a run
from a warm cache is the cold run bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np

from clutch_rig import assembly
from clutch_rig.assembly import assemble, cache_info, clear_caches, propagator
from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.result import SimulationResult
from clutch_rig.studies.fourdof import fig4_network, fourdof_network

_FREE: frozenset[str] = frozenset()


def test_equal_networks_share_configurations_and_propagators():
    clear_caches()
    a1, a2 = assemble(fig4_network(35.6)), assemble(fig4_network(35.6))
    assert a1 is not a2 and a1.digest == a2.digest
    c1, c2 = a1.configuration(_FREE), a2.configuration(_FREE)
    assert c1 is c2
    assert propagator(a1, c1, 2e-3) is propagator(a2, c2, 2e-3)
    assert propagator(a1, c1, 1e-3) is not propagator(a1, c1, 2e-3)
    info = cache_info()
    assert info["propagator_hits"] == 2 and info["propagator_misses"] == 2


def test_different_matrices_are_different_entries():
    # the pressure frequency is an input (same matrices, same digest); a shaft's damping is not
    base = assemble(fig4_network(35.6))
    other_input = assemble(fig4_network(88.5))
    damped = assemble(fig4_network(35.6, overrides={"c1": 0.2}))
    assert other_input.digest == base.digest
    assert damped.digest != base.digest
    assert damped.configuration(_FREE) is not base.configuration(_FREE)
    assert not np.array_equal(damped.configuration(_FREE).acc_x, base.configuration(_FREE).acc_x)
    assert assemble(fourdof_network({"c1": 0.7})).digest != base.digest


def test_uncached_partial_steps_are_not_kept():
    clear_caches()
    asm = assemble(fig4_network(35.6))
    cfg = asm.configuration(_FREE)
    p = propagator(asm, cfg, 1.234e-4, cache=False)
    assert propagator(asm, cfg, 1.234e-4, cache=False) is not p
    assert cache_info()["propagators"] == 0


def test_the_caches_are_bounded(monkeypatch):
    clear_caches()
    monkeypatch.setattr(assembly._PROPAGATORS, "size", 3)
    asm = assemble(fig4_network(35.6))
    cfg = asm.configuration(_FREE)
    first = propagator(asm, cfg, 1e-3)
    for k in range(2, 7):
        propagator(asm, cfg, k * 1e-3)
    assert cache_info()["propagators"] == 3
    assert propagator(asm, cfg, 1e-3) is not first  # evicted (least recently used), rebuilt
    clear_caches()


def test_warm_run_equals_cold_run_bit_for_bit():
    net = fig4_network(35.6)
    opts = SolverOptions(dt=2e-3)

    def run() -> SimulationResult:
        sim = Simulator(net, opts)
        sim.advance(0.6)
        return sim.result()

    clear_caches()
    cold = run()
    misses = cache_info()["propagator_misses"]
    assert misses > 0
    warm = run()
    assert cache_info()["propagator_misses"] == misses  # no full-step propagator rebuilt
    assert cold.events == warm.events
    for f in dataclasses.fields(cold):
        a, b = getattr(cold, f.name), getattr(warm, f.name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b, equal_nan=True), f.name
    for k in ("kinetic", "input_work", "friction_dissipation", "lock_loss"):
        assert np.array_equal(getattr(cold.energy, k), getattr(warm.energy, k)), k
