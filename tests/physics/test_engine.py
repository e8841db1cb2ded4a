"""Engine properties: exact propagator, energy balance, convergence, exact vs paper Tint,
three clutches in series, simultaneous locking, overrides and divergence."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from clutch_rig.assembly import assemble, propagator
from clutch_rig.engine import Simulator, SolverOptions, simulate
from clutch_rig.errors import InputValidationError, SolverDivergence, UnknownElementError
from clutch_rig.network import network_from_dict, replace_friction
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.profiles import Constant, Fluctuation
from clutch_rig.state import ClutchState, EventKind
from clutch_rig.studies.fourdof import fig4_network, fourdof_network


def test_propagator_exact_for_linear_inputs():
    asm = assemble(fourdof_network({"c1": 0.7, "c3": 0.3}))
    cfg = asm.configuration(frozenset())
    h = 2e-3
    p = propagator(asm, cfg, h)
    X0 = np.array([0.0, 0.013, 0.06, 0.0, 630, 631, 210, 209.0])
    u0, u1 = np.array([200.0, -180.0, -400.0]), np.array([230.0, -170.0, -460.0])
    X1 = p.P @ X0 + p.Q1 @ u0 + p.Q2 @ (u1 - u0)

    def f(t, x):
        u = u0 + (u1 - u0) * t / h
        return np.r_[x[4:], np.linalg.solve(asm.M, asm.S @ u - asm.K @ x[:4] - asm.C @ x[4:])]

    ref = solve_ivp(f, (0, h), X0, method="DOP853", rtol=1e-13, atol=1e-12).y[:, -1]
    assert np.max(np.abs(X1 - ref)) < 1e-9


def _damped_fig4(dt: float, tint_method: str = "exact"):
    net = fig4_network(35.6, overrides={"c1": 0.2, "c2": 0.1, "c3": 0.1, "c4": 0.5})
    return simulate(net, 0.9, SolverOptions(dt=dt, tint_method=tint_method))


def test_energy_balance_slide_lock_break():
    res = _damped_fig4(2e-4)
    kinds = {e.kind for e in res.events}
    assert {EventKind.LOCK, EventKind.BREAK_AWAY} <= kinds
    assert res.energy.viscous_dissipation[-1] > 0 and res.energy.friction_dissipation[-1] > 0
    assert np.all(np.diff(res.energy.friction_dissipation) >= -1e-9)
    # input work = stored + dissipated, to 1e-6 of the energy scale (issue 3 acceptance)
    assert res.energy.relative_error < 1e-6


def test_convergence_with_step():
    # sliding phase with +-10 % pressure fluctuation: the state at t = 0.3 s and the first lock
    # converge as dt shrinks (reference: dt = 2.5e-5); the quadratic input hold gives 4th order
    # for time-only inputs (here), the linear hold 2nd order
    def run(dt):
        sim = Simulator(fig4_network(35.6), SolverOptions(dt=dt))
        sim.advance(0.3)
        x = np.r_[sim.state.q, sim.state.omega]
        sim.advance(0.2)
        return x, sim.events[0].time

    ref_x, ref_t = run(2.5e-5)
    errs = []
    for dt in (8e-4, 4e-4, 2e-4):
        x, t_lock = run(dt)
        errs.append((np.max(np.abs(x - ref_x)), abs(t_lock - ref_t)))
    for (e_big, _), (e_small, _) in itertools.pairwise(errs):
        assert e_small < e_big / 3.0  # at least ~4x per halving (2nd order or better)
    assert errs[-1][0] < 2e-2 and errs[-1][1] < 1e-5  # state ~ 600 rad/s, 200 rad
    lin = []
    for dt in (4e-4, 2e-4):
        sim = Simulator(fig4_network(35.6), SolverOptions(dt=dt, input_hold="linear"))
        sim.advance(0.3)
        lin.append(np.max(np.abs(np.r_[sim.state.q, sim.state.omega] - ref_x)))
    assert 3.0 < lin[0] / lin[1] < 5.0  # linear hold: 2nd order


J3_TINT = 0.2  # J2 != J3: with Table 1's J2 == J3 the mean of eqs 19-20 cancels the lag exactly


def _locked_network(J3: float = J3_TINT):
    # the 4-DOF system starting stuck with an initial twist; Tst far above Tint (never breaks)
    net = fourdof_network({"mu_static": 1.0, "omega_lower": 630.0, "J3": J3})
    import dataclasses

    ini = dataclasses.replace(net.initial, equilibrium_mu=(), stuck=("clutch",),
                              angle=(("engine", 0.01), ("driveline", -0.02)))
    return dataclasses.replace(net, initial=ini)


def _locked_closed_form(t, J3: float = J3_TINT):
    # hand-written locked equations (eqs 5-7) of Table 1, solved by a dense matrix exponential;
    # Tint from the left-hand side balance with the *exact* acceleration
    J = np.array([0.2, 0.1 + J3, 3.0])
    K = np.array([[20600, -20600, 0], [-20600, 20600 + 4840, -4840], [0, -4840, 4840.0]])
    f = np.array([200.0, 0.0, -180.0])
    A = np.zeros((7, 7))
    A[:3, 3:6] = np.eye(3)
    A[3:6, :3] = -K / J[:, None]
    A[3:6, 6] = f / J
    x0 = np.array([0.01, 0.0, -0.02, 630, 630, 630, 1.0])
    out = []
    for ti in t:
        x = sla.expm(A * ti) @ x0
        q = x[:3]
        a2 = (-K[1] @ q + f[1]) / J[1]  # locked body 2/3 acceleration
        out.append(20600 * (q[0] - q[1]) - 0.1 * a2)  # eq 19 with the exact acceleration
    return np.array(out)


def test_exact_tint_vs_paper_estimate():
    errs = {}
    for dt in (2e-3, 1e-3, 5e-4, 2.5e-4):
        r_exact = simulate(_locked_network(), 0.1, SolverOptions(dt=dt))
        r_paper = simulate(_locked_network(), 0.1, SolverOptions(dt=dt, tint_method="paper"))
        ref = _locked_closed_form(r_exact.t[5:])
        e_exact = np.max(np.abs(r_exact.tint[5:, 0] - ref))
        e_paper = np.max(np.abs(r_paper.tint[5:, 0] - ref))
        errs[dt] = (e_exact, e_paper)
    amp = np.ptp(_locked_closed_form(np.linspace(0, 0.1, 400)))
    # exact constraint torque is right at any step (here 2e-3 s, 14 steps per 88 Hz period)
    assert errs[2e-3][0] < 1e-6 * amp
    # the paper estimate lags by one step: error O(dt), large at dt = 2e-3 ...
    assert errs[2e-3][1] > 0.05 * amp
    # ... and it converges to the exact torque as dt -> 0 (first order)
    assert errs[1e-3][1] < 0.6 * errs[2e-3][1]
    assert errs[2.5e-4][1] < 0.15 * errs[2e-3][1]
    print({k: (float(a), float(b), float(b / amp)) for k, (a, b) in errs.items()}, amp)


def test_paper_mean_is_exact_when_j2_equals_j3():
    # eqs 19-20: mean = (k1 d1 + k2 d2)/2 + (J3 - J2) alpha(t-1)/2, so Table 1's J2 = J3 = 0.1
    # cancels the lagged acceleration: the paper's estimate is then exact at any step
    r_exact = simulate(_locked_network(0.1), 0.1, SolverOptions(dt=2e-3))
    r_paper = simulate(_locked_network(0.1), 0.1, SolverOptions(dt=2e-3, tint_method="paper"))
    assert np.max(np.abs(r_exact.tint[5:, 0] - r_paper.tint[5:, 0])) < 1e-8


def _series_network():
    lam = {"type": "piecewise_linear"}
    return network_from_dict({
        "name": "series3",
        "inertias": [{"name": "A", "J": 1.0}, {"name": "B", "J": 0.5}, {"name": "C", "J": 0.5},
                     {"name": "D", "J": 0.5}],
        "shafts": [{"name": "dD", "a": "D", "b": "ground", "k": 0.0, "c": 0.5}],
        "frictions": [
            {"name": f"c{i}", "kind": "clutch", "a": a, "b": b,
             "geometry": {"ro": 0.1, "ri": 0.08, "surfaces": 2},
             "friction": {"type": "constant", "mu": 0.12}, "mu_static": 0.14,
             "normal_force": {**lam, "times": [t_on, t_on + 0.05, t_off, t_off + 0.1],
                              "values": [0.0, 9000.0, 9000.0, 1500.0]}}
            for i, (a, b, t_on, t_off) in enumerate(
                [("A", "B", 0.0, 2.0), ("B", "C", 0.3, 1.7), ("C", "D", 0.6, 1.4)], start=1)],
        "sources": [{"name": "TA", "node": "A", "torque": 100.0},
                    {"name": "TD", "node": "D", "torque": 20.0, "gain": -1.0}],
        "initial": {"omega": {"A": 200.0, "B": 150.0, "C": 100.0, "D": 80.0}}})


def _chain_tint(res, k):
    """Hand-derived constraint torques of a rigid chain A-B-C-D at sample k: within each group
    of stuck clutches the group accelerates as one body; the torque in a stuck clutch is the
    net external torque upstream of it minus upstream inertia times the group acceleration."""
    J = np.array([1.0, 0.5, 0.5, 0.5])
    w = res.omega[k]
    ext = np.array([100.0, 0.0, 0.0, -20.0 - 0.5 * w[3]])
    st = res.element_state[k]
    tq = res.element_torque[k]
    for j in range(3):  # sliding clutch torques act on their nodes
        if st[j] == 1:
            ext[j] -= tq[j]
            ext[j + 1] += tq[j]
    out = {}
    i = 0
    while i < 4:
        g = [i]
        while g[-1] < 3 and st[g[-1]] == 2:
            g.append(g[-1] + 1)
        a = ext[g].sum() / J[g].sum()
        for m in g[:-1]:
            up = g[: g.index(m) + 1]
            out[m] = ext[up].sum() - J[up].sum() * a
        i = g[-1] + 1
    return out


def test_three_clutches_in_series():
    res = simulate(_series_network(), 2.6, SolverOptions(dt=5e-4))
    for name in ("c1", "c2", "c3"):
        kinds = [e.kind for e in res.events_of(name)]
        assert EventKind.CLOSE in kinds and EventKind.LOCK in kinds, (name, kinds)
        assert EventKind.BREAK_AWAY in kinds, (name, kinds)
        # each slides before locking (closing at different times)
    closes = [res.events_of(n, EventKind.CLOSE)[0].time for n in ("c1", "c2", "c3")]
    assert closes == pytest.approx([0.0, 0.3, 0.6], abs=1e-9)
    stuck_samples = np.nonzero((res.element_state == 2).any(axis=1))[0]
    assert stuck_samples.size > 100
    worst = 0.0
    for k in stuck_samples[::7]:
        ref = _chain_tint(res, k)
        for j, v in ref.items():
            worst = max(worst, abs(res.tint[k, j] - v))
    assert worst < 1e-8
    # every break-away happens exactly at |Tint| = Tst, every lock with |Tint| <= Tst
    for e in res.events:
        if e.kind == EventKind.BREAK_AWAY:
            assert abs(e.tint) == pytest.approx(e.tst, rel=1e-6)
        if e.kind == EventKind.LOCK:
            assert abs(e.tint) <= e.tst * (1 + 1e-9)
    assert res.energy.relative_error < 1e-6


def test_two_clutches_lock_at_the_same_instant():
    branch = {"kind": "clutch", "a": "H", "geometry": {"ro": 0.1, "ri": 0.08, "surfaces": 2},
              "friction": 0.12, "mu_static": 0.15, "normal_force": 5000.0}
    net = network_from_dict({
        "inertias": [{"name": "H", "J": 1.0}, {"name": "X", "J": 0.4}, {"name": "Y", "J": 0.4}],
        "frictions": [{**branch, "name": "cx", "b": "X"}, {**branch, "name": "cy", "b": "Y"}],
        "sources": [{"name": "T", "node": "H", "torque": 30.0}],
        "initial": {"omega": {"H": 100.0, "X": 20.0, "Y": 20.0}}})
    res = simulate(net, 1.0, SolverOptions(dt=1e-3))
    locks = [e for e in res.events if e.kind == EventKind.LOCK]
    assert {e.element for e in locks} == {"cx", "cy"}
    assert locks[0].time == locks[1].time
    # closed form after lock: one body J = 1.8 with 30 Nm; each branch carries 0.4 * 30 / 1.8
    assert res.tint[-1] == pytest.approx([0.4 * 30 / 1.8] * 2, rel=1e-9)
    assert len(res.events) == 2


def test_overrides_open_close_and_validation():
    sim = Simulator(fourdof_network(), SolverOptions(dt=5e-4))
    sim.advance(0.1)
    sim.set_override("clutch", 0.0)
    ev = sim.advance(0.01)
    assert [e.kind for e in ev] == [EventKind.OPEN]
    assert sim.state.element("clutch").state is ClutchState.OPEN
    assert sim.state.element("clutch").torque == 0.0
    sim.set_override("clutch", None)
    ev = sim.advance(0.01)
    assert [e.kind for e in ev] == [EventKind.CLOSE]
    sim.set_override("T1", 250.0)
    sim.advance(0.001)
    assert sim.state.source_torque[0] == 250.0
    assert sim.overrides() == {"T1": 250.0}
    for bad in (float("nan"), float("inf"), -1.0):
        with pytest.raises(InputValidationError):
            sim.set_override("clutch", bad)
    with pytest.raises(InputValidationError):
        sim.set_override("T1", float("-inf"))
    with pytest.raises(UnknownElementError):
        sim.set_override("C9", 1.0)
    st = sim.state
    assert st.q.shape == (4,) and st.shaft_torque.shape == (6,)
    sim.reset()
    assert sim.t == 0.0 and sim.events == ()


def test_overrides_of_one_period_at_once():
    """``set_overrides`` (the rig's commands of one period) runs the same steps as the overrides
    set one by one, and a bad value among them changes nothing (the 13-DOF shift's C1 and B1
    pressures, the shift controller's two commands)."""
    setup = build_shift(ShiftOptions(t_end=1.0, record=False))
    one, many = (Simulator(setup.network, setup.solver) for _ in range(2))
    for sim in (one, many):
        sim.advance(0.6)  # C1 slipping, B1 stuck (the nominal shift: B1 breaks away at 0.69 s)
    one.set_override("C1", 2.1e5)
    one.set_override("B1", 3.0e5)
    many.set_overrides({"C1": 2.1e5, "B1": 3.0e5})
    one.advance(0.05)
    many.advance(0.05)
    assert np.array_equal(one.state.omega, many.state.omega)
    assert [(e.time, e.kind) for e in one.events] == [(e.time, e.kind) for e in many.events]
    assert many.overrides() == {"C1": 2.1e5, "B1": 3.0e5}
    for bad in ({"C1": 1.0e5, "B1": -1.0}, {"C1": 1.0e5, "C9": 1.0}):
        with pytest.raises((InputValidationError, UnknownElementError)):
            many.set_overrides(bad)
        assert many.overrides() == {"C1": 2.1e5, "B1": 3.0e5}


def test_divergence_is_reported():
    sim = Simulator(fourdof_network(), SolverOptions(dt=1e-3))
    sim.set_override("T1", 1e200)
    with pytest.raises(SolverDivergence):
        sim.advance(1.0)


def test_no_chattering_at_the_boundary():
    # mu_static == mu_kinetic (0.13): break-away starts at zero relative acceleration, the
    # worst case for re-lock chatter.  Consecutive transitions of one element are never closer
    # than a small fraction of the oscillation period.
    res = simulate(replace_friction(fourdof_network(), "clutch",
                                    normal_force=Fluctuation(Constant(6000.0), 10.0, 88.5)),
                   1.0, SolverOptions(dt=2e-4))
    times = [e.time for e in res.events]
    assert len(times) > 5
    assert min(np.diff(times)) > 1e-4
