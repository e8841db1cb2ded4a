"""Friction laws, profiles and the network description (YAML)."""

from __future__ import annotations

import math
import re

import pytest

from clutch_rig.errors import ConfigError, UnknownElementError
from clutch_rig.friction import (
    BandGeometry,
    ClutchGeometry,
    LinearMu,
    TabulatedMu,
    band_capacity,
    clutch_torque,
    friction_model_from_dict,
    mean_radius,
)
from clutch_rig.network import load_network, network_from_dict, packaged_config
from clutch_rig.profiles import (
    Burst,
    Constant,
    Fluctuation,
    PiecewiseLinear,
    Ramp,
    Sine,
    Sum,
    profile_from_dict,
)


def test_mean_radius_eq9_and_clutch_torque_eq8():
    # eq 9 with Table 1 radii, evaluated by hand: 2(0.0635^3-0.051^3)/(3(0.0635^2-0.051^2))
    ro, ri = 0.0635, 0.051
    expected = 2 * (ro**3 - ri**3) / (3 * (ro**2 - ri**2))
    assert mean_radius(ro, ri) == pytest.approx(expected, rel=1e-15)
    assert mean_radius(ro, ri) == pytest.approx(0.0574774, rel=1e-6)
    # eq 8: Ts = Ns Rm mu F = 10 * 0.0574774 * 0.13 * 6000 = 448.32 Nm (Table 1, mu0 = 0.13)
    assert clutch_torque(0.13, 6000.0, 10, mean_radius(ro, ri)) == pytest.approx(448.324, rel=1e-5)
    assert clutch_torque(0.13, 0.0, 10, 0.05) == 0.0
    assert clutch_torque(0.13, -5.0, 10, 0.05) == 0.0
    with pytest.raises(ConfigError):
        mean_radius(0.05, 0.06)


def test_band_eqs_28_29():
    # eqs 28/29 with beta = 320 deg, r_B = 0.0725 m (Table 4), mu = 0.12, F = 1000 N
    beta = math.radians(320.0)
    e = band_capacity(0.12, 1000.0, 0.0725, beta, energized=True)
    d = band_capacity(0.12, 1000.0, 0.0725, beta, energized=False)
    assert e == pytest.approx(0.0725 * 1000 * (math.exp(0.12 * beta) - 1.0), rel=1e-14)
    assert d == pytest.approx(0.0725 * 1000 * (1.0 - math.exp(-0.12 * beta)), rel=1e-14)
    assert e > d  # self-energizing band holds more
    g = BandGeometry(0.0725, beta, energizing_direction=1.0)
    assert g.capacity(0.12, 1000.0, +1.0) == pytest.approx(e)
    assert g.capacity(0.12, 1000.0, -1.0) == pytest.approx(d)
    assert g.capacity(0.12, 0.0, 1.0) == 0.0


def test_friction_models():
    lin = LinearMu(0.13, -1e-4)
    # paper section 2.3: initial sliding mu 0.0881 (mu' = -1e-4) and 0.1719 (+1e-4) at ~420 rad/s
    assert lin(420.0) == pytest.approx(0.088, abs=1e-12)
    assert LinearMu(0.13, 1e-4)(419.0) == pytest.approx(0.1719, abs=1e-12)
    assert lin.slope_at(10.0) == -1e-4
    tab = TabulatedMu((0.0, 100.0, 200.0), (0.15, 0.14, 0.13))
    assert tab(50.0) == pytest.approx(0.145)
    assert tab(500.0) == 0.13 and tab(0.0) == 0.15
    assert tab.slope_at(150.0) == pytest.approx(-1e-4)
    with pytest.raises(ConfigError):
        TabulatedMu((0.0, 0.0), (0.1, 0.1))
    cg = ClutchGeometry(0.0635, 0.051, 10)
    assert cg.capacity(0.13, 6000, 1.0) == pytest.approx(448.324, rel=1e-5)


