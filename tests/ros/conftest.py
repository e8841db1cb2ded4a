"""Fixtures for ROS 2 integration tests: real processes on an isolated, localhost-only domain."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from clutch_rig.bench.domain import free_domain_id

PEERS = Path(__file__).parent / "peers"
REPO = Path(__file__).resolve().parents[2]
INSTALL = REPO / "ros2_ws" / "install"


def _require_ros() -> None:
    try:
        import clutch_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
    except ImportError as exc:  # pragma: no cover - environment guard
        pytest.fail(
            f"ROS 2 environment not active ({exc}); run the suite with scripts/test",
            pytrace=False,
        )


@pytest.fixture
def ros_domain_env() -> dict[str, str]:
    """Environment for child processes: a fresh ROS_DOMAIN_ID, discovery limited to localhost."""
    _require_ros()
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(free_domain_id())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def spawn(ros_domain_env: dict[str, str]) -> Iterator:
    """Start processes on the test's domain; every one is terminated at teardown."""
    procs: list[subprocess.Popen[str]] = []

    def _spawn(*args: str | Path, **kw: object) -> subprocess.Popen[str]:
        proc = subprocess.Popen(
            [str(a) for a in args],
            env=kw.pop("env", ros_domain_env),  # type: ignore[arg-type]
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            **kw,  # type: ignore[arg-type]
        )
        procs.append(proc)
        return proc

    yield _spawn
    for proc in procs:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture
def python() -> str:
    return sys.executable
