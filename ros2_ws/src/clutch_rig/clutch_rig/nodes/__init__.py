"""ROS 2 nodes: thin rclpy adapters over the physics core (the only modules that import rclpy)."""

__all__: list[str] = []
