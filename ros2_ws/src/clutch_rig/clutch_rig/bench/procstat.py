"""CPU time of processes and their threads from /proc (Linux), for the benchmarks.

:func:`sample` reads ``utime + stime`` of a process and of each of its threads; the difference of
two samples over the wall time between them is the share of one core the process used
(:func:`shares`). A process that has exited keeps its last sample.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["CpuSample", "machine_busy", "sample", "shares"]

_TICK = float(os.sysconf("SC_CLK_TCK"))


@dataclass(frozen=True)
class CpuSample:
    """CPU seconds of one process (``cpu``) and of its threads (``threads``: ``comm/tid``) at
    monotonic time ``t``; ``alive`` is False when /proc no longer had the process."""

    t: float
    cpu: float
    threads: dict[str, float] = field(default_factory=dict)
    alive: bool = True


def _ticks(stat_text: str) -> float:
    fields = stat_text.rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICK  # utime + stime


def sample(pid: int, previous: CpuSample | None = None) -> CpuSample:
    """The process's CPU seconds now (``previous`` again, marked dead, once it has gone)."""
    now = time.monotonic()
    try:
        cpu = _ticks(Path(f"/proc/{pid}/stat").read_text())
    except (OSError, IndexError, ValueError):
        if previous is None:
            return CpuSample(now, 0.0, {}, alive=False)
        return CpuSample(previous.t, previous.cpu, previous.threads, alive=False)
    threads: dict[str, float] = {}
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        tasks = []
    for task in tasks:
        try:
            comm = (task / "comm").read_text().strip()
            threads[f"{comm}/{task.name}"] = _ticks((task / "stat").read_text())
        except (OSError, IndexError, ValueError):
            continue
    return CpuSample(now, cpu, threads)


def shares(a: CpuSample, b: CpuSample, wall: float | None = None
           ) -> tuple[float, dict[str, float]]:
    """(share of one core, {thread: share}) between two samples of one process, over ``wall``
    seconds (default: the samples' own interval)."""
    span = wall if wall is not None else b.t - a.t
    if span <= 0:
        return 0.0, {}
    threads = {k: (v - a.threads.get(k, 0.0)) / span for k, v in b.threads.items()}
    return (b.cpu - a.cpu) / span, threads


def machine_busy() -> tuple[float, float]:
    """(busy, total) jiffies of all CPUs from /proc/stat (idle and iowait count as not busy)."""
    v = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    total = sum(v[:8])
    return float(total - v[3] - v[4]), float(total)
