"""ROS 2 nodes: thin rclpy adapters over the physics core (the only modules that import rclpy).

Importing this package caps OpenBLAS at one thread (unless the caller set it): threaded BLAS
makes the many tiny matrix products of a physics step far slower and steals the core the
middleware needs. It runs before any node module loads numpy.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__all__: list[str] = []
