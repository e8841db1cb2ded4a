"""Control ownership: one controller at a time per command channel.

The first publisher whose command arrives on a channel (the sim has two: apply pressure and
turbine torque) claims control of it. Commands from any other publisher are then rejected
(:attr:`~clutch_rig.rig.commands.Rejection.NOT_IN_CONTROL`) until the owner is gone -- its
publisher no longer exists, as ``is_present`` reports (the node asks the ROS graph) -- or control
is released (:meth:`ControlArbiter.release`, the sim's ``~/release_control`` service and
``~/reset``). Whether the owner is still there is asked only while someone else is being refused,
and at most once per ``recheck`` seconds, so a flood of foreign commands costs one graph query
per ``recheck``, not one per command.

Publishers are told apart by an opaque identity (the middleware's publisher GID); ``None`` -- a
middleware that gives none -- is one identity of its own.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Claim", "ControlArbiter"]

Source = bytes | None


@dataclass(frozen=True)
class Claim:
    """A change of control: ``previous`` (None: nobody) handed to ``owner`` (None: released)."""

    channel: str
    owner: Source
    previous: Source
    why: str  # "claimed", "taken over: the previous owner is gone", "released"


class ControlArbiter:
    """Thread-safe. ``is_present(channel, source)``: does that publisher still exist?
    ``on_change`` is called (outside the lock) on every claim, hand-over and release."""

    def __init__(self, is_present: Callable[[str, Source], bool],
                 on_change: Callable[[Claim], None] | None = None, recheck: float = 0.1,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._is_present = is_present
        self._on_change = on_change
        self._recheck = recheck
        self._clock = clock
        self._lock = threading.Lock()
        self._owners: dict[str, Source] = {}
        self._checked: dict[str, float] = {}

    def owner(self, channel: str) -> Source:
        with self._lock:
            return self._owners.get(channel)

    def held(self, channel: str) -> bool:
        with self._lock:
            return channel in self._owners

    def admit(self, channel: str, source: Source) -> bool:
        """True if ``source`` holds (or now claims) control of ``channel``."""
        with self._lock:
            if channel not in self._owners:
                self._owners[channel] = source
                claim = Claim(channel, source, None, "claimed")
                takeover = False
            elif self._owners[channel] == source:
                return True
            else:
                now = self._clock()
                if now - self._checked.get(channel, -float("inf")) < self._recheck:
                    return False
                self._checked[channel] = now
                claim = Claim(channel, source, self._owners[channel],
                              "taken over: the previous owner is gone")
                takeover = True
        if takeover:
            # asked outside the lock: a graph query must not hold up the owner's commands
            if self._is_present(channel, claim.previous):
                return False
            with self._lock:
                if self._owners.get(channel, claim.previous) != claim.previous:
                    return self._owners.get(channel) == source  # changed meanwhile
                self._owners[channel] = source
        if self._on_change is not None:
            self._on_change(claim)
        return True

    def release(self, channel: str | None = None) -> list[Claim]:
        """Release one channel (None: all). Returns the releases made."""
        with self._lock:
            names = list(self._owners) if channel is None else [channel]
            released = [Claim(c, None, self._owners.pop(c), "released")
                        for c in names if c in self._owners]
            for c in names:
                self._checked.pop(c, None)
        if self._on_change is not None:
            for claim in released:
                self._on_change(claim)
        return released
