"""The bench probe's drain figures (clutch_rig/bench/rigprobe.py ``drain_cost``) on made-up
periods whose answer is known by construction: a drain that costs 100 us plus 5 us a command
taken gives that line back, the CPU per command is the total over the commands, and the
periods that took nothing are reported apart (not timed: plain arrays)."""

from __future__ import annotations

import numpy as np
import pytest

from clutch_rig.bench.rigprobe import drain_cost


def test_the_line_of_a_drain_is_found_again() -> None:
    taken = np.r_[np.arange(1, 21), np.zeros(5)]
    cpu = np.where(taken > 0, 100e-6 + 5e-6 * taken, 20e-6)  # s; empty drains 20 us
    cpu[3], taken[4] = np.nan, np.nan  # a period the probe did not see is left out
    out = drain_cost(cpu, taken)
    fixed, per = out["probe_drain_fit_fixed_us_per_command_us"]  # type: ignore[misc]
    assert fixed == pytest.approx(100.0, abs=0.05) and per == pytest.approx(5.0, abs=0.005)
    some = np.isfinite(cpu) & np.isfinite(taken) & (taken > 0)
    assert out["probe_drain_cpu_per_command_us"] == round(
        1e6 * cpu[some].sum() / taken[some].sum(), 2)
    assert out["probe_drain_periods_with_commands"] == "18 of 23"
    assert out["probe_drain_cpu_without_commands_p50_p99_ms"] == (0.02, 0.02)


def test_no_command_at_all_gives_no_line() -> None:
    out = drain_cost(np.full(10, 30e-6), np.zeros(10))
    assert "probe_drain_fit_fixed_us_per_command_us" not in out
    assert "probe_drain_cpu_per_command_us" not in out
    assert out["probe_drain_cpu_without_commands_p50_p99_ms"] == (0.03, 0.03)
