"""The ``clutch-rig`` command line (argparse); subcommands live in :mod:`clutch_rig.commands`.

A later issue adds a subcommand by writing ``clutch_rig/commands/<name>.py`` with a
``register(subparsers)`` function (which sets ``func`` via ``set_defaults``) and adding its module
name to :data:`COMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .errors import ClutchRigError

__all__ = ["COMMANDS", "build_parser", "main"]

COMMANDS: tuple[str, ...] = ("stability", "simulate", "study", "modes", "shift", "analyze")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="clutch-rig", description="Virtual transmission test rig: clutch judder and "
        "stick-slip (Crowther et al. 2004).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        mod = importlib.import_module(f"clutch_rig.commands.{name}")
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except ClutchRigError as exc:
        print(f"clutch-rig: error: {exc}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
