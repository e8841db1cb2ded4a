"""A process's output lines, collected by a thread, for tests that wait for a line while the
process runs (and so that its pipe never fills up)."""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from typing import Any


class StreamLines:
    """The lines of ``stream`` (a process's stdout or stderr, text mode); wait for one."""

    def __init__(self, stream: Any) -> None:
        self.lines: list[str] = []
        self._cv = threading.Condition()
        threading.Thread(target=self._pump, args=(stream,), daemon=True).start()

    def _pump(self, stream: Any) -> None:
        for line in stream:
            with self._cv:
                self.lines.append(line.rstrip("\n"))
                self._cv.notify_all()

    def wait_for(self, text: str, timeout: float, start: int = 0) -> int:
        """The index of the first line from ``start`` that contains ``text``; fails on timeout."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while True:
                for i in range(start, len(self.lines)):
                    if text in self.lines[i]:
                        return i
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no {text!r} in {timeout:g} s: {self.lines[-20:]}")
                self._cv.wait(left)


#: the participant lease of the recorder and the live node (nodes/record.py LEASE_S, which live
#: uses too; not imported here: this module must load without rclpy)
LEASE_S = 3.0


def stall_past_lease(proc: subprocess.Popen[str], seen: StreamLines, said: StreamLines,
                     timeout: float) -> int:
    """SIGSTOP ``proc`` until a graph peer (its lines ``seen``) drops its node ("node absent"),
    and for longer than :data:`LEASE_S` in any case, then SIGCONT it and wait until it says
    (its lines ``said``) that it re-announces its graph entities. Only lines from the SIGSTOP
    on count: an "absent" flicker of the peer's graph cache before the stall, or a
    re-announcement after a slow start, must not. Returns the index of the peer's "absent"."""
    seen_mark, said_mark = len(seen.lines), len(said.lines)
    proc.send_signal(signal.SIGSTOP)
    stopped = time.monotonic()
    try:
        gone = seen.wait_for("node absent", timeout, seen_mark)  # the lease lapsed
        # and stopped past the lease in any case (a flicker just after the SIGSTOP)
        time.sleep(max(0.0, stopped + LEASE_S + 1.0 - time.monotonic()))
    finally:
        proc.send_signal(signal.SIGCONT)
    said.wait_for("re-announcing its graph entities", timeout, said_mark)
    return gone
