"""The full-throttle 2-3 upshift (paper section 3.3) with the calibrated assumed inputs.

Paper values: torque phase starts about 0.45 s, band slips (inertia phase) about 0.69 s, C1 fully
engaged about 1.22 s (we require +-0.03 s), apply-pressure ramp at 1.28 s; no stick-slip with the
positive curve and no added oscillation (3.3.2); damped 3rd-gear shuffle 10.3 Hz after engagement.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from clutch_rig.engine import Simulator
from clutch_rig.powertrain.shift import (
    B1_INPUT,
    C1_INPUT,
    TURBINE_INPUT,
    Phase,
    ShiftOptions,
    build_shift,
    parse_burst,
    parse_oscillation,
    phase_of,
    run_shift,
)
from clutch_rig.state import EventKind
from clutch_rig.studies.at13 import shuffle_after_lock


@pytest.fixture(scope="module")
def nominal():
    rep, res, sim = run_shift(ShiftOptions(dt=1e-4))
    return rep, res, sim


def test_nominal_event_times(nominal) -> None:
    rep, _, _ = nominal
    assert rep.torque_phase_start == pytest.approx(0.45, abs=0.03)
    assert rep.inertia_phase_start == pytest.approx(0.69, abs=0.03)
    assert rep.band_first_slip == rep.inertia_phase_start   # the band slips forwards, no flare
    assert rep.lockup == pytest.approx(1.22, abs=0.03)
    assert rep.first_lock == rep.lockup          # one lock, never slips again
    assert rep.c1_break_aways == 0               # paper 3.3.2: no stick-slip, positive curve


def test_nominal_energy_balance_closes(nominal) -> None:
    _, res, _ = nominal   # input work = stored + viscous + friction + lock losses
    assert res.energy.relative_error < 1e-6


def test_pressure_ramp_at_1_28() -> None:
    p = build_shift(ShiftOptions()).inputs[C1_INPUT]
    slope_before = (p(1.27) - p(1.26)) / 0.01
    slope_after = (p(1.30) - p(1.29)) / 0.01
    assert slope_after > 10 * slope_before                       # the final ramp starts at 1.28
    assert p(1.2799) < p(1.2801) < p(1.2799) + 0.01 * (p(1.38) - p(1.28))
    moved = build_shift(ShiftOptions(ramp_at=1.58)).inputs[C1_INPUT]
    assert moved(1.30) < p(1.30) and moved(1.60) > moved(1.57)


def test_after_lock_ends_in_third_gear(nominal) -> None:
    _rep, _res, sim = nominal
    s = sim.state
    assert phase_of(s) is Phase.THIRD
    i = s.coordinate_names.index
    for name in ("drum", "c1_hub", "forward_sun", "reverse_sun", "carrier", "ring"):
        assert s.omega[i(name)] == pytest.approx(s.omega[i("turbine")], rel=0.02)
    assert s.element(B1_INPUT).normal_force == 0.0


def test_shuffle_after_engagement_vs_modal_and_paper(nominal) -> None:
    from clutch_rig.powertrain.modes import gear_modes

    rep, res, _ = nominal
    f_run = shuffle_after_lock(res, float(rep.lockup))
    modal = min((m for m in gear_modes("3", damping=True).modes if m.frequency_hz > 3),
                key=lambda m: m.frequency_hz).frequency_hz
    assert f_run == pytest.approx(modal, rel=0.03)     # run vs damped modal value
    assert f_run == pytest.approx(10.3, rel=0.06)      # paper: 10.3 Hz


def test_phase_sequence_through_the_simulator_api() -> None:
    setup = build_shift(ShiftOptions(dt=2e-4, record=False, t_end=1.4))
    sim = Simulator(setup.network, setup.solver)
    seen: list[Phase] = []
    while sim.t < setup.t_end - 1e-9:
        sim.advance(0.005)
        ph = phase_of(sim.state)
        if not seen or seen[-1] is not ph:
            seen.append(ph)
    # a band that re-sticks for a moment would repeat TORQUE/INERTIA; the order must hold
    order = [p for i, p in enumerate(seen) if p not in seen[:i]]
    assert order == [Phase.SECOND, Phase.TORQUE, Phase.INERTIA, Phase.THIRD]


def test_overrides_take_over_the_inputs() -> None:
    setup = build_shift(ShiftOptions(dt=2e-4, record=False))
    sim = Simulator(setup.network, setup.solver)
    sim.advance(0.5)
    sim.set_override(C1_INPUT, 0.0)            # controller holds C1 released: stays in 2nd
    sim.set_override(B1_INPUT, 1.0e6)
    sim.set_override(TURBINE_INPUT, 250.0)
    sim.advance(0.5)
    s = sim.state
    assert phase_of(s) is Phase.SECOND
    assert s.source_torque[0] == pytest.approx(250.0)
    sim.set_override(C1_INPUT, None)           # back to the built-in profiles
    sim.set_override(B1_INPUT, None)
    sim.advance(0.8)
    assert phase_of(sim.state) in (Phase.INERTIA, Phase.THIRD)


def test_cli_parsers() -> None:
    assert parse_oscillation("2.5@80") == (2.5, 80.0)
    assert parse_burst("200@80:1.1:0.25") == (200.0, 80.0, 1.1, 0.25)
    with pytest.raises(ValueError):
        parse_burst("200@80")


def test_shift_cli_json_and_result_file(tmp_path, capsys) -> None:
    from clutch_rig.commands import shift as cmd

    parser = argparse.ArgumentParser()
    cmd.register(parser.add_subparsers())
    args = parser.parse_args(["shift", "--friction", "positive", "--t-end", "1.3", "--dt", "2e-4",
                              "--json", "--quiet", "--out", str(tmp_path)])
    assert args.func(args) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("torque_phase_start", "inertia_phase_start", "lockup", "stick_slip"):
        assert key in data
    assert data["lockup"] == pytest.approx(1.22, abs=0.03)
    assert all({"time", "element", "kind", "tint", "tst"} <= set(e) for e in data["stick_slip"])
    assert (tmp_path / "result.npz").exists() and (tmp_path / "shift.json").exists()


def test_negative_curve_no_damping_grows_in_torque_phase() -> None:
    """Fig 13: negative curve, damping removed -> judder grows over the torque phase; drum and
    hub spectra peak at modes of the 2nd-gear configuration (ours: hub 109/140 Hz, drum 490 Hz;
    paper: hub 117 and 195 Hz, drum 195 Hz -- see docs/at13.md)."""
    from clutch_rig.studies.at13 import growth_ratio, spectrum_peaks, uniform

    opts = ShiftOptions(friction="negative", damping=False, dt=5e-5, t_end=0.75)
    rep, res, _ = run_shift(opts)
    t1 = float(rep.band_first_slip or 0.69)      # B1 held until its first slip
    _grid, ip = uniform(res, 0.455, t1, 5e-5)
    hub = ip(res.alpha[:, res.coord("c1_hub")])
    drum = ip(res.alpha[:, res.coord("drum")])
    growth_neg = growth_ratio(hub, 5e-5)
    assert growth_neg > 1.3
    hub_f = [p["frequency_hz"] for p in spectrum_peaks(hub, 5e-5, 3, fmin=50)]
    drum_f = [p["frequency_hz"] for p in spectrum_peaks(drum, 5e-5, 3, fmin=50)]
    assert any(abs(f - 109.4) < 8 or abs(f - 140.2) < 8 for f in hub_f[:2]), hub_f
    assert any(abs(f - 489.9) < 25 or abs(f - 140.2) < 8 for f in drum_f[:2]), drum_f
    # the positive curve without damping: no such growth over the same window
    _rep_p, res_p, _ = run_shift(ShiftOptions(friction="positive", damping=False, dt=5e-5,
                                             t_end=0.75))
    _, ipp = uniform(res_p, 0.455, t1, 5e-5)
    growth_pos = growth_ratio(ipp(res_p.alpha[:, res_p.coord("c1_hub")]), 5e-5)
    assert growth_neg > 1.25 * growth_pos


def test_117hz_pressure_oscillation_finishes() -> None:
    """Paper: at 117 Hz the solver could not finish the shift; ours must."""
    rep, _, sim = run_shift(ShiftOptions(pressure_oscillation=(2.5, 117.0), dt=2e-4,
                                         record=False))
    assert sim.t == pytest.approx(2.5)
    assert rep.lockup is not None and np.isfinite(sim.state.omega).all()


def test_moved_ramp_negative_curve_with_burst_stick_slip() -> None:
    """Fig 19 case: ramp at 1.58 s, negative curve, 200 kPa 80 Hz burst.  Paper: lock 1.291,
    break-away 1.294, re-lock 1.297 s.  Ours (slope -1e-4): lock, repeated break-away, final
    lock -- reported beside the paper in docs/at13.md."""
    from clutch_rig.studies.at13 import BURST

    rep, _, _ = run_shift(ShiftOptions(friction="negative", ramp_at=1.58, pressure_burst=BURST,
                                       dt=1e-4, record=False))
    c1 = [e for e in rep.stick_slip_events if e.element == C1_INPUT]
    assert c1[0].kind == EventKind.LOCK and 1.2 < c1[0].time < 1.35
    assert rep.c1_break_aways >= 1                 # stick-slip occurs, as in the paper
    assert c1[-1].kind == EventKind.LOCK and rep.lockup is not None
    for e in c1:
        if e.kind == EventKind.BREAK_AWAY:
            assert abs(e.tint) >= e.tst * (1 - 1e-6)   # breaks exactly at |Tint| = Tst


def test_positive_curve_turbine_oscillation_closest_approach() -> None:
    """Fig 20 case: positive curve, burst, ramp 1.58 s, 10 % turbine-torque oscillation at the
    turbine's speed.  Paper: no stick-slip, |Tint| very close to Tst at 1.32 s."""
    from clutch_rig.studies.at13 import BURST

    rep, _, _ = run_shift(ShiftOptions(friction="positive", ramp_at=1.58, pressure_burst=BURST,
                                       turbine_oscillation=10.0, dt=1e-4))
    assert rep.c1_break_aways == 0
    ca = rep.closest_approach
    assert ca is not None
    assert ca["ratio"] > 0.9                      # close to slipping ...
    assert ca["margin"] > 0                       # ... but holds
    assert 1.2 < ca["time"] < 1.6


