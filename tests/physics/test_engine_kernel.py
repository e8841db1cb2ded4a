"""The compiled kernel (clutch_rig.physics.kernel) as one implementation: the same source run
interpreted (NUMBA_DISABLE_JIT=1) gives the compiled run's events and states; the compiled loop
releases the GIL; the JIT cache lives in a per-user directory, so an install whose package
directory is read-only still runs; inputs the encoding does not know are refused by name.

Reference values: the interpreted run is the reference of the compiled one (the same arithmetic
up to reassociation: events within 1e-12 s, states within 1e-12 relative, far inside the golden
regression's 1e-9); the Fig 4 case (35.6 Hz, mu_static 0.13) is the paper's section 2.3 run."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clutch_rig.engine import Simulator, SolverOptions, simulate
from clutch_rig.errors import ConfigError
from clutch_rig.network import replace_friction, replace_source
from clutch_rig.physics import jit, kernel
from clutch_rig.studies.fourdof import fig4_network, fourdof_network

PKG = Path(__file__).resolve().parents[2] / "ros2_ws" / "src" / "clutch_rig"

# a short Fig 4 run that slides, locks and breaks away (0.36 .. 0.41 s holds three events)
SCRIPT = """
import json, sys
from clutch_rig.engine import SolverOptions, Simulator
from clutch_rig.studies.fourdof import fig4_network
from clutch_rig.physics import jit
sim = Simulator(fig4_network(35.6, mu_static=0.13), SolverOptions(dt=1e-3))
sim.advance(0.36)
sim.advance(0.05)
res = sim.result()
print(json.dumps({"jit": jit.jit_enabled(), "cache": jit.CACHE_DIR, "module": jit.__file__,
                  "events": [[e.time, e.element, e.kind.value] for e in res.events],
                  "X": res.omega[-1].tolist() + res.q[-1].tolist(), "n": int(res.t.size)}))
