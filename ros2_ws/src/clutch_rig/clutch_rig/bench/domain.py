"""A ROS domain of its own for a run of the rig (demo, benchmarks, tests): rclpy-free."""

from __future__ import annotations

import fcntl
import os
import random
import re
import socket
import time
from contextlib import suppress

__all__ = ["clear_dead_ports", "clear_dead_segments", "clear_leftover_ports", "domain_in_use",
           "free_domain_id", "leftover_ports", "port_depth", "port_depths", "port_ids",
           "shallow_ports"]


def domain_in_use(domain: int) -> bool:
    """Whether a DDS participant on this host already uses ``domain``: Fast DDS's first
    participant of a domain binds the metatraffic unicast port 7410 + 250 * domain (RTPS port
    mapping, participant 0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", 7410 + 250 * domain))
        except OSError:
            return True
    return False


#: where Fast DDS keeps its shared-memory ports (``fastdds_port<N>``)
SHM_DIR = "/dev/shm"


def port_ids(domain: int) -> range:
    """The shared-memory port ids of ``domain``'s participants: 7400 + 250 * domain + 0..60 (RTPS
    port mapping, see :func:`leftover_ports`)."""
    base = 7400 + 250 * domain
    return range(base, base + 61)


def _port_files(domain: int) -> list[str]:
    return [f for n in port_ids(domain) if os.path.exists(f := f"{SHM_DIR}/fastdds_port{n}")]


def leftover_ports(domain: int) -> bool:
    """Whether shared-memory ports of ``domain`` are left in /dev/shm by participants that are
    gone (a killed process, or one whose port a writer still held). A port's depth is fixed by
    whoever created it and a new participant with the same port id opens it as it is
    (nodes/transport.py), so a run on such a domain may get another process's 512-deep port.
    Port ids of a domain: 7400 + 250 * domain + 0..60 (RTPS port mapping: multicast d0/d2,
    unicast d1/d3 with 2 per participant id, ~25 participants)."""
    return bool(_port_files(domain))


#: a port file's size for a depth: a 42160-byte header and 20 bytes per descriptor (Fast DDS
#: 2.x/3.x SharedMemGlobal port layout, measured on this machine's files: 512 -> 52400,
#: 16384 -> 369840, 65536 -> 1352880 bytes)
def port_depth(size: int) -> int:
    return max(0, (size - 42160) // 20)


def port_depths(domain: int) -> dict[int, int]:
    """Port id -> depth (descriptors, :func:`port_depth` of the file's size) of the
    shared-memory ports of ``domain`` in /dev/shm now."""
    out = {}
    for n in port_ids(domain):
        with suppress(OSError):
            out[n] = port_depth(os.path.getsize(f"{SHM_DIR}/fastdds_port{n}"))
    return out


def shallow_ports(domain: int, depth: int = 65536) -> bool:
    """Whether a leftover port of ``domain`` holds fewer than ``depth`` descriptors (the rig's
    processes create 65536-deep ones, nodes/transport.py): such a port, opened as it is by the
    next participant with its id, loses messages in a stall of ~0.1 s at the rig's rates."""
    return any(d < depth for d in port_depths(domain).values())


def _listener_alive(port_file: str) -> bool:
    """Whether a process listens on this port: a port's listener holds an exclusive ``flock`` on
    ``<port>_el`` while it lives (Fast DDS ``RobustExclusiveLock``; seen in /proc/locks as
    FLOCK WRITE on exactly those files). A lock we can take, or no such file: no listener."""
    return _held(port_file + "_el")


def _held(lock_file: str) -> bool:
    """Whether a live process holds an exclusive ``flock`` on ``lock_file`` (False: we could take
    it, or there is no such file)."""
    try:
        fd = os.open(lock_file, os.O_RDONLY)
    except FileNotFoundError:
        return False
    except OSError:
        return True  # cannot tell: assume it lives
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def clear_leftover_ports(domain: int) -> bool:
    """Remove the leftover shared-memory ports of ``domain`` (what Fast DDS's ``fastdds shm
    clean`` does for zombie ports): the port file, its ``_el`` lock file and its named mutex
    (``sem.fastdds_port<N>_mutex``). Only for a domain no participant uses
    (:func:`domain_in_use`), and only ports no listener holds: True when the domain is clean
    afterwards. The next participants of the domain then create their ports with their own
    depth instead of opening a dead process's (nodes/transport.py)."""
    if domain_in_use(domain):
        return False
    ports = _port_files(domain)
    if any(_listener_alive(f) for f in ports):
        return False
    for f in ports:
        name = os.path.basename(f)
        for leftover in (f, f + "_el", f"{SHM_DIR}/sem.{name}_mutex"):
            with suppress(FileNotFoundError, PermissionError):
                os.unlink(leftover)
    return not leftover_ports(domain)


#: a Fast DDS data segment (not a port): ``fastdds_`` and 16 hex digits, with its lock file
_DATA_SEGMENT = re.compile(r"fastdds_[0-9a-f]{16}")
#: a segment whose lock file is younger than this is left alone (a participant that has just
#: created it may not have taken its lock yet)
SEGMENT_MIN_AGE_S = 10.0
_cleared_once = False


def _young(path: str, min_age: float, now: float) -> bool:
    try:
        return now - os.stat(path).st_mtime < min_age
    except OSError:
        return False


def clear_dead_segments(min_age: float = SEGMENT_MIN_AGE_S) -> tuple[int, int]:
    """Remove the shared-memory data segments of processes that are gone; returns (segments
    removed, bytes freed). A participant's segment (``fastdds_<16 hex>``, allocated in full:
    11 MiB for the 8 MiB of the rig's recorder, 35 MiB for the sim's 32) is removed by Fast DDS
    when the participant closes, but a SIGKILLed or crashed process leaves it behind, in
    memory (/dev/shm is a tmpfs): a day of test runs left 3674 Fast DDS files, 9.8 GB, on this
    project's machine, and a container's 64 MiB /dev/shm holds less than one rig. Its owner holds an
    exclusive ``flock`` on ``<segment>_el`` while it lives (Fast DDS ``RobustExclusiveLock``), so
    a segment whose lock file exists, is older than ``min_age`` s and can be locked has no
    owner; it and its lock file are removed (what ``fastdds shm clean`` does for zombie
    segments). A process that still maps it keeps its mapping. Ports are left to
    :func:`clear_leftover_ports`."""
    removed = freed = 0
    try:
        names = os.listdir(SHM_DIR)
    except OSError:
        return 0, 0
    now = time.time()
    for name in names:
        if not _DATA_SEGMENT.fullmatch(name):
            continue
        segment = os.path.join(SHM_DIR, name)
        lock = segment + "_el"
        if not os.path.exists(lock) or _young(lock, min_age, now):
            continue  # no lock file (cannot tell whose it is), or just created
        try:
            size = os.stat(segment).st_size
        except OSError:  # gone meanwhile
            continue
        if _held(lock):
            continue
        with suppress(FileNotFoundError, PermissionError):
            os.unlink(segment)
            removed += 1
            freed += size
        with suppress(FileNotFoundError, PermissionError):
            os.unlink(lock)
    return removed, freed


def clear_dead_ports(min_age: float = SEGMENT_MIN_AGE_S) -> int:
    """:func:`clear_leftover_ports` for every domain with leftover ports, except where a port
    file or its lock file is younger than ``min_age`` s (a participant starting there may not
    have locked its port yet); returns how many domains were cleared. A 65536-deep port is a
    1.3 MB file: 112 ports, 97 MB, were in /dev/shm here an hour after it was cleared (a running
    CI's among them)."""
    now = time.time()
    cleared = 0
    for domain in range(1, 233):  # the rig's domains (free_domain_id); 0, the default, left alone
        ports = _port_files(domain)
        if not ports or any(_young(p, min_age, now) or _young(p + "_el", min_age, now)
                            for p in ports):
            continue
        cleared += clear_leftover_ports(domain)
    return cleared


def free_domain_id() -> int:
    """A random ROS_DOMAIN_ID (1-232, Fast DDS's range) no process on this host uses yet: two
    rigs on one domain would mix their topics. Preferably one without leftover shared-memory
    ports (:func:`leftover_ports`); else one whose leftover ports could be cleared
    (:func:`clear_leftover_ports`: on a host where a day of killed processes had left ports in
    every domain, a 512-deep one lost 0.4 s of states in a 0.5 s recorder stall); else one whose
    leftover ports are all as deep as the rig's own (:func:`shallow_ports`), else any;
    RuntimeError when none is free. The first call of a process also removes the data
    segments and the ports dead processes left (:func:`clear_dead_segments`,
    :func:`clear_dead_ports`)."""
    global _cleared_once
    if not _cleared_once:
        _cleared_once = True
        clear_dead_segments()
        clear_dead_ports()
    tiers = (lambda d: not leftover_ports(d), clear_leftover_ports,
             lambda d: not shallow_ports(d), lambda d: True)
    for ok in tiers:
        candidates = list(range(1, 233))
        random.shuffle(candidates)
        for domain in candidates:
            if ok(domain) and not domain_in_use(domain):
                return domain
    raise RuntimeError("no free ROS domain id found")
