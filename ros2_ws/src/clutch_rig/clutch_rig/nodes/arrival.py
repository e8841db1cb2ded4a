"""Which subscriptions have a message waiting, known without taking from them.

rcl calls a C function of the application when a message arrives on a subscription
(``rcl_subscription_set_on_new_message_callback``; rmw_fastrtps calls it from Fast DDS's
reception thread, with the subscription's number of new messages). :class:`ArrivalFlags`
registers one compiled callback (a numba ``cfunc``: no Python, no GIL) that sets the
subscription's flag, an int64 in an array this module keeps for the life of the process. A reader
then takes from a subscription only when its flag is set: it clears the flag first and then
takes everything waiting, so that a message that arrives during the take sets it again and is
taken next time, never lost.

Why: the sim's physics thread drains its two command subscriptions at the start of every 1 ms
loop period, right after its sleep; a take that finds nothing still crosses rclpy, rcl, rmw and
Fast DDS's reader lock on cold caches, ~14 us each there (docs/realtime.md). With no command
(a paused or free-running sim, the turbine-torque topic of the shift controller's rig) that
was ~3 % of a core.

Only rclpy's own librcl is bound (:func:`~.rcl_take.loaded`). When it cannot be (another RMW
that refuses the callback, no librcl symbol, numba unable to compile), :attr:`ArrivalFlags.ok`
is False with :attr:`ArrivalFlags.error` saying why, every flag stays set and a reader takes
every time, as without it.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from contextlib import suppress
from typing import Any

import numpy as np

__all__ = ["ArrivalFlags"]

#: every flag array handed to rcl, kept for the life of the process: a callback registered with
#: a subscription that is never unregistered (a process that ends without tearing its node down)
#: must never write into freed memory
_KEPT: list[np.ndarray] = []
_CALLBACK: Any = None  # the compiled callback (built once per process)


def _on_new_message(flag: Any, _n: int) -> None:
    """The callback's body: store 1 in the subscription's flag (``flag`` points at it)."""
    flag[0] = 1


def _callback() -> Any:
    """The compiled ``void (*)(const void *user_data, size_t n)`` that stores 1 at user_data:
    nopython mode, in numba's on-disk cache (:mod:`..physics.jit`; compiling it took ~0.4 s of
    every sim's start)."""
    global _CALLBACK
    if _CALLBACK is None:
        from ..physics.jit import numba

        sig = numba.types.void(numba.types.CPointer(numba.types.int64), numba.types.uintp)
        _CALLBACK = numba.cfunc(sig, cache=True)(_on_new_message)
    return _CALLBACK


class ArrivalFlags:
    """Flags of ``subscriptions`` (rclpy subscriptions of one context): :meth:`take_due`
    ``(i)`` says whether subscription ``i`` may have something to take (and clears its flag);
    :meth:`close` unregisters the callbacks (before the subscriptions are destroyed)."""

    def __init__(self, subscriptions: Sequence[Any]) -> None:
        self._subs = list(subscriptions)
        # every flag set at first: whatever arrived before the callback was registered is taken
        self.flags = np.ones(len(self._subs), dtype=np.int64)
        _KEPT.append(self.flags)
        self.ok = False
        self.error: str | None = None
        self._set: Any = None
        self._registered: list[int] = []
        try:
            from .rcl_take import loaded

            rcl = loaded("librcl.so")
            setter = rcl.rcl_subscription_set_on_new_message_callback
            setter.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
            setter.restype = ctypes.c_int
            address = _callback().address
        except Exception as exc:  # no librcl / symbol, numba cannot compile: take every time
            self.error = f"{type(exc).__name__}: {exc}"
            return
        self._set = setter
        base = self.flags.ctypes.data
        for i, sub in enumerate(self._subs):
            with sub.handle:
                rc = setter(sub.handle.pointer, address, base + 8 * i)
            if rc != 0:
                self.error = f"rcl_subscription_set_on_new_message_callback returned {rc}"
                self.close()
                self.flags[:] = 1
                return
            self._registered.append(i)
        self.ok = True

    def take_due(self, i: int) -> bool:
        """Whether subscription ``i`` has had a message since the last call that returned True
        (always True when the callbacks are not in effect); the flag is cleared before the
        caller takes, so a message arriving meanwhile sets it again."""
        flags = self.flags
        if flags[i]:
            if self.ok:
                flags[i] = 0
            return True
        return False

    def close(self) -> None:
        """Unregister the callbacks (idempotent); every flag is set from then on."""
        if self._set is not None:
            for i in self._registered:
                sub = self._subs[i]
                with suppress(Exception), sub.handle:  # a handle already destroyed
                    self._set(sub.handle.pointer, None, None)
        self._registered = []
        self.ok = False
        self.flags[:] = 1