def test_profiles():
    assert Constant(3.0)(12.0) == 3.0
    pl = PiecewiseLinear((0.0, 1.0, 2.0), (0.0, 10.0, 10.0))
    assert pl(-1) == 0.0 and pl(0.5) == 5.0 and pl(3.0) == 10.0
    r = Ramp(1.0, 2.0, 0.0, 4.0)
    assert r(0.0) == 0.0 and r(1.5) == 2.0 and r(5.0) == 4.0
    f = Fluctuation(Constant(6000.0), 10.0, 35.6)
    t = 0.25 / 35.6  # quarter period: sin = 1
    assert f(t) == pytest.approx(6600.0)
    s = Sine(5.0, 2.0, offset=1.0)
    assert s(0.125) == pytest.approx(6.0)
    b = Burst(200e3, 80.0, t0=1.0, duration=0.25)
    assert b(0.99) == 0.0 and b(1.26) == 0.0
    # sin^2 envelope is 1 at the window centre; 80 Hz * 0.125 s = 10 cycles -> phase 0
    tc = 1.0 + 0.125 + 0.25 / 80.0
    assert b(tc) == pytest.approx(200e3 * math.sin(math.pi * (tc - 1.0) / 0.25) ** 2, rel=1e-9)
    assert Sum((Constant(1.0), Constant(2.0)))(0.0) == 3.0
    p = profile_from_dict({"type": "sum", "terms": [
        100.0, {"type": "fluctuation", "base": 50.0, "amplitude_pct": 10, "frequency": 1.0}]})
    assert p(0.25) == pytest.approx(155.0)
    with pytest.raises(ConfigError):
        profile_from_dict({"type": "nope"})


def test_profile_and_friction_keys_are_strict():
    with pytest.raises(ConfigError, match=re.escape(
            "profile.v_1: unknown key in a ramp profile (did you mean 'v1'?)")):
        profile_from_dict({"type": "ramp", "t0": 0, "t1": 1, "v0": 0, "v_1": 1})
    with pytest.raises(ConfigError, match=re.escape(
            "p.terms[0].type: unknown profile type 'sine_wave' (did you mean 'sine'?)")):
        profile_from_dict({"type": "sum", "terms": [{"type": "sine_wave"}]}, path="p")
    with pytest.raises(ConfigError, match=re.escape("profile.type: missing profile type")):
        profile_from_dict({"value": 3.0})
    with pytest.raises(ConfigError, match=re.escape(
            "friction.slope_: unknown key in a linear friction model (did you mean 'slope'?)")):
        friction_model_from_dict({"type": "linear", "mu0": 0.1, "slope_": 0.0}, float)
    with pytest.raises(ConfigError, match=re.escape(
            "f.type: unknown friction model type 'tables' (did you mean 'table'?)")):
        friction_model_from_dict({"type": "tables"}, float, "f")
    # every key each type reads is accepted
    assert profile_from_dict({"type": "sine", "amplitude": 1, "frequency": 2, "phase": 0,
                              "offset": 1, "t_start": 0})(0.0) == 1.0
    assert friction_model_from_dict({"type": "linear", "mu0": 0.1, "slope": 0.0}, float)(5) == 0.1


def test_fourdof_yaml_is_table1():
    net = load_network(packaged_config("fourdof"))
    assert net.coordinate_names == ("engine", "drum", "hub", "driveline")
    # Table 1: J1..J4 = 0.2, 0.1, 0.1, 3; k1 = 20600, k2 = 4840; Ns 10; F 6000; ro, ri
    assert [i.J for i in net.inertias] == [0.2, 0.1, 0.1, 3.0]
    shafts = {s.name: s for s in net.shafts}
    assert shafts["k1"].k == 20600 and shafts["k2"].k == 4840
    cl = net.friction("clutch")
    assert isinstance(cl.geometry, ClutchGeometry)
    assert (cl.geometry.surfaces, cl.geometry.ro, cl.geometry.ri) == (10, 0.0635, 0.051)
    assert cl.force(0.3) == 6000.0
    # section 2.3: T1 200 Nm, T4 180 Nm resisting, 630 / 210 rad/s
    assert net.source("T1").model(0.0) == 200.0
    assert net.source("T4").gain * net.source("T4").model(0.0) == -180.0
    assert dict(net.initial.omega) == {"engine": 630.0, "drum": 630.0, "hub": 210.0,
                                       "driveline": 210.0}
    over = load_network(packaged_config("fourdof"), {"F": 1000.0})
    assert over.friction("clutch").force(0.0) == 1000.0


def _base() -> dict:
    return {"name": "x", "parameters": {"J": 1.0, "k": 2.0},
            "inertias": [{"name": "a", "J": "J"}, {"name": "b", "J": "2*J + 1"}],
            "shafts": [{"name": "s", "a": "a", "b": "b", "k": "k"}]}


