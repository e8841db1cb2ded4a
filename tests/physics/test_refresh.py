"""The state's refresh in one compiled call (``physics.kernel.refresh``, run by
``Simulator.set_overrides`` and after every transition) and the override rows it reads.

Reference values: the configuration's exact accelerations and constraint torques are linear in
the state and the inputs, alpha = acc_x X + acc_u u and Tint = tint_x X + tint_u u
(docs/physics.md, *Lock configurations*: the reduced equations of motion solved for the
accelerations and the Lagrange multipliers), here taken with numpy's products of the same
matrices; the inputs, normal forces and holding torques are the kernel's own input evaluation
(``Evaluator.inputs`` / ``Evaluator.holding``); the paper's estimate is eqs 19-20
(``Evaluator.tint``). The states are the nominal 2-3 shift's (section 3.3.1) in its four lock
configurations: C1 open and B1 stuck (t = 0.3 s), C1 slipping and B1 stuck (0.6 s), both
slipping (0.75 s), C1 stuck and B1 open (1.5 s)."""

from __future__ import annotations

import numpy as np
import pytest

from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.network import network_from_dict
from clutch_rig.physics.input_plan import InputPlan
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.state import ClutchState

EPS = np.finfo(float).eps


def _shift_at(t: float, tint_method: str = "exact") -> Simulator:
    setup = build_shift(ShiftOptions(t_end=2.5, record=False,
                                     tint_method=tint_method))  # type: ignore[arg-type]
    sim = Simulator(setup.network, setup.solver)
    sim.advance(t)
    return sim


def _expected(sim: Simulator) -> dict[str, np.ndarray]:
    k, cfg, ev = sim._k, sim._cfg, sim._ev
    X = k.X.copy()
    u, Fs, tst = ev.inputs(sim.t, X, k.mode, k.dir, k.ctl, not sim._state_free)
    alpha = cfg.acc_x @ X + cfg.acc_u @ u
    tint = ev.tint(X, u, k.alpha_prev if sim._ap_valid else alpha, cfg)
    ev.holding(tint, Fs, tst, cfg)
    return {"u": u, "F": Fs, "tst": tst, "alpha": alpha, "tint": tint}


def _close(got: np.ndarray, want: np.ndarray, Ax: np.ndarray, Au: np.ndarray, X: np.ndarray,
           u: np.ndarray) -> None:
    """Equal up to the rounding of two summation orders of Ax X + Au u (numpy's BLAS sums in
    its own order, the kernel in column order): the classical bound of a sum of N products,
    N eps sum |a x| per row, for each of the two (Higham 2002, eq 3.5), doubled. The terms
    are large against the sums here (angles ~1e3 rad times the stiff rows), so the bound is
    relative to the terms, not to the result."""
    n_terms = Ax.shape[1] + Au.shape[1]
    bound = 2 * n_terms * EPS * (np.abs(Ax) @ np.abs(X) + np.abs(Au) @ np.abs(u))
    assert got.shape == want.shape
    assert np.all(np.abs(got - want) <= bound), (got - want, bound)


@pytest.mark.parametrize("t, modes", [
    (0.3, (ClutchState.OPEN, ClutchState.STUCK)),
    (0.6, (ClutchState.SLIPPING, ClutchState.STUCK)),
    (0.75, (ClutchState.SLIPPING, ClutchState.SLIPPING)),
    (1.5, (ClutchState.STUCK, ClutchState.OPEN)),
])
def test_refresh_after_overrides_is_the_configurations_physics(t, modes):
    sim = _shift_at(t)
    assert tuple(ClutchState(int(v)) for v in sim._k.mode) == modes
    sim.set_overrides({"C1": 2.05e5, "B1": 2.9e5})
    want = _expected(sim)
    k = sim._k
    nk = len(sim._cfg.stuck_order)
    # the same compiled input evaluation and holding torques: the same numbers
    assert np.array_equal(k.u, want["u"])
    assert np.array_equal(k.F, want["F"])
    assert np.array_equal(k.tst, want["tst"])
    cfg = sim._cfg
    _close(k.alpha, want["alpha"], cfg.acc_x, cfg.acc_u, k.X, k.u)
    _close(k.tint_vec[:nk], want["tint"], cfg.tint_x, cfg.tint_u, k.X, k.u)
    # per element: the stuck ones' Tint, NaN for the others
    for j in range(len(k.mode)):
        if j in sim._cfg.stuck_order:
            assert k.tint_el[j] == k.tint_vec[sim._cfg.stuck_order.index(j)]
        else:
            assert np.isnan(k.tint_el[j])
    # the override is what the element's force now is (pressure x piston area)
    assert k.F[0] == 2.05e5 * sim._plan.areas[0]
    assert k.F[1] == 2.9e5 * sim._plan.areas[1]


