"""Bounded command ingress: a per-loop-period budget per topic, the rest dropped and counted.

The command intake admits at most ``per_period`` commands per loop period and topic from the
publisher in control of that topic, and as many again from all other publishers of it together
(which the control check then rejects or, with no holder yet, admits). Everything beyond that is
dropped before it is decoded and counted in :attr:`IngressBudget.dropped`. So a flood costs the
intake one raw take per message beyond the budget, a foreign flood can never crowd out the
controller in charge, and a flood on one topic never takes the budget of the other.

Commands the middleware lost (the intake sees a publisher's sequence numbers skip, e.g. a
KEEP_LAST publisher that overwrote samples the sim had not acknowledged) are counted as dropped
too (:meth:`IngressBudget.lost`). Every command that reached the sim is therefore accepted,
rejected or dropped, and counted once: ``accepted + rejected + dropped == taken + lost``.

Only the intake (the sim's physics thread) calls :meth:`admit` and :meth:`lost`; the counters
are read from other threads (int reads).
"""

from __future__ import annotations

from collections.abc import Callable

from ..errors import ConfigError

__all__ = ["MAX_PUBLISHERS", "IngressBudget", "PublisherSequences"]

#: the most publishers whose last sequence number :class:`PublisherSequences` keeps
MAX_PUBLISHERS = 1024


class IngressBudget:
    """``period_index()`` returns the number of the current loop period (any int that changes
    once per period); ``topics`` is how many command topics share the budget's rules (each its
    own counts)."""

    def __init__(self, per_period: int, period_index: Callable[[], int], topics: int = 2) -> None:
        if per_period < 1:
            raise ConfigError(f"a command budget must be at least 1 per period, got {per_period}")
        if topics < 1:
            raise ConfigError(f"an ingress budget needs at least 1 topic, got {topics}")
        self.per_period = per_period
        self._period_index = period_index
        self._k = period_index()
        self._in_control = [0] * topics
        self._others = [0] * topics
        self.dropped = 0  #: over the budget, plus lost in the middleware (:meth:`lost`)
        self.lost_in_middleware = 0  #: of :attr:`dropped`, the ones :meth:`lost` reported
        self.peak = 0  #: the most commands admitted in one period on one topic (both kinds)

    def admit(self, in_control: bool, topic: int = 0) -> bool:
        k = self._period_index()
        if k != self._k:
            self._k = k
            for i in range(len(self._in_control)):
                self._in_control[i] = self._others[i] = 0
        counts = self._in_control if in_control else self._others
        if counts[topic] >= self.per_period:
            self.dropped += 1
            return False
        counts[topic] += 1
        self.peak = max(self.peak, self._in_control[topic] + self._others[topic])
        return True

    def grant(self, topic: int, in_control: int, others: int) -> tuple[int, int]:
        """:meth:`admit` for a batch of ``in_control`` + ``others`` commands of ``topic`` at once:
        how many of each kind are admitted (the rest are counted as dropped)."""
        k = self._period_index()
        if k != self._k:
            self._k = k
            for i in range(len(self._in_control)):
                self._in_control[i] = self._others[i] = 0
        g_in = min(in_control, self.per_period - self._in_control[topic])
        g_out = min(others, self.per_period - self._others[topic])
        self._in_control[topic] += g_in
        self._others[topic] += g_out
        self.dropped += in_control - g_in + others - g_out
        self.peak = max(self.peak, self._in_control[topic] + self._others[topic])
        return g_in, g_out

    def lost(self, n: int) -> None:
        """``n`` commands the middleware dropped before the intake could take them."""
        self.dropped += n
        self.lost_in_middleware += n


class PublisherSequences:
    """What the middleware never delivered from each publisher of one topic, from the publication
    sequence numbers of the messages taken (RTPS numbers a writer's samples 1, 2, ...):
    :attr:`unseen` before a publisher's first taken message (``first - 1``: sent before this
    reader matched it), :attr:`gaps` between two (a KEEP_LAST writer overwrote samples not yet
    acknowledged). Memory is bounded: beyond ``max_publishers`` the publisher seen first is
    forgotten (its next message then counts as a first one)."""

    def __init__(self, max_publishers: int = MAX_PUBLISHERS) -> None:
        if max_publishers < 1:
            raise ConfigError(f"max_publishers must be at least 1, got {max_publishers}")
        self._max = max_publishers
        self._last: dict[bytes, int] = {}
        self.unseen = 0
        self.gaps = 0

    def see(self, publisher: bytes, seq: int) -> int:
        """Message ``seq`` of ``publisher`` taken; returns how many of its messages were skipped
        since its previous one (0 for the first and for an unknown number, ``seq`` < 1)."""
        if seq < 1:  # rmw's "unsupported" (UINT64_MAX, -1 as int64) or no number
            return 0
        last = self._last
        before = last.get(publisher)
        last[publisher] = seq
        if before is None:
            if len(last) > self._max:
                del last[next(iter(last))]
            self.unseen += seq - 1
            return 0
        gap = seq - before - 1
        if gap > 0:
            self.gaps += gap
            return gap
        return 0
