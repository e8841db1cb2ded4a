"""The teardown deadline (clutch_rig.rig.teardown): a process stuck in native code holding the GIL
(as in the Fast DDS participant-teardown spin, eProsima/Fast-DDS#6513) still exits, with the code
it was given and one line on stderr; a process that ends in time is not touched."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import clutch_rig
from clutch_rig.rig.teardown import exit_deadline

# libc's sleep() called through ctypes.PyDLL keeps the GIL held for the whole call: no Python
# thread, signal handler or atexit hook can run while it sleeps
STUCK = """
import ctypes, sys
from clutch_rig.rig.teardown import exit_deadline
exit_deadline(int(sys.argv[1]), "stuck", float(sys.argv[2]))
if sys.argv[3] == "stuck":
    ctypes.PyDLL(None).sleep(600)
print("ended normally", flush=True)
"""


def run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(Path(clutch_rig.__file__).parents[1])}
    return subprocess.run([sys.executable, "-c", STUCK, *args], capture_output=True, text=True,
                          timeout=300, env=env)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX timers on glibc")
def test_a_process_stuck_with_the_gil_held_exits_with_its_code() -> None:
    res = run("3", "0.5", "stuck")
    assert res.returncode == 3, res
    assert "ended normally" not in res.stdout
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert "stuck: the middleware's teardown did not end within 0.5 s" in lines[0]
    assert "exiting with code 3" in lines[0]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX timers on glibc")
def test_a_process_that_ends_in_time_is_untouched() -> None:
    res = run("3", "120", "fine")
    assert res.returncode == 0, res
    assert res.stdout.strip() == "ended normally"
    assert res.stderr == ""


@pytest.mark.parametrize(("code", "seconds"), [(-1, 1.0), (256, 1.0), (0, 0.0),
                                               (0, float("nan"))])
def test_out_of_range_arguments_are_refused(code: int, seconds: float) -> None:
    with pytest.raises(ValueError, match="out of range"):
        exit_deadline(code, "x", seconds)
