"""A whole sweep: points of a spec -> the ones missing from the table -> backend -> table.

Resumable (points already in ``DIR`` are not run again, keyed by their configuration hash) and
deterministic (the final table is sorted by point index; only ``wall_time`` differs between two
runs of the same spec).
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .backends import Backend
from .spec import AtlasSpec
from .table import TABLE, AtlasTable

__all__ = ["SweepReport", "run_sweep"]


@dataclass(frozen=True)
class SweepReport:
    points: int        # in the spec
    present: int       # already in the table before this run
    ran: int           # run now
    failed: int        # rows (in the final table) with status != ok
    table: Path
    wall_time: float
    backend: str


def _bar(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc="atlas", unit="run", file=sys.stderr, disable=not enabled,
                dynamic_ncols=True, mininterval=0.5 if sys.stderr.isatty() else 10.0,
                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}, "
                           "{rate_fmt}]{postfix}")


def run_sweep(spec: AtlasSpec, out: str | Path, backend: Backend, *, progress: bool = True,
              retry_failed: bool = False, spec_text: str | None = None,
              on_row: Callable[[int], None] | None = None) -> SweepReport:
    """Run every point of ``spec`` not yet in ``out``; returns what happened.

    ``retry_failed`` also reruns the points whose row is not ``ok``; ``on_row`` is called with
    the number of rows written so far in this run (after each one is on disk)."""
    t0 = time.perf_counter()
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    if spec_text is not None:
        (d / "spec.yaml").write_text(spec_text)
    elif spec.source and Path(spec.source).is_file():
        shutil.copyfile(spec.source, d / "spec.yaml")
    table = AtlasTable(d, spec)
    points = spec.points()
    rows = table.existing()
    table.check_same_spec(points, rows)
    keep = {h for h, r in rows.items() if not retry_failed or r["status"] == "ok"}
    todo = [p for p in points if p.hash not in keep]
    present = len(points) - len(todo)
    bar = _bar(len(todo), progress)
    n_failed = 0
    n = 0
    try:
        for point, row in backend.run(todo):
            table.append(point, row)
            n += 1
            if row["status"] != "ok":
                n_failed += 1
                bar.set_postfix_str(f"{n_failed} failed", refresh=False)
            bar.update(1)
            if on_row is not None:
                on_row(n)
    finally:
        bar.close()
        table.close()
    final = table.compact(points)
    failed = sum(1 for s in final.column("status").to_pylist() if s != "ok")
    return SweepReport(len(points), present, n, failed, d / TABLE, time.perf_counter() - t0,
                       backend.description)
