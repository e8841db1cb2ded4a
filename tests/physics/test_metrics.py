"""Shift-quality metrics (clutch_rig.metrics, docs/metrics.md): closed forms and hand-computed
values, the engine's own energy bookkeeping, the 2-3 shift report, and bag == result."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clutch_rig import metrics as mt
from clutch_rig.engine import SolverOptions, simulate
from clutch_rig.state import EventKind
from clutch_rig.studies.fourdof import fig4_network

SL, ST, OP = mt.SLIPPING, mt.STUCK, mt.OPEN


def _el(t: np.ndarray, state: np.ndarray, slip: np.ndarray | None = None,
        torque: np.ndarray | None = None, tst: np.ndarray | None = None,
        tint: np.ndarray | None = None) -> mt.ElementTrace:
    z = np.zeros_like(t)
    return mt.ElementTrace(t, state, z if slip is None else slip, z if torque is None else torque,
                          z if tst is None else tst, np.full_like(t, np.nan) if tint is None
                          else tint)


def test_energy_closed_form_linear_slip_decay() -> None:
    # T = 200 Nm while slip falls linearly 100 -> 0 rad/s over 0.5 s, then stuck:
    # E = int T s dt = T s0 tau / 2 = 200 * 100 * 0.5 / 2 = 5000 J; peak power T s0 = 20 kW.
    # The trapezoid rule is exact for this linear integrand.  Area 0.01 m^2 -> 5e5 J/m^2.
    t = np.linspace(0.0, 1.0, 1001)
    slip = np.clip(100.0 * (1.0 - t / 0.5), 0.0, None)
    state = np.where(t < 0.5, SL, ST)
    el = _el(t, state, slip, np.full_like(t, 200.0))
    e = mt.energy_metrics(el, area=0.01)
    assert e["dissipated_energy"] == pytest.approx(5000.0, rel=1e-12)
    assert e["peak_slip_power"] == pytest.approx(20000.0, rel=1e-12)
    assert e["dissipated_energy_per_area"] == pytest.approx(5e5, rel=1e-12)
    assert e["peak_slip_power_per_area"] == pytest.approx(2e6, rel=1e-12)
    assert math.isnan(mt.energy_metrics(el)["dissipated_energy_per_area"])


def test_energy_matches_engine_friction_dissipation() -> None:
    # Independent reference: the engine integrates the friction dissipation itself (energy
    # balance terms, clutch_rig.result.EnergyTerms); the 4-DOF has one friction element, so its
    # final friction_dissipation is the clutch's energy.  Measured agreement at dt 1e-3: 3e-4.
    res = simulate(fig4_network(88.5, mu_static=0.13), 0.6, SolverOptions(dt=1e-3))
    e = mt.energy_metrics(mt.trace_from_result(res).elements["clutch"])
    assert e["dissipated_energy"] == pytest.approx(res.energy.friction_dissipation[-1], rel=2e-3)
    # friction area of the 4-DOF clutch (Table 1): Ns pi (ro^2 - ri^2) = 10 pi (0.0635^2 - 0.051^2)
    area = mt.friction_area(fig4_network(None).friction("clutch").geometry)
    assert area == pytest.approx(10 * math.pi * (0.0635**2 - 0.051**2), rel=1e-12)


def _events(*spec: tuple[float, str]) -> tuple[mt.TraceEvent, ...]:
    return tuple(mt.TraceEvent(t, "C1", EventKind(k), 0.0, 0.0) for t, k in spec)


def test_stick_slip_hand_counted() -> None:
    # Hand-made history: lock 1.00, break 1.01, lock 1.02, break 1.03, lock 1.10, stuck to 1.5.
    # locks 3, break-aways 2, span 1.10 - 1.00 = 0.10 s; the main burst ends at the first lock
    # followed by >= 30 ms without a transition = 1.10 -> burst span 0.10 s.
    t = np.array([0.9, 1.0, 1.005, 1.01, 1.02, 1.025, 1.03, 1.1, 1.2, 1.5])
    state = np.array([SL, ST, ST, SL, ST, ST, SL, ST, ST, ST])
    tst = np.array([0, 100, 100, 0, 100, 100, 0, 300, 300, 300], dtype=float)
    tint = np.array([np.nan, 90, -95, np.nan, 60, 70, np.nan, 250, 280, 200])
    ev = _events((1.0, "LOCK"), (1.01, "BREAK_AWAY"), (1.02, "LOCK"), (1.03, "BREAK_AWAY"),
                 (1.1, "LOCK"))
    s = mt.stick_slip_metrics(_el(t, state, tst=tst, tint=tint), ev, "C1")
    assert s["locks"] == 3 and s["break_aways"] == 2 and s["stick_slip"] == 1
    assert s["stick_slip_span"] == pytest.approx(0.10)
    assert s["stick_slip_burst_span"] == pytest.approx(0.10)
    # margins Tst - |Tint| on the stuck samples: 10, 5, 40, 30, 50, 20, 100 -> min 5 Nm
    assert s["min_holding_margin"] == pytest.approx(5.0)
    # without a lock: no span, no margin, no stick-slip
    none = mt.stick_slip_metrics(_el(t, np.full(t.size, SL)), (), "C1")
    assert none["locks"] == 0 and none["stick_slip"] == 0 and math.isnan(none["stick_slip_span"])


def test_torque_dip_and_overshoot_hand_computed() -> None:
    # Output torque 400 Nm before the shift (t < 1), a dip to 300 at t = 1.5, a spike to 450 at
    # t = 2.05, back to 380: pre level 400 -> dip 100 Nm (25 %), overshoot 50 Nm (12.5 %).
    t = np.linspace(0.0, 3.0, 3001)
    y = np.interp(t, [0, 1, 1.5, 2.0, 2.05, 2.1, 3.0], [400, 400, 300, 380, 450, 380, 380])
    d = mt.torque_dip_metrics(t, y, 1.0, 2.5, 0.05)
    assert d["output_torque_pre"] == pytest.approx(400.0)
    assert d["output_torque_dip"] == pytest.approx(100.0)
    assert d["output_torque_dip_pct"] == pytest.approx(25.0)
    assert d["output_torque_overshoot"] == pytest.approx(50.0)
    assert d["output_torque_overshoot_pct"] == pytest.approx(12.5)


def test_jerk_of_a_sine_acceleration() -> None:
    # a = A sin(w t), A = 2 m/s^2, f = 5 Hz: j = A w cos(w t); peak A w = 20 pi = 62.83 m/s^3,
    # RMS over whole half-periods A w / sqrt(2).  Central differences at h = 1e-4 s err by
    # (w h)^2 / 6 = 1.6e-6 relative.
    t = np.arange(0.0, 1.0 + 5e-5, 1e-4)
    aw = 2.0 * 2 * math.pi * 5.0
    j = mt.jerk_metrics(t, 2.0 * np.sin(2 * math.pi * 5.0 * t), 0.05, 0.95)
    assert j["jerk_peak"] == pytest.approx(aw, rel=1e-5)
    assert j["jerk_rms"] == pytest.approx(aw / math.sqrt(2), rel=1e-3)


def test_judder_peak_to_peak_and_frequency() -> None:
    # y = 300 + 20 tau + 40 cos(2 pi 12 tau) over 0.5 s (6 whole periods): the cosine is
    # orthogonal to 1 and tau over whole periods, so the detrended signal is 40 cos(...):
    # p-p = 80 Nm, dominant frequency 12 Hz.
    t = np.arange(0.0, 2.0, 1e-4)
    tau = np.clip(t - 1.0, 0.0, None)
    y = np.where(t >= 1.0, 300 + 20 * tau + 40 * np.cos(2 * math.pi * 12 * tau), 250.0)
    jd = mt.judder_metrics(t, y, 1.0, 0.5)
    assert jd["judder_p2p"] == pytest.approx(80.0, rel=2e-3)
    assert jd["judder_frequency"] == pytest.approx(12.0, abs=0.05)


def test_forced_amplitude_least_squares() -> None:
    # 5 + 3 t + 7 sin(2 pi 80 t + 0.3) + 4 sin(2 pi 137 t): amplitude at 80 Hz = 7 (the 137 Hz
    # component is near-orthogonal over 0.7 s = 56 periods of 80 Hz).
    t = np.arange(0.45, 1.15, 1e-4)
    y = 5 + 3 * t + 7 * np.sin(2 * math.pi * 80 * t + 0.3) + 4 * np.sin(2 * math.pi * 137 * t)
    assert mt.forced_amplitude(t, y, 80.0, 0.45, 1.15) == pytest.approx(7.0, rel=5e-3)


def test_shift_timing_from_events() -> None:
    # Hand-made 2-3 events: C1 CLOSE 0.45, B1 backward flare (Tint < 0) 0.60, B1 forward slip
    # 0.69, C1 lock 1.22 (final) -> shift 0.77 s, torque phase 0.24 s, inertia phase 0.53 s.
    ev = (mt.TraceEvent(0.45, "C1", EventKind.CLOSE, math.nan, 0.0),
          mt.TraceEvent(0.60, "B1", EventKind.BREAK_AWAY, -10.0, 5.0),
          mt.TraceEvent(0.69, "B1", EventKind.BREAK_AWAY, 10.0, 5.0),
          mt.TraceEvent(1.22, "C1", EventKind.LOCK, 200.0, 230.0))
    t = np.array([0.0, 2.0])
    tr = mt.Trace(t, None, None, None, {"C1": _el(t, np.array([OP, ST])),
                                       "B1": _el(t, np.array([ST, OP]))}, ev, "C1", "B1")
    s = mt.shift_timing(tr)
    assert s["shift_time"] == pytest.approx(0.77)
    assert s["torque_phase_duration"] == pytest.approx(0.24)
    assert s["inertia_phase_duration"] == pytest.approx(0.53)


@pytest.fixture(scope="module")
def nominal_shift() -> Any:
    from clutch_rig.powertrain.shift import ShiftOptions, run_shift

    return run_shift(ShiftOptions(event_tol=1e-6))


def test_nominal_shift_metrics(nominal_shift: Any) -> None:
    report, result, sim = nominal_shift
    area = mt.friction_area(sim.network.friction("C1").geometry)
    assert area is not None
    m = mt.shift_metrics(mt.trace_from_result(result, area=area))
    # docs/at13.md, "The nominal shift": torque phase 0.450 s, band slips 0.6916 s, C1 locks
    # 1.2210 s, one lock, no stick-slip, margin 16 Nm at lock; 3rd-gear shuffle 9.9 Hz
    assert m["engagement_start"] == pytest.approx(0.45, abs=1e-9)
    assert m["inertia_phase_start"] == pytest.approx(0.6916, abs=1e-4)
    assert m["lockup"] == pytest.approx(1.2210, abs=1e-4)
    assert m["shift_time"] == pytest.approx(report.lockup - report.torque_phase_start)
    assert m["locks"] == 1 and m["break_aways"] == 0 and m["stick_slip"] == 0
    assert m["min_holding_margin"] == pytest.approx(report.closest_approach["margin"])
    assert 8.5 < m["judder_frequency"] < 11.0
    # C1 area (at13.yaml): Ns_C1 pi (ro^2 - ri^2) = 8 pi (0.0635^2 - 0.051^2) = 0.03597 m^2
    assert area == pytest.approx(8 * math.pi * (0.0635**2 - 0.051**2), rel=1e-12)
    assert m["dissipated_energy_per_area"] == pytest.approx(m["dissipated_energy"] / area)
    assert m["output_torque_dip"] > 0 and m["jerk_peak"] > m["jerk_rms"] > 0
    assert math.isnan(m["hub_accel_amplitude"])  # no forcing frequency given


def _bag_from_result(path: Path, result: Any) -> None:
    """A rig bag of ``result`` (every sample a PowertrainState + FrictionElementStates message,
    every transition a StickSlipEvent), written with the project's BagWriter."""
    from tests.bag.bagmaker import TOPICS, encoder, write_bag

    enc = {topic: encoder(tn) for topic, (tn, _q) in TOPICS.items()}
    # wire codes spelled independently of clutch_rig.state, from the message files:
    # clutch_msgs/msg/FrictionElementState.msg (STUCK 0, SLIPPING 1, OPEN 2) and
    # clutch_msgs/msg/StickSlipEvent.msg (LOCK 0, BREAK_AWAY 1, OPEN 2, CLOSE 3, REVERSAL 4)
    code = {mt.STUCK: 0, mt.SLIPPING: 1, mt.OPEN: 2}
    kinds = {"LOCK": 0, "BREAK_AWAY": 1, "OPEN": 2, "CLOSE": 3, "REVERSAL": 4}
    stream = []
    ns0 = 1_800_000_000 * 10**9

    def hdr(t: float) -> dict[str, Any]:
        ns = ns0 + round(t * 1e9)
        return {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": ""}

    for i, t in enumerate(result.t):
        ns = ns0 + round(float(t) * 1e9) + i
        stream.append(("/clutch_rig/state", ns, ns, enc["/clutch_rig/state"]({
            "header": hdr(t), "sim_time": float(t), "phase": 255,
            "coordinate_names": list(result.coordinate_names), "angle": result.q[i].tolist(),
            "angular_velocity": result.omega[i].tolist(),
            "angular_acceleration": result.alpha[i].tolist(),
            "shaft_names": list(result.shaft_names),
            "shaft_torque": result.shaft_torque[i].tolist()})))
        stream.append(("/clutch_rig/friction", ns, ns, enc["/clutch_rig/friction"]({
            "header": hdr(t), "sim_time": float(t), "elements": [{
                "name": n, "state": code[int(result.element_state[i, j])],
                "slip_speed": float(result.slip[i, j]),
                "transmitted_torque": float(result.element_torque[i, j]),
                "holding_torque": float(result.tst[i, j]),
                "shearing_torque": float(result.tint[i, j]),
                "normal_force": float(result.normal_force[i, j]), "apply_pressure": 0.0,
                "friction_coefficient": float(result.mu[i, j])}
                for j, n in enumerate(result.element_names)]})))
    for e in result.events:
        ns = ns0 + round(e.time * 1e9)
        stream.append(("/clutch_rig/events", ns, ns, enc["/clutch_rig/events"]({
            "header": hdr(e.time), "element": e.element, "kind": kinds[e.kind.value],
            "sim_time": e.time, "shearing_torque": e.tint, "holding_torque": e.tst})))
    stream.sort(key=lambda r: r[1])
    write_bag(path, stream)


def test_bag_and_result_give_the_same_metrics(tmp_path: Path) -> None:
    # The same run through both adapters: a bag written from the result and read back by the
    # independent decoder must give identical metrics (float64 survives CDR exactly).
    res = simulate(fig4_network(88.5, mu_static=0.14), 0.6, SolverOptions(dt=1e-3))
    bag = tmp_path / "run.mcap"
    _bag_from_result(bag, res)
    opts = mt.MetricOptions(forcing_hz=88.5)
    a = mt.shift_metrics(mt.trace_from_result(res, mt.FOURDOF_ROLES), opts)
    b = mt.shift_metrics(mt.trace_from_bag(bag, mt.FOURDOF_ROLES), opts)
    assert a["locks"] > 1  # a case with stick-slip, so the counts are exercised
    for k in mt.METRIC_NAMES:
        assert (math.isnan(a[k]) and math.isnan(b[k])) or a[k] == pytest.approx(b[k], rel=1e-12,
                                                                                 abs=1e-12), k


def test_bad_metric_option_refused() -> None:
    from clutch_rig.errors import ConfigError

    with pytest.raises(ConfigError, match="judder_window"):
        mt.MetricOptions(judder_window=0.0)
