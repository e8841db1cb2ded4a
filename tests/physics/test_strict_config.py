"""Strict network files (issue 9 item 9): an unknown or misspelt key anywhere is refused with its
path and the nearest valid key; every shipped configuration still loads."""

from __future__ import annotations

import copy
import re
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
import yaml

from clutch_rig.cli import main
from clutch_rig.errors import ConfigError
from clutch_rig.network import Network, load_network, network_from_dict, packaged_config
from clutch_rig.powertrain.config import load_at13, load_at13_dict

Mutation = Callable[[dict[str, Any]], None]


def _fourdof() -> dict[str, Any]:
    return yaml.safe_load(packaged_config("fourdof").read_text())


def _set(path: tuple[Any, ...], key: str, value: Any) -> Mutation:
    def mutate(d: dict[str, Any]) -> None:
        for p in path:
            d = d[p]
        d[key] = value
    return mutate


# (mutation of configs/fourdof.yaml, path named by the error, the suggestion it must make)
FOURDOF_CASES = [
    (_set((), "frictons", []), "frictons", "frictions"),
    (_set((), "solver_options", {}), "solver_options", None),
    (_set(("inertias", 2), "j", 0.1), "inertias[2].j", "J"),
    (_set(("shafts", 1), "damping", 3.0), "shafts[1].damping", None),
    (_set(("shafts", 0), "K", 1.0), "shafts[0].K", "k"),
    (_set(("frictions", 0), "peak_factr", 1.1), "frictions[0].peak_factr", "peak_factor"),
    (_set(("frictions", 0), "mu_statc", 0.2), "frictions[0].mu_statc", "mu_static"),
    (_set(("frictions", 0, "friction"), "mu00", 0.2), "frictions[0].friction.mu00", "mu0"),
    (_set(("frictions", 0, "friction"), "type", "linaer"), "frictions[0].friction.type",
     "linear"),
    (_set(("frictions", 0, "geometry"), "surface", 8), "frictions[0].geometry.surface",
     "surfaces"),
    (_set(("frictions", 0), "normal_force",
           {"type": "ramp", "t0": 0, "t1": 0.1, "v0": 0, "v_1": 6000}),
     "frictions[0].normal_force.v_1", "v1"),
    (_set(("frictions", 0), "normal_force",
           {"type": "sum", "terms": [6000, {"type": "fluctuation", "base": 0, "frequency": 35.6,
                                           "amplitude_pct": 10, "tstart": 0.1}]}),
     "frictions[0].normal_force.terms[1].tstart", "t_start"),
    (_set(("sources", 1), "gian", -1), "sources[1].gian", "gain"),
    (_set(("sources", 0), "torque", {"type": "sine", "amplitude": 20, "frequency": 35.6,
                                     "ofset": 200}), "sources[0].torque.ofset", "offset"),
    (_set(("initial",), "omgea", {}), "initial.omgea", "omega"),
]


@pytest.mark.parametrize(("mutate", "path", "hint"), FOURDOF_CASES,
                         ids=[c[1] for c in FOURDOF_CASES])
def test_fourdof_unknown_key_refused(mutate: Mutation, path: str, hint: str | None) -> None:
    d = _fourdof()
    network_from_dict(d)  # the unmodified file loads
    mutate(d)
    with pytest.raises(ConfigError) as info:
        network_from_dict(d)
    msg = str(info.value)
    assert msg.startswith(f"{path}: unknown "), msg  # unknown key / unknown ... type
    if hint is not None:
        assert f"did you mean {hint!r}?" in msg, msg
    else:
        assert "valid: " in msg, msg  # no close match: the valid keys are listed


def test_misspelt_peak_factor_in_a_file_is_refused_with_file_and_path(tmp_path: Path) -> None:
    text = packaged_config("fourdof").read_text()
    good = tmp_path / "good.yaml"
    good.write_text(text.replace("    mu_static: mu_static\n", "    peak_factor: 1.1\n"))
    net = load_network(good)
    # the spelt-out key changes the physics: static mu = peak_factor * mu(0) = 1.1 * 0.13
    # (FrictionElement.static_mu; mu0 = 0.13 in configs/fourdof.yaml, Table 1 section 2.3)
    assert net.friction("clutch").static_mu == pytest.approx(1.1 * 0.13)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("    mu_static: mu_static\n", "    peak_factr: 1.1\n"))
    with pytest.raises(ConfigError, match=re.escape(
            f"{bad}: frictions[0].peak_factr: unknown key in friction element 'clutch' "
            "(did you mean 'peak_factor'?)")):
        load_network(bad)


def test_unknown_top_level_key_in_a_file(tmp_path: Path) -> None:
    bad = tmp_path / "top.yaml"
    bad.write_text(packaged_config("fourdof").read_text() + "\ninitial_state: {}\n")
    with pytest.raises(ConfigError, match=re.escape(
            f"{bad}: initial_state: unknown key in the network description (top level) "
            "(did you mean 'initial'?)")):
        load_network(bad)


