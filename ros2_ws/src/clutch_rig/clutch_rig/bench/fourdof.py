"""Benchmark: the Fig 4 (35.6 Hz) run -- real-time factor and speed ratio against a scipy
``solve_ivp(method="BDF")`` implementation of the same equations with the paper's switching.

Run: ``python -m clutch_rig.bench.fourdof [--t-end 1.0] [--repeat 5] [--no-jit-timing] [--json]``
(sets OPENBLAS_NUM_THREADS=1 etc. before numpy loads: one core, no BLAS thread contention).
The engine's time is the whole ``simulate`` call (set-up, steps, events, result), printed twice:
with a cold propagator cache (:func:`clutch_rig.assembly.clear_caches` before every run: a fresh
process's first shift builds its configurations and matrix exponentials) and a warm one (the
same run repeated: the per-process caches of :mod:`clutch_rig.assembly` hold the configurations,
the full-step propagators and the post-event partial steps' ones; a sweep point with other event
times reuses the first two only, so it lies between the two figures). The JIT's cold-cache
compile and warm start are measured in fresh processes (:mod:`.jit_timing`).

Accuracy matching: both solvers are compared with a fine reference (the engine at dt = 2.5e-5,
which agrees with BDF at rtol = 1e-9 to ~1e-3 rad/s) by the maximum speed error over all four
coordinates on a 2 ms grid (or the step, if larger) over the whole run (sliding, stick-slip and
locked phases) and by the event times.  The engine runs at ``--dt``; BDF runs at the loosest
rtol (atol = 1e-2 rtol) of a half-decade ladder whose error is <= the engine's; its run time is
then compared.  Times are the best of ``--repeat`` runs (wall clock, one process, one thread);
CPU time is reported too.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from ..assembly import assemble, clear_caches  # noqa: E402
from ..engine import SolverOptions, initial_state, simulate  # noqa: E402
from ..result import SimulationResult  # noqa: E402
from ..studies.fourdof import fig4_network  # noqa: E402
from .bdf_reference import FourDofParams, run_bdf  # noqa: E402
from .calltimers import timed_calls  # noqa: E402
from .jit_timing import compile_and_start  # noqa: E402

__all__ = ["main", "run_benchmark"]

GRID_DT = 2e-3


def _best(fn: Callable[[], Any], repeat: int) -> tuple[Any, float, float]:
    best_wall, best_cpu, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return out, best_wall, best_cpu


def _on_grid(res: SimulationResult, grid: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(res.t, grid + 1e-12, side="right") - 1
    if not np.allclose(res.t[idx], grid, atol=1e-12, rtol=0):
        raise RuntimeError("engine samples are not on the comparison grid")
    return res.omega[idx]


def _breakdown(run: Callable[[], SimulationResult], repeat: int) -> dict[str, float]:
    """Where a warm ``simulate`` call goes (its fastest of ``repeat``): the simulator's set-up
    (but the kernel calls and propagators in it), the compiled kernel calls, the propagators
    and step matrices (matrix exponentials and fused matrices, formed in Python), the result's
    assembly, and the rest (event location and transitions in Python); exclusive buckets of
    :func:`.calltimers.timed_calls`."""
    from .. import engine as eng
    from ..physics import kernel as kn

    keys = ("setup", "kernel", "exponentials", "result")
    best: dict[str, float] | None = None
    with timed_calls([(eng.Simulator, "__init__", "setup"), (kn, "run", "kernel"),
                      (kn, "step_once", "kernel"), (eng, "propagator", "exponentials"),
                      (eng, "partial_fused", "exponentials"),
                      (eng.Simulator, "result", "result")]) as acc:
        for _ in range(repeat):
            acc.clear()
            w0 = time.perf_counter()
            res = run()
            wall = time.perf_counter() - w0
            if best is None or wall < best["wall_s"]:
                best = {"wall_s": wall, **{f"{k}_s": acc.seconds[k] for k in keys},
                        "events": float(len(res.events))}
    assert best is not None
    best["rest_s"] = best["wall_s"] - sum(best[f"{k}_s"] for k in keys)
    return best


def run_benchmark(t_end: float = 1.0, dt: float = 2e-3, repeat: int = 5,
                  frequency: float = 35.6, jit_timing: bool = True) -> dict[str, Any]:
    net = fig4_network(frequency)
    gdt = max(GRID_DT, dt)
    grid = np.arange(0, round(t_end / gdt) + 1) * gdt
    ref = simulate(net, t_end, SolverOptions(dt=2.5e-5))
    w_ref = _on_grid(ref, grid)
    ref_events = [e.time for e in ref.events]

    def event_err(times: Sequence[float]) -> float | None:
        if len(times) != len(ref_events):
            return None
        return float(max((abs(a - b) for a, b in zip(times, ref_events, strict=True)),
                         default=0.0))

    opts = SolverOptions(dt=dt)
    simulate(net, t_end, opts)  # warm the code paths (and the propagator caches)

    def cold() -> SimulationResult:
        clear_caches()
        return simulate(net, t_end, opts)

    _, cold_wall, cold_cpu = _best(cold, repeat)
    simulate(net, t_end, opts)
    res, wall, cpu = _best(lambda: simulate(net, t_end, opts), repeat)
    err_engine = float(np.max(np.abs(_on_grid(res, grid) - w_ref)))
    ev_engine = event_err([e.time for e in res.events])

    x0 = initial_state(assemble(net))
    force = net.friction("clutch").normal_force
    params = FourDofParams()
    ladder = [10 ** (-k / 2) for k in range(8, 21)]  # 1e-4 ... 1e-10
    chosen = None
    tried = []
    for rtol in ladder:
        b = run_bdf(x0, t_end, force, params, rtol=rtol, atol=1e-2 * rtol)
        err = float(np.max(np.abs(b.sol(grid)[4:].T - w_ref)))
        ev = event_err([t for t, k in b.events if k != "REVERSAL"])
        tried.append({"rtol": rtol, "error": err, "events": len(b.events), "event_error": ev})
        if err <= err_engine and ev is not None and (ev_engine is None or ev <= 10 * ev_engine):
            chosen = rtol
            break
    matched = chosen is not None
    if chosen is None:  # BDF cannot reach the engine's accuracy: compare with its tightest run
        chosen = ladder[-1]
    bres, bwall, bcpu = _best(
        lambda: run_bdf(x0, t_end, force, params, rtol=chosen, atol=1e-2 * chosen),
        max(1, repeat // 2))
    err_bdf = float(np.max(np.abs(bres.sol(grid)[4:].T - w_ref)))
    # where the engine's time goes: steps alone (advance) vs the whole simulate call
    from ..engine import Simulator

    def advance_only(cold: bool) -> float:
        if cold:
            clear_caches()
        sim = Simulator(net, opts)
        w0 = time.perf_counter()
        sim.advance(t_end)
        return time.perf_counter() - w0

    adv_cold = min(advance_only(True) for _ in range(repeat))
    simulate(net, t_end, opts)
    adv = min(advance_only(False) for _ in range(repeat))
    parts = _breakdown(lambda: simulate(net, t_end, opts), max(repeat, 10))
    jt = compile_and_start() if jit_timing else None
    return {
        "advance_wall_s": adv, "advance_cold_cache_wall_s": adv_cold, "jit": jt,
        "breakdown": parts,
        "case": f"Fig 4, +-10 % apply pressure at {frequency} Hz, mu' = 0, mu_static 0.13",
        "t_end_s": t_end,
        "engine": {"dt": dt, "wall_s": wall, "cpu_s": cpu, "real_time_factor": t_end / wall,
                   "max_speed_error_rad_s": err_engine, "max_event_time_error_s": ev_engine,
                   "events": len(res.events), "cold_cache_wall_s": cold_wall,
                   "cold_cache_cpu_s": cold_cpu, "cold_cache_real_time_factor": t_end / cold_wall},
        "bdf": {"rtol": chosen, "atol": 1e-2 * chosen, "wall_s": bwall, "cpu_s": bcpu,
                "real_time_factor": t_end / bwall, "max_speed_error_rad_s": err_bdf,
                "nfev": bres.nfev, "events": len(bres.events), "ladder": tried},
        "speed_ratio_vs_bdf": bwall / wall,
        "bdf_matched_accuracy": matched,
        "reference": "engine at dt = 2.5e-5 s (2nd-order convergent; BDF rtol 1e-8 agrees)",
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m clutch_rig.bench.fourdof",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--dt", type=float, default=2e-3)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-jit-timing", action="store_true",
                    help="skip the cold/warm start processes")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    r = run_benchmark(args.t_end, args.dt, args.repeat, jit_timing=not args.no_jit_timing)
    if args.json:
        print(json.dumps(r, indent=1))
        return 0
    e, b = r["engine"], r["bdf"]
    print(r["case"], f"-- {r['t_end_s']:g} s simulated")
    print(f"engine  dt={e['dt']:g} s, max speed error {e['max_speed_error_rad_s']:.3g} rad/s, "
          f"event times +-{e['max_event_time_error_s']} (target >= 1000x real time)")
    print(f"  cold propagator cache (fresh process, first run): "
          f"{e['cold_cache_wall_s'] * 1e3:7.2f} ms wall "
          f"({e['cold_cache_cpu_s'] * 1e3:.2f} ms CPU), real-time factor "
          f"{e['cold_cache_real_time_factor']:6.1f}x; advance "
          f"{r['advance_cold_cache_wall_s'] * 1e3:.2f} ms")
    print(f"  warm propagator cache (the same run repeated):      {e['wall_s'] * 1e3:7.2f} ms wall "
          f"({e['cpu_s'] * 1e3:.2f} ms CPU), real-time factor {e['real_time_factor']:6.1f}x; "
          f"advance {r['advance_wall_s'] * 1e3:.2f} ms (steps + {e['events']} located events; "
          f"set-up and result the rest)")
    p = r["breakdown"]
    ev = max(p["events"], 1.0)
    print(f"  where a warm call goes ({p['wall_s'] * 1e3:.2f} ms): set-up {p['setup_s'] * 1e3:.2f} "
          f"ms, compiled kernel {p['kernel_s'] * 1e3:.2f} ms, exponentials and step matrices "
          f"{p['exponentials_s'] * 1e3:.2f} ms, event location and transitions in Python "
          f"{p['rest_s'] * 1e3:.2f} ms ({p['rest_s'] / ev * 1e6:.0f} us per event), result "
          f"{p['result_s'] * 1e3:.2f} ms")
    print(f"BDF rtol={b['rtol']:.1e}: {b['wall_s'] * 1e3:7.1f} ms wall ({b['cpu_s'] * 1e3:.1f} ms "
          f"CPU), real-time factor {b['real_time_factor']:6.1f}x, max speed error "
          f"{b['max_speed_error_rad_s']:.3g} rad/s")
    if r["bdf_matched_accuracy"]:
        print(f"speed ratio engine / BDF at matched accuracy: {r['speed_ratio_vs_bdf']:.1f}x")
    else:
        print(f"BDF never reached the engine's accuracy; ratio against its tightest rtol "
              f"(a lower bound): {r['speed_ratio_vs_bdf']:.1f}x")
    jt = r["jit"]
    if jt is not None:
        c, w = jt["cold"], jt["warm"]
        print(f"JIT cold cache: import {c['import_s']:.2f} s, first run {c['first_run_s']:.2f} s "
              f"(compile ~{jt['compile_s']:.1f} s), process {c['process_wall_s']:.2f} s")
        print(f"JIT warm start: import {w['import_s']:.2f} s, first run {w['first_run_s']:.3f} s, "
              f"process {w['process_wall_s']:.2f} s")
    print(f"machine load average: {' '.join(f'{x:.1f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} CPUs, shared with other work: numbers vary)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
