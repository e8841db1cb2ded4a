"""``clutch-rig analyze`` on synthetic bags: plots, phases, events, judder metrics."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from clutch_rig.bag import analyze

from . import synthetic
from .bagmaker import synthetic_bag


def _refuse(name: str) -> Any:
    raise ValueError(f"analysis.json is not strict JSON: {name}")


def _strict_json(text: str) -> Any:
    """analysis.json must parse with a strict parser (no NaN / Infinity; issue 9 item 10)."""
    return json.loads(text, parse_constant=_refuse)


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("an") / "shift.mcap"
    synthetic_bag(path, 2.2)
    return path


def test_analyze_outputs(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert analyze.main([str(bag), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    doc = _strict_json((out / "analysis.json").read_text())
    for name in ("shaft_velocities", "shaft_torques", "engagement", "accel_spectra"):
        png = Path(doc["plots"][name])
        assert png.is_file() and png.stat().st_size > 20_000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p["phase"] for p in doc["phases"]] == [0, 1, 2, 3]
    starts = [p["start"] for p in doc["phases"]]
    assert starts[1:] == pytest.approx(
        [synthetic.T_TORQUE, synthetic.T_INERTIA, synthetic.T_LOCK], abs=1.5e-3)
    locks = [e for e in doc["events"] if e["kind"] == "LOCK"]
    assert locks and locks[0]["element"] == "C1"
    assert locks[0]["sim_time"] == pytest.approx(synthetic.T_LOCK)
    j = doc["judder"][0]
    assert j["shaft"] == "driveline"
    # Synthetic driveline torque: 300 + 40 e^{-3 tau} sin(2 pi 12 tau) -> p-p just under 80.
    assert 60 < j["peak_to_peak_oscillation"] < 80
    assert j["dominant_frequencies"][0]["hz"] == pytest.approx(synthetic.JUDDER_HZ, abs=0.5)
    for c in ("clutch_drum", "c1_hub"):
        assert doc["spectra"][c]["dominant_frequencies"][0]["hz"] == pytest.approx(12.0, abs=0.5)
    assert "C1" in printed and "LOCK" in printed and "1.2200" in printed
    assert "inertia phase" in printed


def test_analyze_fallback_names(bag: Path, tmp_path: Path) -> None:
    doc = analyze.analyze(bag, tmp_path, spectrum_coordinates=["nope"],
                          driveline_shafts=["nope"], element="X9")
    assert "engagement" not in doc["plots"]
    assert set(doc["spectra"]) <= {"clutch_drum", "c1_hub"} and doc["spectra"]
    assert doc["judder"][0]["shaft"] in synthetic.SHAFTS
    assert len(doc["notes"]) >= 3


def test_analyze_truncated_bag(bag: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    data = bag.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.8)])
    doc = analyze.analyze(cut, tmp_path / "o")
    assert doc["bag"]["truncated"] and not doc["bag"]["complete"]
    assert doc["plots"]["shaft_velocities"]
    assert any("truncated" in n for n in doc["notes"])
    assert doc["phases"][0]["phase"] == 0


def test_analyze_missing_file(tmp_path: Path) -> None:
    assert analyze.main([str(tmp_path / "none.mcap"), "--out", str(tmp_path)]) == 2


def test_registers_as_subcommand(bag: Path, tmp_path: Path) -> None:
    import argparse

    parser = argparse.ArgumentParser(prog="clutch-rig")
    analyze.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["analyze", str(bag), "--out", str(tmp_path / "cli"),
                              "--spectrum-coordinates", "c1_hub"])
    assert args.func(args) == 0
    doc = _strict_json((tmp_path / "cli" / "analysis.json").read_text())
    assert list(doc["spectra"]) == ["c1_hub"]


def test_transient_locks_are_not_lock_ups() -> None:
    d = analyze.RigData()
    d.t = __import__("numpy").arange(0, 2, 1e-3)
    d.shafts = ["driveline"]
    d.torque = (100 + 0 * d.t).reshape(-1, 1)
    events = [
        {"element": "B1", "kind": "LOCK", "sim_time": 0.6859},
        {"element": "B1", "kind": "BREAK_AWAY", "sim_time": 0.6870},
        {"element": "C1", "kind": "LOCK", "sim_time": 1.22},
    ]
    lockups, transient = analyze.judder_metrics(d, events, "driveline", 0.5)
    assert [j["element"] for j in lockups] == ["C1"]
    assert [t["element"] for t in transient] == ["B1"]
