"""QoS profiles shared by the rig's nodes (sensor-data QoS comes from rclpy itself)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["COMMANDS", "LATCHED", "RELIABLE"]

#: reliable, volatile, 1000 deep: command publishers
RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=1000)
#: the sim's command intake: every command must be seen (and counted), so keep all until drained
COMMANDS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_ALL)
#: events and diagnostics, also kept for late joiners (a recorder or a viewer started later)
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=1000)
