"""The clutch-rig CLI (stability / simulate / study subcommands)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import clutch_rig
from clutch_rig.cli import EXIT_DIVERGED, EXIT_USAGE, main
from clutch_rig.powertrain.torque_converter import STORE_ENV
from clutch_rig.result import SimulationResult


@pytest.fixture(autouse=True)
def _own_converter_store(tmp_path, monkeypatch):
    """The shifts' converter tables go to the test's own store, not the user's
    ~/.cache/clutch_rig/converter (numba's cache stays where it is: moved, every child process
    would compile the kernel again); the CLI child processes inherit it."""
    monkeypatch.setenv(STORE_ENV, str(tmp_path / "converter-store"))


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


# -- errors: one line on stderr, no traceback, exit 2 (config / usage) or 3 (divergence) --------
_PKG = str(Path(clutch_rig.__file__).resolve().parents[1])


def _cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The real ``clutch-rig`` process (python -m), so exit code and stderr are the user's."""
    env = {**os.environ, "PYTHONPATH": _PKG}
    return subprocess.run([sys.executable, "-m", "clutch_rig.cli", *argv], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=600)


@pytest.mark.parametrize("out", [False, True])
def test_divergence_exits_3_with_one_line_saying_when(tmp_path, out):
    # issue 9 item 1: `clutch-rig simulate fourdof --set T1=1e200` (T1 = 1e200 Nm on the 4-DOF
    # network blows the state up within ms) exits non-zero with one line: diverged, and when
    argv = ["simulate", "fourdof", "--set", "T1=1e200"]
    r = _cli(*argv, *(["--out", str(tmp_path / "o")] if out else []), cwd=tmp_path)
    assert r.returncode == EXIT_DIVERGED == 3, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("clutch-rig simulate: the run diverged: ")
    assert re.search(r"at t=[0-9.eE+-]+ s", lines[0]), lines[0]
    assert r.stdout == "" and not (tmp_path / "o").exists()  # no result of a diverged run


def test_simulate_without_out_prints_the_summary_only(tmp_path, capsys):
    assert main(["simulate", "fourdof", "--t-end", "0.2", "--quiet"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["out"] is None and isinstance(doc["energy_balance_relative_error"], float)
    assert set(doc["stick_slip"]) == {"clutch"}


def test_config_error_exits_2_in_one_line_in_a_real_process(tmp_path):
    r = _cli("shift", "--set", "C1_slop=5e4", "--t-end", "0.1", "--quiet", cwd=tmp_path)
    assert r.returncode == EXIT_USAGE == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "unknown parameter 'C1_slop' (did you mean 'C1_slope'?)" in r.stderr


@pytest.mark.parametrize(("argv", "code", "needle"), [
    (["stability", "fourdof", "--set", "Fx=3"], 2, "unknown parameter 'Fx'"),
    (["stability", "fourdof", "--set", "F"], 2, "--set expects NAME=VALUE"),
    (["stability", "fourdof", "--set", "F=nan"], 2, "'nan' is not a finite number"),
    (["simulate", "fourdof", "--out", "{tmp}/o", "--set", "T1=-inf"], 2, "not a finite number"),
    (["simulate", "/nonexistent/net.yaml", "--out", "{tmp}/o"], 2, "cannot read network file"),
    (["simulate", "{tmp}/broken.yaml", "--out", "{tmp}/o"], 2, "invalid YAML"),
    (["simulate", "fourdof", "--out", "{tmp}/o", "--dt", "-1"], 2, "dt"),
    (["simulate", "fourdof", "--out", "{tmp}/file/o"], 1, "NotADirectoryError"),
    (["study", "fourdof", "fig10", "--out", "{tmp}/o"], 2, "figure must be fig3"),
    (["study", "at13", "fig3", "--out", "{tmp}/o"], 2, "figure must be one of"),
    (["shift", "--pressure-burst", "lots", "--t-end", "0.1"], 2, "lots"),
    (["shift", "--set", "nope=1", "--t-end", "0.1"], 2, "unknown parameter 'nope'"),
    (["analyze", "{tmp}/missing.mcap"], 2, "no such file"),
    (["analyze", "{tmp}/broken.yaml"], 2, "error"),
])
def test_every_subcommand_reports_errors_in_one_line(argv, code, needle, tmp_path, capsys):
    (tmp_path / "broken.yaml").write_text("inertias: [{name: a, J: 1}\n  bad: [\n")
    (tmp_path / "file").write_text("a file, not a directory")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main([*argv, "--quiet"] if argv[0] in ("simulate", "study", "shift") else argv) == code
    cap = capsys.readouterr()
    assert cap.err.count("\n") == 1, cap.err
    assert needle in cap.err and "Traceback" not in cap.err
    assert cap.out == ""


def test_shift_out_keeps_the_energy_terms(tmp_path, capsys):
    # without --out the shift skips the energy bookkeeping (its report and metrics do not read
    # it); result.npz keeps it: finite, and the run's input work grows (the engine drives)
    assert main(["shift", "--t-end", "0.05", "--quiet", "--json", "--out", str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["result_dir"] == str(tmp_path)
    res = SimulationResult.load(tmp_path)
    for name in ("kinetic", "potential", "input_work", "viscous_dissipation",
                 "friction_dissipation", "lock_loss"):
        assert np.isfinite(getattr(res.energy, name)).all(), name
    assert res.energy.input_work[-1] > 0
