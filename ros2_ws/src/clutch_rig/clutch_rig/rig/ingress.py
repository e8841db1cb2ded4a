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

__all__ = ["IngressBudget"]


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

    def lost(self, n: int) -> None:
        """``n`` commands the middleware dropped before the intake could take them."""
        self.dropped += n
        self.lost_in_middleware += n