@pytest.mark.parametrize(("mutate", "needle"), [
    (_set(("frictions", 0), "pressure", 1e5), "give only one of normal_force, pressure"),
    (_set(("frictions", 0), "peak_factor", 1.1), "give only one of mu_static, peak_factor"),
    (_set(("frictions", 0), "area", 1e-3), "frictions[0].area: area is only read with a pressure"),
    (_set(("sources", 0), "speed_table", {"speed": [0, 1], "torque": [0, 1]}),
     "give only one of torque, speed_table"),
    (_set(("frictions", 0), "kind", "brake"),
     "frictions[0].kind: unknown friction element kind 'brake' (valid: band, clutch)"),
    (_set(("initial",), "stuck", "clutch"), "initial.stuck must be a list"),
])
def test_keys_that_would_be_ignored_are_refused(mutate: Mutation, needle: str) -> None:
    d = _fourdof()
    mutate(d)
    with pytest.raises(ConfigError, match=re.escape(needle)):
        network_from_dict(d)


def _at13_set(path: tuple[Any, ...], key: str, value: Any) -> Mutation:
    return _set(path, key, value)


AT13_CASES = [
    (_at13_set((), "vehicel", {}), "vehicel", "vehicle"),
    (_at13_set(("vehicle",), "mas", 1500.0), "vehicle.mas", "mass"),
    (_at13_set(("torque_converter",), "tabel", {}), "torque_converter.tabel", "table"),
    (_at13_set(("torque_converter", "converter"), "K", []), "torque_converter.converter.K",
     None),
    (_at13_set(("torque_converter", "table"), "steps", 2.0), "torque_converter.table.steps",
     "step"),
    (_at13_set(("friction_curves", "negative"), "mu_statc", 0.15),
     "friction_curves.negative.mu_statc", "mu_static"),
    (_at13_set(("frictions", 0, "friction"), "sllip", []), "frictions[0].friction.sllip", "slip"),
    (_at13_set(("frictions", 1), "peak_factr", 1.1), "frictions[1].peak_factr", "peak_factor"),
    (_at13_set(("frictions", 1, "geometry"), "radius_m", 0.07), "frictions[1].geometry.radius_m",
     "radius"),
    (_at13_set(("frictions", 1, "pressure"), "time", []), "frictions[1].pressure.time", "times"),
    (_at13_set(("sources", 0), "gain_", 1.0), "sources[0].gain_", "gain"),
    (_at13_set(("initial",), "omega", {}), "initial.omega", None),
]


@pytest.mark.parametrize(("mutate", "path", "hint"), AT13_CASES,
                         ids=[c[1] for c in AT13_CASES])
def test_at13_unknown_key_refused(mutate: Mutation, path: str, hint: str | None) -> None:
    d = copy.deepcopy(load_at13_dict())
    mutate(d)
    with pytest.raises(ConfigError) as info:
        load_at13(data=d)
    msg = str(info.value)
    assert msg.startswith(f"at13 data: {path}: unknown key"), msg
    if hint is not None:
        assert f"did you mean {hint!r}?" in msg, msg


def test_at13_file_error_names_the_file(tmp_path: Path) -> None:
    src = Path(str(resources.files("clutch_rig") / "configs" / "at13.yaml")).read_text()
    bad = tmp_path / "at13.yaml"
    bad.write_text(src.replace("  drag_coefficient: 0.33", "  drag_coeficient: 0.33"))
    with pytest.raises(ConfigError, match=re.escape(
            f"{bad}: vehicle.drag_coeficient: unknown key in the vehicle "
            "(did you mean 'drag_coefficient'?)")):
        load_at13(bad)


def _shipped() -> list[Path]:
    return sorted(Path(str(p)) for p in (resources.files("clutch_rig") / "configs").iterdir()
                  if p.name.endswith((".yaml", ".yml")))


def test_shipped_configs_are_the_known_two() -> None:
    # a new shipped file must be added to test_every_shipped_config_loads' loader choice
    assert [p.name for p in _shipped()] == ["at13.yaml", "fourdof.yaml"]


@pytest.mark.parametrize("path", _shipped(), ids=lambda p: p.name)
def test_every_shipped_config_loads(path: Path) -> None:
    net: Network
    if path.stem == "at13":
        for friction in ("positive", "negative"):
            for damping in (True, False):
                net = load_at13(path, friction=friction, damping=damping).network
                assert len(net.inertias) == 14 and {e.name for e in net.frictions} == {"C1", "B1"}
    else:
        net = load_network(path)
        assert net.inertias


def test_cli_refuses_a_misspelt_key_in_one_line(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(packaged_config("fourdof").read_text().replace("normal_force: F",
                                                                  "normal_forc: F"))
    assert main(["simulate", str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"{bad}: frictions[0].normal_forc: unknown key" in err
    assert "did you mean 'normal_force'?" in err
    assert not (tmp_path / "out").exists()  # nothing written for a refused file
