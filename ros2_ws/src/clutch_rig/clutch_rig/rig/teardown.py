"""A deadline for the middleware's teardown that needs neither the GIL nor Python.

Why it exists: the Fast DDS 3.2.3 of the Kilted wheels can spin for ever while a process destroys
its participant. ``rmw_fastrtps`` calls ``DomainParticipant::set_listener(nullptr)``, whose
default timeout is ``seconds::max()``; when a discovery callback is in flight at that moment (a
peer process leaving at the same instant: the rig's processes stopping together) it waits for the
callback with a deadline computed in overflowing arithmetic, ``pthread_cond_timedwait`` returns
at once, and the loop spins re-taking the mutex the callback needs to finish, which it never gets
(reported upstream as eProsima/Fast-DDS#6513; seen here as a sim and a probe each stuck at 100 %
of a core inside ``rcl_node_fini``). The spinning thread holds the GIL, so no Python thread,
signal handler or ``atexit`` hook can run.

What it does: :func:`exit_deadline` arms a POSIX timer (``timer_create``) whose ``SIGEV_THREAD``
notification is a libc function called on a fresh native thread: first ``warnx`` with a one-line
message, 50 ms later ``_exit`` with the process's exit code as its argument (the notification's
``sigval`` is passed as the function's one integer argument). Call it when nothing is left but the
teardown — every file closed, every last message acknowledged — so that the forced exit loses
nothing; a teardown that ends in time exits as usual and the timer dies with the process.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
from typing import Any

__all__ = ["TEARDOWN_DEADLINE_S", "exit_deadline"]

#: a participant's teardown takes ~0.1-0.5 s here, seconds on a loaded machine
TEARDOWN_DEADLINE_S = 10.0

_CLOCK_MONOTONIC = 1
_SIGEV_THREAD = 2


class _Sigevent(ctypes.Structure):
    """``struct sigevent`` (Linux, 64 bytes): value, signo, notify, then the thread notification
    (function, attributes) in a union padded to the full size."""

    _fields_ = [("sigev_value", ctypes.c_void_p), ("sigev_signo", ctypes.c_int),
                ("sigev_notify", ctypes.c_int), ("sigev_notify_function", ctypes.c_void_p),
                ("sigev_notify_attributes", ctypes.c_void_p), ("_pad", ctypes.c_int * 8)]


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


# kept alive for the life of the process: the timers' thread reads the message and calls these
_keep: list[object] = []


def _arm(libc: ctypes.CDLL, function: Any, value: int, seconds: float) -> None:
    event = _Sigevent(sigev_value=value, sigev_notify=_SIGEV_THREAD,
                      sigev_notify_function=ctypes.cast(function, ctypes.c_void_p).value)
    timer = ctypes.c_void_p()
    if libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
        raise OSError(ctypes.get_errno(), "timer_create failed")
    whole = int(seconds)
    spec = _Itimerspec(it_value=_Timespec(whole, int((seconds - whole) * 1e9)))
    if libc.timer_settime(timer, 0, ctypes.byref(spec), None) != 0:
        raise OSError(ctypes.get_errno(), "timer_settime failed")
    _keep.extend((event, timer, function))


def exit_deadline(code: int, what: str, seconds: float = TEARDOWN_DEADLINE_S) -> None:
    """Exit the process with ``code`` if it is still running ``seconds`` from now, after one line
    on stderr naming ``what`` (e.g. ``"clutch_rig sim"``). Linux and glibc only; elsewhere (or if
    the timers cannot be made) it does nothing and says so on stderr."""
    if not 0 <= code <= 255 or not seconds > 0:
        raise ValueError(f"exit_deadline: code {code} or deadline {seconds} s out of range")
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        text = (f"{what}: the middleware's teardown did not end within {seconds:g} s (Fast DDS "
                f"participant teardown spin, eProsima/Fast-DDS#6513); exiting with code {code}, "
                f"nothing lost").replace("%", "%%")
        message = ctypes.create_string_buffer(text.encode())
        _keep.append(message)
        _arm(libc, libc.warnx, ctypes.addressof(message), seconds)
        _arm(libc, libc._exit, code, seconds + 0.05)
    except (OSError, AttributeError) as exc:
        print(f"{what}: no teardown deadline ({exc})", file=sys.stderr, flush=True)
