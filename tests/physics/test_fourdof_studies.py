"""The paper's 4-DOF studies (Crowther et al. 2004, section 2.3, Figs 3-6)."""

from __future__ import annotations

import numpy as np
import pytest

from clutch_rig.engine import SolverOptions, simulate
from clutch_rig.state import ClutchState, EventKind
from clutch_rig.studies.fourdof import (
    PAPER,
    fig3,
    fig4_network,
    fig5_network,
    fig6_network,
    fourdof_network,
    measure_growth,
)


def test_initial_twist_is_equilibrium_at_mu_0881():
    # section 2.3: "initial angular displacement twist ... set for equilibrium with mu = 0.0881":
    # with mu fixed at 0.0881 the sliding system accelerates uniformly -- no oscillation
    net = fourdof_network({"mu0": 0.0881})
    res = simulate(net, 0.2, SolverOptions(dt=1e-3))
    tk = res.shaft_torque[:, :2]
    Tc = 10 * 0.0574774 * 0.0881 * 6000  # eq 8
    # closed form: k1 twist torque = (J2 T1 + J1 Tc)/(J1+J2), k2: (J4 Tc + J3 T4)/(J3+J4)
    assert tk[:, 0] == pytest.approx((0.1 * 200 + 0.2 * Tc) / 0.3, rel=1e-6)
    assert tk[:, 1] == pytest.approx((3.0 * Tc + 0.1 * 180) / 3.1, rel=1e-6)


def test_measure_growth_on_a_known_signal():
    t = np.arange(0, 1.0, 2e-4)
    y = 50 + 30 * t + 5 * np.exp(-1.3 * t) * np.sin(2 * np.pi * 40 * t + 0.3)
    fit = measure_growth(t, y, 1 / 40)
    assert fit.rate == pytest.approx(-1.3, rel=0.02)
    assert fit.frequency_hz == pytest.approx(40.0, rel=1e-3)


def test_fig3_growth_rates_match_eigenvalues():
    data = fig3(dt=2e-4)
    by_slope = {r["slope"]: r for r in data["runs"]}
    for slope in (1e-4, -1e-4):
        for mode in ("upper", "lower"):
            m = by_slope[slope]["modes"][mode]
            # issue 3 acceptance: measured envelope growth within 10 % of the eigenvalue real part
            assert m["relative_error"] < 0.10, (slope, mode, m)
            assert np.sign(m["measured_rate"]) == -np.sign(slope)
            assert m["cycles"] >= 8
    for mode in ("upper", "lower"):  # flat slope: undamped (Table 2 real part 0)
        assert abs(by_slope[0.0]["modes"][mode]["measured_rate"]) < 0.01
    # section 2.3 / Fig 3: initial sliding mu 0.13, 0.1719, 0.0881 -> lock order +, 0, -
    locks = [by_slope[s]["first_lock"] for s in (1e-4, 0.0, -1e-4)]
    assert locks == sorted(locks)


@pytest.mark.parametrize("freq", [35.6, 88.5])
def test_fig4_pressure_fluctuation_gives_stick_slip(freq):
    res = simulate(fig4_network(freq), 1.2, SolverOptions(dt=2e-4))
    ss = res.stick_slip("clutch")
    assert ss["break_aways"] >= 1 and ss["stuck_at_end"]
    # report beside the paper (section 2.3: about 0.15 s at 35.6 Hz, 0.12 s at 88.5 Hz)
    print(f"Fig 4 {freq} Hz: span {ss['span']:.4f} s (paper {PAPER['fig4_span'][freq]} s), "
          f"first lock {ss['first_lock']:.4f} s, {ss['break_aways']} break-aways")
    # main burst (first lock to the first lock that holds >= 0.03 s): this model gives 0.139 s
    # at 35.6 Hz and 0.124 s at 88.5 Hz (docs/physics.md); paper ~0.15 s and ~0.12 s
    expected = {35.6: 0.139, 88.5: 0.124}[freq]
    assert ss["burst_span"] == pytest.approx(expected, abs=0.003)
    assert ss["burst_span"] == pytest.approx(PAPER["fig4_span"][freq], abs=0.015)


def test_fig4_without_fluctuation_locks_once():
    res = simulate(fig4_network(None), 1.2, SolverOptions(dt=2e-4))
    assert [e.kind for e in res.events] == [EventKind.LOCK]
    assert res.element_state[-1, 0] == ClutchState.STUCK


def test_fig4_mu_static_study():
    spans = {}
    for mus in (0.13, 0.15):
        res = simulate(fig4_network(88.5, mu_static=mus), 1.2, SolverOptions(dt=2e-4))
        spans[mus] = res.stick_slip("clutch")
    # the paper: raising mu_static from 0.13 to 0.15 reduces the propensity to stick-slip
    assert spans[0.15]["break_aways"] < spans[0.13]["break_aways"]
    assert spans[0.15]["span"] < spans[0.13]["span"]


def test_fig5_judder_short_stick_one_break_away():
    res = simulate(fig5_network(), 1.0, SolverOptions(dt=2e-4))
    kinds = [e.kind for e in res.events]
    # paper Fig 5: "a short period of sticking, ... followed by a short period of slipping,
    # after which the plates stay locked"
    assert kinds == [EventKind.LOCK, EventKind.BREAK_AWAY, EventKind.LOCK]


def test_fig6_threshold_bracket():
    # smallest engine-torque fluctuation (35.6 Hz) with stick-slip: 33.0 % of T1 in this model
    # (found by clutch_rig.studies.fourdof.fig6_threshold); check both sides of it
    def breaks(a):
        return simulate(fig6_network(a), 1.2, SolverOptions(dt=5e-4)).stick_slip("clutch")

    assert breaks(31.0)["break_aways"] == 0
    assert breaks(35.0)["break_aways"] >= 1
