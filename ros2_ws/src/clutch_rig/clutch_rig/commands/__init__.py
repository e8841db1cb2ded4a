"""CLI subcommands; each module has ``register(subparsers)``. Shared helpers live here."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

from ..errors import ConfigError

__all__ = ["parse_sets", "progress_bar"]


def parse_sets(items: Sequence[str] | None) -> dict[str, float]:
    """``["F=1000", "J1=0.3"]`` -> ``{"F": 1000.0, "J1": 0.3}``."""
    out: dict[str, float] = {}
    for item in items or ():
        if "=" not in item:
            raise ConfigError(f"--set expects NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            x = float(v)
        except ValueError as exc:
            raise ConfigError(f"--set {k}: {v!r} is not a number") from exc
        if not math.isfinite(x):
            raise ConfigError(f"--set {k}: {v!r} is not a finite number")
        out[k.strip()] = x
    return out


class _Bar:
    def __init__(self, total: float, desc: str, enabled: bool) -> None:
        self._bar: Any = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=round(total, 6), desc=desc, unit="s sim", file=sys.stderr,
                             leave=False, bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s")
        self._base = 0.0
        self._last = 0.0

    def callback(self) -> Callable[[float], None]:
        def cb(t: float) -> None:
            if self._bar is not None:
                self._bar.update(max(0.0, t - self._last))
                self._last = t
        return cb

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def progress_bar(args: argparse.Namespace, total: float, desc: str) -> _Bar:
    """A tqdm bar on stderr, disabled by --quiet or when stderr is not a TTY."""
    enabled = not getattr(args, "quiet", False) and sys.stderr.isatty()
    return _Bar(total, desc, enabled)
