"""Golden regression of every paper case (issue 10): the engine must reproduce the event
sequences, event times, final states and energy residuals recorded in
tests/physics/golden/golden.json (written by tests/physics/golden/make_golden.py with the engine
of commit "golden regression", before the compiled kernel).

Tolerances (issue 10 acceptance): the same event sequence (element, kind), every event time within
1e-9 s, every state value within 1e-9 relative to the largest magnitude of its vector (a vector
norm, so that a near-zero entry of a large vector is not judged alone), the energy residual
within 1e-9 of the energy scale. The torques recorded with an event (Tint, Tst at the located
time) are checked to 1e-6 of the holding torque only: they are the torques at the located time,
which is exact only to ``event_tol`` (1e-7 s in the shift), so a located time that moves by
4e-11 s inside that tolerance moves a break-away's Tint by dTint/dt x 4e-11 s (7e-9 Nm at the
Fig 13 B1 break-away, 180 Nm/s). The final shaft and element torques are derived from the state
by cancellation (k x (q_a - q_b) of angles ~1e3 rad, twists ~1e-3 rad), so they are checked to
1e-7 relative: the undamped Fig 13 runs keep every rounding difference in their locked
oscillation (measured after the compiled kernel: q 2e-12, omega 4e-10, shaft torque 3.3e-8).

The golden values themselves are exact only to their exponentials' rounding: the same engine with
every exponential computed in extended precision (tests/physics/golden/conditioning.py, its
differences recorded once in conditioning.json) ends 1-2e-9 from the golden file in every 13-DOF
case (the stiff shift's exponential is exact to ~3e-12 in double, and 25 000 steps carry it),
1e-8 in at13_fig13_negative's omega (the undamped judder keeps it) and 7.3e-9 s in at13_fig20's C1
lock (a slip that closes at only 12.3 rad/s^2). A case is therefore judged to the larger of the
issue's 1e-9 and its own recorded difference, per quantity (event times, q, omega): another
double-precision exponential (the engine's structured one, since 17 Dec 2026) may move a case by
as much as the golden's own exponentials moved it from the exact ones, and no more."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.physics.golden.cases import CASES, DATA, PARAM_FILES, summarize
from tests.physics.golden.conditioning import CONDITIONING, difference, extended_exponentials

GOLDEN = json.loads(DATA.read_text())["cases"] if DATA.exists() else {}
COND = json.loads(CONDITIONING.read_text())["cases"] if CONDITIONING.exists() else {}
TIME_TOL = 1e-9  # s
REL_TOL = 1e-9
EVENT_TORQUE_TOL = 1e-6  # of the holding torque (see the module docstring)
TORQUE_TOL = 1e-7  # derived torques, relative (see the module docstring)


def test_golden_file_covers_every_case_and_parameter_file():
    assert sorted(GOLDEN) == sorted(CASES)
    from pathlib import Path

    params = Path(__file__).resolve().parents[2] / "ros2_ws/src/clutch_rig/params"
    shift_files = sorted(p.name for p in params.glob("*.yaml") if p.name != "sim.yaml")
    assert sorted(PARAM_FILES) == shift_files
    for case in PARAM_FILES.values():
        assert case is None or case in CASES
    assert sorted(COND) == sorted(CASES)
    for name, c in COND.items():
        assert c["same_sequence"], name


# a 4-DOF case and the two 13-DOF cases whose recorded differences are the largest in time
@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18,
                    reason="long double is no wider than double on this platform")
@pytest.mark.parametrize("name", ["fourdof_fig4_35.6hz_mus0.13", "at13_nominal", "at13_fig20"])
def test_conditioning_file_is_reproduced(name):
    """The recorded differences are what the extended-precision run gives: within a factor of 2
    (the engine's other rounding differs between machines and versions) plus 1e-10."""
    with extended_exponentials():
        got = json.loads(json.dumps(summarize(CASES[name].run())))
    diff = difference(got, GOLDEN[name])
    assert diff["same_sequence"]
    for key in ("event_time", "q", "omega"):
        rec = COND[name][key]
        assert rec / 2 - 1e-10 <= diff[key] <= 2 * rec + 1e-10, (name, key, diff[key], rec)


def _close_vec(name: str, got: list[float], want: list[float], tol: float = REL_TOL) -> None:
    g, w = np.asarray(got, float), np.asarray(want, float)
    assert g.shape == w.shape, name
    scale = max(float(np.max(np.abs(w))) if w.size else 0.0, 1e-300)
    err = float(np.max(np.abs(g - w))) if w.size else 0.0
    assert err <= tol * scale, f"{name}: max error {err:.3g} vs scale {scale:.3g}"


def _nan(x: float | None) -> float:
    return math.nan if x is None else float(x)


@pytest.mark.parametrize("name", sorted(CASES))
def test_case_reproduces_golden(name):
    want = GOLDEN[name]
    cond = COND[name]
    time_tol = max(TIME_TOL, cond["event_time"])
    got = json.loads(json.dumps(summarize(CASES[name].run())))
    seq_g = [(e["element"], e["kind"]) for e in got["events"]]
    seq_w = [(e["element"], e["kind"]) for e in want["events"]]
    assert seq_g == seq_w, f"{name}: event sequence changed"
    for eg, ew in zip(got["events"], want["events"], strict=True):
        assert abs(eg["time"] - ew["time"]) <= time_tol, (name, eg, ew)
        scale = max(abs(_nan(ew["tst"])) if ew["tst"] is not None else 0.0, 1.0)
        for key in ("tint", "tst"):
            a, b = _nan(eg[key]), _nan(ew[key])
            assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= EVENT_TORQUE_TOL * scale, \
                (name, key, eg, ew)
    assert got["samples"] == want["samples"]
    assert abs(got["t_final"] - want["t_final"]) <= TIME_TOL
    assert got["element_state"] == want["element_state"]
    for key in ("q", "omega"):
        _close_vec(f"{name} {key}", got[key], want[key], max(REL_TOL, cond[key]))
    for key in ("element_torque", "shaft_torque"):
        _close_vec(f"{name} {key}", got[key], want[key], TORQUE_TOL)
    assert abs(got["energy_relative_error"] - want["energy_relative_error"]) <= REL_TOL
    assert abs(got["input_work"] - want["input_work"]) <= REL_TOL * max(abs(want["input_work"]),
                                                                          1.0)
