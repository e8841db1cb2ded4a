"""Benchmark: the nominal 2.5 s 2-3 upshift of the 13-DOF powertrain (issue 4).

Prints, in one run (issue 10): the engine's real-time factor (simulated / wall time of
``advance``, one process, one BLAS thread) at ``--dt`` (default 1e-4 s) with every transition
located to ``--event-tol`` (default 1e-6 s); the speed ratio against a scipy
``solve_ivp(method="BDF")`` run of the same model in the same process
(:mod:`clutch_rig.powertrain.reference`: the same assembled equations, inputs and switching rule,
events located by ``solve_ivp`` on its dense output) at matched accuracy; the compute limit
measured in the same run -- the bare arithmetic of a step, two compiled mat-vecs of the reduced
state (2 x the degrees of freedom of the free configuration), no inputs, no events -- and the
engine's ratio to it; the JIT's cold-cache compile and warm start (fresh processes) and the wall
time of a whole warm ``clutch-rig shift``.

Accuracy matching: "truth" is BDF at rtol 1e-8 (rtol 1e-9 takes minutes).  Two error measures
against it: the event-time errors of the band slip and the C1 lock-up, and the largest turbine /
C1-hub speed error on a 2 ms grid.  BDF runs at the loosest rtol (atol = 1e-2 rtol) of a
half-decade ladder whose event-time error AND speed error are both <= the engine's; its run time
(without dense output) is then compared.  Times are the best of ``--repeat`` runs.  Not a
test: numbers depend on the machine and its load.

    scripts/bench at13 [--dt 1e-4] [--repeat 3] [--no-jit-timing] [--json]
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "clutch_rig"))

import numpy as np  # noqa: E402

from clutch_rig.assembly import clear_caches  # noqa: E402
from clutch_rig.bench.calltimers import timed_calls  # noqa: E402
from clutch_rig.bench.jit_timing import compile_and_start, compute_limit, shift_cli_wall  # noqa: E402
from clutch_rig.engine import Simulator  # noqa: E402
from clutch_rig.powertrain.reference import solve_bdf  # noqa: E402
from clutch_rig.powertrain.shift import ShiftOptions, build_shift  # noqa: E402

T_END = 2.5
GRID = 2e-3
KEY_EVENTS = (("B1", "BREAK_AWAY"), ("C1", "LOCK"))


def _key_times(events: list[tuple[float, str, str]]) -> dict[str, float]:
    out = {}
    for el, kind in KEY_EVENTS:
        ts = [t for t, e, k in events if e == el and k == kind]
        out[f"{el}_{kind}"] = ts[0] if ts else float("nan")
    return out


def engine_run(dt: float, event_tol: float, record: bool, cold: bool = True
               ) -> tuple[Simulator, float]:
    """One shift's ``advance`` (wall s). ``cold``: the per-process configuration and propagator
    caches (:func:`clutch_rig.assembly.clear_caches`) emptied first, as for a process's first
    shift; warm: a repeat of the same shift in the same process, which reuses every full- and
    partial-step propagator (a sweep point of another friction or pressure reuses the full-step
    ones only, so it falls between the two)."""
    if cold:
        clear_caches()
    setup = build_shift(ShiftOptions(dt=dt, event_tol=event_tol, record=record, t_end=T_END))
    sim = Simulator(setup.network, setup.solver)
    t0 = time.perf_counter()
    sim.advance(T_END)
    return sim, time.perf_counter() - t0


def breakdown(dt: float, event_tol: float, repeat: int = 10) -> dict[str, float]:
    """Where a cold run's ``advance`` goes (the fastest of ``repeat`` runs): the compiled
    kernel calls (the grid steps and the partial steps after events), the propagators and step
    matrices formed in Python (matrix exponentials of the configurations' full steps and of the
    event-location and post-event partial steps, and their fused matrices), and the rest (event
    location and transitions in Python, configuration changes). Measured by wrapping the
    engine's references to those functions with a timer (~1 us per call, ~30 calls a run)."""
    import clutch_rig.engine as eng
    from clutch_rig.physics import kernel as kn

    best: dict[str, float] | None = None
    with timed_calls([(kn, "run", "kernel"), (kn, "step_once", "kernel"),
                      (eng, "propagator", "exponentials"),
                      (eng, "partial_fused", "exponentials")]) as acc:
        for _ in range(repeat):
            acc.clear()
            sim, wall = engine_run(dt, event_tol, record=False)
            row = {"wall_s": wall, "kernel_s": acc.seconds["kernel"],
                   "kernel_calls": acc.calls["kernel"],
                   "exponentials_s": acc.seconds["exponentials"],
                   "exponential_calls": acc.calls["exponentials"],
                   "rest_s": wall - acc.seconds["kernel"] - acc.seconds["exponentials"],
                   "events": len(sim.events)}
            if best is None or wall < best["wall_s"]:
                best = row
    assert best is not None
    return best


