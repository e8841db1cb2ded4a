"""What the compiled kernel costs before it runs: cold-cache compile and warm start, each in a
fresh process, and the compute limit of a step (the bare arithmetic, no inputs, no events).

Used by the benchmarks (``scripts/bench fourdof``, ``scripts/bench at13``); not a test.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..physics.jit import jit
from ..physics.kernel import matvec_t

__all__ = ["compile_and_start", "compute_limit", "shift_cli_runs", "shift_cli_wall"]

_SNIPPET = """
import json, time
t0 = time.perf_counter()
from clutch_rig.engine import SolverOptions, simulate
from clutch_rig.studies.fourdof import fig4_network
t1 = time.perf_counter()
simulate(fig4_network(35.6), 0.5, SolverOptions(dt=2e-3))
t2 = time.perf_counter()
simulate(fig4_network(35.6), 0.5, SolverOptions(dt=2e-3))
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_run_s": t2 - t1, "second_run_s": t3 - t2}))
"""


def _child(env: dict[str, str]) -> dict[str, float]:
    w0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _SNIPPET], env=env, check=True,
                         capture_output=True, text=True, timeout=1800)
    d: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    d["process_wall_s"] = time.perf_counter() - w0
    return d


def compile_and_start() -> dict[str, Any]:
    """Cold (empty JIT cache) and warm process: import, first run (cold: includes the compile),
    second run, and the whole process' wall time."""
    pkg = Path(__file__).resolve().parents[2]
    with tempfile.TemporaryDirectory(prefix="clutch-rig-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache,
                   PYTHONPATH=os.pathsep.join([str(pkg), os.environ.get("PYTHONPATH", "")]))
        env.pop("NUMBA_DISABLE_JIT", None)
        cold = _child(env)
        warm = _child(env)
    return {"cold": cold, "warm": warm,
            "compile_s": cold["first_run_s"] - warm["first_run_s"]}


def shift_cli_runs(runs: int = 5) -> dict[str, Any]:
    """Whole warm ``clutch-rig shift`` processes (the nominal shift, dt 1e-4), after one that
    warms the caches (the kernel's, the converter table's): each one's wall and CPU time (user +
    system, all its threads), and their ranges and medians. On a shared machine the wall
    follows the load; the CPU time is what the process itself costs."""
    pkg = Path(__file__).resolve().parents[2]
    env = dict(os.environ,
               PYTHONPATH=os.pathsep.join([str(pkg), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "clutch_rig.cli", "shift", "--quiet"]
    subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=600)  # warm the cache
    walls, cpus = [], []
    for _ in range(runs):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        w0 = time.perf_counter()
        subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=600)
        walls.append(time.perf_counter() - w0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return {"wall_s": walls, "cpu_s": cpus, "wall_median_s": statistics.median(walls),
            "wall_range_s": (min(walls), max(walls)), "cpu_median_s": statistics.median(cpus),
            "cpu_range_s": (min(cpus), max(cpus))}


def shift_cli_wall(runs: int = 5) -> float:
    """Median wall time of ``runs`` whole warm ``clutch-rig shift`` processes
    (:func:`shift_cli_runs`)."""
    return float(shift_cli_runs(runs)["wall_median_s"])


@jit()
def _bare_steps(A: np.ndarray, B: np.ndarray, x: np.ndarray, y: np.ndarray, steps: int) -> float:
    for _ in range(steps):
        matvec_t(A, x, y)
        matvec_t(B, y, x)
    return x[0]


def compute_limit(size: int, steps: int, repeat: int = 5) -> dict[str, float]:
    """Seconds for ``steps`` steps of the bare arithmetic of a step: two compiled mat-vecs of a
    ``size`` state (the kernel's own mat-vec), best of ``repeat``."""
    rng = np.random.default_rng(0)
    # a rotation-like pair keeps the state bounded over any number of steps
    Q, _ = np.linalg.qr(rng.standard_normal((size, size)))
    A = np.ascontiguousarray(Q.T)
    B = np.ascontiguousarray(Q)
    x = rng.standard_normal(size)
    y = np.zeros(size)
    _bare_steps(A, B, x, y, 10)
    best = float("inf")
    for _ in range(repeat):
        w0 = time.perf_counter()
        _bare_steps(A, B, x, y, steps)
        best = min(best, time.perf_counter() - w0)
    return {"size": size, "steps": steps, "wall_s": best, "ns_per_step": best / steps * 1e9}
