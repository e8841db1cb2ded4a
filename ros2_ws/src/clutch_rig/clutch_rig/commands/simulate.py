"""``clutch-rig simulate CONFIG.yaml [--out DIR] [--t-end S] [--dt S] [--set NAME=VALUE]``.

Prints the events, stick-slip statistics and energy-balance error as JSON; with ``--out`` also
writes result.npz, events.json and summary.json there.  A diverging run ends with exit code 3
and one line saying when (:mod:`clutch_rig.cli`).
"""

from __future__ import annotations

import argparse
from typing import Any

from ..jsonio import dumps
from . import parse_sets, progress_bar

__all__ = ["register"]


def register(sub: Any) -> None:
    p = sub.add_parser("simulate", help="simulate a network description",
                       description="Run a network YAML with its inputs and print a JSON "
                       "summary; with --out DIR also write result.npz, events.json and "
                       "summary.json there (see clutch_rig.result).")
    p.add_argument("config", help="network YAML (or the name of a packaged config, e.g. fourdof)")
    p.add_argument("--out", default=None,
                   help="output directory for result.npz, events.json, summary.json")
    p.add_argument("--t-end", type=float, default=1.0, help="simulated time (s), default 1")
    p.add_argument("--dt", type=float, default=2e-4, help="step (s), default 2e-4")
    p.add_argument("--event-tol", type=float, default=1e-9, help="event time tolerance (s)")
    p.add_argument("--tint-method", choices=["exact", "paper"], default="exact")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a parameter")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..engine import SolverOptions, simulate
    from ..network import load_network, packaged_config

    path = Path(args.config)
    if not path.exists() and not args.config.endswith((".yaml", ".yml")):
        path = packaged_config(args.config)
    net = load_network(path, parse_sets(args.set))
    opts = SolverOptions(dt=args.dt, event_tol=args.event_tol, tint_method=args.tint_method)
    bar = progress_bar(args, args.t_end, net.name)
    try:
        res = simulate(net, args.t_end, opts, bar.callback())
    finally:
        bar.close()
    summ = res.summary()
    out = str(res.save(args.out)) if args.out else None
    print(dumps({"out": out, "events": summ["events"], "stick_slip": summ["stick_slip"],
                 "energy_balance_relative_error": summ["energy_balance_relative_error"]}))
    return 0
