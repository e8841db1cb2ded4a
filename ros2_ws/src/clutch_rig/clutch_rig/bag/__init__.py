"""MCAP bag I/O for the rig: schema text, rosbag2 metadata, writing, robust reading, analysis.

Pure library: nothing here imports rclpy (only ``clutch_rig.nodes`` does), so bags can be written
in tests and analysed on machines without a ROS graph.
"""

from ..errors import (
    BagError,
    NotAnMcapFileError,
    RecorderStartError,
    RecorderWriteError,
    SchemaError,
)
from .reader import BagReadResult, iter_decoded, iter_raw, read_summary
from .schema import message_definition, normalize_type_name
from .writer import BagWriter

__all__ = [
    "BagError",
    "BagReadResult",
    "BagWriter",
    "NotAnMcapFileError",
    "RecorderStartError",
    "RecorderWriteError",
    "SchemaError",
    "iter_decoded",
    "iter_raw",
    "message_definition",
    "normalize_type_name",
    "read_summary",
]
