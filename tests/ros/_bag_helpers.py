"""Shared helpers for the recorder / replay process tests."""

from __future__ import annotations

import json
import pickle
import select
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

from .conftest import INSTALL, PEERS

RECORD = INSTALL / "clutch_rig" / "lib" / "clutch_rig" / "record"
REPLAY = INSTALL / "clutch_rig" / "lib" / "clutch_rig" / "replay"
PUBLISHER = PEERS / "rig_publisher.py"
LISTENER = PEERS / "raw_listener.py"

RIG_TOPICS = {
    "/clutch_rig/state": "clutch_msgs/msg/PowertrainState",
    "/clutch_rig/friction": "clutch_msgs/msg/FrictionElementStates",
    "/clutch_rig/events": "clutch_msgs/msg/StickSlipEvent:reliable",
    "/clutch_rig/diagnostics": "clutch_msgs/msg/RigDiagnostics:reliable",
}


def listener_args(topics: dict[str, str] = RIG_TOPICS) -> list[str]:
    return [f"{t}={spec}" for t, spec in topics.items()]


def finish(proc: subprocess.Popen[str], timeout: float = 30.0) -> tuple[str, str]:
    out, err = proc.communicate(timeout=timeout)
    return out, err


def stop(proc: subprocess.Popen[str], sig: int = signal.SIGINT, timeout: float = 30.0):
    proc.send_signal(sig)
    return finish(proc, timeout)


def publisher_result(out: str) -> dict[str, Any]:
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert lines, f"publisher printed no result: {out!r}"
    return json.loads(lines[-1])


def load_listener(path: Path) -> list[tuple[str, int, int, bytes]]:
    with open(path, "rb") as f:
        return pickle.load(f)


def wait_for_file(path: Path, timeout: float = 20.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if path.exists() and path.stat().st_size > 0:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} was not created within {timeout} s")


def wait_line(proc: subprocess.Popen[str], needle: str, timeout: float = 60.0) -> list[str]:
    """Read ``proc``'s stdout until a line containing ``needle``; returns the lines read."""
    assert proc.stdout is not None
    lines: list[str] = []
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        ready, _, _ = select.select([proc.stdout], [], [], 0.1)
        if ready:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if needle in line:
                return lines
        elif proc.poll() is not None:
            break
    raise AssertionError(f"{needle!r} not printed within {timeout} s; got {lines}")


class StderrLines:
    """Collects a process's stderr lines in a thread, so a test can wait for one while the
    process runs (and the pipe never fills up)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        import threading

        assert proc.stderr is not None
        self.proc = proc
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)

    def text(self) -> str:
        return "".join(self.lines)

    def wait(self, needle: str, timeout: float = 60.0) -> str:
        """The first line containing ``needle`` (fails after ``timeout`` s or if the process
        ends without printing it)."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for line in list(self.lines):
                if needle in line:
                    return line
            if self.proc.poll() is not None and not self._thread.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f"{needle!r} not printed within {timeout} s:\n{self.text()[-3000:]}")

    def stop(self, sig: int = signal.SIGINT, timeout: float = 30.0) -> str:
        """Signal the process, wait for it to exit and return its whole stderr."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        self.proc.wait(timeout=timeout)
        self._thread.join(timeout=10)
        return self.text()
