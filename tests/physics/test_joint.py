"""A trial lock configuration's physics in one compiled call (``physics.kernel.joint``, which
``Evaluator.joint`` gives the transitions' resolution).

Reference values: the trial configuration's speeds are the momentum-conserving projection of
the current ones, w_p = proj w (docs/physics.md, *Lock configurations*), here summed by a plain
loop in column order (the kernel's order, so the same numbers); the inputs, normal forces and
holding torques are the kernel's own input evaluation at the projected state
(``Evaluator.inputs`` / ``Evaluator.holding``); the exact constraint torques are linear,
Tint = tint_x X + tint_u u, taken with numpy's products (equal up to two summation orders,
Higham 2002, eq 3.5), and the paper's estimate (eqs 19-20) is ``Evaluator.tint``'s. The states
are the nominal 2-3 shift's (section 3.3.1) in its four lock configurations, each evaluated
with every trial set of stuck elements."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from clutch_rig.engine import Simulator
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.state import ClutchState

EPS = np.finfo(float).eps


def _shift_at(t: float, tint_method: str) -> Simulator:
    setup = build_shift(ShiftOptions(t_end=2.5, record=False,
                                     tint_method=tint_method))  # type: ignore[arg-type]
    sim = Simulator(setup.network, setup.solver)
    sim.advance(t)
    return sim


def _projected(proj: np.ndarray, X: np.ndarray, dof: int) -> np.ndarray:
    n = len(X) // 2
    w = np.zeros(n)
    if dof:
        for i in range(n):
            acc = 0.0
            for c in range(n):
                acc += float(proj[i, c]) * float(X[n + c])
            w[i] = acc
    return np.concatenate([X[:n], w])


@pytest.mark.parametrize("tint_method", ["exact", "paper"])
@pytest.mark.parametrize("t", [0.3, 0.6, 0.75, 1.5])
def test_joint_is_the_trial_configurations_physics(t: float, tint_method: str) -> None:
    sim = _shift_at(t, tint_method)
    k, ev = sim._k, sim._ev
    names = sim._names
    X = k.X.copy()
    alpha_prev = k.alpha.copy()
    seen = 0
    for r in range(len(names) + 1):
        for stuck in map(frozenset, itertools.combinations(range(len(names)), r)):
            modes, dirs = k.mode.copy(), k.dir.copy()
            for j in stuck:
                modes[j] = int(ClutchState.STUCK)
            got = ev.joint(sim.asm, sim.t, X, modes, dirs, k.ctl, names, stuck, alpha_prev)
            cfg = sim.asm.configuration(frozenset(names[j] for j in stuck))
            Xp = _projected(cfg.proj, X, cfg.dof)
            u, Fs, tst = ev.inputs(sim.t, Xp, modes, dirs, k.ctl, True)
            assert got.order == cfg.stuck_order
            assert np.array_equal(got.F, Fs)
            if tint_method == "paper":
                tint = ev.tint(Xp, u, alpha_prev, cfg)
                assert np.array_equal(got.tint, tint)
            else:
                tint = cfg.tint_x @ Xp + cfg.tint_u @ u
                bound = 2 * (Xp.size + u.size) * EPS * (np.abs(cfg.tint_x) @ np.abs(Xp)
                                                       + np.abs(cfg.tint_u) @ np.abs(u))
                assert got.tint.shape == tint.shape
                assert np.all(np.abs(got.tint - tint) <= bound), (got.tint - tint, bound)
            ev.holding(got.tint, Fs, tst, cfg)  # on the kernel's Tint: its signs pick the side
            assert np.array_equal(got.tst, tst)
            seen += 1
    assert seen == 2 ** len(names)


def test_joint_returns_new_arrays() -> None:
    """A resolution keeps the evaluations of several trials: none may share the kernel's
    scratch."""
    sim = _shift_at(0.6, "exact")
    k, ev = sim._k, sim._ev
    X = k.X.copy()
    a = ev.joint(sim.asm, sim.t, X, k.mode.copy(), k.dir.copy(), k.ctl, sim._names,
                 frozenset({1}), k.alpha.copy())
    before = (a.tint.copy(), a.F.copy(), a.tst.copy())
    b = ev.joint(sim.asm, sim.t, X, k.mode.copy(), k.dir.copy(), k.ctl, sim._names,
                 frozenset({0, 1}), k.alpha.copy())
    assert not any(np.shares_memory(x, y) for x in (a.tint, a.F, a.tst)
                   for y in (b.tint, b.F, b.tst))
    assert all(np.array_equal(x, y) for x, y in zip(before, (a.tint, a.F, a.tst), strict=True))
