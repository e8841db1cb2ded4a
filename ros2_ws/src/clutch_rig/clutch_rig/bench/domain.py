"""A ROS domain of its own for a run of the rig (demo, benchmarks, tests): rclpy-free."""

from __future__ import annotations

import fcntl
import os
import random
import socket
from contextlib import suppress

__all__ = ["clear_leftover_ports", "domain_in_use", "free_domain_id", "leftover_ports",
           "port_depth", "shallow_ports"]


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


def _port_files(domain: int) -> list[str]:
    base = 7400 + 250 * domain
    return [f for k in range(61) if os.path.exists(f := f"{SHM_DIR}/fastdds_port{base + k}")]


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


def shallow_ports(domain: int, depth: int = 65536) -> bool:
    """Whether a leftover port of ``domain`` holds fewer than ``depth`` descriptors (the rig's
    processes create 65536-deep ones, nodes/transport.py): such a port, opened as it is by the
    next participant with its id, loses messages in a stall of ~0.1 s at the rig's rates."""
    for f in _port_files(domain):
        try:
            if port_depth(os.path.getsize(f)) < depth:
                return True
        except OSError:
            continue
    return False


def _listener_alive(port_file: str) -> bool:
    """Whether a process listens on this port: a port's listener holds an exclusive ``flock`` on
    ``<port>_el`` while it lives (Fast DDS ``RobustExclusiveLock``; seen in /proc/locks as
    FLOCK WRITE on exactly those files). A lock we can take, or no such file: no listener."""
    try:
        fd = os.open(port_file + "_el", os.O_RDONLY)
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


def free_domain_id() -> int:
    """A random ROS_DOMAIN_ID (1-232, Fast DDS's range) no process on this host uses yet: two
    rigs on one domain would mix their topics. Preferably one without leftover shared-memory
    ports (:func:`leftover_ports`); else one whose leftover ports could be cleared
    (:func:`clear_leftover_ports`: on a host where a day of killed processes had left ports in
    every domain, a 512-deep one lost 0.4 s of states in a 0.5 s recorder stall); else one whose
    leftover ports are all as deep as the rig's own (:func:`shallow_ports`), else any;
    RuntimeError when none is free."""
    tiers = (lambda d: not leftover_ports(d), clear_leftover_ports,
             lambda d: not shallow_ports(d), lambda d: True)
    for ok in tiers:
        candidates = list(range(1, 233))
        random.shuffle(candidates)
        for domain in candidates:
            if ok(domain) and not domain_in_use(domain):
                return domain
    raise RuntimeError("no free ROS domain id found")
