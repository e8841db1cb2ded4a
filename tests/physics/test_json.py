"""Every JSON the project writes is strict JSON (issue 9 item 10): null for a missing or
non-finite value, never NaN / Infinity, through the one helper clutch_rig.jsonio."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clutch_rig.cli import main
from clutch_rig.jsonio import dumps, loads_strict, to_jsonable, write_json
from clutch_rig.result import SimulationResult
from clutch_rig.state import EventKind


def _refuse(name: str) -> Any:
    raise ValueError(f"non-strict JSON constant {name}")


def strict(text: str) -> Any:
    """An independent strict parser: the standard library refusing NaN / Infinity literals."""
    return json.loads(text, parse_constant=_refuse)


def strict_file(path: Path) -> Any:
    return strict(path.read_text(encoding="utf-8"))


def test_the_strict_parser_can_fail() -> None:
    # the standard encoder writes NaN / Infinity by default; the parser above refuses them
    for bad in (json.dumps(math.nan), json.dumps([math.inf]), json.dumps({"x": -math.inf})):
        with pytest.raises(ValueError, match="non-strict"):
            strict(bad)


def test_helper_turns_numpy_and_non_finite_into_plain_json(tmp_path: Path) -> None:
    doc = {"nan": math.nan, "inf": np.inf, "ninf": -math.inf, "f64": np.float64(1.5),
           "f32nan": np.float32("nan"), "i64": np.int64(3), "b": np.bool_(True),
           "arr": np.array([[1.0, np.nan], [np.inf, 2.0]]), "tuple": (1, (2.5, None)),
           "kind": EventKind.LOCK, "path": Path("/x/y"), 7: "int key", True: False}
    expected = {"nan": None, "inf": None, "ninf": None, "f64": 1.5, "f32nan": None, "i64": 3,
                "b": True, "arr": [[1.0, None], [None, 2.0]], "tuple": [1, [2.5, None]],
                "kind": "LOCK", "path": "/x/y", "7": "int key", "True": False}
    assert to_jsonable(doc) == expected
    assert strict(dumps(doc)) == expected
    p = write_json(tmp_path / "x.json", doc)
    assert strict_file(p) == expected and p.read_text().endswith("}\n")
    assert type(to_jsonable(np.int64(3))) is int and type(to_jsonable(np.float32(2))) is float


def test_helper_refuses_what_it_cannot_write() -> None:
    with pytest.raises(TypeError, match="cannot write object"):
        dumps({"x": object()})
    for bad in ("NaN", "[Infinity]", '{"a": -Infinity}'):
        with pytest.raises(ValueError, match="not strict JSON"):
            loads_strict(bad)
    assert loads_strict('{"a": null}') == {"a": None}


_CLOSE_NET = """
name: two
inertias: [{name: a, J: 0.5}, {name: b, J: 1.0}]
frictions:
  - {name: c, kind: clutch, a: a, b: b, geometry: {ro: 0.1, ri: 0.08, surfaces: 2},
     friction: 0.12, mu_static: 0.14, normal_force: {type: ramp, t0: 0.0, t1: 0.1, v0: 0, v1: 4000}}
sources: [{name: T, node: a, torque: 20}]
initial: {omega: {a: 100, b: 0}}
"""


def test_simulate_with_a_close_event_writes_strict_json(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    cfg = tmp_path / "net.yaml"
    cfg.write_text(_CLOSE_NET)
    out = tmp_path / "out"
    assert main(["simulate", str(cfg), "--out", str(out), "--t-end", "1.0", "--quiet"]) == 0
    printed = strict(capsys.readouterr().out)
    events = strict_file(out / "events.json")
    summary = strict_file(out / "summary.json")
    # the ramp starts at 0 N (open), force > 0 right after t = 0: CLOSE, then LOCK (as in
    # test_cli.test_simulate_writes_result); an element closing from open has no shearing torque
    assert [e["kind"] for e in events] == ["CLOSE", "LOCK"]
    assert events[0]["tint"] is None  # was NaN (issue 9 item 10)
    assert isinstance(events[1]["tint"], float)
    assert printed["events"] == events == summary["events"]
    res = SimulationResult.load(out)  # null reads back as NaN, the in-memory convention
    assert math.isnan(res.events[0].tint) and math.isfinite(res.events[1].tint)


def test_shift_json_and_out_are_strict(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    out = tmp_path / "shift"
    assert main(["shift", "--t-end", "0.8", "--dt", "2.5e-4", "--json", "--out", str(out),
                 "--quiet"]) == 0
    printed = strict(capsys.readouterr().out)
    report = strict_file(out / "shift.json")
    events = strict_file(out / "events.json")
    strict_file(out / "summary.json")
    assert printed["result_dir"] == str(out)
    assert {k: v for k, v in printed.items() if k != "result_dir"} == report
    # C1 closes at the end of its fill, C1_t_fill = 0.45 s (configs/at13.yaml): no Tint yet
    close = [e for e in events if e["element"] == "C1" and e["kind"] == "CLOSE"]
    assert close and close[0]["time"] == pytest.approx(0.45) and close[0]["tint"] is None
    assert report["first_lock"] is None  # no lock before 0.8 s: a missing value is null


def test_study_outputs_are_strict(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", "fourdof", "fig5", "--out", str(tmp_path), "--t-end", "0.8",
                 "--quiet"]) == 0
    assert strict(capsys.readouterr().out) == strict_file(tmp_path / "fourdof_fig5.json")
    assert main(["study", "at13", "fig10", "--out", str(tmp_path), "--quiet"]) == 0
    doc = strict(capsys.readouterr().out)
    assert doc == strict_file(tmp_path / "at13_fig10.json")
    assert not any(str(k).startswith("_") for k in doc)  # private entries are not written


def test_stability_and_modes_json_are_strict(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["stability", "fourdof", "--friction-slope", "-0.0001", "--json"]) == 0
    assert strict(capsys.readouterr().out)["eigenvalues"]
    assert main(["modes", "at13", "--gear", "2", "--json"]) == 0
    assert strict(capsys.readouterr().out)["modes"]
    assert main(["modes", "at13", "--gear", "inertia", "--curve", "negative", "--json"]) == 0
    assert strict(capsys.readouterr().out)["modes"]


def test_analyze_of_a_synthetic_bag_is_strict(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    from tests.bag.bagmaker import synthetic_bag

    bag = tmp_path / "shift.mcap"
    synthetic_bag(bag, 2.2)
    out = tmp_path / "analysis"
    assert main(["analyze", str(bag), "--out", str(out)]) == 0
    capsys.readouterr()
    doc = strict_file(out / "analysis.json")
    assert doc["phases"]
    # the synthetic bag's CLOSE event carries NaN shearing torque (tests/bag/synthetic.py):
    close = [e for e in doc["events"] if e["kind"] == "CLOSE"]
    assert close and all(e["shearing_torque"] is None for e in close)
    # a cut bag (no footer) has missing values: still strict
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(bag.read_bytes()[: bag.stat().st_size // 2])
    assert main(["analyze", str(cut), "--out", str(tmp_path / "cut")]) == 0
    assert strict_file(tmp_path / "cut" / "analysis.json")["bag"]["truncated"] is True
