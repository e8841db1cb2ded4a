"""Eigenvalue analysis: closed forms, Table 2 (Crowther et al. 2004), gear-constrained networks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_rig.network import network_from_dict
from clutch_rig.stability import modal_analysis
from clutch_rig.studies.fourdof import PAPER, fourdof_network, stability_table

RM = 2 * (0.0635**3 - 0.051**3) / (3 * (0.0635**2 - 0.051**2))  # eq 9, Table 1 radii


def test_two_inertia_closed_form():
    # closed form: omega = sqrt(k (Ja + Jb) / (Ja Jb)) for two free inertias on a shaft
    Ja, Jb, k = 0.3, 1.7, 5.0e4
    net = network_from_dict({"inertias": [{"name": "a", "J": Ja}, {"name": "b", "J": Jb}],
                             "shafts": [{"name": "s", "a": "a", "b": "b", "k": k}]})
    ma = modal_analysis(net)
    osc = ma.oscillatory()
    assert len(osc) == 1
    assert osc[0].imag == pytest.approx(math.sqrt(k * (Ja + Jb) / (Ja * Jb)), rel=1e-12)
    assert osc[0].real == 0.0
    # kinetic-energy shares of the two-inertia mode: Jb/(Ja+Jb) on a (phi_a/phi_b = -Jb/Ja)
    assert osc[0].shares["a"] == pytest.approx(Jb / (Ja + Jb), rel=1e-9)
    assert sum(1 for m in ma.modes if m.eigenvalue == 0) == 2  # rigid-body zeros kept


def test_table2_frequencies():
    rows = stability_table(0.0)
    hz = sorted(r["frequency_hz"] for r in rows if r["imag"] > 0)
    # Table 2: 35.6 and 88.5 Hz; closed forms for the decoupled sub-systems
    f_up = math.sqrt(20600 * 0.3 / 0.02) / (2 * math.pi)
    f_lo = math.sqrt(4840 * 3.1 / 0.3) / (2 * math.pi)
    assert hz == pytest.approx([f_lo, f_up], rel=1e-12)
    assert round(hz[0], 1) == 35.6 and round(hz[1], 1) == 88.5
    assert all(r["real"] == 0.0 for r in rows)
    assert len(rows) == 8  # 4 rigid-body zeros (two Jordan pairs) + 2 conjugate pairs


@pytest.mark.parametrize("slope", [1e-4, -1e-4])
def test_table2_real_parts_from_table1(slope):
    rows = stability_table(slope)
    up = min((r for r in rows if r["imag"] > 0), key=lambda r: abs(r["frequency_hz"] - 88.5))
    lo = min((r for r in rows if r["imag"] > 0), key=lambda r: abs(r["frequency_hz"] - 35.6))
    g = slope * 10 * RM * 6000.0  # g = mu' Ns Rm F = 0.3449 Nms/rad (eq 13-14 damping term)
    # first-order modal estimate -1/2 phi^T C phi / phi^T M phi with the uncoupled shapes
    # upper: phi = (1, -2, 0, 0) -> -g*4/(2*0.6); lower: phi = (0, 0, 1, -1/30) -> -g/(2*0.10333)
    assert up["real"] == pytest.approx(-g * 4 / 1.2, rel=2e-3)
    assert lo["real"] == pytest.approx(-g / (2 * (0.1 + 3 / 900)), rel=2e-3)
    # What Table 1 as printed gives (F = 6000 N):
    assert up["real"] == pytest.approx(-math.copysign(1.1494, slope), rel=1e-3)
    assert lo["real"] == pytest.approx(-math.copysign(1.6687, slope), rel=1e-3)
    # The printed values (Table 2: -+0.192, -+0.278) are 6.00x smaller:
    printed = PAPER["table2"][slope]
    assert up["real"] / printed[0][0] == pytest.approx(6.0, rel=3e-3)
    assert lo["real"] / printed[1][0] == pytest.approx(6.0, rel=3e-3)
    # ... which is F = 1000 N instead of 6000 N (explanation in docs/physics.md)
    rows_1k = stability_table(slope, {"F": 1000.0})
    up1 = max((r for r in rows_1k if r["imag"] > 0), key=lambda r: r["frequency_hz"])
    lo1 = min((r for r in rows_1k if r["imag"] > 0), key=lambda r: r["frequency_hz"])
    assert up1["real"] == pytest.approx(printed[0][0], abs=5e-4)
    assert lo1["real"] == pytest.approx(printed[1][0], abs=5e-4)
    # printed "imaginary parts" 5.559 / 2.236 are in units of 100 rad/s
    assert up["imag"] / 100 == pytest.approx(printed[0][1], abs=1e-3)
    assert lo["imag"] / 100 == pytest.approx(printed[1][1], abs=1e-3)


def test_rigid_slip_mode_and_stuck_configuration():
    rows = stability_table(1e-4)
    real_rigid = [r["real"] for r in rows if r["imag"] == 0 and r["real"] != 0]
    g = 1e-4 * 10 * RM * 6000
    # the relative rigid rotation of the two halves is damped by g: -g (1/0.3 + 1/3.1) to first
    # order (rigid-halves closed form; coupling to the elastic modes shifts it by ~1e-4)
    assert real_rigid == pytest.approx([-g * (1 / 0.3 + 1 / 3.1)], rel=3e-4)
    stuck = modal_analysis(fourdof_network(), stuck={"clutch"})
    assert len(stuck.modes) == 6
    # locked 3-DOF chain: compare with a dense eigen-solve of the hand-written locked system
    M = np.diag([0.2, 0.2, 3.0])
    K = np.array([[20600, -20600, 0], [-20600, 20600 + 4840, -4840], [0, -4840, 4840]])
    w = np.sort(np.sqrt(np.abs(np.linalg.eigvals(np.linalg.solve(M, K)))))[1:]
    got = sorted(m.imag for m in stuck.oscillatory())
    assert got == pytest.approx(list(w), rel=1e-10)


def test_gear_constrained_network_shares():
    # input -k- a ==gear(ratio 3)== b -k- out : constraint omega_a - 3 omega_b = 0
    net = network_from_dict({
        "inertias": [{"name": "in", "J": 0.5}, {"name": "a", "J": 0.1}, {"name": "b", "J": 0.9},
                     {"name": "out", "J": 2.0}],
        "shafts": [{"name": "s1", "a": "in", "b": "a", "k": 1000.0},
                   {"name": "s2", "a": "b", "b": "out", "k": 3000.0}],
        "gears": [{"name": "g", "terms": [["a", 1.0], ["b", -3.0]]}]})
    ma = modal_analysis(net)
    # independent dense check in coordinates (th_in, th_a, th_out), th_b = th_a / 3
    n = 3.0
    M = np.diag([0.5, 0.1 + 0.9 / n**2, 2.0])
    K = np.array([[1000, -1000, 0], [-1000, 1000 + 3000 / n**2, -3000 / n], [0, -3000 / n, 3000]])
    ref = np.sort(np.sqrt(np.abs(np.linalg.eigvals(np.linalg.solve(M, K)))))[1:]
    got = sorted(m.imag for m in ma.oscillatory())
    assert got == pytest.approx(list(ref), rel=1e-10)
    for m in ma.oscillatory():
        assert sum(m.shares.values()) == pytest.approx(1.0)
        assert set(m.shares) == {"in", "a", "b", "out"}
        # shares respect the gear: KE_b / KE_a = (Jb/9) / Ja
        if m.shares["a"] > 1e-9:
            assert m.shares["b"] / m.shares["a"] == pytest.approx(0.9 / 9 / 0.1, rel=1e-8)
