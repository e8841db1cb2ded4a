"""A ROS domain of its own for a run of the rig (demo, benchmarks, tests): rclpy-free."""

from __future__ import annotations

import os
import random
import socket

__all__ = ["domain_in_use", "free_domain_id", "leftover_ports"]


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


def leftover_ports(domain: int) -> bool:
    """Whether shared-memory ports of ``domain`` are left in /dev/shm by participants that are
    gone (a killed process, or one whose port a writer still held). A port's depth is fixed by
    whoever created it and a new participant with the same port id opens it as it is
    (nodes/transport.py), so a run on such a domain may get another process's 512-deep port.
    Port ids of a domain: 7400 + 250 * domain + 0..60 (RTPS port mapping: multicast d0/d2,
    unicast d1/d3 with 2 per participant id, ~25 participants)."""
    base = 7400 + 250 * domain
    return any(os.path.exists(f"{SHM_DIR}/fastdds_port{base + k}") for k in range(61))


def free_domain_id() -> int:
    """A random ROS_DOMAIN_ID (1-232, Fast DDS's range) no process on this host uses yet: two
    rigs on one domain would mix their topics. Preferably one without leftover shared-memory
    ports either (:func:`leftover_ports`); RuntimeError when none is found."""
    for clean in (True, False):
        for _ in range(200):
            domain = random.randint(1, 232)
            if not domain_in_use(domain) and not (clean and leftover_ports(domain)):
                return domain
    raise RuntimeError("no free ROS domain id found")
