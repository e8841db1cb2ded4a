"""The ``clutch-rig`` command line (argparse); subcommands live in :mod:`clutch_rig.commands`.

A later issue adds a subcommand by writing ``clutch_rig/commands/<name>.py`` with a
``register(subparsers)`` function (which sets ``func`` via ``set_defaults``) and adding its module
name to :data:`COMMANDS`.

Exit codes (every subcommand): 0 success; 2 bad configuration or usage (:class:`ConfigError`,
:class:`UnknownElementError`, :class:`InputValidationError`, argparse errors); 3 the run diverged
(:class:`SolverDivergence`); 1 any other clutch_rig error or an OS error (a file that cannot be
read or written); 130 interrupted.  An error is reported as one line on stderr, no traceback.

A run of one subcommand imports that subcommand's module only (``clutch-rig shift`` does not
import the bag reader behind ``analyze``); help and a usage error name every subcommand.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import sys
from collections.abc import Sequence

from .errors import (
    ClutchRigError,
    ConfigError,
    InputValidationError,
    SolverDivergence,
    UnknownElementError,
)

__all__ = ["COMMANDS", "EXIT_DIVERGED", "EXIT_FAILURE", "EXIT_USAGE", "build_parser",
           "error_line", "exit_code", "main"]

EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130
_MAX_MESSAGE = 2000  # characters of an error message printed (a YAML excerpt can be long)
# The collector's thresholds in a clutch-rig process (Python's default is (700, 10, 10)). A
# command imports numpy, scipy and numba: ~130 000 long-lived objects and no garbage, which the
# default thresholds traverse again and again (a warm ``clutch-rig shift``: ~200 young and ~20
# older collections and two full ones, 0.1-0.2 s). A young collection every 50 000 net
# allocations still collects a long command's garbage cycles.
_GC_THRESHOLD = (50_000, 20, 100)

COMMANDS: tuple[str, ...] = ("stability", "simulate", "study", "modes", "shift", "analyze",
                             "atlas")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or of ``command`` alone when it names one (its module is
    then the only one imported)."""
    parser = argparse.ArgumentParser(
        prog="clutch-rig", description="Virtual transmission test rig: clutch judder and "
        "stick-slip (Crowther et al. 2004).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in (command,) if command in COMMANDS else COMMANDS:
        mod = importlib.import_module(f"clutch_rig.commands.{name}")
        mod.register(sub)
    return parser


def exit_code(exc: BaseException) -> int:
    """The process exit code for an error (see the module docstring)."""
    if isinstance(exc, SolverDivergence):
        return EXIT_DIVERGED
    if isinstance(exc, ConfigError | UnknownElementError | InputValidationError):
        return EXIT_USAGE
    return EXIT_FAILURE


def error_line(command: str, exc: BaseException) -> str:
    """One line: ``clutch-rig <command>: <what>: <message>`` (newlines folded, length bounded)."""
    what = ("the run diverged" if isinstance(exc, SolverDivergence)
            else "error" if isinstance(exc, ClutchRigError) else type(exc).__name__)
    msg = " | ".join(part.strip() for part in str(exc).splitlines() if part.strip())
    if len(msg) > _MAX_MESSAGE:
        msg = msg[:_MAX_MESSAGE] + f"... ({len(msg) - _MAX_MESSAGE} more characters)"
    return f"clutch-rig {command}: {what}: {msg or type(exc).__name__}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run one subcommand; ``argv`` None: this process' own command line (``sys.argv``), and the
    process ends when it returns."""
    if argv is None:
        _tune_process()
        try:
            return _run(sys.argv[1:])
        finally:
            # what is alive now lives until the exit: the interpreter's final collection need
            # not traverse it (~0.1 s after a shift)
            gc.freeze()
    return _run(argv)


def _tune_process() -> None:
    """A clutch-rig process: the collector's thresholds (:data:`_GC_THRESHOLD`) and, unless
    the caller chose, one OpenBLAS thread. The commands' matrices are small (a few dozen
    columns; the largest products are the result's energy terms, samples x 26 x 26): extra BLAS
    threads buy nothing and spin on the CPUs after each product (a warm ``clutch-rig shift``:
    ~0.3 s of CPU and, on a loaded machine, of wall). Its results do not change (measured: the
    shift's result.npz, events.json and summary.json are the same bit for bit with 1 or 2
    threads). Pool workers a command starts inherit the setting."""
    if "numpy" not in sys.modules:  # read when numpy loads OpenBLAS
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    gc.set_threshold(*_GC_THRESHOLD)


def _run(argv: Sequence[str]) -> int:
    parser = build_parser(argv[0] if argv else None)
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
        sys.stdout.flush()
    except BrokenPipeError:  # stdout closed by the reader (e.g. ``| head``): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAILURE
    except (ClutchRigError, OSError) as exc:
        print(error_line(args.command, exc), file=sys.stderr)
        return exit_code(exc)
    except KeyboardInterrupt:
        print(f"clutch-rig {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
