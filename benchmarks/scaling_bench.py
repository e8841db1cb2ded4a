"""Benchmark: cost growth of a physics step with the network size (issue 10 item 7).

Generated chain networks of N inertias (N in ``--dofs``, default 4 13 26 52) with E friction
elements (``--elements``, default 1 3 6): the inertias in one line, J = 1 kg m^2 each, joined by
shafts (k = 1e4 Nm/rad, c = 1 Nms/rad); E of the N - 1 links are clutches instead (evenly
spaced, constant normal force, mu = 0.13 + 1e-4 slip: a slip-dependent input as in the shift),
and when the chain has fewer links than E the rest are brakes to ground on evenly spaced nodes.
Every segment between clutches starts 100 rad/s slower than the one before it (so every element
slides throughout, no event); an engine torque drives node 0 and a load brakes the last node.

Measured: ``Simulator.advance`` over ``--t-end`` (default 0.2 s) at ``--dt`` (default 1e-4 s)
without recording, best of ``--repeat``; printed as microseconds per physics step in one table
(rows N, columns E), with the reduced state size 2N (no element is stuck) and the growth order
p of t ~ N^p fitted by least squares on log-log per column. Not a test: numbers depend on the
machine and its load (one process, one BLAS thread).

    scripts/bench scaling [--dofs 4 13 26 52] [--elements 1 3 6] [--dt 1e-4] [--json]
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

from clutch_rig.engine import Simulator, SolverOptions  # noqa: E402
from clutch_rig.network import Network, network_from_dict  # noqa: E402

SLIP_STEP = 100.0  # rad/s between consecutive segments
OMEGA0 = 50.0 + 6 * SLIP_STEP  # rad/s of node 0 (every brake node keeps > 0 speed)


def _spread(count: int, total: int) -> list[int]:
    """``count`` distinct indices evenly spread over range(total)."""
    return sorted({round((i + 0.5) * total / count - 0.5) for i in range(count)})


def chain_network(n: int, elements: int) -> Network:
    """The generated chain of ``n`` inertias with ``elements`` friction elements (see module
    docstring)."""
    if n < 2 or elements < 1:
        raise ValueError("a chain needs >= 2 inertias and >= 1 friction element")
    nodes = [f"j{i}" for i in range(n)]
    n_clutch = min(elements, n - 1)
    clutch_links = set(_spread(n_clutch, n - 1))  # link i joins node i and i + 1
    n_brake = elements - n_clutch
    brake_nodes = _spread(n_brake, n) if n_brake else []
    if len(brake_nodes) != n_brake:
        raise ValueError(f"cannot place {n_brake} brakes on {n} nodes")
    geometry = {"ro": 0.0635, "ri": 0.051, "surfaces": 4}
    friction = {"type": "linear", "mu0": 0.13, "slope": 1e-4}
    shafts: list[dict[str, Any]] = []
    frictions: list[dict[str, Any]] = []
    omega: dict[str, float] = {}
    w = OMEGA0
    for i, name in enumerate(nodes):
        omega[name] = w
        if i == n - 1:
            break
        if i in clutch_links:
            frictions.append({"name": f"c{i}", "kind": "clutch", "a": name, "b": nodes[i + 1],
                              "geometry": geometry, "friction": friction, "mu_static": 0.15,
                              "normal_force": 1000.0, "input": f"c{i}"})
            w -= SLIP_STEP
        else:
            shafts.append({"name": f"k{i}", "a": name, "b": nodes[i + 1], "k": 1e4, "c": 1.0})
    for i in brake_nodes:
        frictions.append({"name": f"b{i}", "kind": "clutch", "a": nodes[i], "b": "ground",
                          "geometry": geometry, "friction": friction, "mu_static": 0.15,
                          "normal_force": 200.0, "input": f"b{i}"})
    data = {
        "name": f"chain{n}x{elements}",
        "inertias": [{"name": nm, "J": 1.0} for nm in nodes],
        "shafts": shafts,
        "frictions": frictions,
        "sources": [{"name": "engine", "node": nodes[0], "torque": 150.0},
                    {"name": "load", "node": nodes[-1], "torque": 100.0, "gain": -1}],
        "initial": {"omega": omega},
    }
    return network_from_dict(data)


def measure(n: int, elements: int, dt: float, t_end: float, repeat: int) -> dict[str, Any]:
    net = chain_network(n, elements)
    opts = SolverOptions(dt=dt, record=False)
    sim = Simulator(net, opts)
    sim.advance(10 * dt)  # warm: JIT load, propagator of the step
    best = float("inf")
    events = 0
    steps = round(t_end / dt)
    for _ in range(repeat):
        sim = Simulator(net, opts)
        w0 = time.perf_counter()
        ev = sim.advance(t_end)
        best = min(best, time.perf_counter() - w0)
        events = len(ev)
    return {"dof": n, "elements": elements, "state": 2 * n, "steps": steps, "wall_s": best,
            "us_per_step": best / steps * 1e6, "events": events}


def growth_order(dofs: list[int], us: list[float]) -> float:
    """Exponent p of us ~ dof^p (least squares on log-log)."""
    return float(np.polyfit(np.log(dofs), np.log(us), 1)[0])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dofs", type=int, nargs="+", default=[4, 13, 26, 52])
    ap.add_argument("--elements", type=int, nargs="+", default=[1, 3, 6])
    ap.add_argument("--dt", type=float, default=1e-4)
    ap.add_argument("--t-end", type=float, default=0.2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rows = [measure(n, e, a.dt, a.t_end, a.repeat) for n in a.dofs for e in a.elements]
    orders = {e: growth_order(a.dofs, [r["us_per_step"] for r in rows if r["elements"] == e])
              for e in a.elements} if len(a.dofs) > 1 else {}
    if a.json:
        print(json.dumps({"rows": rows, "growth_order": orders}, indent=2))
        return 0
    print(f"us per physics step (dt {a.dt:g} s, {round(a.t_end / a.dt)} steps, no recording, "
          f"best of {a.repeat}; load {os.getloadavg()[0]:.1f})")
    print(f"{'DOF':>5} {'state':>6} " + " ".join(f"{f'E={e}':>10}" for e in a.elements))
    for n in a.dofs:
        cells = []
        for e in a.elements:
            r = next(x for x in rows if x["dof"] == n and x["elements"] == e)
            mark = "*" if r["events"] else " "
            cells.append(f"{r['us_per_step']:>9.2f}{mark}")
        print(f"{n:>5} {2 * n:>6} " + " ".join(cells))
    if orders:
        print("growth order p (us ~ DOF^p): "
              + ", ".join(f"E={e}: {p:.2f}" for e, p in orders.items()))
    if any(r["events"] for r in rows):
        print("* the run had located events (their cost is included)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
