"""Golden regression of every paper case (issue 10): the engine must reproduce the event
sequences, event times, final states and energy residuals recorded in
tests/physics/golden/golden.json (written by tests/physics/golden/make_golden.py with the engine
of commit "golden regression", before the compiled kernel).

Tolerances (issue 10 acceptance): the same event sequence (element, kind), every event time within
1e-9 s, every state value within 1e-9 relative to the largest magnitude of its vector (a vector
norm, so that a near-zero entry of a large vector is not judged alone), event torques within
1e-9 relative to the element's holding torque, the energy residual within 1e-9 of the energy
scale."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.physics.golden.cases import CASES, DATA, PARAM_FILES, summarize

GOLDEN = json.loads(DATA.read_text())["cases"] if DATA.exists() else {}
TIME_TOL = 1e-9  # s
REL_TOL = 1e-9


def test_golden_file_covers_every_case_and_parameter_file():
    assert sorted(GOLDEN) == sorted(CASES)
    from pathlib import Path

    params = Path(__file__).resolve().parents[2] / "ros2_ws/src/clutch_rig/params"
    shift_files = sorted(p.name for p in params.glob("*.yaml") if p.name != "sim.yaml")
    assert sorted(PARAM_FILES) == shift_files
    for case in PARAM_FILES.values():
        assert case is None or case in CASES


def _close_vec(name: str, got: list[float], want: list[float]) -> None:
    g, w = np.asarray(got, float), np.asarray(want, float)
    assert g.shape == w.shape, name
    scale = max(float(np.max(np.abs(w))) if w.size else 0.0, 1e-300)
    err = float(np.max(np.abs(g - w))) if w.size else 0.0
    assert err <= REL_TOL * scale, f"{name}: max error {err:.3g} vs scale {scale:.3g}"


def _nan(x: float | None) -> float:
    return math.nan if x is None else float(x)


@pytest.mark.parametrize("name", sorted(CASES))
def test_case_reproduces_golden(name):
    want = GOLDEN[name]
    got = json.loads(json.dumps(summarize(CASES[name].run())))
    seq_g = [(e["element"], e["kind"]) for e in got["events"]]
    seq_w = [(e["element"], e["kind"]) for e in want["events"]]
    assert seq_g == seq_w, f"{name}: event sequence changed"
    for eg, ew in zip(got["events"], want["events"], strict=True):
        assert abs(eg["time"] - ew["time"]) <= TIME_TOL, (name, eg, ew)
        scale = max(abs(_nan(ew["tst"])) if ew["tst"] is not None else 0.0, 1.0)
        for key in ("tint", "tst"):
            a, b = _nan(eg[key]), _nan(ew[key])
            assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= REL_TOL * scale, \
                (name, key, eg, ew)
    assert got["samples"] == want["samples"]
    assert abs(got["t_final"] - want["t_final"]) <= TIME_TOL
    assert got["element_state"] == want["element_state"]
    for key in ("q", "omega", "element_torque", "shaft_torque"):
        _close_vec(f"{name} {key}", got[key], want[key])
    assert abs(got["energy_relative_error"] - want["energy_relative_error"]) <= REL_TOL
    assert abs(got["input_work"] - want["input_work"]) <= REL_TOL * max(abs(want["input_work"]),
                                                                          1.0)