"""


def _run_child(env_extra: dict[str, str], cwd: Path, pythonpath: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_DISABLE_JIT",
                                                             "NUMBA_CACHE_DIR")}
    env["PYTHONPATH"] = str(pythonpath)
    env.update(env_extra)
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, cwd=cwd, check=True,
                         capture_output=True, text=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _in_process() -> dict:
    sim = Simulator(fig4_network(35.6, mu_static=0.13), SolverOptions(dt=1e-3))
    sim.advance(0.36)
    sim.advance(0.05)
    res = sim.result()
    return {"events": [[e.time, e.element, e.kind.value] for e in res.events],
            "X": res.omega[-1].tolist() + res.q[-1].tolist(), "n": int(res.t.size)}


def _same(a: dict, b: dict) -> None:
    assert [e[1:] for e in a["events"]] == [e[1:] for e in b["events"]]
    assert len(a["events"]) >= 3
    for ea, eb in zip(a["events"], b["events"], strict=True):
        assert abs(ea[0] - eb[0]) <= 1e-12
    assert a["n"] == b["n"]
    xa, xb = np.array(a["X"]), np.array(b["X"])
    assert np.max(np.abs(xa - xb)) <= 1e-12 * np.max(np.abs(xb))


def test_interpreted_kernel_matches_compiled(tmp_path):
    interp = _run_child({"NUMBA_DISABLE_JIT": "1"}, tmp_path, PKG)
    assert interp["jit"] is False
    _same(interp, _in_process())


def test_compiled_loop_releases_the_gil():
    assert kernel.run.targetoptions.get("nogil") is True


def test_read_only_install_runs_with_a_per_user_cache(tmp_path):
    site = tmp_path / "site"
    shutil.copytree(PKG / "clutch_rig", site / "clutch_rig",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for p in [site, *site.rglob("*")]:
        mode = p.stat().st_mode
        p.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    home = tmp_path / "home"
    home.mkdir()
    try:
        got = _run_child({"HOME": str(home), "XDG_CACHE_HOME": "", "PYTHONDONTWRITEBYTECODE": "1"},
                         tmp_path, site)
    finally:
        for p in [site, *site.rglob("*")]:
            p.chmod(p.stat().st_mode | stat.S_IWUSR)
    assert got["module"].startswith(str(site))
    # named after the sources it compiles (physics/jit.py, source_digest)
    assert got["cache"] == str(home / ".cache" / "clutch_rig" / "numba"
                               / ("src-" + jit.source_digest(site / "clutch_rig")))
    if got["jit"]:
        assert any((home / ".cache" / "clutch_rig" / "numba").rglob("*.nbi"))
    _same(got, _in_process())


def test_unknown_profile_is_refused_by_name():
    net = fourdof_network()

    def wobble(t: float) -> float:
        return 6000.0

    with pytest.raises(ConfigError, match=r"friction element 'clutch': profile type function"):
        Simulator(replace_friction(net, "clutch", normal_force=wobble))
    with pytest.raises(ConfigError, match=r"torque source 'T1': profile type function"):
        Simulator(replace_source(net, "T1", model=wobble))


def test_nested_profiles_evaluate_like_the_model():
    # Sum / Fluctuation / Sine / Burst / Ramp / PiecewiseLinear nested: the kernel's program
    # gives the profile's own value at every time (the model class is the reference)
    from clutch_rig.profiles import Burst, Constant, Fluctuation, PiecewiseLinear, Ramp, Sine, Sum

    prof = Sum((Fluctuation(PiecewiseLinear((0.0, 0.1, 0.1, 0.3), (0.0, 5e3, 6e3, 6e3)), 10.0,
                            35.6, 0.3, 0.05),
                Sine(200.0, 88.5, 0.1, 50.0, 0.02), Burst(300.0, 80.0, 0.05, 0.2, 0.4),
                Ramp(0.1, 0.2, 0.0, 100.0), Constant(7.0)))
    sim = Simulator(replace_friction(fourdof_network(), "clutch", normal_force=prof))
    for t in np.linspace(-0.01, 0.35, 721):
        assert sim._force(0, float(t)) == pytest.approx(prof(float(t)), rel=1e-14, abs=1e-9)


def test_result_of_a_kernel_run_closes_the_energy_balance():
    res = simulate(fig4_network(88.5, mu_static=0.13), 0.6, SolverOptions(dt=5e-4))
    assert len(res.events) > 5
    assert res.energy.relative_error < 1e-6


def test_marginal_paper_method_lock_does_not_chatter():
    # Table 1 with the paper's Tint at dt 2e-3: mu_static = mu_kinetic, so at the lock |Tint|
    # sits a hair above Tst and the first attempts slip through; the retry at the same instant
    # uses the current accelerations and locks. Reference: the interpreted engine before the
    # kernel (commit 48d441b) locks once, at 0.4532331430368 s, with Tint 448.32401746738 Nm.
    sim = Simulator(fourdof_network(), SolverOptions(dt=2e-3, tint_method="paper"))
    sim.advance(0.6)
    assert [(e.element, e.kind.value) for e in sim.events] == [("clutch", "LOCK")]
    assert abs(sim.events[0].time - 0.4532331430368) < 1e-9
    assert abs(sim.events[0].tint - 448.32401746738) < 1e-6


def test_lazy_accelerations_are_those_of_the_full_product():
    # Inside one kernel call the step-end accelerations are left out of the fused product
    # unless a guard needs them (kernel._settle computes them before the call returns). The
    # 13-DOF shift's first 0.05 s (C1 open, B1 stuck: no guard needs them) taken as one call
    # must leave the same state, alpha and alpha_prev, bit for bit, as the same steps taken
    # one call per step, where alpha is that of the single step of the call. Independent
    # reference: alpha = acc_x X + acc_u u of the configuration (assembly.py). The fused rows
    # (acc_x Fx, entries up to ~1e6 in this stiff network) differ from it by reassociation
    # only: 2.4e-9 of the scale measured here, so 1e-7; a stale alpha (the previous state's)
    # would be off by the one-step change, which the last assertion shows is far larger.
    from clutch_rig.powertrain.shift import ShiftOptions, build_shift

    setup = build_shift(ShiftOptions(dt=1e-4, record=False))
    one = Simulator(setup.network, setup.solver)
    one.advance(0.05)
    per = Simulator(setup.network, setup.solver)
    prev = per._k.alpha.copy()
    for _ in range(500):
        prev = per._k.alpha.copy()
        per.advance(1e-4)
    assert abs(one.t - 0.05) < 1e-12 and abs(per.t - one.t) < 1e-12
    assert not one.events and not per.events
    assert np.array_equal(one._k.X, per._k.X)
    assert np.array_equal(one._k.alpha, per._k.alpha)
    assert np.array_equal(one._k.alpha_prev, prev)
    cfg = one.asm.configuration(one.state.stuck)
    want = cfg.acc_x @ one._k.X + cfg.acc_u @ one._k.u
    err = np.max(np.abs(one._k.alpha - want))
    assert err <= 1e-7 * np.max(np.abs(want))
    assert np.max(np.abs(one._k.alpha_prev - one._k.alpha)) > 100.0 * err


# the 13-DOF shift through all four of its events (C1 closes at 0.45 s, B1 breaks away, B1
# opens at 0.8 s, C1 locks at ~1.22 s), recording: every path of the reduced-coordinate kernel
# (the kept reduced state, the full state formed for samples, the trial steps of location)
SCRIPT13 = """
import json
from clutch_rig.engine import Simulator
from clutch_rig.physics import jit
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
s = build_shift(ShiftOptions(t_end=1.3, record=True))
sim = Simulator(s.network, s.solver)
sim.advance(1.3)
res = sim.result(energy=False)
print(json.dumps({"jit": jit.jit_enabled(), "events": [[e.time, e.element, e.kind.value]
                  for e in res.events], "w": res.omega[::997].tolist(), "n": int(res.t.size)}))
