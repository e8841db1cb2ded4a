"""Bounded command ingress: a per-loop-period budget, the rest dropped and counted.

The command intake admits at most ``per_period`` commands per loop period from the publishers in
control of their topics, and as many again from all other publishers together (which the control
check then rejects or, with no holder yet, admits). Everything beyond that is dropped before it
is decoded and counted in :attr:`IngressBudget.dropped`. So a flood costs the intake one raw take
per message beyond the budget, and a foreign flood can never crowd out the controller in charge.

Every command taken is therefore accepted, rejected or dropped, and counted once:
``accepted + rejected + dropped == taken``.

Only the intake thread calls :meth:`admit`; the counters are read from other threads (int reads).
"""

from __future__ import annotations

from collections.abc import Callable

from ..errors import ConfigError

__all__ = ["IngressBudget"]


class IngressBudget:
    """``period_index()`` returns the number of the current loop period (any int that changes
    once per period)."""

    def __init__(self, per_period: int, period_index: Callable[[], int]) -> None:
        if per_period < 1:
            raise ConfigError(f"a command budget must be at least 1 per period, got {per_period}")
        self.per_period = per_period
        self._period_index = period_index
        self._k = period_index()
        self._in_control = 0
        self._others = 0
        self.dropped = 0
        self.peak = 0  #: the most commands admitted in one period (both kinds together)

    def admit(self, in_control: bool) -> bool:
        k = self._period_index()
        if k != self._k:
            self._k, self._in_control, self._others = k, 0, 0
        if in_control:
            if self._in_control >= self.per_period:
                self.dropped += 1
                return False
            self._in_control += 1
        else:
            if self._others >= self.per_period:
                self.dropped += 1
                return False
            self._others += 1
        self.peak = max(self.peak, self._in_control + self._others)
        return True