def test_refresh_with_the_papers_estimate():
    """tint_method "paper": the estimate from the previous step's accelerations (eqs 19-20),
    the same compiled function the Python side calls, so the same numbers."""
    sim = _shift_at(0.6, "paper")
    sim.set_overrides({"C1": 2.05e5})
    want = _expected(sim)
    k = sim._k
    nk = len(sim._cfg.stuck_order)
    assert nk == 1
    assert np.array_equal(k.tint_vec[:nk], want["tint"])
    assert np.array_equal(k.tst, want["tst"])


def test_override_rows_set_again_and_restored():
    """A value set again on an overridden row changes only the stored force / value; restoring
    gives the rows as built; the rows always equal those of one override applied to a fresh plan
    (the 13-DOF shift's elements C1, B1 and its torque sources)."""
    setup = build_shift(ShiftOptions(t_end=0.1, record=False))
    sim = Simulator(setup.network, setup.solver)
    plan = sim._plan

    def fresh(el: dict[int, float], src: dict[int, float]) -> InputPlan:
        p = InputPlan(sim.asm)
        for j, v in el.items():
            p.override_element(j, v)
        for j, v in src.items():
            p.override_source(j, v)
        return p

    def same(a: InputPlan, b: InputPlan) -> bool:
        return all(np.array_equal(getattr(a, f), getattr(b, f))
                   for f in ("el_i", "el_f", "src_i", "src_f"))

    base = fresh({}, {})
    plan.override_element(0, 1.0e5)
    plan.override_element(0, 2.0e5)
    plan.override_source(1, 50.0)
    plan.override_source(1, 75.0)
    assert same(plan, fresh({0: 2.0e5}, {1: 75.0}))
    plan.override_element(0, None)
    plan.override_source(1, None)
    assert same(plan, base)
    plan.override_element(0, 3.0e5)
    assert same(plan, fresh({0: 3.0e5}, {}))
    plan.override_element(0, None)
    assert same(plan, base)


def test_refresh_with_a_source_on_the_locked_pair():
    """An override of a torque acting on a stuck clutch's own inertia moves its constraint
    torque at once (the inputs' part of Tint). Two inertias locked by a clutch, a torque on
    each: one body, alpha = (TA + TB) / (JA + JB), and the clutch carries into B what B's
    acceleration needs beyond TB, Tint = JB alpha - TB (Newton's second law for B)."""
    JA, JB, TB = 0.2, 1.0, -4.0
    net = network_from_dict({
        "inertias": [{"name": "A", "J": JA}, {"name": "B", "J": JB}],
        "frictions": [{"name": "cl", "kind": "clutch", "a": "A", "b": "B",
                       "geometry": {"ro": 0.1, "ri": 0.08, "surfaces": 2},
                       "friction": 0.12, "mu_static": 0.14, "normal_force": 4000.0}],
        "sources": [{"name": "TA", "node": "A", "torque": 30.0},
                    {"name": "TB", "node": "B", "torque": TB}],
        "initial": {"omega": {"A": 100.0, "B": 100.0}}})
    sim = Simulator(net, SolverOptions(dt=1e-3, record=False))
    sim.advance(0.01)
    assert sim.state.element("cl").state is ClutchState.STUCK
    for TA in (50.0, -20.0):
        sim.set_overrides({"TA": TA})
        alpha = (TA + TB) / (JA + JB)
        st = sim.state
        assert st.alpha == pytest.approx([alpha, alpha], rel=1e-12)
        assert st.element("cl").tint == pytest.approx(JB * alpha - TB, rel=1e-12)
