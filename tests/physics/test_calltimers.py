"""The benchmarks' call timers (clutch_rig.bench.calltimers): exclusive buckets, call counts,
the originals put back -- on a fake clock, so nothing here depends on the machine's speed."""

from __future__ import annotations

import types

import pytest

from clutch_rig.bench import calltimers


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_nested_calls_count_in_their_own_bucket_only(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = _Clock()
    monkeypatch.setattr(calltimers, "time", types.SimpleNamespace(perf_counter=clock))

    class Work:
        def inner(self) -> int:
            clock.now += 3.0
            return 7

        def outer(self) -> int:
            clock.now += 2.0
            return self.inner() + 1

    original_outer, original_inner = Work.outer, Work.inner
    with calltimers.timed_calls([(Work, "outer", "o"), (Work, "inner", "i")]) as b:
        assert Work().outer() == 8 and Work().inner() == 7
        # outer's 5 s less the 3 s inside inner; inner 3 + 3 (hand-counted from the fake clock)
        assert b.seconds == {"o": 2.0, "i": 6.0} and b.calls == {"o": 1, "i": 2}
        b.clear()
        assert b.seconds == {"o": 0.0, "i": 0.0} and b.calls == {"o": 0, "i": 0}
    assert Work.outer is original_outer and Work.inner is original_inner


def test_the_originals_come_back_after_an_error() -> None:
    ns = types.SimpleNamespace(f=lambda: 1)
    f = ns.f
    with pytest.raises(RuntimeError), calltimers.timed_calls([(ns, "f", "b")]):
        assert ns.f() == 1 and ns.f is not f
        raise RuntimeError("boom")
    assert ns.f is f
