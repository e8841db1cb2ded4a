"""A command intake thread: subscriptions drained by a thread blocked on its own wait set.

The sim's command subscriptions belong to a node that no executor spins. This thread waits on a
wait set holding just those subscriptions (and a guard condition to stop it), and when any is
ready takes *every* waiting message of every subscription and hands each to the subscription's
callback. Compared with an executor, one wake-up serves a whole burst (a 10 kHz command flood
costs one take, ~2 us, per message, instead of an executor round per message), and compared with
polling the subscriptions from the physics thread before each physics step (20 takes per 1 ms
loop period, ~35 us, even when nothing is sent) it costs nothing while no command arrives.

The callbacks run in this thread: they must be thread-safe (the sim's validate a command and
queue it in :class:`~clutch_rig.rig.runtime.RigRuntime`, which applies it before the next
physics step).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from contextlib import ExitStack
from typing import Any

from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

__all__ = ["CommandIntake"]

_WAIT_NS = 100_000_000  # 0.1 s: how often the thread re-checks that it should keep running


class CommandIntake:
    """Start with :meth:`start`, stop with :meth:`stop` (joins the thread)."""

    def __init__(self, context: Context, subscriptions: Sequence[Subscription[Any]],
                 name: str = "command-intake") -> None:
        handle = context.handle
        if handle is None:
            raise RuntimeError("the context is not initialised")
        self._context = context
        self._handle = handle
        self._subs = list(subscriptions)
        self._stop = threading.Event()
        with handle:
            self._guard = _rclpy.GuardCondition(handle)
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.taken = 0

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._context.ok():
            with self._guard:
                self._guard.trigger_guard_condition()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def drain(self) -> int:
        """Take every waiting message now and deliver it; returns how many were taken."""
        n = 0
        for sub in self._subs:
            while True:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is None:
                    break
                sub.callback(taken[0])  # type: ignore[call-arg]
                n += 1
        self.taken += n
        return n

    def _run(self) -> None:
        try:
            with ExitStack() as stack:
                stack.enter_context(self._handle)
                for sub in self._subs:
                    stack.enter_context(sub.handle)
                stack.enter_context(self._guard)
                ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self._handle)
                while not self._stop.is_set() and self._context.ok():
                    ws.clear_entities()
                    for sub in self._subs:
                        ws.add_subscription(sub.handle)
                    ws.add_guard_condition(self._guard)
                    ws.wait(_WAIT_NS)
                    if self._stop.is_set():
                        return
                    if ws.get_ready_entities("subscription"):
                        self.drain()
        except Exception:  # the context went down under us (shutdown): nothing left to take
            if self._context.ok() and not self._stop.is_set():
                raise
