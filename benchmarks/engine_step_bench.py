"""Per-step cost of ``Simulator.advance`` (the physics core alone, one BLAS thread).

Runs, each ``--repeat`` times (medians printed, min / max beside them):

* the 13-DOF 2-3 shift as the ROS sim node drives it (``build_shift(ShiftOptions(dt, record=False,
  event_tol=1e-6))``, ``advance(dt)`` per step and ``Simulator.state`` once per 1 ms) at dt = 1e-4
  and 2.5e-4 s: microseconds per physics step (advance only), per ``state`` call, and the
  real-time factor (simulated / wall time of advance + state);
* the 4-DOF Fig 4 run (35.6 Hz, mu_static 0.13, dt 2e-4, recording, ``advance(t_end)``).

Not a test: the numbers depend on the machine and its load.

    python benchmarks/engine_step_bench.py [--repeat 5] [--t-end 2.5] [--json]
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "clutch_rig"))

from clutch_rig.engine import Simulator, SolverOptions  # noqa: E402
from clutch_rig.powertrain.shift import ShiftOptions, build_shift  # noqa: E402
from clutch_rig.studies.fourdof import fig4_network  # noqa: E402


def shift_once(dt: float, t_end: float) -> dict[str, float]:
    """One node-like shift run; wall times of advance and state separately."""
    setup = build_shift(ShiftOptions(dt=dt, record=False, event_tol=1e-6))
    sim = Simulator(setup.network, setup.solver)
    per_ms = max(round(1e-3 / dt), 1)
    n_ms = round(t_end / (per_ms * dt))
    clock = time.perf_counter
    t_adv = 0.0
    t_state = 0.0
    for _ in range(n_ms):
        t0 = clock()
        for _ in range(per_ms):
            sim.advance(dt)
        t1 = clock()
        _ = sim.state
        t2 = clock()
        t_adv += t1 - t0
        t_state += t2 - t1
    steps = n_ms * per_ms
    return {"us_per_step": 1e6 * t_adv / steps, "us_per_state": 1e6 * t_state / n_ms,
            "rtf": sim.t / (t_adv + t_state), "events": float(len(sim.events))}


def fig4_once(t_end: float = 1.2, dt: float = 2e-4) -> dict[str, float]:
    sim = Simulator(fig4_network(35.6, mu_static=0.13), SolverOptions(dt=dt))
    t0 = time.perf_counter()
    sim.advance(t_end)
    wall = time.perf_counter() - t0
    steps = round(t_end / dt)
    return {"us_per_step": 1e6 * wall / steps, "rtf": t_end / wall,
            "events": float(len(sim.events))}


def _summary(runs: list[dict[str, float]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k in runs[0]:
        vals = [r[k] for r in runs]
        out[k] = {"median": statistics.median(vals), "min": min(vals), "max": max(vals)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--t-end", type=float, default=2.5, help="simulated seconds of the shift")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    report: dict[str, Any] = {}
    # warm-up: propagators / configurations are cached per Simulator, imports and allocator
    shift_once(1e-4, 0.05)
    for label, dt in (("shift13_dt1e-4", 1e-4), ("shift13_dt2.5e-4", 2.5e-4)):
        report[label] = _summary([shift_once(dt, a.t_end) for _ in range(a.repeat)])
    report["fig4_4dof_dt2e-4"] = _summary([fig4_once() for _ in range(a.repeat)])
    if a.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"repeat={a.repeat} (median [min, max])")
    for label, s in report.items():
        parts = [f"{label:18s}"]
        for k, fmt in (("us_per_step", "{:7.2f} us/step"), ("us_per_state", "{:7.2f} us/state"),
                       ("rtf", "RTF {:6.2f}")):
            if k in s:
                v = s[k]
                parts.append(fmt.format(v["median"]) + f" [{v['min']:.2f}, {v['max']:.2f}]")
        parts.append(f"events {int(s['events']['median'])}")
        print("  ".join(parts))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
