"""Wall time spent in chosen functions during a run (the benchmarks' "where the time goes").

:func:`timed_calls` replaces attributes (a module's function, a class's method) by wrappers that
add each call's wall time and count to a bucket, and puts the originals back on exit. The
buckets are exclusive: a timed call made inside another timed call counts in its own bucket
only, so the buckets add up to at most the run's time. Wrap the reference the caller looks up
(``clutch_rig.engine.propagator``, not the function's home module), and expect ~1 us of timer
overhead per call."""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

__all__ = ["Buckets", "timed_calls"]


class Buckets:
    """Seconds and calls per bucket name."""

    def __init__(self, names: Sequence[str]) -> None:
        self.seconds = dict.fromkeys(names, 0.0)
        self.calls = dict.fromkeys(names, 0)

    def clear(self) -> None:
        for k in self.seconds:
            self.seconds[k], self.calls[k] = 0.0, 0


@contextmanager
def timed_calls(targets: Sequence[tuple[Any, str, str]]) -> Iterator[Buckets]:
    """Time ``obj.name`` into ``bucket`` for every ``(obj, name, bucket)`` while inside."""
    buckets = Buckets(list(dict.fromkeys(b for _, _, b in targets)))
    originals: list[tuple[Any, str, Any]] = []
    inner = [0.0]  # time in timed calls nested in the current one (exclusive buckets)

    def wrap(f: Any, bucket: str) -> Any:
        def timed(*a: Any, **k: Any) -> Any:
            outer, inner[0] = inner[0], 0.0
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent = time.perf_counter() - t0
                buckets.seconds[bucket] += spent - inner[0]
                buckets.calls[bucket] += 1
                inner[0] = outer + spent
        return timed

    try:
        for obj, name, bucket in targets:
            f = getattr(obj, name)
            originals.append((obj, name, f))
            setattr(obj, name, wrap(f, bucket))
        yield buckets
    finally:
        for obj, name, f in reversed(originals):
            setattr(obj, name, f)
