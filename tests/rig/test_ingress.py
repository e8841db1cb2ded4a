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


@pytest.mark.parametrize("seed", range(20))
def test_a_batch_of_sequence_numbers_counts_as_one_by_one(seed: int) -> None:
    """PublisherSequences.see_runs (the compiled intake's: a batch of GIDs and numbers at once)
    returns what see() returns message by message and leaves the same state: the same unseen
    and gap counts, the same last number per publisher (so the next message counts the same),
    the same publishers forgotten beyond the bound. Random batches of three publishers in runs,
    numbers that go up with gaps, and rmw's "unsupported" (-1) here and there."""
    import numpy as np

    from clutch_rig.rig.ingress import PublisherSequences

    rng = np.random.default_rng(seed)
    gids = [bytes([g]) * 16 for g in range(1, 4)]
    one, batch = PublisherSequences(max_publishers=2), PublisherSequences(max_publishers=2)
    nxt = {g: int(rng.integers(1, 5)) for g in gids}
    for _ in range(30):
        k = int(rng.integers(1, 12))
        who, seqs = [], []
        while len(who) < k:
            g = gids[int(rng.integers(0, 3))]
            for _ in range(int(rng.integers(1, 4))):
                nxt[g] += int(rng.choice([1, 1, 1, 2, 5]))
                who.append(g)
                seqs.append(-1 if rng.random() < 0.1 else nxt[g])
        expected = sum(one.see(g, s) for g, s in zip(who, seqs, strict=True))
        got = batch.see_runs(np.frombuffer(b"".join(who), dtype=np.uint8).reshape(-1, 16),
                             np.asarray(seqs, dtype=np.int64))
        assert got == expected
        assert (batch.unseen, batch.gaps) == (one.unseen, one.gaps)
        assert batch._last == one._last and list(batch._last) == list(one._last)
