"""A process's output lines, collected by a thread, for tests that wait for a line while the
process runs (and so that its pipe never fills up)."""

from __future__ import annotations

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
