"""The compiled passes that replaced numpy expressions (18 Dec 2026): the step matrices' products
run in a fixed order, so they are the same numbers whatever the BLAS kernel; the energy
bookkeeping's compiled pass agrees with the whole-array numpy formulas it replaced (kept here as
the reference: the quadratic hold's input work with Hermite speeds by 4-point Gauss quadrature,
docs/physics.md) to rounding."""

from __future__ import annotations

import numpy as np

from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.physics.recording import _SLIPPING, Recording, _gauss4, energy_terms
from clutch_rig.physics.stepmats import _mm
from clutch_rig.studies.fourdof import fig4_network


def test_products_sum_each_entry_in_order() -> None:
    rng = np.random.default_rng(3)
    for p, q, s in ((1, 1, 1), (7, 13, 5), (22, 13, 61), (0, 4, 3), (3, 0, 2)):
        A = rng.normal(size=(p, q)) * 10.0 ** rng.integers(-8, 8, size=(p, q))
        B = rng.normal(size=(q, s))
        got = _mm(A, B)
        want = np.zeros((p, s))
        for i in range(p):
            for j in range(s):
                acc = 0.0
                for k in range(q):
                    acc += float(A[i, k]) * float(B[k, j])
                want[i, j] = acc
        assert got.shape == (p, s)
        assert np.array_equal(got, want)
        # strided operands (the blocks of the Van Loan rows are column slices)
        wide = np.hstack([A, A])
        assert np.array_equal(_mm(wide[:, q:], B), want)


def _numpy_energy(asm, rec: Recording, A: np.ndarray):  # type: ignore[no-untyped-def]
    """The whole-array formulas of the energy bookkeeping before it was compiled."""
    net = asm.network
    ns = asm.n_sources
    t, q, w, U, UM, modes = rec.t, rec.q, rec.omega, rec.U, rec.UM, rec.modes
    ke = 0.5 * ((w * asm.J) * w).sum(axis=1)
    pe = 0.5 * ((q @ asm.K) * q).sum(axis=1)
    gx, gw = _gauss4()
    dt = np.diff(t)
    w0, w1, a0, a1 = w[:-1], w[1:], A[:-1], A[1:]
    u0, u1, um = U[:-1], U[1:], UM[1:]
    ub = 4.0 * um - 3.0 * u0 - u1
    uc = 2.0 * (u0 + u1) - 4.0 * um
    h = dt[:, None]
    p_in, p_fr, p_visc = (np.zeros(len(dt)) for _ in range(3))
    src = [net.index(s.node) for s in net.sources]
    sides = [(net.index(e.a), -1 if e.b is None else net.index(e.b)) for e in net.frictions]
    for x, wt in zip(gx, gw, strict=True):
        ws = ((2 * x**3 - 3 * x**2 + 1) * w0 + (x**3 - 2 * x**2 + x) * h * a0
              + (-2 * x**3 + 3 * x**2) * w1 + (x**3 - x**2) * h * a1)
        us = u0 + ub * x + uc * x * x
        pin = sum(us[:, jj] * ws[:, node] for jj, node in enumerate(src))
        pfr = np.zeros(len(dt))
        for j, (ia, ib) in enumerate(sides):
            rel = ws[:, ia] - (ws[:, ib] if ib >= 0 else 0.0)
            pfr += np.where(modes[:-1, j] == _SLIPPING, us[:, ns + j] * rel, 0.0)
        p_in += wt * pin
        p_fr += wt * pfr
        p_visc += wt * ((ws @ asm.C) * ws).sum(axis=1)
    zero = np.zeros(1)
    jump = np.where(dt == 0.0, ke[:-1] - ke[1:] + pe[:-1] - pe[1:], 0.0)
    return (ke, pe, np.concatenate([zero, np.cumsum(p_in * dt)]),
            np.concatenate([zero, np.cumsum(p_visc * dt)]),
            np.concatenate([zero, np.cumsum(p_fr * dt)]), np.concatenate([zero, np.cumsum(jump)]))


def test_energy_pass_agrees_with_the_whole_array_formulas() -> None:
    # Fig 4 at 88.5 Hz, mu_static 0.13 (paper section 2.3): stick-slip, so slipping and stuck
    # samples, zero-length event pairs and lock losses all occur
    sim = Simulator(fig4_network(88.5, mu_static=0.13), SolverOptions(dt=2e-3))
    sim.advance(0.6)
    res = sim.result()
    assert res.energy.lock_loss[-1] != 0.0
    rec = Recording(res.t, res.q, res.omega,
                    np.hstack([res.source_torque, _friction_inputs(sim)]), _mid_inputs(sim),
                    res.element_state, res.normal_force, res.tst, res.tint)
    got = energy_terms(sim.asm, rec, res.alpha)
    want = _numpy_energy(sim.asm, rec, res.alpha)
    scale = float(np.max(np.abs(res.energy.input_work)))
    for a, b in zip((got.kinetic, got.potential, got.input_work, got.viscous_dissipation,
                     got.friction_dissipation, got.lock_loss), want, strict=True):
        assert a.shape == b.shape
        assert np.max(np.abs(a - b)) <= 1e-12 * scale
    # and the result's own terms are the compiled pass's
    assert np.array_equal(got.input_work, res.energy.input_work)


def _friction_inputs(sim: Simulator) -> np.ndarray:
    rows = sim.recorded_rows()
    n2, m, ns = 2 * sim.asm.n, sim.asm.m, sim.asm.n_sources
    return rows[:, 1 + n2 + ns:1 + n2 + m]


def _mid_inputs(sim: Simulator) -> np.ndarray:
    rows = sim.recorded_rows()
    n2, m = 2 * sim.asm.n, sim.asm.m
    return np.ascontiguousarray(rows[:, 1 + n2 + m:1 + n2 + 2 * m])
