"""Atlas throughput: 13-DOF 2-3 shifts per minute through the process pool at 1 and 2 workers
(scaling ratio) and on a Dask LocalCluster of 2 workers (overhead against the pool), same sweep.

Each point is a full atlas run: the shift (dt 1e-4 s, events to 1e-6 s, recorded), every metric,
one fsynced journal line in the sweep process.  Wall times are steady state: each backend's
workers first run a short warm-up sweep (process start, JIT cache load), then the timed sweep
runs on the same workers; the Dask cluster's start-up is printed separately.  The pool runs
first with no Dask cluster up (a LocalCluster's scheduler lives in this process and takes CPU
even idle); then the LocalCluster and the 2-worker pool are interleaved, and the Dask overhead
is against that pool.  Each timed sweep also prints the points' own wall time in the workers
(per point), how busy the workers were (sum of those / workers x sweep wall) and the sweep
process's CPU per point (table writes, IPC).  Each repeat first measures the machine's own
2-process reference -- the same pure-Python loop on two processes against one -- and prints the
pool's 1 -> 2 ratio of that repeat beside it: on a shared machine the pool's ratio cannot exceed
what the neighbours leave.  The ratio is then split, exactly, into three factors: the workers'
CPU per point at 1 over 2 workers and their CPU share while inside a point at 2 over 1 workers
(the machine: the same code costing more CPU while both cores are busy, other processes
taking the cores) and the share of the sweep's wall clock the workers spent inside points at 2
over 1 (the pool: the sweep process, the pipes, the sweep's start and tail); beside them the
CPU time of a pure-Python loop and of a memory-bound 40 MB copy alone over beside a twin (two
vCPUs sharing a memory system slow each other's memory-bound work, not a loop in registers).
First of all a profile of a warm point in this process, part by part (build_shift,
Simulator(), advance, the metric trace from the recorded rows, metrics, the row's journal line,
the row's pickle round trip).  Issue 12 target once the compiled engine has landed: >= 4000
shifts/min on the 2-core machine, 1 -> 2 workers >= 1.8x.

    python benchmarks/atlas_bench.py [--shifts 24] [--repeat 3] [--t-end 2.5] [--dt 1e-4]
                                     [--event-tol 1e-6] [--profile 12] [--no-dask]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from clutch_rig.atlas.backends import WORKER_ENV, Backend, DaskBackend, PoolBackend
from clutch_rig.atlas.runner import run_point
from clutch_rig.atlas.spec import AtlasSpec, parse_spec
from clutch_rig.atlas.sweep import run_sweep

TARGET_PER_MIN = 4000.0
TARGET_SCALING = 1.8


def bench_spec(shifts: int, t_end: float, dt: float, event_tol: float) -> AtlasSpec:
    """The nominal shift with the C1 inertia-phase pressure slope varied (+-8 %): every point a
    different but equally long shift."""
    return parse_spec({
        "model": "shift",
        "base": {"friction": "positive", "t_end": t_end, "dt": dt, "event_tol": event_tol},
        "axes": [{"param": "set.C1_slope", "linspace": [2.3e5, 2.7e5, shifts]}],
    })


def timed(spec: AtlasSpec, backend: Backend, root: Path, name: str,
          warm: AtlasSpec | None) -> tuple[float, float, float, float]:
    """Wall time of the sweep on a backend whose workers have first run the ``warm`` sweep
    (steady state: process start-up and JIT cache loading are not per-point costs), the sum of
    the points' own wall times (in the workers), the sweep process's CPU time and the pool
    workers' CPU time (NaN for Dask)."""
    import pyarrow.parquet as pq

    if warm is not None:
        run_sweep(warm, root / f"{name}_warm", backend, progress=False)
    cpu_w = backend.worker_cpu if isinstance(backend, PoolBackend) else None
    w0 = cpu_w() if cpu_w else math.nan
    t0, c0 = time.perf_counter(), time.process_time()
    rep = run_sweep(spec, root / name, backend, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    wcpu = cpu_w() - w0 if cpu_w else math.nan
    rows = pq.read_table(rep.table).to_pylist()
    if rep.ran != rep.points or rep.failed:
        errors = {r["error"] for r in rows if r["error"]}
        raise SystemExit(f"{name}: {rep.ran}/{rep.points} run, {rep.failed} failed: {errors}")
    return wall, sum(r["wall_time"] for r in rows), cpu, wcpu


def _spin(n: int) -> float:
    """CPU time (s) of a pure-Python loop of ``n`` iterations."""
    c0 = time.process_time()
    x = 0
    for i in range(n):
        x += i * i
    return time.process_time() - c0


def _stream(mb: int) -> float:
    """CPU time (s) of copying ``mb`` MB between two arrays 40 times (memory-bound: far more than
    a core's L2, like a point's ~35 MB of recorded rows and result arrays)."""
    import numpy as np

    a = np.ones(mb << 17)
    b = np.empty_like(a)
    c0 = time.process_time()
    for _ in range(40):
        np.copyto(b, a)
        a, b = b, a
    return time.process_time() - c0


def machine_scaling(n: int = 3_000_000) -> tuple[float, float, float]:
    """What the machine gives two processes right now: the same pure-Python loop twice, on one
    process and on two (the ceiling of the pool's 1 -> 2 ratio on a shared machine): the wall
    ratio; the CPU time of one loop alone over its CPU time beside its twin (1.0 when two busy
    cores do not slow each other's compute); and the same CPU ratio of a memory-bound copy
    (below 1 when the two cores share the memory system: a point's CPU grows with it)."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    walls, cpus, mem = [], [], []
    for procs in (1, 2):
        with ctx.Pool(procs) as p:
            t0 = time.perf_counter()
            c = p.map(_spin, [n, n], chunksize=1)
            walls.append(time.perf_counter() - t0)
            cpus.append(sum(c) / len(c))
            m = p.map(_stream, [40] * procs, chunksize=1)
            mem.append(sum(m) / len(m))
    return walls[0] / walls[1], cpus[0] / cpus[1], mem[0] / mem[1]


def point_profile(spec: AtlasSpec, n: int) -> dict[str, list[float]]:
    """Section times of ``n`` warm points in this process, the parts of ``runner.run_point`` in
    its order (the same calls: ``build_shift(cache=True)``, so a point's model is derived from
    the previous one's as in a worker) plus the sweep process's share: the row's journal line
    and the pickle round trip of the row (the pool's IPC payload); the whole ``run_point`` (wall
    and CPU) of the point half the sweep away (its model not kept, as in a sweep)."""
    import json
    import pickle

    from clutch_rig.atlas.runner import _events
    from clutch_rig.atlas.table import AtlasTable
    from clutch_rig.atlas.trace import recorded_trace
    from clutch_rig.engine import Simulator
    from clutch_rig.metrics import (
        AT13_ROLES,
        MetricOptions,
        friction_area,
        shift_metrics,
    )
    from clutch_rig.powertrain.shift import ShiftOptions, build_shift

    parts: dict[str, list[float]] = {k: [] for k in (
        "build_shift", "Simulator()", "advance", "trace (rows)", "metrics", "events",
        "run_point (whole)", "journal line", "row pickle", "run_point CPU")}
    points = spec.points()
    with tempfile.TemporaryDirectory(prefix="atlas_profile_") as tmp:
        table = AtlasTable(tmp, spec)
        for i in range(n + 1):
            p = points[i % len(points)]
            opts = json.loads(p.config)["options"]
            so = ShiftOptions(friction=opts["friction"], t_end=opts["t_end"], dt=opts["dt"],
                              event_tol=opts["event_tol"], overrides=json.loads(p.config)["set"])
            t = [time.perf_counter()]
            setup = build_shift(so, cache=True)  # as the worker builds (runner._run_shift)
            t.append(time.perf_counter())
            sim = Simulator(setup.network, setup.solver)
            t.append(time.perf_counter())
            sim.advance(setup.t_end)
            t.append(time.perf_counter())
            tr = recorded_trace(sim, AT13_ROLES,
                                friction_area(sim.network.friction("C1").geometry))
            assert tr is not None, "the recorded rows are not in the layout atlas.trace reads"
            t.append(time.perf_counter())
            shift_metrics(tr, MetricOptions())
            t.append(time.perf_counter())
            _events(sim.events)
            t.append(time.perf_counter())
            # the whole point: another point's configuration (half the sweep away), whose model
            # the cache has not kept (as in a sweep: derived or loaded, not a cache hit)
            other = points[(i + len(points) // 2) % len(points)]
            c0 = time.process_time()
            row = run_point(other.config)
            t.append(time.perf_counter())
            cpu = time.process_time() - c0
            table.append(other, row)
            t.append(time.perf_counter())
            pickle.loads(pickle.dumps(row))
            t.append(time.perf_counter())
            if i:  # the first is a warm-up
                for k, name in enumerate(list(parts)[:len(t) - 1]):
                    parts[name].append(t[k + 1] - t[k])
                parts["run_point CPU"].append(cpu)
        table.close()
    return parts


def print_profile(spec: AtlasSpec, n: int) -> None:
    """:func:`point_profile` of ``n`` warm points, printed (median [min-max] per part)."""
    import statistics

    run_point(spec.points()[0].config)  # this process' own warm-up (JIT cache load)
    prof = point_profile(spec, n)
    print(f"one warm point, part by part (a process with the pool workers' environment; "
          f"median [min-max] of {n}):")
    for name, v in prof.items():
        print(f"  {name:18s} {1e3 * statistics.median(v):6.1f} ms  "
              f"[{1e3 * min(v):.1f}-{1e3 * max(v):.1f}]")


def scaling_verdict(ratio: float, refs: list[float]) -> str:
    """The 1 -> 2 worker scaling ``ratio`` against :data:`TARGET_SCALING`: "met" or "NOT met";
    "inconclusive" when the machine's own 2-process reference (``refs``, one per repeat of the
    same rounds) was below the target in any of them -- the machine did not offer two
    processes that much, so the pool's figure says nothing about the pool."""
    known = [r for r in refs if math.isfinite(r)]
    if not known or len(known) < len(refs):
        return "inconclusive (no machine reference in some of these repeats)"
    if min(known) < TARGET_SCALING:
        return (f"inconclusive (the machine itself gave two processes {min(known):.2f}x, less "
                f"than {TARGET_SCALING}x, in these repeats)")
    return "met" if ratio >= TARGET_SCALING else "NOT met"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shifts", type=int, default=24)
    ap.add_argument("--t-end", type=float, default=2.5)
    ap.add_argument("--dt", type=float, default=1e-4)
    ap.add_argument("--event-tol", type=float, default=1e-6)
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repeats (best is kept)")
    ap.add_argument("--profile", type=int, default=12,
                    help="warm points timed part by part in this process (0: none)")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--profile-only", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    spec = bench_spec(a.shifts, a.t_end, a.dt, a.event_tol)
    if a.profile_only:
        print_profile(spec, a.profile)
        return 0
    # warm caches (YAML, JIT) once in this process so no worker pays a compile the others don't
    t0 = time.perf_counter()
    row = run_point(spec.points()[0].config)
    print(f"one shift in-process (first call, incl. any JIT warm-up): "
          f"{time.perf_counter() - t0:.3f} s, status {row['status']}")
    row = run_point(spec.points()[0].config)
    print(f"one shift in-process (warm): {row['wall_time']:.3f} s")
    if a.profile > 0:
        # in a child process started with the pool workers' environment (backends.WORKER_ENV:
        # glibc's malloc keeps the heap, single-threaded BLAS): the malloc settings are read at
        # process start, and without them every result array is a fresh mmap, page-faulted in
        # (~3 ms more per point in `result` alone) -- not what a worker pays
        import subprocess

        env = {**os.environ, **WORKER_ENV}
        subprocess.run([sys.executable, __file__, "--profile-only", "--profile", str(a.profile),
                        "--shifts", str(a.shifts), "--t-end", str(a.t_end), "--dt", str(a.dt),
                        "--event-tol", str(a.event_tol)], env=env, check=True)
    print(f"sweep: {a.shifts} shifts of {a.t_end} s, dt {a.dt:g} s, events to {a.event_tol:g} s, "
          f"recorded + all metrics + one journal line each; cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory(prefix="atlas_bench_") as tmp:
        root = Path(tmp)
        warm = bench_spec(4, 0.05, a.dt, a.event_tol)
        best: dict[str, float] = {}
        workers = {"pool1": 1, "pool2": 2, "dask2": 2, "pool2+dask": 2}

        ratios: list[tuple[float, float]] = []  # (pool 1 -> 2 ratio, machine reference)
        cpu_pt: dict[str, list[float]] = {}  # pool: (workers' + sweep process's CPU) per point

        def rounds(backends: dict[str, Backend], tag: str) -> None:
            # interleaved repeats, best of each: the machine is shared, its load drifts
            for k in range(a.repeat):
                ref, ref_cpu, ref_mem = (machine_scaling() if "pool1" in backends
                                         else (math.nan, math.nan, math.nan))
                walls, wcpus, busys = {}, {}, {}
                for name, b in backends.items():
                    w, busy, cpu, wcpu = timed(spec, b, root, f"{name}_{tag}{k}",
                                               warm if k == 0 else None)
                    walls[name], wcpus[name], busys[name] = w, wcpu, busy
                    best[name] = min(best.get(name, w), w)
                    per, use = 1e3 * busy / a.shifts, 100 * busy / (workers[name] * w)
                    if math.isfinite(wcpu):
                        cpu_pt.setdefault(name, []).append((wcpu + cpu) / a.shifts)
                    wc = (f", worker CPU {1e3 * wcpu / a.shifts:.0f} ms per point"
                          if math.isfinite(wcpu) else "")
                    print(f"  repeat {k + 1}: {name} {w:.2f} s; per point {per:.0f} ms in the "
                          f"worker{wc}, workers busy {use:.0f} %, sweep process CPU "
                          f"{1e3 * cpu / a.shifts:.1f} ms per point")
                if "pool1" in walls:
                    r = walls["pool1"] / walls["pool2"]
                    ratios.append((r, ref))
                    print(f"  repeat {k + 1}: pool 1 -> 2 workers {r:.2f}x; machine reference "
                          f"just before (pure-Python loop, 2 processes vs 1): {ref:.2f}x")
                    # the ratio, exactly: 2 x c1/c2 x s2/s1 x b2/b1 with c the workers' CPU per
                    # point, s their CPU share while inside a point (wall clock) and b the share
                    # of the sweep's wall clock they spent inside points.  c and s are the
                    # machine (the same code costing more CPU while both cores are busy; other
                    # processes taking the cores), b the pool (the sweep process, the pipes, the
                    # sweep's start and tail)
                    c1, c2 = wcpus["pool1"], wcpus["pool2"]
                    p1, p2 = busys["pool1"], busys["pool2"]
                    s1, s2 = c1 / p1, c2 / p2
                    b1, b2 = p1 / walls["pool1"], p2 / (2 * walls["pool2"])
                    print(f"  repeat {k + 1}: = 2 x {c1 / c2:.3f} (worker CPU per point, 1 / 2 "
                          f"workers) x {s2 / s1:.3f} (their CPU share inside a point, 2 / 1: "
                          f"{100 * s1:.0f} / {100 * s2:.0f} %) x {b2 / b1:.3f} (their time "
                          f"inside points, 2 / 1: {100 * b1:.1f} / {100 * b2:.1f} %); CPU "
                          f"alone / beside its twin just before: pure-Python loop "
                          f"{ref_cpu:.3f}, 40 MB copy {ref_mem:.3f}")

        pools: dict[str, Backend] = {"pool1": PoolBackend(1), "pool2": PoolBackend(2)}
        try:
            # the pool alone first: a LocalCluster's scheduler runs in this process and its
            # workers stay alive, both taking CPU from the pool's sweeps
            rounds(pools, "")
            if not a.no_dask:
                t0 = time.perf_counter()
                dask = DaskBackend("local", 2, log=lambda s: print(s))
                print(f"Dask LocalCluster start-up (not timed below): "
                      f"{time.perf_counter() - t0:.2f} s")
                try:
                    rounds({"dask2": dask, "pool2+dask": pools["pool2"]}, "d")
                finally:
                    dask.close()
        finally:
            for b in pools.values():
                b.close()
        w1, w2 = best["pool1"], best["pool2"]
        r1, r2 = 60.0 * a.shifts / w1, 60.0 * a.shifts / w2
        print(f"pool, 1 worker : {w1:7.2f} s  {r1:8.1f} shifts/min  (best of {a.repeat})")
        print(f"pool, 2 workers: {w2:7.2f} s  {r2:8.1f} shifts/min")
        rs, refs = [r for r, _ in ratios], [m for _, m in ratios]
        print(f"scaling 1 -> 2 workers: {w1 / w2:.2f}x best against best (per repeat "
              f"{min(rs):.2f}-{max(rs):.2f}x) | machine's own 2-process reference "
              f"{min(refs):.2f}-{max(refs):.2f}x (2.0x on two idle cores) | "
              f"target >= {TARGET_SCALING}x: {scaling_verdict(w1 / w2, refs)}")
        print(f"target >= {TARGET_PER_MIN:.0f} shifts/min with the pool: "
              f"{'met' if r2 >= TARGET_PER_MIN else 'NOT met'} ({r2:.0f})")
        c1 = min(cpu_pt["pool1"])
        print(f"CPU per point (pool workers + sweep process, best repeat): 1 worker "
              f"{1e3 * c1:.1f} ms, 2 workers {1e3 * min(cpu_pt['pool2']):.1f} ms; what two idle "
              f"cores would give at the 1-worker figure: {120.0 / c1:.0f} shifts/min (an "
              f"estimate: CPU time does not count waiting for a loaded machine's cores)")
        if "dask2" in best:
            wd, wp = best["dask2"], best["pool2+dask"]
            print(f"Dask LocalCluster, 2 workers: {wd:7.2f} s  {60.0 * a.shifts / wd:8.1f} "
                  f"shifts/min (the 2-worker pool beside it: {wp:.2f} s)")
            print(f"Dask overhead against the 2-worker pool: {100.0 * (wd / wp - 1.0):+.1f} %")
        if hasattr(os, "getloadavg"):
            print("load average at the end (1/5/15 min): "
                  + " ".join(f"{x:.1f}" for x in os.getloadavg()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
