"""Absolute-deadline pacing and step-time statistics for the real-time loop.

The loop's k-th period ends at ``start + k * period / real_time_factor`` on the monotonic clock —
an absolute deadline, so jitter in one period does not accumulate into drift. A period whose work
finishes after its deadline is a deadline miss. ``real_time_factor == 0`` runs as fast as possible.
``spin_margin`` trades CPU for punctuality: the last part of each wait is spent spinning.
``skip_missed`` is for a sampler rather than a simulation: after a stall, the periods already
past are skipped instead of being run back to back.

:class:`WakeupLatency` is the Linux PM QoS request a real-time loop makes while it runs (as
cyclictest does): writing a latency bound to ``/dev/cpu_dma_latency`` and keeping the file open
keeps the CPUs out of idle states slower to leave than that bound; closing it withdraws the
request. On a VM whose idle driver is ``haltpoll`` a 0 us bound makes an idle vCPU poll in the
guest instead of halting to the host, so a loop that sleeps ~0.8 ms of every 1 ms period wakes up
on a warm CPU: measured on this project's 2-vCPU VM, a paced 1 ms period of the 13-DOF model cost
~350 us of CPU with the halt and ~160 us with the request (~135 us when never sleeping). The price
is an idle vCPU that keeps polling (host CPU, not this process's), which is what a dedicated rig
wants and a laptop on battery does not: the sim's ``cpu_dma_latency`` parameter (-1 = no request).
"""

from __future__ import annotations

import math
import os
import struct
import time
from collections.abc import Callable

import numpy as np

__all__ = ["DeadlineClock", "StepStats", "WakeupLatency", "sched_fifo"]


