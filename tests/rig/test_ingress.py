"""The per-period command budget (clutch_rig/rig/ingress.py): admitted up to the budget per kind
(the topic's holder, everyone else), the rest dropped and counted; a new period starts afresh."""

from __future__ import annotations

import pytest

from clutch_rig.errors import ConfigError
from clutch_rig.rig.ingress import IngressBudget


def test_budget_per_period_and_kind() -> None:
    period = [0]
    b = IngressBudget(3, lambda: period[0])
    admitted = [b.admit(True) for _ in range(5)] + [b.admit(False) for _ in range(4)]
    assert admitted == [True] * 3 + [False] * 2 + [True] * 3 + [False]
    assert b.dropped == 3 and b.peak == 6
    period[0] = 1  # the next loop period: a fresh budget
    assert b.admit(True) and b.admit(False)
    assert b.dropped == 3 and b.peak == 6


def test_every_command_is_admitted_or_dropped() -> None:
    period = [0]
    b = IngressBudget(2, lambda: period[0])
    verdicts = []
    for i in range(1000):
        period[0] = i // 7  # 7 commands per period, every 3rd from the holder
        verdicts.append(b.admit(i % 3 == 0))
    assert sum(verdicts) + b.dropped == 1000
    assert b.peak <= 4


def test_budget_below_one_is_refused() -> None:
    with pytest.raises(ConfigError, match="at least 1"):
        IngressBudget(0, lambda: 0)
