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
