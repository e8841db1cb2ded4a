"""Compile (or load) the kernel for every entry point the engine uses, so that the first
simulation of a process -- a sim node starting on a fresh install -- does not pay the compile.

``python -m clutch_rig.physics.warm`` runs short 4-DOF runs (steps, located events, the
Python-side trial and input evaluations) with the exact and the paper Tint and both input
holds; ``scripts/setup`` runs it after each colcon build (the installed copy has its own cache
entries: numba keys them by source path). Prints the cache directory and the time taken.
"""

from __future__ import annotations

import sys
import time

from ..engine import Simulator, SolverOptions, simulate
from ..studies.fourdof import fig4_network, fourdof_network
from .jit import CACHE_DIR, jit_enabled


def _sim_node_output() -> None:
    """What the sim node runs every loop period besides the steps: a snapshot and its output
    written from the kernel state (:mod:`clutch_rig.rig.frame`; rclpy-free)."""
    from ..rig.frame import FrameWriter
    from ..state import ClutchState

    net = fourdof_network()
    sim = Simulator(net, SolverOptions(dt=1e-3, record=False))
    sim.advance(0.01)
    FrameWriter.of(sim, {c: int(c) for c in ClutchState}, [e.area for e in net.frictions],
                   lambda: 0).write()


def main() -> int:
    t0 = time.perf_counter()
    net = fig4_network(88.5, mu_static=0.13)
    simulate(net, 0.6, SolverOptions(dt=2e-3))
    simulate(net, 0.6, SolverOptions(dt=2e-3, input_hold="linear", record=False))
    # the paper's Tint on the plain Table 1 run (it locks at 0.45 s and stays locked)
    simulate(fourdof_network(), 0.6, SolverOptions(dt=2e-3, tint_method="paper"))
    _sim_node_output()
    print(f"kernel ready ({'compiled' if jit_enabled() else 'interpreted'}, cache {CACHE_DIR}) "
          f"in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