def test_yaml_errors_are_clear():
    net = network_from_dict(_base())
    assert net.inertias[1].J == 3.0
    d = _base()
    d["shafts"][0]["b"] = "nowhere"
    with pytest.raises(ConfigError, match="unknown inertia 'nowhere'"):
        network_from_dict(d)
    d = _base()
    d["inertias"][0]["J"] = "Jx"
    with pytest.raises(ConfigError, match="unknown parameter 'Jx'"):
        network_from_dict(d)
    d = _base()
    del d["inertias"][0]["J"]
    with pytest.raises(ConfigError, match="missing field 'J'"):
        network_from_dict(d)
    with pytest.raises(ConfigError, match="unknown parameter"):
        network_from_dict(_base(), {"nope": 1.0})
    d = _base()
    d["inertias"][1]["name"] = "a"
    with pytest.raises(ConfigError, match="duplicate"):
        network_from_dict(d)
    with pytest.raises(UnknownElementError):
        network_from_dict(_base()).friction("c1")
    with pytest.raises(ConfigError, match="cannot read"):
        load_network("/nonexistent/file.yaml")


def _msg_constants(name: str) -> dict[str, int]:
    """``uint8 NAME = value`` constants of a clutch_msgs message file (read as text, so the
    check needs no ROS build)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2]
            / f"ros2_ws/src/clutch_msgs/msg/{name}.msg").read_text()
    return {m[1]: int(m[2]) for m in re.finditer(r"^uint8\s+([A-Z_]+)\s*=\s*(\d+)", text, re.M)}


def test_state_encoding_is_the_message_constants():
    import numpy as np

    from clutch_rig.state import ClutchState, ElementStateCode, EventKind, states_from_msg_codes

    fes = _msg_constants("FrictionElementState")
    assert {c.name: int(c) for c in ElementStateCode} == fes
    for s in ClutchState:
        assert int(s.msg_code) == fes[s.name]
        assert ClutchState.from_msg_code(fes[s.name]) is s
    ev = _msg_constants("StickSlipEvent")
    assert {k.value: k.msg_code for k in EventKind} == ev
    assert all(EventKind.from_msg_code(v) is EventKind(k) for k, v in ev.items())
    with pytest.raises(ValueError):
        EventKind.from_msg_code(len(ev))
    with pytest.raises(ValueError):
        ClutchState.from_msg_code(3)
    codes = np.array([fes["STUCK"], fes["SLIPPING"], fes["OPEN"], np.nan, 7.0, 0.5])
    assert states_from_msg_codes(codes).tolist() == [
        ClutchState.STUCK, ClutchState.SLIPPING, ClutchState.OPEN] + [ClutchState.OPEN] * 3


def test_model_tables_are_the_one_table_type():
    """SpeedTable, TabulatedMu and PiecewiseLinear hold a public model.table.Table of their rows
    (issue 10); hand-computed values: slopes (0.3-0.1)/(2-0) = 0.1 and (0.2-0.3)/(4-2) = -0.05."""
    from clutch_rig.model.table import Table
    from clutch_rig.network import SpeedTable

    mu = TabulatedMu((0.0, 2.0, 4.0), (0.1, 0.3, 0.2))
    assert isinstance(mu.table, Table) and mu.table.xs == (0.0, 2.0, 4.0)
    assert mu.table.dy == pytest.approx((0.0, 0.2, -0.1)) and mu.table.dx == (1.0, 2.0, 2.0)
    assert mu(1.0) == pytest.approx(0.2) and mu(9.0) == 0.2
    assert mu.slope_at(1.0) == pytest.approx(0.1) and mu.slope_at(2.0) == pytest.approx(-0.05)
    assert mu.slope_at(4.0) == pytest.approx(-0.05) and mu.slope_at(4.5) == 0.0
    assert SpeedTable((0.0, 10.0), (5.0, 25.0)).table(2.5) == 10.0
    step = PiecewiseLinear((0.0, 1.0, 1.0), (0.0, 0.0, 7.0))
    assert step.table.strictly_increasing is False and step(1.0) == 7.0
    with pytest.raises(ConfigError, match=r"^speed_table \(speed, torque\): table xs must be "
                                          r"strictly increasing$"):
        SpeedTable((1.0, 1.0), (2.0, 3.0))
    with pytest.raises(ConfigError, match="piecewise_linear"):
        PiecewiseLinear((1.0, 0.0), (2.0, 3.0))
