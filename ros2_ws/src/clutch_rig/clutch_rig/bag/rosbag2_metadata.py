"""The rosbag2 ``metadata.yaml`` document stored in the MCAP ``rosbag2`` metadata record."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import yaml

from . import qos as qos_yaml

METADATA_VERSION = 9
ROS_DISTRO = "kilted"


@dataclass
class TopicInfo:
    name: str
    type: str  # pkg/msg/Type
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    message_count: int = 0


def bag_metadata(
    *,
    relative_path: str,
    topics: list[TopicInfo],
    start_ns: int,
    end_ns: int,
    ros_distro: str = ROS_DISTRO,
    custom_data: dict[str, str] | None = None,
) -> dict[str, Any]:
    duration = max(0, end_ns - start_ns)
    count = sum(t.message_count for t in topics)
    return {
        "rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start_ns},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": qos_yaml.profiles_to_nodes(
                            t.offered_qos_profiles
                        ),
                        "type_description_hash": t.type_description_hash,
                    },
                    "message_count": t.message_count,
                }
                for t in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [relative_path],
            "files": [
                {
                    "path": relative_path,
                    "starting_time": {"nanoseconds_since_epoch": start_ns},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": dict(custom_data or {}),
            "ros_distro": ros_distro,
        }
    }


def serialize(meta: dict[str, Any]) -> str:
    return yaml.safe_dump(meta, sort_keys=False, default_flow_style=False)
