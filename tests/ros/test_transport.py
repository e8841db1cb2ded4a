"""The shared-memory transport of the installed rig processes (nodes/transport.py): those that
publish every loop period (sim, shift controller) get the large segment, the recorder the
smaller one; every port a rig process creates has the rig's depth and health-check timeout.
Read from what Fast DDS really created: the /dev/shm segment files each process maps (Fast DDS
allocates a segment in full, plus its own bookkeeping, when the participant starts), and the
port files' own records. Each process runs alone on its own domain, so it maps no other
process's segment and creates every port it maps."""

from __future__ import annotations

import os
import re
import struct
import subprocess
import time
from pathlib import Path

import pytest

from clutch_rig.bench.domain import port_ids
from clutch_rig.nodes.transport import (
    PUBLISHER_SEGMENT_BYTES,
    SHM_HEALTHY_CHECK_MS,
    SHM_PORT_QUEUE,
    SHM_SEGMENT_BYTES,
)

from .conftest import INSTALL

pytestmark = pytest.mark.ros

LIB = INSTALL / "clutch_rig" / "lib" / "clutch_rig"
_SEGMENT = re.compile(r"(/dev/shm/fastdds_[0-9a-f]{16})$")
_PORT = re.compile(r"(/dev/shm/fastdds_port(\d+))$")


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


def port_settings(pid: int) -> dict[int, tuple[int, int]]:
    """(healthy_check_timeout_ms, max_buffer_descriptors) of each port file the process maps,
    by port id, from the port's record in the file: Fast DDS's ``SharedMemGlobal::PortNode``
    (SharedMemGlobal.hpp, port ABI version 3) holds five consecutive uint32 fields port_id,
    num_listeners, healthy_check_timeout_ms, port_wait_timeout_ms, max_buffer_descriptors. The
    record is the place where the port's id is followed, 16 bytes on, by a depth the port can
    have (its ring holds that many cells: the file is larger than 16 bytes a cell)."""
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return {}
    found: dict[int, tuple[int, int]] = {}
    for path, port in {(m.group(1), int(m.group(2))) for ln in maps.splitlines()
                       if (m := _PORT.search(ln.strip()))}:
        try:
            data = Path(path).read_bytes()
        except OSError:
            continue
        for hit in re.finditer(re.escape(struct.pack("<I", port)), data):
            if hit.start() + 20 > len(data):
                continue
            _id, _n, healthy, _wait, depth = struct.unpack_from("<5I", data, hit.start())
            if 0 < depth and 16 * depth < len(data):
                found[port] = (healthy, depth)
                break
    return found


@pytest.mark.parametrize(("exe", "args"), [
    ("sim", ["--ros-args", "-p", "auto_start:=false"]),
    ("shift_controller", []),
    ("record", ["-o", "{tmp}/x.mcap"]),
])
def test_each_process_creates_its_ports_with_the_rig_settings(
        spawn, ros_domain_env: dict[str, str], tmp_path: Path, exe: str, args: list[str]
) -> None:
    """The ports a rig process creates on its domain (its unicast port, among the domain's
    ``port_ids``) wait SHM_HEALTHY_CHECK_MS, not Fast DDS's 1000 ms, before a
    still listener's port is marked bad (what decides whether a SIGKILLed subscriber's port is
    reopened on every publish, see nodes/transport.py), and are SHM_PORT_QUEUE deep. Port 7000,
    which every Fast DDS process maps whatever its domain, is left out: it may be older than
    the process (a clean-clone CI run found one 512 deep, from an earlier process)."""
    own = port_ids(int(ros_domain_env["ROS_DOMAIN_ID"]))
    proc = spawn(LIB / exe, *(a.format(tmp=tmp_path) for a in args))
    deadline = time.monotonic() + 90
    seen: dict[int, tuple[int, int]] = {}
    ports: dict[int, tuple[int, int]] = {}
    while time.monotonic() < deadline and proc.poll() is None and not ports:
        seen = port_settings(proc.pid)
        ports = {p: v for p, v in seen.items() if p in own}
        time.sleep(0.2)
    proc.terminate()
    _out, err = proc.communicate(timeout=60)
    assert ports, (exe, seen, err[-2000:])
    assert set(ports.values()) == {(SHM_HEALTHY_CHECK_MS, SHM_PORT_QUEUE)}, (exe, ports)
