"""clutch_rig: clutch engagement judder and stick-slip on a virtual transmission test rig.

The physics core (everything outside ``clutch_rig.nodes``) is pure numpy/scipy and imports no
rclpy; the ROS 2 nodes in ``clutch_rig.nodes`` are thin adapters over it.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
