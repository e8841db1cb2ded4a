"""The clutch-rig CLI (stability / simulate / study subcommands)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from clutch_rig.cli import main
from clutch_rig.result import SimulationResult


def test_stability_json(capsys):
    assert main(["stability", "fourdof", "--friction-slope", "0.0001", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    ev = data["eigenvalues"]
    assert len(ev) == 8 and all(set(e) == {"real", "imag", "frequency_hz"} for e in ev)
    assert sum(1 for e in ev if e["real"] == 0 and e["imag"] == 0) == 3  # rigid-body zeros
    hz = sorted({round(e["frequency_hz"], 1) for e in ev if e["imag"] > 0})
    assert hz == [35.6, 88.5]  # Table 2


def test_stability_set_override(capsys):
    assert main(["stability", "fourdof", "--friction-slope", "0.0001", "--set", "F=1000",
                 "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)["eigenvalues"]
    reals = sorted(round(e["real"], 3) for e in ev if e["imag"] > 0)
    assert reals == [-0.278, -0.192]  # the printed Table 2 (see docs)
    assert main(["stability", "fourdof", "--set", "Fx=3"]) == 2


def test_simulate_writes_result(tmp_path, capsys):
    cfg = tmp_path / "net.yaml"
    cfg.write_text("""
name: two
inertias: [{name: a, J: 0.5}, {name: b, J: 1.0}]
frictions:
  - {name: c, kind: clutch, a: a, b: b, geometry: {ro: 0.1, ri: 0.08, surfaces: 2},
     friction: 0.12, mu_static: 0.14, normal_force: {type: ramp, t0: 0.0, t1: 0.1, v0: 0, v1: 4000}}
sources: [{name: T, node: a, torque: 20}]
initial: {omega: {a: 100, b: 0}}
""")
    out = tmp_path / "out"
    assert main(["simulate", str(cfg), "--out", str(out), "--t-end", "1.0", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [e["kind"] for e in summary["events"]] == ["CLOSE", "LOCK"]
    res = SimulationResult.load(out)
    assert res.omega.shape[1] == 2 and res.element_names == ("c",)
    assert res.events[1].kind.value == "LOCK"
    assert np.isclose(res.omega[-1, 0], res.omega[-1, 1])
    assert json.loads((out / "events.json").read_text())[1]["kind"] == "LOCK"


def test_study_fig5(tmp_path, capsys):
    assert main(["study", "fourdof", "fig5", "--out", str(tmp_path), "--t-end", "0.8",
                 "--quiet"]) == 0
    assert (tmp_path / "fourdof_fig5.png").stat().st_size > 10_000
    data = json.loads((tmp_path / "fourdof_fig5.json").read_text())
    assert data["stick_slip"]["break_aways"] == 1


@pytest.mark.slow
def test_python_dash_m(tmp_path):
    r = subprocess.run([sys.executable, "-m", "clutch_rig.cli", "stability", "fourdof", "--json"],
                       capture_output=True, text=True, check=True,
                       env={"PYTHONPATH": "ros2_ws/src/clutch_rig", "PATH": "/usr/bin:/bin"})
    assert json.loads(r.stdout)["eigenvalues"]
