"""The sim's loop work per period, over all periods and in quiet time (the benchmarks).

The sim writes every loop period's start, work and miss when it stops (its ``period_trace``
parameter, :meth:`clutch_rig.rig.realtime.StepStats.save_trace`). :func:`loop_work` takes the
periods that started in a benchmark's window and splits them with the null-loop peers of
:mod:`clutch_rig.bench.peer`: a period is in *quiet time* when no peer, on any CPU, woke more
than ``threshold`` late within ``guard`` of its start (the guard covers the period itself). The
same bounds split the physics-thread probe's periods (:func:`clutch_rig.bench.rigprobe.
sim_probe_report`): a stall longer than the 0.3 ms loop-work bound of issue 11 could alone
have pushed a period's work over it. The issues' loop-work targets are "in quiet time"; the
figure over all periods is printed beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .peer import PeerTimeline, quiet

__all__ = ["STALL_GUARD", "STALL_THRESHOLD", "LoopWork", "loop_work"]

#: a peer wake-up later than this is a machine stall [s]
STALL_THRESHOLD = 0.3e-3
#: a period is near a stall when one lies within this of its start [s]
STALL_GUARD = 2e-3


def _ms(x: np.ndarray, q: float) -> float | None:
    return round(1e3 * float(np.percentile(x, q)), 3) if x.size else None


@dataclass(frozen=True)
class LoopWork:
    """Loop-work percentiles [ms] over all traced periods of a window and over those in quiet
    time (None without periods), with the counts behind them."""

    periods: int
    late: int
    p50_ms: float | None
    p99_ms: float | None
    quiet_periods: int
    quiet_late: int
    quiet_p50_ms: float | None
    quiet_p99_ms: float | None
    threshold: float
    guard: float

    def report(self) -> dict[str, object]:
        """The benchmarks' printout lines."""
        share = f"{100.0 * self.quiet_periods / self.periods:.1f} %" if self.periods else "-"
        return {
            "trace_periods": self.periods,
            "trace_late_periods": self.late,
            "trace_loop_work_p50_p99_ms": (self.p50_ms, self.p99_ms),
            "trace_quiet_periods": f"{self.quiet_periods} ({share}; no peer > "
                                   f"{1e3 * self.threshold:g} ms late within "
                                   f"{1e3 * self.guard:g} ms of the period's start)",
            "trace_quiet_late_periods": self.quiet_late,
            "trace_quiet_loop_work_p50_p99_ms": (self.quiet_p50_ms, self.quiet_p99_ms),
        }


def loop_work(path: Path, peers: Sequence[PeerTimeline], t0: float, t1: float,
              threshold: float = STALL_THRESHOLD, guard: float = STALL_GUARD) -> LoopWork:
    """The periods of the trace at ``path`` that started in [t0, t1] (monotonic s), over all
    of them and in quiet time."""
    z = np.load(path)
    start, work, missed = z["start"], z["work"], z["missed"].astype(bool)
    keep = (start >= t0) & (start <= t1)
    start, work, missed = start[keep], work[keep], missed[keep]
    calm = quiet(start, peers, threshold=threshold, guard=guard) if peers else np.ones(
        start.shape, dtype=bool)
    return LoopWork(periods=int(start.size), late=int(missed.sum()), p50_ms=_ms(work, 50),
                    p99_ms=_ms(work, 99), quiet_periods=int(calm.sum()),
                    quiet_late=int(missed[calm].sum()), quiet_p50_ms=_ms(work[calm], 50),
                    quiet_p99_ms=_ms(work[calm], 99), threshold=threshold, guard=guard)
