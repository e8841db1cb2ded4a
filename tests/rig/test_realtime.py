"""The absolute-deadline clock: deadlines do not drift, misses are detected (fake clock)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_rig.rig.realtime import DeadlineClock, StepStats


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0
        self.slept: list[float] = []

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.slept.append(dt)
        self.t += dt


def test_deadlines_are_absolute() -> None:
    fc = FakeClock()
    clock = DeadlineClock(1e-3, 1.0, now=fc.now, sleep=fc.sleep)
    for k in range(1, 1001):
        fc.t += 0.4e-3  # work of the period
        assert clock.wait() is False
        # closed form: the k-th deadline is start + k * period, independent of jitter
        assert fc.t == pytest.approx(100.0 + k * 1e-3, abs=1e-9)


def test_overrun_counts_as_miss_and_catches_up() -> None:
    fc = FakeClock()
    clock = DeadlineClock(1e-3, 1.0, now=fc.now, sleep=fc.sleep)
    fc.t += 2.5e-3  # one period overran by 1.5 periods
    assert clock.wait() is True
    fc.t += 0.1e-3
    assert clock.wait() is True  # deadline 2 ms also already passed
    fc.t += 0.1e-3
    assert clock.wait() is False  # deadline 3 ms is met: the schedule did not shift
    assert fc.t == pytest.approx(100.003, abs=1e-9)


def test_skip_missed_resumes_at_the_next_deadline_ahead() -> None:
    """A sampler (the shift controller's command timer) does not burst after a stall."""
    fc = FakeClock()
    clock = DeadlineClock(1e-3, 1.0, now=fc.now, sleep=fc.sleep, skip_missed=True)
    fc.t += 5.5e-3  # a 5.5 ms stall in the first period
    assert clock.wait() is True
    # deadlines 2..5 ms are gone: the next wait sleeps to 6 ms, not to a passed one
    fc.t += 0.1e-3
    assert clock.wait() is False
    assert fc.t == pytest.approx(100.006, abs=1e-9)
    fc.t += 0.1e-3
    assert clock.wait() is False
    assert fc.t == pytest.approx(100.007, abs=1e-9)


def test_real_time_factor_scales_period_and_zero_is_unpaced() -> None:
    fc = FakeClock()
    clock = DeadlineClock(1e-3, 2.0, now=fc.now, sleep=fc.sleep)
    clock.wait()
    assert fc.t == pytest.approx(100.0005)  # 1 ms simulated at 2x real time = 0.5 ms wall
    fast = DeadlineClock(1e-3, 0.0, now=fc.now, sleep=fc.sleep)
    before = len(fc.slept)
    assert fast.wait() is False and len(fc.slept) == before


def test_stats_percentiles() -> None:
    s = StepStats()
    for i in range(100):
        s.record(i * 1e-6, missed=(i == 99))
    p50, p99 = s.percentiles()
    assert p50 == pytest.approx(49.5e-6) and p99 == pytest.approx(98.01e-6)
    assert (s.steps, s.misses) == (100, 1)


@pytest.mark.parametrize("n", [1, 2, 3, 99, 100, 101, 1234, 25_000])
def test_stats_percentiles_are_numpys_over_the_last_window(n: int) -> None:
    """The ring buffer's partial-sort percentiles equal ``np.percentile`` (default linear method)
    of the last ``window`` recorded times, also after the ring has wrapped."""
    rng = np.random.default_rng(n)
    times = rng.exponential(1e-4, size=n)
    s = StepStats(window=10_000)
    for t in times:
        s.record(float(t), missed=False)
    expect = np.percentile(times[-10_000:], [50.0, 99.0])
    assert s.percentiles() == (float(expect[0]), float(expect[1]))
    assert s.steps == n


def test_stats_empty_and_bad_window() -> None:
    p50, p99 = StepStats().percentiles()
    assert math.isnan(p50) and math.isnan(p99)
    with pytest.raises(ValueError, match="window"):
        StepStats(window=0)


def test_overdue_says_what_wait_would_return_without_ending_the_period() -> None:
    """The sim records a period before its diagnostics, in the slack: ``overdue()`` is the
    miss ``wait()`` would report at that instant, and it does not advance the schedule."""
    fc = FakeClock()
    clock = DeadlineClock(1e-3, 1.0, now=fc.now, sleep=fc.sleep)
    fc.t += 0.4e-3
    assert clock.overdue() is False and clock.overdue() is False
    fc.t += 0.7e-3  # 1.1 ms: the first deadline (1 ms) has passed
    assert clock.overdue() is True
    assert clock.wait() is True
    assert clock.overdue() is False  # the second deadline, 2 ms, is still ahead
    assert clock.wait() is False and fc.t == pytest.approx(100.002, abs=1e-9)
    assert DeadlineClock(1e-3, 0.0, now=fc.now, sleep=fc.sleep).overdue() is False  # unpaced


@pytest.mark.parametrize("window", [1, 7, 100, 10_000])
def test_stats_percentiles_asked_between_any_periods_are_numpys(window: int) -> None:
    """Asked between any number of recorded periods (the sim asks every 100, the main thread
    every 1000; here 0 to 3 windows apart), with repeated values and values leaving the window:
    ``np.percentile`` of the last ``window`` times, every time."""
    rng = np.random.default_rng(window)
    s = StepStats(window=window)
    times: list[float] = []
    for _ in range(60):
        n = int(rng.choice([0, 1, 2, 3, 99, 100, max(1, window // 4), window, 3 * window + 1]))
        # ties: a handful of distinct values half of the time
        new = (rng.integers(0, 4, size=n) * 1e-4 if rng.random() < 0.5
               else rng.exponential(1e-4, size=n))
        for t in new:
            s.record(float(t), missed=False)
        times.extend(float(t) for t in new)
        if not times:
            continue
        expect = np.percentile(np.asarray(times[-window:]), [50.0, 99.0])
        assert s.percentiles() == (float(expect[0]), float(expect[1])), len(times)


def test_stats_trace_keeps_the_last_periods_in_order(tmp_path) -> None:
    """The period trace is a ring: after 7 periods of a 4-deep trace it holds periods 3-6, oldest
    first, and its file holds the same with the whole run's counts; the percentile window is
    not changed by it (the same values as without a trace)."""
    plain, traced = StepStats(window=5), StepStats(window=5, trace=4)
    for k in range(7):
        for s in (plain, traced):
            s.record(0.1 * k, k % 3 == 0, start=10.0 + k)
    start, work, missed = traced.trace()
    assert start.tolist() == [13.0, 14.0, 15.0, 16.0]
    assert np.allclose(work, [0.3, 0.4, 0.5, 0.6])
    assert missed.tolist() == [True, False, False, True]
    assert plain.percentiles() == traced.percentiles()
    assert all(a.size == 0 for a in plain.trace())
    path = tmp_path / "t.npz"
    traced.save_trace(str(path))
    z = np.load(path)
    assert z["start"].tolist() == start.tolist() and int(z["steps"]) == 7
    assert int(z["misses"]) == 3  # periods 0, 3 and 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]  # no temporary left


def test_stats_trace_before_it_wraps_and_bad_size() -> None:
    s = StepStats(trace=10)
    s.record(0.5, False, start=2.0)
    s.record(0.25, True, start=3.0)
    start, work, missed = s.trace()
    assert start.tolist() == [2.0, 3.0] and work.tolist() == [0.5, 0.25]
    assert missed.tolist() == [False, True]
    with pytest.raises(ValueError, match="trace"):
        StepStats(trace=-1)
