"""``clutch-rig modes at13 --gear 2 [--friction-slope S] [--curve C] [--damping] [--json]``."""

from __future__ import annotations

import argparse
from typing import Any

from ..jsonio import dumps

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    p = sub.add_parser("modes", help="modal analysis of the 13-DOF powertrain in a gear state",
                       description="Natural frequencies, mode shapes (kinetic-energy shares) "
                       "and C1-slope stability of the AT powertrain (paper section 3.1).")
    p.add_argument("model", choices=["at13"])
    p.add_argument("--gear", default="2", choices=["2", "inertia", "3"],
                   help="2 (2nd / torque phase: B1 held), inertia (B1 and C1 slide), 3 (C1 stuck)")
    p.add_argument("--friction-slope", type=float, default=None,
                   help="C1 friction slope mu' (s/rad, eq 10): adds g = mu' Ns Rm F between "
                   "drum and hub and reports the modes it makes unstable")
    p.add_argument("--curve", choices=["positive", "negative"], default=None,
                   help="linearise a Fig 9 curve at the 2nd-gear slip instead of --friction-slope")
    p.add_argument("--clutch-force", type=float, default=None,
                   help="C1 normal force for the slope term (N; default end-of-torque-phase force)")
    p.add_argument("--damping", action="store_true",
                   help="keep the Table 4 dampers (the paper's Table 5 has none)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..powertrain.modes import PAPER_TABLE5, gear_modes

    gm = gear_modes(args.gear, friction_slope=args.friction_slope, clutch_force=args.clutch_force,
                    damping=args.damping, curve=args.curve)
    data = gm.to_dict()
    data["model"] = args.model
    if args.gear == "2" and not args.damping:
        data["paper_table5_hz"] = [f for f, _ in PAPER_TABLE5]
    if args.json:
        print(dumps(data))
        return 0
    print(f"at13 gear state {args.gear}: stuck {data['stuck']}, g(C1) = {data['g']:.4g} Nms/rad, "
          f"damping {'on' if args.damping else 'off'}, rigid-body modes {data['rigid_body_modes']}")
    print(f"{'freq (Hz)':>10} {'real (1/s)':>12} {'zeta':>9}  top kinetic-energy shares")
    for m in data["modes"]:
        top = sorted(m["shares"].items(), key=lambda kv: -kv[1])[:4]
        flag = "  UNSTABLE" if m["unstable"] else ""
        print(f"{m['frequency_hz']:10.2f} {m['real']:12.4g} {m['damping_ratio']:9.2e}  "
              + ", ".join(f"{k} {v:.2f}" for k, v in top) + flag)
    return 0
