"""``clutch-rig study fourdof fig3|fig4|fig5|fig6 --out DIR``: PNG + JSON summary.

``clutch-rig study at13 fig10 ... fig20 --out DIR`` runs the 13-DOF studies
(:mod:`clutch_rig.commands.at13_study`)."""

from __future__ import annotations

import argparse
from typing import Any

from ..jsonio import dumps, write_json
from . import progress_bar
from .at13_study import FIGURES as AT13_FIGURES

__all__ = ["register"]


def register(sub: Any) -> None:
    p = sub.add_parser("study", help="paper studies (figures + JSON summaries)")
    p.add_argument("model", choices=["fourdof", "at13"])
    p.add_argument("figure", choices=["fig3", "fig4", "fig5", "fig6", *AT13_FIGURES])
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--dt", type=float, default=2e-4, help="step (s), default 2e-4")
    p.add_argument("--t-end", type=float, default=1.2, help="simulated time per run (s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..errors import ConfigError

    if args.model == "at13":
        from .at13_study import run as run_at13

        return run_at13(args)
    if args.figure not in ("fig3", "fig4", "fig5", "fig6"):
        raise ConfigError("study fourdof: figure must be fig3, fig4, fig5 or fig6")

    from ..studies import fourdof as s4

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = {"fig3": 3, "fig4": 7, "fig5": 1, "fig6": 1}[args.figure]
    bar = progress_bar(args, runs * args.t_end, f"study {args.figure}")
    cb = bar.callback()
    done = [0.0]

    def prog(t: float) -> None:
        cb(done[0] + t)
        if t >= args.t_end - 1e-12:
            done[0] += args.t_end

    try:
        if args.figure == "fig3":
            data = s4.fig3(dt=args.dt, t_end=args.t_end, progress=prog)
            res = {f"mu' = {k:g}": v for k, v in data["_results"].items()}
            title = "Fig 3: friction slope flat / positive / negative"
        elif args.figure == "fig4":
            data = s4.fig4(dt=args.dt, t_end=args.t_end, progress=prog)
            r = data["_results"]
            res = {"no fluctuation": r["none"], "35.6 Hz +-10 %": r["35.6@0.13"],
                   "88.5 Hz +-10 %": r["88.5@0.13"]}
            title = "Fig 4: apply pressure fluctuation (mu' = 0, mu_static 0.13)"
        elif args.figure == "fig5":
            data = s4.fig5(dt=args.dt, t_end=args.t_end, progress=prog)
            res = data["_results"]
            title = "Fig 5: judder approaching engagement (mu_static 0.16)"
        else:
            data = s4.fig6(dt=args.dt, t_end=args.t_end, progress=prog)
            res = data["_results"]
            title = f"Fig 6: engine torque fluctuated at 35.6 Hz ({data['amplitude_pct']:.2f} %)"
    finally:
        bar.close()
    png = out / f"fourdof_{args.figure}.png"
    s4.plot_runs(res, title, str(png))
    summary = s4.strip_private(data)
    summary["figure"] = str(png)
    write_json(out / f"fourdof_{args.figure}.json", summary)
    print(dumps(summary))
    return 0

