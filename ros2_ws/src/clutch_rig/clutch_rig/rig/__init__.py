"""Pure (rclpy-free) building blocks of the real-time rig: command validation, the absolute-deadline
loop and its statistics, and the shift-controller law. The ROS nodes in ``clutch_rig.nodes`` wire
these to topics."""

__all__: list[str] = []
