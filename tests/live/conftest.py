"""The live-view tests use the ROS integration fixtures (real processes on a private domain)."""

from tests.ros.conftest import python, ros_domain_env, spawn

__all__ = ["python", "ros_domain_env", "spawn"]
