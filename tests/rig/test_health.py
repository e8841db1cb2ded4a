"""clutch_rig.rig.health: the levels /diagnostics reports, from the nodes' counters.

The thresholds under test are the module's own (HealthLimits defaults: WARN above 5 % late
periods); the counters are made up to sit on either side of them."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from clutch_rig.rig.health import (
    ControllerSample,
    HealthLimits,
    Level,
    LiveSample,
    RecorderSample,
    ReplaySample,
    SimSample,
    controller_health,
    live_health,
    recorder_health,
    replay_health,
    sim_health,
)

SIM0 = SimSample(status="running", sim_time=1.0, periods=1000, late=0, step_p99=2e-4,
                 accepted=2000, rejected=0, dropped=0, timed_out=False, qos_incompatible=0)


def _later(before: SimSample, **changes: object) -> SimSample:
    """One report period (1000 loop periods, 2000 commands) after ``before``."""
    base = replace(before, sim_time=before.sim_time + 1.0, periods=before.periods + 1000,
                   accepted=before.accepted + 2000)
    return replace(base, **changes)  # type: ignore[arg-type]


def test_normal_run_is_ok_and_every_key_has_a_unit_or_is_a_word() -> None:
    r = sim_health(_later(SIM0), SIM0)
    assert r.level is Level.OK and r.message == "running"
    values = dict(r.values)
    assert values["late periods in the last report period [%]"] == "0.00"
    assert values["loop work p99 [ms]"] == "0.2"
    for key, _v in r.values:
        assert "[" in key or key in ("status", "command timeout fallback"), key


def test_command_timeout_warns_while_in_force() -> None:
    now = _later(SIM0, timed_out=True)
    r = sim_health(now, SIM0)
    assert r.level is Level.WARN and "command timeout" in r.message
    assert dict(r.values)["command timeout fallback"] == "active"
    # still in force a report later: still WARN (a lasting state, not a window count)
    assert sim_health(_later(now, timed_out=True), now).level is Level.WARN
    assert sim_health(_later(now, timed_out=False), now).level is Level.OK


@pytest.mark.parametrize("status", ["diverged: SolverDivergence: state not finite at t=1.2",
                                    "error: physics thread failed: ValueError: x"])
def test_divergence_and_failure_are_errors(status: str) -> None:
    r = sim_health(_later(SIM0, status=status, timed_out=True), SIM0)
    assert r.level is Level.ERROR
    assert r.message.startswith(status)  # the worst problem first, then the others
    assert "command timeout" in r.message


def test_late_periods_warn_above_the_limit_of_the_last_period_only() -> None:
    ok = _later(SIM0, late=SIM0.late + 50)  # 50 of 1000 = 5 %: not above 5 %
    assert sim_health(ok, SIM0).level is Level.OK
    bad = _later(SIM0, late=SIM0.late + 51)
    r = sim_health(bad, SIM0)
    assert r.level is Level.WARN and "5.1 % of the loop periods late" in r.message
    # the next period on time: OK again, although the total stays
    assert sim_health(_later(bad), bad).level is Level.OK
    assert sim_health(bad, SIM0, HealthLimits(late_warn=0.2)).level is Level.OK


def test_rejected_commands_warn_in_their_period() -> None:
    r = sim_health(_later(SIM0, rejected=3), SIM0)
    assert r.level is Level.WARN and "3 commands rejected" in r.message
    later = _later(SIM0, rejected=3)
    assert sim_health(_later(later), later).level is Level.OK


def test_dropped_commands_warn_only_in_a_flood() -> None:
    # after a stall a few are dropped (the sim keeps the latest value anyway): OK
    assert sim_health(_later(SIM0, dropped=150), SIM0).level is Level.OK
    # more dropped than taken: 2000 accepted, 2001 dropped of 4001 arrived
    r = sim_health(_later(SIM0, dropped=2001), SIM0)
    assert r.level is Level.WARN and "2001 of 4001 commands dropped" in r.message


def test_first_report_and_idle_sim() -> None:
    waiting = replace(SIM0, status="waiting for start_shift", periods=0, step_p99=math.nan,
                      accepted=0)
    r = sim_health(waiting, None)
    assert r.level is Level.OK and r.message == "waiting for start_shift"
    assert dict(r.values)["loop work p99 [ms]"] == "nan"


def test_controller_warns_without_clock() -> None:
    a = ControllerSample(clocks=0, commands=0, sim_time=math.nan, qos_incompatible=0)
    assert controller_health(a, None).level is Level.WARN
    b = ControllerSample(clocks=1000, commands=2000, sim_time=1.0, qos_incompatible=0)
    assert controller_health(b, a).level is Level.OK
    assert controller_health(b, b).level is Level.WARN  # no /clock since the last report
    c = replace(b, clocks=2000, qos_incompatible=1)
    assert controller_health(c, b).level is Level.WARN


def test_recorder_write_failure_is_an_error() -> None:
    a = RecorderSample(messages=10, topics=8, known_matched=True, write_error="",
                       qos_incompatible=0)
    assert recorder_health(a, None).level is Level.OK
    assert recorder_health(replace(a, known_matched=False), a).level is Level.WARN
    r = recorder_health(replace(a, write_error="No space left on device"), a)
    assert r.level is Level.ERROR and "No space left on device" in r.message
    assert dict(r.values)["write failures [count]"] == "1"


def test_replay_late_publications() -> None:
    a = ReplaySample(published=1000, late=0, late_max=1e-4, qos_incompatible=0)
    assert replay_health(replace(a, published=2000, late=50), a).level is Level.OK
    r = replay_health(replace(a, published=2000, late=100, late_max=0.004), a)
    assert r.level is Level.WARN and dict(r.values)["worst lateness [ms]"] == "4"


def test_live_refused_viewer_messages() -> None:
    a = LiveSample(served=100, forwarded=1, refused=0, channels=9)
    assert live_health(a, None).level is Level.OK
    assert live_health(replace(a, refused=2), a).level is Level.WARN


def test_limits_are_checked() -> None:
    with pytest.raises(ValueError, match="late_warn"):
        HealthLimits(late_warn=1.5)
    with pytest.raises(ValueError, match="dropped_warn"):
        HealthLimits(dropped_warn=-0.1)
