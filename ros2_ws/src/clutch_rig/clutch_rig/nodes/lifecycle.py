"""The part of a node process's life every rig node shares: serving a node with a
single-threaded executor in slices, and the exit that follows (teardown deadline, shutdown,
clean-up of the middleware's files)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from ..rig.teardown import exit_deadline

__all__ = ["run_to_exit", "spin_until_done"]


def spin_until_done(node: Any, slice_s: float, done: Callable[[], bool] = lambda: False) -> None:
    """Spin ``node`` (its services, timers, parameters) in slices of ``slice_s`` until its context
    ends or ``done()``, polling its QoS events between slices (``node.poll_events()``); then
    ``node.stop()``."""
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while node.context.ok() and not done():
            try:
                executor.spin_once(timeout_sec=slice_s)
            except _rclpy.RCLError:  # a signal shut the context down under the executor
                if node.context.ok():
                    raise
            node.poll_events()
    finally:
        node.stop()


def run_to_exit(serve: Callable[[], int], prog: str, cleanup: Callable[[], None]) -> int:
    """``serve()`` (after ``rclpy.init``), then the exit: the teardown deadline armed with its
    code (nothing is left to send, so a Fast DDS teardown spin cannot hang the exit), rclpy shut
    down, ``cleanup()``. A signal's shutdown ends it with 0."""
    code = 0
    try:
        code = serve()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        exit_deadline(code, prog)
        rclpy.try_shutdown()
        cleanup()
    return code