def test_engine_agrees_with_independent_bdf_reference() -> None:
    """The same model integrated by scipy BDF (powertrain/reference.py, events located by
    solve_ivp) gives the same band-slip and lock-up times as the engine."""
    from clutch_rig.powertrain.reference import solve_bdf

    setup = build_shift(ShiftOptions(dt=1e-4, record=False, t_end=1.3))
    sim = Simulator(setup.network, setup.solver)
    sim.advance(1.3)
    eng = {(e.element, e.kind.value): e.time for e in reversed(sim.events)}
    ref = solve_bdf(setup.network, 1.3, rtol=1e-6, atol=1e-8)
    bdf = {(el, k): t for t, el, k in reversed(ref.events)}
    for key in (("C1", "CLOSE"), ("B1", "BREAK_AWAY"), ("C1", "LOCK")):
        assert eng[key] == pytest.approx(bdf[key], abs=2e-4), key


def test_turbine_oscillation_command_follows_turbine_angle() -> None:
    from types import SimpleNamespace

    setup = build_shift(ShiftOptions(turbine_oscillation=10.0))
    assert setup.turbine_command is not None
    net = setup.network
    n = len(net.coordinate_names)
    i = net.index("turbine")
    q, w = np.zeros(n), np.zeros(n)
    w[i] = 500.0
    base = net.source(TURBINE_INPUT).model(500.0)
    for theta, factor in ((0.0, 1.0), (np.pi / 2, 1.1), (3 * np.pi / 2, 0.9)):
        q[i] = theta
        cmd = setup.turbine_command(SimpleNamespace(q=q, omega=w))  # type: ignore[arg-type]
        assert cmd == pytest.approx(base * factor)


def test_study_at13_runner_writes_png_and_json(tmp_path, capsys) -> None:
    from clutch_rig.commands import at13_study

    args = argparse.Namespace(figure="fig15", out=str(tmp_path), quiet=True)
    assert at13_study.run(args) == 0
    data = json.loads((tmp_path / "at13_fig15.json").read_text())
    assert data["burst"] == [200.0, 80.0, 0.95, 0.25]
    assert (tmp_path / "at13_fig15.png").stat().st_size > 1000
    capsys.readouterr()


def test_cli_study_at13_route(tmp_path, capsys) -> None:
    from clutch_rig.cli import main

    assert main(["study", "at13", "fig15", "--out", str(tmp_path), "--quiet"]) == 0
    assert (tmp_path / "at13_fig15.png").exists()
    assert main(["study", "fourdof", "fig15", "--out", str(tmp_path)]) == 2   # not a 4-DOF figure
    capsys.readouterr()
