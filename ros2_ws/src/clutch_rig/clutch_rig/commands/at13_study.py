"""``clutch-rig study at13 fig10 ... fig20 --out DIR``: the 13-DOF studies (PNG + JSON).

Called by :mod:`clutch_rig.commands.study` for ``model == "at13"``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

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
    clean = _clean(data)
    (out / f"at13_{args.figure}.json").write_text(json.dumps(clean, indent=1))
    print(json.dumps(clean, indent=1))
    return 0


def _clean(x: Any) -> Any:
    import math

    import numpy as np

    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items() if not str(k).startswith("_")}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
