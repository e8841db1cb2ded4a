"""Command validation: bad input is rejected and counted, good input passes (no ROS needed)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from clutch_rig.rig.commands import (
    DETAIL_CHARS,
    BatchVerdict,
    CommandGate,
    CommandLimits,
    Rejection,
    shorten,
)


def gate() -> CommandGate:
    return CommandGate(frozenset({"C1", "B1"}), CommandLimits(max_pressure=1.0e6))


@pytest.mark.parametrize(
    ("element", "value", "reason"),
    [
        ("C1", math.nan, Rejection.NON_FINITE),
        ("C1", math.inf, Rejection.NON_FINITE),
        ("B1", -math.inf, Rejection.NON_FINITE),
        ("C1", -1.0, Rejection.NEGATIVE),
        ("C1", 1.0e6 + 1.0, Rejection.ABOVE_LIMIT),
        ("C2", 1.0e5, Rejection.UNKNOWN_ELEMENT),
        ("", 1.0e5, Rejection.UNKNOWN_ELEMENT),
    ],
)
def test_bad_pressure_rejected(element: str, value: float, reason: Rejection) -> None:
    g = gate()
    verdict = g.check_pressure(element, value)
    assert not verdict.accepted and verdict.reason is reason
    assert (g.accepted, g.rejected, g.reasons[reason]) == (0, 1, 1)


def test_good_pressure_and_torque_accepted() -> None:
    g = gate()
    assert g.check_pressure("C1", 0.0).accepted
    assert g.check_pressure("B1", 1.0e6).accepted
    assert g.check_torque(-250.0).accepted
    assert (g.accepted, g.rejected) == (3, 0)


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_counters_partition_every_command(value: float) -> None:
    g = gate()
    v = g.check_pressure("C1", value)
    expected_ok = math.isfinite(value) and 0.0 <= value <= 1.0e6
    assert v.accepted is expected_ok
    assert g.accepted + g.rejected == 1


def test_rejected_values_are_shortened_in_the_verdict() -> None:
    """A 10 MB element name (issue 9 item 6) leaves a short verdict detail, not a 10 MB one."""
    g = gate()
    name = "X" * 10_000_000
    v = g.check_pressure(name, 1.0)
    assert v.reason is Rejection.UNKNOWN_ELEMENT
    assert len(v.detail) < 2 * DETAIL_CHARS and "(10000000 characters)" in v.detail
    assert name not in repr(v)


@pytest.mark.parametrize("value", ["C1", "", "x" * DETAIL_CHARS, 1.5, math.nan, [1] * 1000])
def test_shorten_is_repr_when_short_and_bounded_always(value: object) -> None:
    text = shorten(value)
    assert len(text) < DETAIL_CHARS + 40
    if len(repr(value)) <= DETAIL_CHARS:
        assert text == repr(value)


def test_rejections_counted_at_once() -> None:
    """``reject(reason, count=n)`` counts n rejections of that reason (the sim refuses a batch
    of commands from publishers not in control at once); a count below 1 is refused."""
    gate = CommandGate(frozenset({"C1"}))
    gate.check_pressure("C1", 1.0)
    v = gate.reject(Rejection.NOT_IN_CONTROL, count=7)
    assert not v.accepted and v.reason is Rejection.NOT_IN_CONTROL
    assert (gate.accepted, gate.rejected, gate.reasons[Rejection.NOT_IN_CONTROL]) == (1, 7, 7)
    with pytest.raises(ValueError, match="at least 1"):
        gate.reject(Rejection.NOT_IN_CONTROL, count=0)
    assert gate.rejected == 7


# a batch mixes every kind of value the checks tell apart (the reasons' reference is
# check_pressure / check_torque, one command at a time, on a second gate)
_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, -0.0, 1.0e6, -1.0, 5.0e5]),
                    st.integers(-10, 2 * 10**6))
_elements = st.sampled_from(["C1", "B1", "C2", ""])


@given(st.lists(st.tuples(_elements, _values), max_size=30),
       st.sampled_from([1.0e6, math.inf]))
def test_a_batch_of_pressures_counts_what_one_by_one_counts(
        batch: list[tuple[str, float]], top: float) -> None:
    """``check_pressures`` (the sim's batch of one publisher's commands): the same accepted and
    rejected counts and reasons as ``check_pressure`` per command, the first rejection's verdict
    and place, and the newest accepted pressure of each element (what the one-by-one queue ends
    with); also with an infinite limit, where the chained comparison alone would pass inf."""
    limits = CommandLimits(max_pressure=top)
    one, many = (CommandGate(frozenset({"C1", "B1"}), limits) for _ in range(2))
    verdicts = [one.check_pressure(e, v) for e, v in batch]
    queued: dict[str, float] = {}
    for (e, v), verdict in zip(batch, verdicts, strict=True):
        if verdict.accepted:
            queued[e] = float(v)
    newest, bv = many.check_pressures(batch)
    assert newest == queued
    assert (many.accepted, many.rejected, many.reasons) == (one.accepted, one.rejected,
                                                            one.reasons)
    assert (bv.accepted, bv.rejected) == (one.accepted, one.rejected)
    bad = [i for i, verdict in enumerate(verdicts) if not verdict.accepted]
    assert bv.first_index == (bad[0] if bad else -1)
    assert bv.first_rejection == (verdicts[bad[0]] if bad else None)


@given(st.lists(_values, max_size=30),
       st.sampled_from([(-1000.0, 1000.0), (-math.inf, 1000.0), (0.0, math.inf)]))
def test_a_batch_of_torques_counts_what_one_by_one_counts(
        batch: list[float], bounds: tuple[float, float]) -> None:
    """``check_torques`` against ``check_torque`` per command, as for pressures."""
    limits = CommandLimits(min_turbine_torque=bounds[0], max_turbine_torque=bounds[1])
    one, many = (CommandGate(frozenset({"C1"}), limits) for _ in range(2))
    verdicts = [one.check_torque(v) for v in batch]
    accepted = [float(v) for v, verdict in zip(batch, verdicts, strict=True) if verdict.accepted]
    newest, bv = many.check_torques(batch)
    assert newest == (accepted[-1] if accepted else None)
    assert (many.accepted, many.rejected, many.reasons) == (one.accepted, one.rejected,
                                                            one.reasons)
    bad = [i for i, verdict in enumerate(verdicts) if not verdict.accepted]
    assert bv.first_index == (bad[0] if bad else -1)
    assert bv.first_rejection == (verdicts[bad[0]] if bad else None)


def test_an_empty_batch_counts_nothing() -> None:
    g = gate()
    assert g.check_pressures([]) == ({}, BatchVerdict(0, 0))
    assert g.check_torques([]) == (None, BatchVerdict(0, 0))
    assert (g.accepted, g.rejected) == (0, 0)
