"""The event functions that locate a lock and a break-away (``Evaluator.event_gd``, compiled as
``physics.kernel.event_gd``), against closed forms.

Reference: two inertias A and B joined by a clutch, a torque on each (Newton's second law for
each body). Stuck, they are one body: alpha = (TA + TB) / (JA + JB), and the clutch carries
into B what B's acceleration needs beyond TB, Tint = JB alpha - TB = (JB TA - JA TB) / (JA + JB);
its holding torque is Tst = mu_s Rm F times the surfaces (eq 8, Rm the mean friction radius
2 (ro^3 - ri^3) / (3 (ro^2 - ri^2))). Sliding with slip s = omega_A - omega_B > 0, the clutch
passes its kinetic torque Tk = mu Rm F x 2 from A to B: JA alpha_A = TA - Tk, JB alpha_B = TB +
Tk. The break-away function is |Tint| - Tst with derivative sgn(Tint) dTint/dt - dTst/dt, the
lock function -s with derivative -(alpha_A - alpha_B) (docs/physics.md, *Stick-slip as located
events*)."""

from __future__ import annotations

import numpy as np
import pytest

from clutch_rig.engine import Simulator, SolverOptions
from clutch_rig.network import network_from_dict
from clutch_rig.state import ClutchState, EventKind

JA, JB, TA, TB, F = 0.2, 1.0, 30.0, -4.0, 4000.0
RO, RI, MU, MU_S = 0.1, 0.08, 0.12, 0.14
RM = 2 * (RO**3 - RI**3) / (3 * (RO**2 - RI**2))


def _pair(wa: float, wb: float) -> Simulator:
    net = network_from_dict({
        "inertias": [{"name": "A", "J": JA}, {"name": "B", "J": JB}],
        "frictions": [{"name": "cl", "kind": "clutch", "a": "A", "b": "B",
                       "geometry": {"ro": RO, "ri": RI, "surfaces": 2},
                       "friction": MU, "mu_static": MU_S, "normal_force": F}],
        "sources": [{"name": "TA", "node": "A", "torque": TA},
                    {"name": "TB", "node": "B", "torque": TB}],
        "initial": {"omega": {"A": wa, "B": wb}}})
    return Simulator(net, SolverOptions(dt=1e-3, record=False))


def test_break_away_function_and_its_rate():
    sim = _pair(100.0, 100.0)
    assert sim.state.element("cl").state is ClutchState.STUCK
    k = sim._k
    m = len(k.u)
    du = np.zeros(m)
    du[0] = 250.0  # dTA/dt (N m/s): the inputs taken linear over a step
    g, dg = sim._ev.event_gd(sim._cfg, EventKind.BREAK_AWAY, 0, 1.0, k.X.copy(), k.u.copy(),
                             k.F.copy(), k.tst.copy(), k.alpha.copy(), du, 0.0)
    tint = (JB * TA - JA * TB) / (JA + JB)
    tst = 2 * MU_S * RM * F
    assert g == pytest.approx(abs(tint) - tst, rel=1e-12)
    assert dg == pytest.approx(JB / (JA + JB) * 250.0, rel=1e-12)  # sgn(Tint) = +1


def test_lock_function_and_its_rate():
    sim = _pair(120.0, 100.0)
    assert sim.state.element("cl").state is ClutchState.SLIPPING
    k = sim._k
    d = float(k.dir[0])
    assert d == 1.0
    g, dg = sim._ev.event_gd(sim._cfg, EventKind.LOCK, 0, d, k.X.copy(), k.u.copy(),
                             k.F.copy(), k.tst.copy(), k.alpha.copy(), np.zeros(len(k.u)), 0.0)
    tk = 2 * MU * RM * F
    assert g == pytest.approx(-(120.0 - 100.0), rel=1e-12)
    assert dg == pytest.approx(-((TA - tk) / JA - (TB + tk) / JB), rel=1e-12)
