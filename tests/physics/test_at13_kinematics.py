"""13-DOF powertrain: gearset kinematics (Table 3), final drive, vehicle and converter inputs.

Sources: Crowther et al. 2004 Table 3 (gear ratios), Table 4 (J12, r_w, n_FD), eq 24 (final-drive
coupling), section 3.3 (static torque converter); assumptions in docs/at13.md.
"""

from __future__ import annotations

import math

import pytest

from clutch_rig.powertrain.config import gear_speeds, load_at13
from clutch_rig.powertrain.ravigneaux import RavigneauxSet, fit_second_gear

TABLE3 = {"1st": 2.393, "2nd": 1.480, "3rd": 1.000, "4th": 0.677, "reverse": -2.094}


@pytest.fixture(scope="module")
def model():
    return load_at13()


def test_table3_ratios_from_the_ideal_set() -> None:
    r = RavigneauxSet().ratios()
    for gear in ("1st", "3rd", "4th", "reverse"):   # Table 3, reproduced to print precision
        assert r[gear] == pytest.approx(TABLE3[gear], abs=5e-4), gear
    # our stated choice: the ideal set's 2nd gear, 2.0 % below the printed 1.480
    assert r["2nd"] == pytest.approx(1.4502, abs=1e-4)
    assert r["2nd"] != pytest.approx(TABLE3["2nd"], abs=5e-3)


def test_forcing_1480_moves_other_ratios() -> None:
    keep1 = fit_second_gear(1.480, keep="1st").ratios()
    assert keep1["2nd"] == pytest.approx(1.480, abs=1e-9)
    assert keep1["1st"] == pytest.approx(2.393)
    assert keep1["reverse"] == pytest.approx(-1.902, abs=1e-3)   # reverse and 4th move
    assert keep1["4th"] == pytest.approx(0.655, abs=1e-3)
    keep_r = fit_second_gear(1.480, keep="reverse").ratios()
    assert keep_r["1st"] == pytest.approx(2.485, abs=1e-3)       # or 1st moves


def test_network_constraints_give_the_gear_ratios(model) -> None:
    net = model.network
    w2 = gear_speeds(net, frozenset({"B1"}), "turbine", 500.0)   # 2nd: B1 holds the rear sun
    assert w2["turbine"] / w2["ring"] == pytest.approx(RavigneauxSet().ratio("2nd"), rel=1e-9)
    assert w2["reverse_sun"] == pytest.approx(0.0, abs=1e-9)
    assert w2["c3_drum"] == pytest.approx(0.0, abs=1e-9)
    assert w2["forward_sun"] == pytest.approx(500.0)
    assert w2["c1_hub"] == pytest.approx(w2["carrier"])
    w3 = gear_speeds(net, frozenset({"C1"}), "turbine", 400.0)   # 3rd: everything 1:1
    for name in ("drum", "c1_hub", "forward_sun", "reverse_sun", "carrier", "ring",
                 "differential", "c3_drum"):
        assert w3[name] == pytest.approx(400.0, rel=1e-9), name


def test_final_drive_coordinate_turns_at_ring_speed(model) -> None:
    net = model.network
    w = gear_speeds(net, frozenset({"B1"}), "turbine", 500.0)
    nfd = model.params["nFD"]
    assert w["differential"] == pytest.approx(w["ring"])          # k5 twists theta9 - theta10
    for name in ("right_hub", "right_wheel", "left_hub", "left_wheel", "fd_crown"):
        assert w[name] == pytest.approx(nfd * w["ring"], rel=1e-9)  # eq 24: theta11 - nFD theta10
    j10 = next(i.J for i in net.inertias if i.name == "differential")
    assert j10 == pytest.approx(3.43e-3 + 0.3226**2 * 5.24e-3)     # Table 4 / J10 as printed


def test_vehicle_mass_from_wheel_inertia(model) -> None:
    v = model.vehicle
    assert v.mass == pytest.approx(2 * 70.114 / 0.31**2, rel=1e-12)
    assert 1400 < v.mass < 1500
    # eq 32 at 30 m/s
    w = 30 / 0.31
    expect = 0.31 * (v.rolling_resistance * v.mass * 9.81
                     + 0.5 * v.air_density * v.drag_coefficient * v.frontal_area * 900)
    assert v.resistance_torque(w) == pytest.approx(expect)


def test_static_converter_balance(model) -> None:
    tc = model.converter
    for wt in (0.0, 150.0, 350.0, 500.0):
        op = tc.operating_point(wt)
        assert op.pump_speed >= wt
        assert tc.engine(op.pump_speed) == pytest.approx(op.pump_torque, rel=1e-6)
        assert op.turbine_torque == pytest.approx(tc.tr(op.speed_ratio) * op.pump_torque)
    stall = tc.operating_point(0.0)
    assert stall.torque_ratio == pytest.approx(2.1)
    assert 2000 < stall.pump_speed * 60 / (2 * math.pi) < 2800   # stall speed rpm
    ts = [tc.turbine_torque(w) for w in (100.0, 300.0, 500.0, 600.0)]
    assert ts == sorted(ts, reverse=True)                          # falls with turbine speed


def test_initial_state_is_steady_second_gear(model) -> None:
    from clutch_rig.engine import Simulator, SolverOptions
    from clutch_rig.powertrain.shift import Phase, phase_of

    sim = Simulator(model.network, SolverOptions(dt=1e-4, record=False))
    s0 = sim.state
    assert phase_of(s0) is Phase.SECOND
    i = s0.coordinate_names.index
    a_t = s0.alpha[i("turbine")]
    # quasi-static: every coordinate accelerates with its 2nd-gear kinematic ratio
    w = s0.omega
    for name in ("ring", "carrier", "right_wheel"):
        assert s0.alpha[i(name)] / a_t == pytest.approx(w[i(name)] / w[i("turbine")], rel=1e-6)
    b1 = s0.element("B1")
    assert abs(b1.tint) == pytest.approx(0.4502 * s0.shaft_torque[0], rel=2e-3)  # 2nd-gear reaction
    sim.advance(0.2)
    s1 = sim.state
    # no initial oscillation: the hub-carrier shaft torque stays smooth (tiny change)
    assert abs(s1.shaft_torque[2] - s0.shaft_torque[2]) < 5.0
