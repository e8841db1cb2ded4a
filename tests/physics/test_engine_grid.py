"""Many short ``advance`` calls (the real-time node's pattern) stay on the step grid.

Regression: t accumulated rounding over ~1e5 calls of ``advance(dt)``, fell off the grid by more
than the engine's tolerance and then took a sliver step plus an off-size step per call, each
needing a new matrix exponential (the sim node became ten times slower after ~7 s).
"""

from __future__ import annotations

import pytest

from clutch_rig import engine
from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.network import load_network, packaged_config


def test_many_short_advances_stay_on_the_step_grid(monkeypatch: pytest.MonkeyPatch) -> None:
    dt = 1e-4
    sim = Simulator(load_network(packaged_config("fourdof")), SolverOptions(dt=dt, record=False))
    sim.advance(1.0)  # past the lock-up (about 0.45 s): no events from here on
    off_size: list[float] = []
    real = engine.propagator

    def counting(asm, cfg, h, *args, **kw):  # type: ignore[no-untyped-def]
        if h != dt:
            off_size.append(h)
        return real(asm, cfg, h, *args, **kw)

    monkeypatch.setattr(engine, "propagator", counting)
    n = 70_000
    for _ in range(n):
        sim.advance(dt)
    # closed form: 1 s + n steps of dt end on the grid point (10_000 + n) dt
    assert sim.t == round((10_000 + n) * dt / dt) * dt
    assert off_size == []  # no sliver or off-size steps
