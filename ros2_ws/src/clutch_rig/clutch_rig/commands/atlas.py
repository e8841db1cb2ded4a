"""``clutch-rig atlas SPEC.yaml --out DIR [--workers N | --dask ADDR|local] [--maps M:X[:Y] ...]``.

Runs every point of the spec missing from ``DIR/atlas.parquet`` (docs/atlas.md), then draws the
maps into ``DIR/maps`` (index page ``DIR/maps/index.md``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from ..errors import ConfigError

__all__ = ["main", "parse_map_arg", "register", "run"]


def register(sub: Any) -> None:
    p = sub.add_parser("atlas", help="sweep a spec of shifts / 4-DOF runs into a Parquet table "
                       "and maps", description=__doc__.splitlines()[0])
    add_arguments(p)
    p.set_defaults(func=run)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", help="atlas spec YAML (docs/atlas.md; shipped: clutch_rig/specs/)")
    p.add_argument("--out", required=True, help="output directory (table, parts, maps)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help="local process-pool workers (default: the number of cores)")
    g.add_argument("--dask", metavar="ADDR|local", default=None,
                   help="run on a Dask scheduler (tcp://HOST:PORT) or a LocalCluster (local)")
    p.add_argument("--dask-workers", type=int, default=None,
                   help="worker processes of --dask local (default: the number of cores)")
    p.add_argument("--maps", nargs="+", metavar="METRIC:X[:Y]", default=None,
                   help="maps to draw instead of the spec's (e.g. break_aways:set.neg_slope:"
                        "ramp_at); 'none' draws none")
    p.add_argument("--maps-only", action="store_true",
                   help="draw the maps of the existing table without running points")
    p.add_argument("--retry-failed", action="store_true",
                   help="also rerun the points whose row is not ok")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def parse_map_arg(text: str, spec: Any) -> Any:
    from ..atlas.spec import map_spec
    from ..metrics import METRIC_NAMES

    parts = text.split(":")
    if len(parts) not in (2, 3):
        raise ConfigError(f"--maps expects METRIC:X[:Y], got {text!r}")
    return map_spec(parts[0], parts[1], parts[2] if len(parts) == 3 else None, spec.params,
                    METRIC_NAMES, f"--maps {text}")


def run(args: argparse.Namespace) -> int:
    import pyarrow.parquet as pq

    from ..atlas.backends import Backend, DaskBackend, PoolBackend
    from ..atlas.maps import draw_maps
    from ..atlas.spec import load_spec
    from ..atlas.sweep import run_sweep
    from ..atlas.table import TABLE, AtlasTable

    spec = load_spec(args.spec)
    maps = None
    if args.maps is not None:
        maps = [] if args.maps == ["none"] else [parse_map_arg(m, spec) for m in args.maps]
    if args.maps_only:
        path = AtlasTable(args.out, spec).out / TABLE
        if not path.is_file():
            raise ConfigError(f"--maps-only: no table {path} (run the sweep first)")
        idx = draw_maps(spec, pq.read_table(path), args.out, maps)
        print(f"maps: {idx}")
        return 0
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1 (got {args.workers})")
    backend: Backend
    if args.dask is not None:
        try:
            backend = DaskBackend(args.dask, args.dask_workers)
        except OSError as exc:
            raise ConfigError(f"--dask {args.dask}: cannot connect ({exc})") from exc
    else:
        backend = PoolBackend(args.workers)
    try:
        rep = run_sweep(spec, args.out, backend, progress=not args.quiet,
                        retry_failed=args.retry_failed)
    finally:
        backend.close()
    print(f"atlas: {rep.points} point(s): {rep.present} already in the table, {rep.ran} run "
          f"now ({rep.backend}), {rep.failed} not ok; {rep.wall_time:.1f} s; table {rep.table}")
    if maps != []:
        idx = draw_maps(spec, pq.read_table(rep.table), args.out, maps)
        print(f"maps: {idx}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry (``python -m clutch_rig.commands.atlas``), same errors as the CLI."""
    from ..errors import ClutchRigError

    p = argparse.ArgumentParser(prog="clutch-rig atlas", description=__doc__.splitlines()[0])
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except ClutchRigError as exc:
        print(f"clutch-rig: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
