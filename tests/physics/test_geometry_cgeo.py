"""A clutch's geometry coefficient given directly: ``geometry: {cgeo: ...}``, capacity
cgeo mu F, as an alternative to ro, ri, surfaces (capacity Ns Rm mu F, eq 8 of the paper).

Reference values: eq 8/9 of the paper with Table 1 (ro 0.0635 m, ri 0.051 m, Ns 10: Rm 0.0574774
m, capacity 448.324 Nm at mu 0.13, F 6000 N -- the values of test_models.py); a network with
cgeo = Ns Rm of its radii case (the same float, ClutchGeometry.factor) must give the radii run
bit for bit (the kernel multiplies the same factor)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from clutch_rig.engine import SolverOptions, simulate
from clutch_rig.errors import ConfigError
from clutch_rig.friction import ClutchGeometry, CoefficientGeometry
from clutch_rig.network import network_from_dict, packaged_config

RO, RI, NS = 0.0635, 0.051, 10  # Table 1


def _fourdof() -> dict:
    return yaml.safe_load(packaged_config("fourdof").read_text())


def _with_geometry(geo: dict, d: dict | None = None) -> dict:
    d = copy.deepcopy(d or _fourdof())
    d["frictions"][0]["geometry"] = geo
    return d


def test_capacity_equals_eq8():
    cg = ClutchGeometry(RO, RI, NS)
    g = CoefficientGeometry(cg.factor)
    assert cg.factor == pytest.approx(NS * 0.0574774, rel=1e-6)  # eq 9 Rm, Table 1
    assert g.capacity(0.13, 6000.0, 1.0) == cg.capacity(0.13, 6000.0, 1.0)
    assert g.capacity(0.13, 6000.0, -1.0) == pytest.approx(448.324, rel=1e-5)
    assert g.capacity(0.13, 0.0, 1.0) == 0.0 == g.capacity(0.13, -5.0, 1.0)
    assert g.dcapacity_dmu(0.13, 6000.0, 1.0) == pytest.approx(
        cg.dcapacity_dmu(0.13, 6000.0, 1.0), rel=1e-15)


@pytest.mark.parametrize("variant", ["fourdof", "fig4_stick_slip"])
def test_cgeo_gives_the_identical_simulation(variant):
    base = _fourdof()
    if variant == "fig4_stick_slip":
        # the Fig 4 case: 10 % force fluctuation at 35.6 Hz, mu_static 0.13 (section 2.3)
        base["frictions"][0]["normal_force"] = {"type": "fluctuation", "base": "F",
                                                "amplitude_pct": 10, "frequency": 35.6}
        base["frictions"][0]["friction"] = {"type": "linear", "mu0": 0.13, "slope": -1e-4}
    cgeo = ClutchGeometry(RO, RI, NS).factor
    radii = network_from_dict(base)
    direct = network_from_dict(_with_geometry({"cgeo": cgeo}, base))
    assert isinstance(direct.frictions[0].geometry, CoefficientGeometry)
    opts = SolverOptions(dt=1e-3)
    a, b = simulate(radii, 0.6, opts), simulate(direct, 0.6, opts)
    assert len(a.events) >= 1
    assert [(e.time, e.element, e.kind, e.tint, e.tst) for e in a.events] == \
        [(e.time, e.element, e.kind, e.tint, e.tst) for e in b.events]
    for name in ("t", "q", "omega", "element_torque", "tst", "normal_force"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


def test_cgeo_may_be_a_parameter_expression():
    d = _with_geometry({"cgeo": "Ns * 2 * (ro**3 - ri**3) / (3 * (ro**2 - ri**2))"})
    g = network_from_dict(d).frictions[0].geometry
    assert isinstance(g, CoefficientGeometry)
    assert g.cgeo == pytest.approx(ClutchGeometry(RO, RI, NS).factor, rel=1e-15)


@pytest.mark.parametrize(("geo", "msg"), [
    ({"cgeo": 0.57, "ro": 0.0635}, r"frictions\[0\]\.geometry: give either cgeo or ro, ri, "
                                   r"surfaces, not both \(cgeo = Ns Rm; ro would be ignored\)"),
    ({"cgeo": 0.57, "ro": "ro", "ri": "ri", "surfaces": "Ns"}, "ro, ri, surfaces would be "
                                                               "ignored"),
    ({"cgeo": 0.0}, r"frictions\[0\]\.geometry\.cgeo: clutch needs a finite cgeo > 0"),
    ({"cgeo": -0.5}, "finite cgeo > 0"),
    ({"cgeo": float("inf")}, "finite cgeo > 0"),
    ({"cgeo": "no_such_param"}, "no_such_param"),
    ({"cgeoo": 0.57}, "did you mean 'cgeo'"),
    ({"ro": "ro", "ri": "ri"}, "surfaces"),
])
def test_conflicts_and_bad_values_are_refused(geo, msg):
    with pytest.raises(ConfigError, match=msg) as ei:
        network_from_dict(_with_geometry(geo))
    assert "\n" not in str(ei.value)


def test_cgeo_is_not_a_band_key():
    d = _fourdof()
    d["frictions"][0]["kind"] = "band"
    d["frictions"][0]["geometry"] = {"radius": 0.1, "wrap_angle_deg": 300, "cgeo": 0.5}
    with pytest.raises(ConfigError, match=r"frictions\[0\]\.geometry\.cgeo: unknown key"):
        network_from_dict(d)
