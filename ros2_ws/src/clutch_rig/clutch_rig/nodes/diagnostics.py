"""The standard ``/diagnostics`` of a rig node: one ``DiagnosticStatus`` per report, at 1 Hz.

Every rig node (sim, shift_controller, record, replay, live) publishes a
``diagnostic_msgs/DiagnosticArray`` on the global ``/diagnostics`` (what rqt_robot_monitor and
Foxglove's Diagnostics panel read) once a second. The level, message and key/values come from
:mod:`clutch_rig.rig.health` (pure functions, unit tested); this module only fills the message.
The status is named ``<node's full name without the leading slash>: <task>``, e.g.
``clutch_rig/sim: physics loop``; ``hardware_id`` is the node's full name.

QoS: reliable, volatile, 10 deep -- the ROS 2 ``diagnostic_updater``'s choice, so any monitor
(which subscribes reliable or best effort) matches.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile

from ..rig.health import Report

__all__ = ["DIAGNOSTICS_PERIOD", "DIAGNOSTICS_QOS", "DIAGNOSTICS_TOPIC", "Diagnostics"]

DIAGNOSTICS_TOPIC = "/diagnostics"
DIAGNOSTICS_QOS = QoSProfile(depth=10)
#: [s] between two reports (1 Hz)
DIAGNOSTICS_PERIOD = 1.0


class Diagnostics:
    """``Diagnostics(node, task)``; :meth:`publish` sends one report (thread-safe)."""

    def __init__(self, node: Node, task: str) -> None:
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        fqn = node.get_fully_qualified_name()
        self.name = f"{fqn.lstrip('/')}: {task}"
        self._hardware_id = fqn

    def publish(self, report: Report, stamp: TimeMsg) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = stamp
        msg.status = [DiagnosticStatus(
            level=bytes([int(report.level)]), name=self.name, message=report.message,
            hardware_id=self._hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in report.values])]
        self._pub.publish(msg)

    def wait_for_all_acked(self, timeout: float) -> None:
        self._pub.wait_for_all_acked(Duration(seconds=timeout))

    @property
    def subscribers(self) -> int:
        return self._pub.get_subscription_count()
