"""The benchmarks' timing peer: a null 1 kHz loop that shows what the machine does to any loop.

``NULL_LOOP`` is run as its own process (``python -c NULL_LOOP OUT.npz WINDOW PERIOD MARGIN
DMA CPU``) next to the process under test, one pinned to each CPU (:func:`start_peers`): a VM's
host deschedules one vCPU at a time, so a stall shows only in the peer on that vCPU. Each paces
itself exactly like the rig (:class:`clutch_rig.rig.realtime.DeadlineClock`, the same period,
spin margin and wake-up latency request) but does no work, and records for every period its
deadline and how late it woke (both on CLOCK_MONOTONIC, which every process on the machine
shares). Lateness there is the
machine's alone: timer slack, and on a VM the host descheduling the vCPU for tens of ms.

:func:`quiet` then marks the instants of the measured process at which the peer was on time, so a
benchmark can print its timing over all instants *and* over those the machine left alone.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["NULL_LOOP", "PeerTimeline", "load_peer", "quiet", "start_peers", "stop_peers",
           "summary"]

NULL_LOOP = r'''
import signal, sys, time
import numpy as np
from clutch_rig.rig.realtime import DeadlineClock, WakeupLatency
import os
out, window, period, margin, dma, cpu = (sys.argv[1], float(sys.argv[2]), float(sys.argv[3]),
                                         float(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6]))
if cpu >= 0:
    os.sched_setaffinity(0, {cpu})
hold = None
if dma >= 0:
    try:
        hold = WakeupLatency.request(dma)
    except OSError:
        pass
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(1))  # stop early, still save the record
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
clock = DeadlineClock(period, 1.0, spin_margin=margin)
n_max = int(window / period) + 10
deadlines = np.empty(n_max)
late = np.empty(n_max)
misses = n = 0
cpu0 = time.process_time()
t_end = time.monotonic() + window
while time.monotonic() < t_end and n < n_max and not stop:
    d = clock.next_deadline()
    misses += clock.wait()
    deadlines[n] = d
    late[n] = time.monotonic() - d
    n += 1
np.savez(out, deadlines=deadlines[:n], late=late[:n], misses=misses,
         cpu_share=(time.process_time() - cpu0) / max(1e-9, n * period),
         wakeup_request=hold is not None)
'''


class PeerTimeline:
    """The null loop's record: deadlines (s, monotonic), lateness (s), misses, CPU share."""

    def __init__(self, deadlines: np.ndarray, late: np.ndarray, misses: int, cpu_share: float,
                 wakeup_request: bool) -> None:
        self.deadlines = deadlines
        self.late = late
        self.misses = misses
        self.cpu_share = cpu_share
        self.wakeup_request = wakeup_request

    @property
    def periods(self) -> int:
        return int(self.late.size)

    def late_pct(self, threshold: float = 1e-3) -> float:
        return 100.0 * float(np.mean(self.late > threshold)) if self.late.size else float("nan")


def load_peer(path: Path) -> PeerTimeline:
    z = np.load(path)
    return PeerTimeline(z["deadlines"], z["late"], int(z["misses"]), float(z["cpu_share"]),
                        bool(z["wakeup_request"]))


def start_peers(directory: Path, window: float, period: float = 1e-3, margin: float = 0.0,
                dma: int = 0, env: Mapping[str, str] | None = None
                ) -> list[tuple[subprocess.Popen[bytes], Path]]:
    """One null loop per CPU this process may run on, each pinned to its CPU."""
    cpus = sorted(os.sched_getaffinity(0))
    out = []
    for cpu in cpus:
        path = directory / f"peer{cpu}.npz"
        proc = subprocess.Popen([sys.executable, "-c", NULL_LOOP, str(path), str(window),
                                 str(period), str(margin), str(dma), str(cpu)],
                                env=None if env is None else dict(env))
        out.append((proc, path))
    return out


def stop_peers(peers: Sequence[tuple[subprocess.Popen[bytes], Path]], timeout: float = 10.0
               ) -> list[PeerTimeline]:
    """Stop the null loops (SIGINT: each saves its record so far) and load their records."""
    for proc, _path in peers:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc, _path in peers:
        proc.wait(timeout=timeout)
    return [load_peer(path) for _proc, path in peers]


def quiet(times: np.ndarray, peers: Sequence[PeerTimeline], threshold: float = 1e-3,
          guard: float = 5e-3) -> np.ndarray:
    """True where no peer wake-up (on any CPU) within ``guard`` s of the instant was later than
    ``threshold`` s, and the instant lies inside every peer's record."""
    times = np.asarray(times, dtype=float)
    ok = np.ones(times.shape, dtype=bool)
    for peer in peers:
        ok &= _quiet_one(times, peer, threshold, guard)
    return ok


def _quiet_one(times: np.ndarray, peer: PeerTimeline, threshold: float, guard: float
               ) -> np.ndarray:
    if peer.late.size == 0:
        return np.zeros(times.shape, dtype=bool)
    # a wake-up late by L covers [deadline, deadline + L]: the machine was stalled then
    bad = peer.late > threshold
    starts = peer.deadlines[bad] - guard
    ends = peer.deadlines[bad] + peer.late[bad] + guard
    inside = (times >= peer.deadlines[0]) & (times <= peer.deadlines[-1])
    if starts.size == 0:
        return inside
    order = np.argsort(starts)
    starts, ends = starts[order], np.maximum.accumulate(ends[order])
    i = np.searchsorted(starts, times, side="right") - 1
    covered = (i >= 0) & (times <= ends[np.clip(i, 0, None)])
    return inside & ~covered


def summary(peers: Sequence[PeerTimeline]) -> dict[str, object]:
    """Per-CPU null-loop figures for a benchmark's printout."""
    return {
        "peer_null_loop_over_1ms_late_pct": [round(p.late_pct(), 2) for p in peers],
        "peer_null_loop_lateness_p99_ms": [round(1e3 * float(np.percentile(p.late, 99)), 2)
                                           for p in peers],
        "peer_null_loop_worst_lateness_ms": [round(1e3 * float(p.late.max()), 2)
                                             for p in peers],
        "peer_null_loop_misses": [p.misses for p in peers],
        "peer_null_loop_cpu_share_pct": [round(100.0 * p.cpu_share, 2) for p in peers],
    }
