"""The ``clip`` profile: ``of(t)`` limited to [min, max] (either bound optional, not both), e.g.
a normal force max(0, ...) that must not go negative; the model
(:class:`clutch_rig.profiles.Clip`) and the kernel (``OP_CLIP``, compiled and interpreted) agree.

Reference values: the definition min(max(of(t), min), max) computed here by hand from the
closed forms of the inner profiles (a sine 2000 sin(2 pi 5 t) and a ramp 0 -> 6000 over
[0, 0.1]); the interpreted kernel (NUMBA_DISABLE_JIT=1) is the reference of the compiled one
(test_engine_kernel.py: one source, the same arithmetic)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clutch_rig.engine import SolverOptions, simulate
from clutch_rig.errors import ConfigError
from clutch_rig.network import network_from_dict, packaged_config, replace_friction
from clutch_rig.profiles import Clip, Ramp, Sine, Step, Sum, profile_from_dict
from clutch_rig.state import EventKind
from clutch_rig.studies.fourdof import fourdof_network

from .test_profile_step import kernel_value

PKG = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "clutch_rig"

# the force of a user's textbook chain: a ramp with an oscillation that dips below zero, cut at 0
SPEC = {"type": "clip", "min": 0,
        "of": {"type": "sum", "terms": [
            {"type": "ramp", "t0": 0.0, "t1": 0.1, "v0": -1000.0, "v1": 6000.0},
            {"type": "sine", "amplitude": 2000.0, "frequency": 5.0}]}}
TIMES = np.linspace(-0.05, 0.5, 2201).tolist()


def _by_hand(t: float) -> float:
    ramp = -1000.0 if t <= 0 else 6000.0 if t >= 0.1 else -1000.0 + 7000.0 * t / 0.1
    sine = 2000.0 * math.sin(2 * math.pi * 5.0 * t) if t >= 0 else 0.0
    return max(0.0, ramp + sine)


def test_clip_values_model_and_kernel():
    p = profile_from_dict(SPEC)
    assert isinstance(p, Clip) and p.lo == 0.0 and p.hi is None
    negative = 0
    for t in TIMES:
        want = _by_hand(t)
        assert p(t) == pytest.approx(want, rel=1e-12, abs=1e-9)
        assert kernel_value(p, t) == p(t)
        negative += p.of(t) < 0
    assert negative > 100  # the clip is active on part of the grid


def test_both_bounds_and_upper_only():
    s = Sine(10.0, 1.0)
    both = Clip(s, -2.0, 3.0)
    upper = profile_from_dict({"type": "clip", "of": {"type": "sine", "amplitude": 10.0,
                                                      "frequency": 1.0}, "max": 3.0})
    for t in TIMES:
        v = s(t)
        assert both(t) == min(max(v, -2.0), 3.0) == kernel_value(both, t)
        assert upper(t) == min(v, 3.0) == kernel_value(upper, t)


def test_clip_nested_in_sum_and_sum_in_clip_in_clip():
    inner = Clip(Ramp(0.0, 1.0, -5.0, 5.0), lo=0.0)
    s = Sum((inner, Step(0.5, 0.0, 1.0), Clip(Sine(4.0, 2.0), hi=1.0)))
    outer = Clip(Sum((s, Clip(s, lo=2.0))), lo=0.5, hi=7.0)
    for t in TIMES:
        r = min(max(-5.0 + 10.0 * t, -5.0), 5.0) if 0 < t < 1 else (-5.0 if t <= 0 else 5.0)
        by_hand = max(r, 0.0) + (1.0 if t >= 0.5 else 0.0) + min(Sine(4.0, 2.0)(t), 1.0)
        assert s(t) == pytest.approx(by_hand, abs=1e-12)
        assert kernel_value(s, t) == s(t)
        assert outer(t) == min(max(s(t) + max(s(t), 2.0), 0.5), 7.0)
        assert kernel_value(outer, t) == outer(t)


def test_bad_clip_specs_are_refused():
    sine = {"type": "sine", "amplitude": 1.0, "frequency": 1.0}
    cases = [
        ({"type": "clip", "of": sine}, "needs 'min' or 'max'"),
        ({"type": "clip", "min": 0}, "needs 'of'"),
        ({"type": "clip", "of": sine, "min": 2, "max": 1}, "min <= max"),
        ({"type": "clip", "of": sine, "min": ".nan"}, "expected a number"),
        ({"type": "clip", "of": sine, "min": float("inf")}, "finite"),
        ({"type": "clip", "of": sine, "mn": 0}, "did you mean 'min'"),
        ({"type": "clip", "of": {"type": "sine", "amplitud": 1.0, "frequency": 1.0}, "min": 0},
         r"profile\.of\.amplitud"),
    ]
    for spec, msg in cases:
        with pytest.raises(ConfigError, match=msg) as ei:
            profile_from_dict(spec)
        assert "\n" not in str(ei.value)


def test_clipped_force_in_a_network_file_opens_and_closes():
    import yaml

    d = yaml.safe_load(packaged_config("fourdof").read_text())
    # 6000 N with a 8000 N sine dipping it below 0 around t = 0.0375 s, clipped at 0
    d["frictions"][0]["normal_force"] = {"type": "clip", "min": 0, "of": {
        "type": "sum", "terms": ["F", {"type": "sine", "amplitude": 8000.0, "frequency": 10.0,
                                        "phase": math.pi}]}}
    net = network_from_dict(d)
    res = simulate(net, 0.1, SolverOptions(dt=1e-4))
    opens = [e.time for e in res.events if e.kind is EventKind.OPEN]
    closes = [e.time for e in res.events if e.kind is EventKind.CLOSE]
    # 6000 - 8000 sin(2 pi 10 t) <= 0 for sin >= 0.75: t in [asin(.75), pi - asin(.75)]/(20 pi)
    t_open = math.asin(0.75) / (20 * math.pi)
    t_close = (math.pi - math.asin(0.75)) / (20 * math.pi)
    assert len(opens) >= 1 and len(closes) >= 1
    assert abs(opens[0] - t_open) <= 1e-8 and abs(closes[0] - t_close) <= 1e-8
    assert float(np.min(res.normal_force[:, 0])) >= 0.0
    ref = replace_friction(fourdof_network(), "clutch", normal_force=net.frictions[0].normal_force)
    assert [e.time for e in simulate(ref, 0.1, SolverOptions(dt=1e-4)).events] == \
        [e.time for e in res.events]


CHILD = """
import json
import numpy as np
from clutch_rig.physics import jit, kernel
from clutch_rig.physics.input_plan import _Builder
from clutch_rig.profiles import profile_from_dict
spec = json.loads(%r)
b = _Builder()
start, ln = b.program(profile_from_dict(spec), "t")
tab, pi, pf = b.arrays()
ts = np.linspace(-0.05, 0.5, 2201)
print(json.dumps({"jit": jit.jit_enabled(), "v": [float(kernel.eval_program(
    pi, pf, tab, start, ln, float(t), np.zeros(b.depth))) for t in ts]}))
"""


def test_new_ops_interpreted_equal_compiled(tmp_path):
    spec = {"type": "sum", "terms": [SPEC, {"type": "step", "time": 0.25, "before": 0.0,
                                            "after": 1.0},
                                     {"type": "clip", "of": {"type": "step", "time": 0.3,
                                                             "before": -1.0, "after": 9.0},
                                      "min": 0.0, "max": 2.0}]}
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    env["PYTHONPATH"] = str(PKG)
    got = {}
    for flag in ("0", "1"):
        env["NUMBA_DISABLE_JIT"] = flag
        out = subprocess.run([sys.executable, "-c", CHILD % json.dumps(spec)], env=env,
                             cwd=tmp_path, check=True, capture_output=True, text=True,
                             timeout=600)
        got[flag] = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["1"]["jit"] is False and got["0"]["jit"] is True
    p = profile_from_dict(spec)
    assert got["0"]["v"] == got["1"]["v"] == [p(t) for t in TIMES]
