"""The rig's health, as the standard ``/diagnostics`` reports it: OK, WARN or ERROR, and why.

Pure functions (no rclpy): each node samples its counters once a second into a frozen
``...Sample`` and calls the matching ``..._health(now, before, limits)`` with the previous sample
(``None`` for the first report); the node only copies the returned :class:`Report` into a
``diagnostic_msgs/DiagnosticStatus``. Counters are totals since start; a report judges what
happened *between* the two samples (the last report period), so a fault that is over is reported
once, then the level returns to OK -- except states that last (a command timeout fallback in
force, a diverged model, a failed write), which stay until they end.

Levels (the values of ``DiagnosticStatus.OK / WARN / ERROR``):

* sim: ERROR when the model diverged or the physics loop failed; WARN when the command-timeout
  fallback is in force, commands were rejected, more than :attr:`HealthLimits.dropped_warn` of
  them dropped (a flood), more than :attr:`HealthLimits.late_warn` of the loop periods were
  late, or QoS incompatibilities appeared;
* shift_controller: WARN when no ``/clock`` arrived (it commands nothing new), QoS
  incompatibilities appeared;
* record: ERROR on a write failure; WARN while not every rig topic has a publisher, or on QoS
  incompatibilities;
* replay: WARN when more than :attr:`HealthLimits.late_warn` of the publications were later than
  their deadline by more than the lateness bound, or on QoS incompatibilities;
* live: WARN when viewers' messages were refused (malformed, or not a command topic).

Every key carries its unit: ``[%]``, ``[s]``, ``[ms]``, ``[count]`` or ``[Hz]``, or is a word
(the sim's ``status``, ``command timeout fallback`` and ``scheduler``: the physics thread's
scheduler, e.g. ``SCHED_FIFO 10`` or ``normal (SCHED_FIFO refused: Operation not permitted)``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "ControllerSample",
    "HealthLimits",
    "Level",
    "LiveSample",
    "RecorderSample",
    "ReplaySample",
    "Report",
    "SimSample",
    "controller_health",
    "live_health",
    "recorder_health",
    "replay_health",
    "sim_health",
]


class Level(IntEnum):
    """The levels of ``diagnostic_msgs/DiagnosticStatus`` (its byte constants)."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class HealthLimits:
    """Thresholds; fractions in [0, 1]."""

    #: WARN when more than this fraction of the loop periods (sim) or publications (replay) of
    #: a report period were late
    late_warn: float = 0.05
    #: WARN when more than this fraction of the commands that arrived in a report period were
    #: dropped (over the sim's per-period budget): a flood. A few dropped after a stall of the
    #: sim are normal (it keeps only the latest value per input: 127 of ~5000 in a clean CI run)
    dropped_warn: float = 0.5

    def __post_init__(self) -> None:
        for name in ("late_warn", "dropped_warn"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be within [0, 1], got {v}")


@dataclass(frozen=True)
class Report:
    """One ``DiagnosticStatus``: level, a one-line message, key/value pairs (units in the key)."""

    level: Level
    message: str
    values: tuple[tuple[str, str], ...]


def _report(problems: Sequence[tuple[Level, str]], values: Sequence[tuple[str, str]],
            ok: str = "ok") -> Report:
    """The worst level; the message names the problems of that level first, then the others."""
    if not problems:
        return Report(Level.OK, ok, tuple(values))
    ranked = sorted(problems, key=lambda p: -p[0])
    return Report(ranked[0][0], "; ".join(text for _lvl, text in ranked), tuple(values))


def _pct(part: int, whole: int) -> float:
    return 100.0 * part / whole if whole > 0 else 0.0


def _num(v: float, fmt: str = ".3g") -> str:
    return format(v, fmt) if math.isfinite(v) else "nan"


# -- sim -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SimSample:
    """The sim's counters at one instant (totals since start)."""

    status: str  #: "running", "waiting for start_shift", "finished", "diverged: ...", "error: ..."
    sim_time: float  #: [s]
    periods: int  #: loop periods stepped
    late: int  #: of which late (deadline missed)
    step_p99: float  #: [s] loop work, 99th percentile of the recent window
    accepted: int
    rejected: int
    dropped: int  #: beyond the per-period command budget
    timed_out: bool  #: the command-timeout fallback is in force
    qos_incompatible: int
    #: the physics thread's scheduler: "SCHED_FIFO 10", "normal (SCHED_FIFO refused: ...)",
    #: "normal (real_time_factor 0)", ...; "" (unknown): no ``scheduler`` key in the report
    scheduler: str = ""


def sim_health(now: SimSample, before: SimSample | None,
               limits: HealthLimits = HealthLimits()) -> Report:
    b = before or SimSample("", 0.0, 0, 0, math.nan, 0, 0, 0, False, 0)
    periods, late = now.periods - b.periods, now.late - b.late
    rejected, dropped = now.rejected - b.rejected, now.dropped - b.dropped
    arrived = now.accepted - b.accepted + rejected + dropped
    late_pct = _pct(late, periods)
    problems: list[tuple[Level, str]] = []
    if now.status.startswith(("diverged", "error")):
        problems.append((Level.ERROR, now.status))
    if now.timed_out:
        problems.append((Level.WARN, "command timeout: fallback behaviour in force"))
    if periods > 0 and late / periods > limits.late_warn:
        problems.append((Level.WARN, f"{late_pct:.1f} % of the loop periods late"))
    if rejected > 0:
        problems.append((Level.WARN, f"{rejected} commands rejected"))
    if arrived > 0 and dropped / arrived > limits.dropped_warn:
        problems.append((Level.WARN, f"{dropped} of {arrived} commands dropped (over the "
                                     "per-period budget)"))
    if now.qos_incompatible > b.qos_incompatible:
        problems.append((Level.WARN, "QoS-incompatible endpoints"))
    values = [
        ("status", now.status),
        ("sim time [s]", _num(now.sim_time, ".4f")),
        ("loop periods [count]", str(now.periods)),
        ("late periods [count]", str(now.late)),
        ("late periods in the last report period [%]", _num(late_pct, ".2f")),
        ("loop work p99 [ms]", _num(1e3 * now.step_p99)),
        ("commands accepted [count]", str(now.accepted)),
        ("commands rejected [count]", str(now.rejected)),
        ("commands dropped [count]", str(now.dropped)),
        ("command timeout fallback", "active" if now.timed_out else "inactive"),
        ("QoS incompatibilities [count]", str(now.qos_incompatible)),
    ]
    if now.scheduler:  # a word, no unit
        values.append(("scheduler", now.scheduler))
    return _report(problems, values, ok=now.status)


# -- shift controller ------------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerSample:
    clocks: int  #: /clock messages taken
    commands: int  #: command messages published
    sim_time: float  #: [s] the latest /clock (nan: none yet)
    qos_incompatible: int


def controller_health(now: ControllerSample, before: ControllerSample | None,
                      limits: HealthLimits = HealthLimits()) -> Report:
    b = before or ControllerSample(0, 0, math.nan, 0)
    problems: list[tuple[Level, str]] = []
    if now.clocks == b.clocks:
        problems.append((Level.WARN, "no /clock received: commands follow no sim time"))
    if now.qos_incompatible > b.qos_incompatible:
        problems.append((Level.WARN, "QoS-incompatible endpoints"))
    values = [
        ("sim time [s]", _num(now.sim_time, ".4f")),
        ("/clock messages [count]", str(now.clocks)),
        ("commands published [count]", str(now.commands)),
        ("QoS incompatibilities [count]", str(now.qos_incompatible)),
    ]
    return _report(problems, values)


# -- recorder --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RecorderSample:
    messages: int  #: taken so far
    topics: int  #: recorded topics
    known_matched: bool  #: every known rig topic has a publisher
    write_error: str  #: "" or the failure
    qos_incompatible: int


def recorder_health(now: RecorderSample, before: RecorderSample | None,
                    limits: HealthLimits = HealthLimits()) -> Report:
    b = before or RecorderSample(0, 0, False, "", 0)
    problems: list[tuple[Level, str]] = []
    if now.write_error:
        problems.append((Level.ERROR, f"write failed: {now.write_error}"))
    if not now.known_matched:
        problems.append((Level.WARN, "not every rig topic has a publisher yet"))
    if now.qos_incompatible > b.qos_incompatible:
        problems.append((Level.WARN, "QoS-incompatible endpoints"))
    values = [
        ("messages [count]", str(now.messages)),
        ("recorded topics [count]", str(now.topics)),
        ("all rig topics matched", "yes" if now.known_matched else "no"),
        ("write failures [count]", "1" if now.write_error else "0"),
        ("QoS incompatibilities [count]", str(now.qos_incompatible)),
    ]
    return _report(problems, values, ok="recording")


# -- replay ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReplaySample:
    published: int
    late: int  #: publications later than the lateness bound
    late_max: float  #: [s] the worst lateness so far
    qos_incompatible: int


def replay_health(now: ReplaySample, before: ReplaySample | None,
                  limits: HealthLimits = HealthLimits()) -> Report:
    b = before or ReplaySample(0, 0, 0.0, 0)
    published, late = now.published - b.published, now.late - b.late
    problems: list[tuple[Level, str]] = []
    if published > 0 and late / published > limits.late_warn:
        problems.append((Level.WARN, f"{_pct(late, published):.1f} % of the publications late"))
    if now.qos_incompatible > b.qos_incompatible:
        problems.append((Level.WARN, "QoS-incompatible endpoints"))
    values = [
        ("messages published [count]", str(now.published)),
        ("late publications [count]", str(now.late)),
        ("late publications in the last report period [%]", _num(_pct(late, published), ".2f")),
        ("worst lateness [ms]", _num(1e3 * now.late_max)),
        ("QoS incompatibilities [count]", str(now.qos_incompatible)),
    ]
    return _report(problems, values, ok="replaying")


# -- live view -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LiveSample:
    served: int  #: ROS messages handed to the server
    forwarded: int  #: viewers' messages republished on ROS
    refused: int  #: viewers' messages or advertisements refused
    channels: int  #: topics offered to viewers


def live_health(now: LiveSample, before: LiveSample | None,
                limits: HealthLimits = HealthLimits()) -> Report:
    b = before or LiveSample(0, 0, 0, 0)
    problems: list[tuple[Level, str]] = []
    if now.refused > b.refused:
        problems.append((Level.WARN, f"{now.refused - b.refused} viewer messages refused"))
    values = [
        ("channels [count]", str(now.channels)),
        ("messages served [count]", str(now.served)),
        ("viewer messages forwarded [count]", str(now.forwarded)),
        ("viewer messages refused [count]", str(now.refused)),
    ]
    return _report(problems, values, ok="serving")
