"""The live-view tests use the ROS integration fixtures (real processes on a private domain), with
a domain that no process on this machine is using when the test starts: several test runs share
the machine, and a second rig on the same domain would be another test's data in this one."""

from __future__ import annotations

import os
import random
from pathlib import Path

import pytest

from tests.ros.conftest import _require_ros, python, spawn

__all__ = ["python", "ros_domain_env", "spawn"]

# Fast DDS's well-known ports (RTPS spec 9.6.1.1): PB 7400 + DG 250 x domain, 250 ports each
_PB, _DG = 7400, 250


def _bound_udp_ports() -> set[int]:
    ports: set[int] = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        path = Path(table)
        if path.exists():
            for line in path.read_text().splitlines()[1:]:
                ports.add(int(line.split()[1].rsplit(":", 1)[1], 16))
    return ports


def free_domain() -> int:
    """A random ROS domain in 1..100 with no RTPS port bound on this machine."""
    busy = {(p - _PB) // _DG for p in _bound_udp_ports() if p >= _PB}
    free = [d for d in range(1, 101) if d not in busy]
    return random.choice(free or list(range(1, 101)))


@pytest.fixture
def ros_domain_env() -> dict[str, str]:
    """As tests/ros/conftest.py's, on a free domain."""
    _require_ros()
    return dict(os.environ, ROS_DOMAIN_ID=str(free_domain()),
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
                PYTHONUNBUFFERED="1")
