"""``clutch-rig study at13 fig10 ... fig20 --out DIR``: the 13-DOF studies (PNG + JSON).

Called by :mod:`clutch_rig.commands.study` for ``model == "at13"``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..jsonio import dumps, write_json
from . import progress_bar

__all__ = ["FIGURES", "run"]

FIGURES = ("fig10", "fig11", "fig12", "fig13", "fig14", "fig15", "fig16", "fig17", "fig18",
           "fig19", "fig20")
_RUNS = {"fig13": 2, "fig14": 14, "fig15": 0, "fig16": 2}


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..studies import at13

    if args.figure not in FIGURES:
        raise ConfigError(f"study at13: figure must be one of {', '.join(FIGURES)}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = _RUNS.get(args.figure, 1)
    bar = progress_bar(args, max(runs, 1) * 2.5, f"study at13 {args.figure}")
    cb = bar.callback()
    done = [0.0, 0.0]

    def prog(t: float) -> None:
        if t < done[1]:
            done[0] += 2.5
        done[1] = t
        cb(done[0] + t)

    try:
        data = at13.run(args.figure, out, prog)
    finally:
        bar.close()
    from ..studies.fourdof import strip_private

    summary = strip_private(data)
    write_json(out / f"at13_{args.figure}.json", summary)
    print(dumps(summary))
    return 0