class StepStats:
    """Rolling window of step wall times with p50/p99, plus totals. One thread records (the
    loop's, no lock: ~0.3 us a period saved); any thread may ask for the percentiles (the window
    is copied in one numpy call, under the GIL).

    The window is a preallocated ring of float64, and the percentiles are taken by partial sorting
    (``np.partition`` at the two order statistics around each quantile, interpolated as
    ``np.percentile``'s default "linear" method does: the same values): ~0.1 ms for a full window
    of 10 000 instead of ~0.4 ms for ``np.percentile`` over a deque. They run on the physics thread
    at the diagnostics rate, between two periods. (A sorted copy of the window kept up to date
    between calls, the new periods inserted and the old deleted, cost 58 us against ~0.3 ms warm
    in a microbenchmark, but the same ~0.2 ms as this in the sim after a sleep, where both are
    the cold window's memory: not kept.)"""

    def __init__(self, window: int = 10_000, trace: int = 0) -> None:
        if window < 1:
            raise ValueError(f"window must be at least 1, got {window}")
        if trace < 0:
            raise ValueError(f"trace must be >= 0 periods, got {trace}")
        self._times = np.zeros(window)
        self._window = window
        self.steps = 0
        self.misses = 0
        # the period trace (``trace`` > 0: the last ``trace`` periods' start, work and miss, for
        # a benchmark to split them by what the machine did at the time): preallocated rings
        self._trace = trace
        self._t_start = np.zeros(trace)
        self._t_work = np.zeros(trace)
        self._t_missed = np.zeros(trace, dtype=bool)

    def record(self, seconds: float, missed: bool, start: float = 0.0) -> None:
        """One period of ``seconds`` of work, started at ``start`` (the monotonic clock; kept
        only with a trace), from the loop's thread."""
        self._times[self.steps % self._window] = seconds
        if self._trace:
            i = self.steps % self._trace
            self._t_start[i] = start
            self._t_work[i] = seconds
            self._t_missed[i] = missed
        self.misses += missed
        self.steps += 1

    def trace(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The traced periods in order, oldest first: start [s, monotonic], work [s], missed
        (empty arrays without a trace)."""
        n = min(self.steps, self._trace)
        k = self.steps % self._trace if self._trace else 0
        order = np.r_[k:n, 0:k] if n == self._trace else np.arange(n)
        return (self._t_start[order].copy(), self._t_work[order].copy(),
                self._t_missed[order].copy())

    def save_trace(self, path: str) -> None:
        """:meth:`trace` as an ``.npz`` (``start``, ``work``, ``missed``, and ``steps`` and
        ``misses`` over the whole run), written to a temporary name and renamed: a reader never
        sees half a file."""
        start, work, missed = self.trace()
        tmp = f"{path}.tmp.npz"
        np.savez(tmp, start=start, work=work, missed=missed, steps=self.steps,
                 misses=self.misses)
        os.replace(tmp, path)

    def percentiles(self) -> tuple[float, float]:
        data = self._times[:min(self.steps, self._window)].copy()
        n = data.size
        if n == 0:
            return (float("nan"), float("nan"))
        ranks = [q / 100.0 * (n - 1) for q in (50.0, 99.0)]
        kth = sorted({math.floor(r) for r in ranks} | {math.ceil(r) for r in ranks})
        part = np.partition(data, kth)
        out = []
        for r in ranks:
            lo, hi = part[math.floor(r)], part[math.ceil(r)]
            frac = r - math.floor(r)
            # numpy's _lerp: from the nearer end, so that frac 1 gives hi exactly
            out.append(float(hi - (hi - lo) * (1.0 - frac) if frac >= 0.5
                             else lo + (hi - lo) * frac))
        return (out[0], out[1])


class DeadlineClock:
    """Absolute deadlines on the monotonic clock for a loop of fixed simulated period."""

    def __init__(
        self,
        period: float,
        real_time_factor: float = 1.0,
        now: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        spin_margin: float = 0.0,
        skip_missed: bool = False,
    ) -> None:
        if period <= 0.0:
            raise ValueError(f"period must be positive, got {period}")
        if real_time_factor < 0.0:
            raise ValueError(f"real_time_factor must be >= 0, got {real_time_factor}")
        self.period = period
        self.real_time_factor = real_time_factor
        self.spin_margin = spin_margin
        self.skip_missed = skip_missed
        self._now = now
        self._sleep = sleep
        self._start = now()
        self._k = 0

    def restart(self) -> None:
        self._start = self._now()
        self._k = 0

    def next_deadline(self) -> float:
        """Wall-clock (monotonic) deadline of the current period; inf when unpaced."""
        if self.real_time_factor == 0.0:
            return float("inf")
        return self._start + (self._k + 1) * self.period / self.real_time_factor

    def overdue(self) -> bool:
        """Whether the current period's deadline has passed already (what :meth:`wait` would
        return now): a loop that records its period before the work it does in the slack."""
        return self._now() > self.next_deadline()

    def wait(self) -> bool:
        """End the current period: sleep until its deadline. Returns True if it was missed."""
        deadline = self.next_deadline()
        self._k += 1
        now = self._now()
        if now > deadline:
            if self.skip_missed and deadline != float("inf"):
                # a sampler (a controller's command timer): no catch-up burst after a stall,
                # the next period ends at the next deadline still ahead
                wall = self.period / self.real_time_factor
                self._k = max(self._k, int((now - self._start) / wall))
            return True
        if deadline != float("inf"):
            # sleep in the kernel up to spin_margin before the deadline, then spin: the kernel's
            # wake-up latency (often > 0.1 ms on a VM) would otherwise make the next period late
            if deadline - now > self.spin_margin:
                self._sleep(deadline - now - self.spin_margin)
            while self._now() < deadline:
                pass
        return False


class WakeupLatency:
    """A PM QoS CPU wake-up latency request, held until :meth:`release` (or garbage collection).

    ``WakeupLatency.request(us)`` returns the held request, or raises ``OSError`` when the request
    cannot be made (no ``/dev/cpu_dma_latency``, or not permitted: it is root-only by default).
    """

    DEVICE = "/dev/cpu_dma_latency"

    def __init__(self, fd: int, microseconds: int) -> None:
        self._fd: int | None = fd
        self.microseconds = microseconds

    @classmethod
    def request(cls, microseconds: int, device: str = DEVICE) -> WakeupLatency:
        if microseconds < 0:
            raise ValueError(f"latency bound must be >= 0 us, got {microseconds}")
        fd = os.open(device, os.O_WRONLY)
        try:
            os.write(fd, struct.pack("i", microseconds))
        except OSError:
            os.close(fd)
            raise
        return cls(fd, microseconds)

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)

    def __del__(self) -> None:
        self.release()


def sched_fifo(priority: int) -> str | None:
    """SCHED_FIFO at ``priority`` for the calling thread only (Linux: pid 0 is the calling
    thread; threads it starts afterwards inherit the policy): None when granted, else why the OS
    refused (no CAP_SYS_NICE, or an RLIMIT_RTPRIO below ``priority``)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return None
