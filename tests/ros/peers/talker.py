"""Peer process: publishes clutch_msgs/StickSlipEvent on a topic until terminated."""

import sys

import rclpy
from clutch_msgs.msg import StickSlipEvent
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


class Talker(Node):
    def __init__(self, topic: str) -> None:
        super().__init__("test_talker")
        self._pub = self.create_publisher(StickSlipEvent, topic, 10)
        self._count = 0
        self.create_timer(0.05, self._tick)

    def _tick(self) -> None:
        msg = StickSlipEvent()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.element = "C1"
        msg.kind = StickSlipEvent.LOCK
        msg.sim_time = 1.22 + 1e-3 * self._count
        msg.shearing_torque = 123.5
        msg.holding_torque = 456.25
        self._pub.publish(msg)
        self._count += 1


def main() -> None:
    topic = sys.argv[1]
    try:
        with rclpy.init():
            rclpy.spin(Talker(topic))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == "__main__":
    main()
