"""``clutch-rig stability fourdof [--friction-slope S] [--set NAME=VALUE ...] [--json]``."""

from __future__ import annotations

import argparse
from typing import Any

from ..jsonio import dumps
from . import parse_sets

__all__ = ["register"]


def register(sub: Any) -> None:
    p = sub.add_parser("stability", help="eigenvalue analysis of a sliding network",
                       description="Linearised stability about sliding (paper section 2.1).")
    p.add_argument("model", choices=["fourdof"], help="model (fourdof: Table 1 system)")
    p.add_argument("--friction-slope", type=float, default=0.0,
                   help="friction slope mu' (s/rad), eq 10 (default 0)")
    p.add_argument("--slip", type=float, default=420.0, help="operating slip (rad/s)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override a Table 1 parameter (J1..J4, k1, k2, c1..c4, Ns, F, ro, ri)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..studies.fourdof import PAPER, stability_table

    overrides = parse_sets(args.set)
    rows = stability_table(args.friction_slope, overrides, slip=args.slip)
    data = {"model": args.model, "friction_slope": args.friction_slope,
            "overrides": overrides,
            "eigenvalues": [{"real": r["real"], "imag": r["imag"],
                             "frequency_hz": r["frequency_hz"]} for r in rows],
            "modes": rows}
    if args.json:
        print(dumps(data))
        return 0
    print(f"4-DOF stability, mu' = {args.friction_slope:g}, overrides {overrides or 'none'}")
    print(f"{'real (1/s)':>14} {'imag (rad/s)':>14} {'freq (Hz)':>10} {'zeta':>10}  shares")
    for r in rows:
        shares = ", ".join(f"{k} {v:.2f}" for k, v in r["shares"].items() if v > 0.01)
        print(f"{r['real']:14.5f} {r['imag']:14.4f} {r['frequency_hz']:10.3f} "
              f"{r['damping_ratio']:10.2e}  {shares}")
    printed = PAPER["table2"].get(args.friction_slope)
    if printed:
        print("paper Table 2 (printed): " + "; ".join(
            f"{re:+.3f} +-{im}i ({hz} Hz)" for re, im, hz in printed))
    return 0
