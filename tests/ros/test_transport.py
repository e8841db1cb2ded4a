"""The shared-memory transport of the installed rig processes (nodes/transport.py): those that
publish every loop period (sim, shift controller) get the large segment, the recorder the
smaller one. Read from what Fast DDS really created: the /dev/shm segment files each process
maps (Fast DDS allocates a segment in full, plus its own bookkeeping, when the participant
starts). Each process runs alone on its own domain, so it maps no other process's segment."""

from __future__ import annotations

import os
import re
import subprocess
import time
from pathlib import Path

import pytest

from clutch_rig.nodes.transport import PUBLISHER_SEGMENT_BYTES, SHM_SEGMENT_BYTES

from .conftest import INSTALL

pytestmark = pytest.mark.ros

LIB = INSTALL / "clutch_rig" / "lib" / "clutch_rig"
_SEGMENT = re.compile(r"(/dev/shm/fastdds_[0-9a-f]{16})$")


def segment_sizes(pid: int) -> list[int]:
    """Sizes of the Fast DDS data segments (not ports) the process maps."""
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return []
    paths = {m.group(1) for ln in maps.splitlines() if (m := _SEGMENT.search(ln.strip()))}
    sizes = []
    for p in paths:
        try:
            sizes.append(os.stat(p).st_size)
        except OSError:
            pass
    return sizes


def largest_segment(proc: subprocess.Popen[str], at_least: int, timeout: float = 90) -> int:
    deadline = time.monotonic() + timeout
    largest = 0
    while time.monotonic() < deadline and proc.poll() is None:
        largest = max(segment_sizes(proc.pid), default=0)
        if largest >= at_least:
            return largest
        time.sleep(0.2)
    return largest


@pytest.mark.parametrize(("exe", "args", "size"), [
    ("sim", ["--ros-args", "-p", "auto_start:=false"], PUBLISHER_SEGMENT_BYTES),
    ("shift_controller", [], PUBLISHER_SEGMENT_BYTES),
    ("record", ["-o", "{tmp}/x.mcap"], SHM_SEGMENT_BYTES),
])
def test_each_process_gets_its_segment(spawn, tmp_path: Path, exe: str, args: list[str],
                                       size: int) -> None:
    proc = spawn(LIB / exe, *(a.format(tmp=tmp_path) for a in args))
    largest = largest_segment(proc, size)
    proc.terminate()
    _out, err = proc.communicate(timeout=60)
    # the file is the segment plus Fast DDS's bookkeeping (35 MiB for 32, 11 MiB for 8)
    assert size <= largest < 2 * size, (exe, largest, err[-2000:])
