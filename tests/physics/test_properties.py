"""Randomised invariants of the engine (hypothesis): energy balance, stuck elements never
exceed their holding torque, stuck elements do not slip, events are ordered."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clutch_rig.engine import SolverOptions, simulate
from clutch_rig.network import network_from_dict
from clutch_rig.state import EventKind


def _net(J, k, c, F, amp, freq, mu_s, T, slope=0.0):
    return network_from_dict({
        "name": "random4",
        "inertias": [{"name": f"n{i}", "J": j} for i, j in enumerate(J)],
        "shafts": [{"name": "s01", "a": "n0", "b": "n1", "k": k[0], "c": c},
                   {"name": "s23", "a": "n2", "b": "n3", "k": k[1], "c": c}],
        "frictions": [{"name": "cl", "kind": "clutch", "a": "n1", "b": "n2",
                       "geometry": {"ro": 0.0635, "ri": 0.051, "surfaces": 10},
                       "friction": {"type": "linear", "mu0": 0.13, "slope": slope},
                       "mu_static": mu_s,
                       "normal_force": {"type": "fluctuation", "base": F, "amplitude_pct": amp,
                                        "frequency": freq}}],
        "sources": [{"name": "T1", "node": "n0", "torque": T[0]},
                    {"name": "T4", "node": "n3", "torque": T[1], "gain": -1.0}],
        "initial": {"omega": {"n0": 300.0, "n1": 300.0, "n2": 100.0, "n3": 100.0}}})


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(J=st.tuples(*[st.floats(0.05, 2.0)] * 4), k=st.tuples(*[st.floats(2e3, 5e4)] * 2),
       c=st.floats(0.0, 2.0), F=st.floats(2000.0, 8000.0), amp=st.floats(0.0, 25.0),
       freq=st.floats(10.0, 120.0), mu_s=st.floats(0.10, 0.16),
       T=st.tuples(st.floats(50.0, 250.0), st.floats(50.0, 250.0)),
       slope=st.sampled_from([0.0, 1e-4, -1e-4, -2e-4]))
def test_invariants(J, k, c, F, amp, freq, mu_s, T, slope):
    opts = SolverOptions(dt=5e-4)
    res = simulate(_net(J, k, c, F, amp, freq, mu_s, T, slope), 0.8, opts)
    assert res.energy.relative_error < 1e-5
    stuck = res.element_state[:, 0] == 2
    # |Tint| <= Tst while stuck. A break-away is located to event_tol in time, so its sample may
    # be past |Tint| = Tst by event_tol x d(|Tint| - Tst)/dt; that rate is estimated by the secant
    # from the preceding stuck sample (x3 for curvature within the step: a location error of
    # even 1e-7 s would exceed the allowance 30-fold).
    g = np.where(stuck, np.abs(res.tint[:, 0]) - res.tst[:, 0], -np.inf)
    allow = 1e-9 * np.abs(res.tst[:, 0]) + 1e-9
    prev = np.r_[False, stuck[:-1]] & stuck
    dt = np.diff(res.t, prepend=res.t[0])
    rate = np.zeros_like(g)
    ok = prev & (dt > 0)
    rate[ok] = np.maximum(0.0, (g[ok] - np.r_[0.0, g[:-1]][ok]) / dt[ok])
    allow += 3.0 * opts.event_tol * rate
    if stuck.any():
        assert np.all(g[stuck] <= allow[stuck]), np.max(g[stuck] - allow[stuck])
        assert np.max(np.abs(res.slip[stuck, 0])) < 1e-6
    times = [e.time for e in res.events]
    assert times == sorted(times)
    for e in res.events:
        if e.kind is EventKind.BREAK_AWAY:
            # located to event_tol: |Tint| - Tst is zero up to the same allowance as its sample
            i = int(np.nonzero(stuck & (res.t == e.time))[0][-1])
            assert abs(abs(e.tint) - e.tst) <= allow[i], (abs(e.tint) - e.tst, allow[i])