"""


def test_interpreted_kernel_matches_compiled_through_the_shift(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR",)}
    env.update({"PYTHONPATH": str(PKG), "NUMBA_DISABLE_JIT": "1"})
    out = subprocess.run([sys.executable, "-c", SCRIPT13], env=env, cwd=tmp_path, check=True,
                         capture_output=True, text=True, timeout=900)
    interp = json.loads(out.stdout.strip().splitlines()[-1])
    assert interp["jit"] is False
    from clutch_rig.powertrain.shift import ShiftOptions, build_shift

    s = build_shift(ShiftOptions(t_end=1.3, record=True))
    sim = Simulator(s.network, s.solver)
    sim.advance(1.3)
    res = sim.result(energy=False)
    assert [e[1:] for e in interp["events"]] == [[e.element, e.kind.value] for e in res.events]
    assert [e[1:] for e in interp["events"]] == [["C1", "CLOSE"], ["B1", "BREAK_AWAY"],
                                                 ["B1", "OPEN"], ["C1", "LOCK"]]
    # the matrix exponentials of the stiff shift differ between the two (BLAS products in the
    # compiled expm, numpy's interpreted) by up to ~3e-12 relative (tests/physics/test_expm.py,
    # STIFF_TOL), which the stiff shift amplifies: measured here 5e-11 s and 6e-11 relative;
    # bounds those of the golden regression (1e-9 s, 1e-9 relative). A path of the kernel that
    # differs between the two (an index out of its slice, a branch) moves them far more.
    err_t = max(abs(ea[0] - eb.time) for ea, eb in zip(interp["events"], res.events,
                                                        strict=True))
    assert err_t <= 1e-9
    assert interp["n"] == res.t.size
    wa, wb = np.array(interp["w"]), res.omega[::997]
    err_w = np.max(np.abs(wa - wb)) / np.max(np.abs(wb))
    assert err_w <= 1e-9, (err_t, err_w)
    print(f"interpreted vs compiled: events {err_t:.2e} s, speeds {err_w:.2e} relative")
