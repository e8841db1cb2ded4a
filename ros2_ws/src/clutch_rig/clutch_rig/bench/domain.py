"""A ROS domain of its own for a run of the rig (demo, benchmarks, tests): rclpy-free."""

from __future__ import annotations

import random
import socket

__all__ = ["domain_in_use", "free_domain_id"]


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


def free_domain_id() -> int:
    """A random ROS_DOMAIN_ID (1-232, Fast DDS's range) no process on this host uses yet: two
    rigs on one domain would mix their topics. RuntimeError when none is found in 200 tries."""
    for _ in range(200):
        domain = random.randint(1, 232)
        if not domain_in_use(domain):
            return domain
    raise RuntimeError("no free ROS domain id found")