def _engine_grid(sim: Simulator, grid: np.ndarray) -> np.ndarray:
    res = sim.result()
    t = res.t
    keep = np.concatenate([[True], np.diff(t) > 0])
    return np.column_stack([np.interp(grid, t[keep], res.omega[keep, k])
                            for k in range(res.omega.shape[1])])


def run_benchmark(dt: float = 1e-4, event_tol: float = 1e-6, repeat: int = 3,
                  jit_timing: bool = True) -> dict[str, Any]:
    setup = build_shift(ShiftOptions(t_end=T_END))
    net = setup.network
    names = net.coordinate_names
    cols = [names.index("turbine"), names.index("c1_hub")]
    grid = np.arange(0.0, T_END - 1e-9, GRID)
    truth = solve_bdf(net, T_END, rtol=1e-8, atol=1e-10, t_eval=grid)
    t_truth = _key_times(list(truth.events))
    w_truth = truth.X_grid[:, len(names):][:, cols]

    # ---- engine: accuracy (recorded run) and speed (best of repeat, not recording) ----------
    sim, _ = engine_run(dt, event_tol, record=True)
    ev = [(e.time, e.element, e.kind.value) for e in sim.events]
    t_eng = _key_times(ev)
    eng_event_err = max(abs(t_eng[k] - t_truth[k]) for k in t_truth)
    eng_speed_err = float(np.max(np.abs(_engine_grid(sim, grid)[:, cols] - w_truth)))
    # the engine and the limit are cheap (~20 and ~10 ms a run): best of many, because this
    # VM runs the same compiled loop at two speeds, in phases (the bare mat-vec loop 181 and
    # 324 ns/step in two runs of this bench minutes apart). So both take the same number of
    # runs, alternating run by run, and see the same phases: until 18 Dec 2026 the engine's
    # best of 10 was taken before the limit's best of 30, and a phase change between them
    # moved the ratio to 1.1 or 2.2
    fast_repeat = max(repeat, 30)
    steps = round(T_END / dt)
    size = 2 * sim.asm.configuration(frozenset()).dof
    walls, limits = [], []
    for _ in range(fast_repeat):
        walls.append(engine_run(dt, event_tol, record=False)[1])
        limits.append(compute_limit(size, steps, repeat=1))
    eng_wall = min(walls)
    limit = min(limits, key=lambda x: x["wall_s"])
    warm_wall = min(engine_run(dt, event_tol, record=False, cold=False)[1]
                    for _ in range(fast_repeat))
    parts = breakdown(dt, event_tol, fast_repeat)

    # ---- BDF ladder at matched accuracy ------------------------------------------------------
    chosen = None
    ladder = []
    for rtol in (1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8):
        r = solve_bdf(net, T_END, rtol=rtol, atol=rtol * 1e-2, t_eval=grid)
        tb = _key_times(list(r.events))
        e_ev = max(abs(tb[k] - t_truth[k]) for k in t_truth)
        e_sp = float(np.max(np.abs(r.X_grid[:, len(names):][:, cols] - w_truth)))
        ladder.append({"rtol": rtol, "event_err_s": e_ev, "speed_err_rad_s": e_sp,
                       "wall_s": r.wall, "nfev": r.nfev, "restarts": r.restarts})
        if e_ev <= max(eng_event_err, 1e-9) and e_sp <= eng_speed_err:
            chosen = rtol
            break
    if chosen is None:
        chosen = ladder[-1]["rtol"]
    bdf_walls = [solve_bdf(net, T_END, rtol=chosen, atol=chosen * 1e-2).wall
                 for _ in range(repeat)]
    bdf_wall = min(bdf_walls)
    jt = compile_and_start() if jit_timing else None
    cli = shift_cli_wall() if jit_timing else None
    return {
        "model": "at13 nominal 2-3 shift", "t_end_s": T_END, "engine_dt_s": dt,
        "event_tol_s": event_tol, "engine_wall_s": eng_wall,
        "real_time_factor": T_END / eng_wall,
        "engine_warm_wall_s": warm_wall, "warm_real_time_factor": T_END / warm_wall,
        "engine_event_err_s": eng_event_err, "engine_speed_err_rad_s": eng_speed_err,
        "engine_events": t_eng, "truth_events": t_truth,
        "bdf_rtol": chosen, "bdf_wall_s": bdf_wall, "speed_ratio_vs_bdf": bdf_wall / eng_wall,
        "bdf_ladder": ladder,
        "engine_ns_per_step": eng_wall / steps * 1e9,
        "compute_limit": limit, "limit_real_time_factor": T_END / limit["wall_s"],
        "ratio_to_limit": eng_wall / limit["wall_s"],
        "jit": jt, "shift_cli_wall_s": cli, "breakdown": parts,
        "targets": {"real_time_factor": 200.0, "speed_ratio_vs_bdf": 100.0,
                    "ratio_to_limit": 2.0, "shift_cli_wall_s": 1.5},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=1e-4)
    ap.add_argument("--event-tol", type=float, default=1e-6)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-jit-timing", action="store_true",
                    help="skip the cold/warm start processes and the CLI timing")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    r = run_benchmark(a.dt, a.event_tol, a.repeat, not a.no_jit_timing)
    if a.json:
        print(json.dumps(r, indent=1))
        return 0
    print(f"at13 nominal 2-3 shift, {T_END} s simulated, engine dt {a.dt:g} s, events located to "
          f"{a.event_tol:g} s")
    print(f"  engine: wall {r['engine_wall_s']:.4f} s ({r['engine_ns_per_step']:.0f} ns per step) "
          f"-> real-time factor {r['real_time_factor']:.1f}x (target >= 200x), caches emptied "
          f"before each run")
    print(f"  engine, warm caches (the same shift repeated in one process): wall "
          f"{r['engine_warm_wall_s']:.4f} s -> {r['warm_real_time_factor']:.1f}x")
    lim = r["compute_limit"]
    print(f"  compute limit (two compiled {lim['size']}x{lim['size']} mat-vecs per step, no "
          f"inputs, no events): {lim['wall_s']:.4f} s ({lim['ns_per_step']:.0f} ns per step) -> "
          f"{r['limit_real_time_factor']:.0f}x real time; engine / limit = "
          f"{r['ratio_to_limit']:.2f} (target <= 2)")
    b = r["breakdown"]
    steps = round(T_END / a.dt)
    print(f"  where a cold run goes (fastest of its runs, {b['wall_s'] * 1e3:.2f} ms): compiled "
          f"kernel {b['kernel_s'] * 1e3:.2f} ms ({b['kernel_s'] / steps * 1e9:.0f} ns per step, "
          f"{b['kernel_calls']} calls); exponentials and step matrices "
          f"{b['exponentials_s'] * 1e3:.2f} ms ({b['exponential_calls']} propagators); event "
          f"location, transitions and the rest in Python {b['rest_s'] * 1e3:.2f} ms "
          f"({b['events']} events)")
    print(f"  engine error vs BDF rtol 1e-8: events {r['engine_event_err_s']:.2e} s, "
          f"speeds {r['engine_speed_err_rad_s']:.2e} rad/s")
    print(f"  BDF at matched accuracy (rtol {r['bdf_rtol']:g}): wall {r['bdf_wall_s']:.3f} s -> "
          f"engine is {r['speed_ratio_vs_bdf']:.1f}x faster (target >= 100x)")
    for row in r["bdf_ladder"]:
        print(f"    BDF rtol {row['rtol']:.0e}: event err {row['event_err_s']:.2e} s, speed err "
              f"{row['speed_err_rad_s']:.2e} rad/s, wall {row['wall_s']:.2f} s")
    jt = r["jit"]
    if jt is not None:
        c, w = jt["cold"], jt["warm"]
        print(f"  JIT cold cache: import {c['import_s']:.2f} s, first run {c['first_run_s']:.2f} s "
              f"(compile ~{jt['compile_s']:.1f} s), process {c['process_wall_s']:.2f} s")
        print(f"  JIT warm start: import {w['import_s']:.2f} s, first run "
              f"{w['first_run_s']:.3f} s, process {w['process_wall_s']:.2f} s")
        print(f"  warm 'clutch-rig shift' (nominal, dt 1e-4): {r['shift_cli_wall_s']:.2f} s wall "
              f"in all (target < 1.5 s)")
    print(f"  machine load average: {' '.join(f'{x:.1f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} CPUs; shared with other work, numbers vary)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
