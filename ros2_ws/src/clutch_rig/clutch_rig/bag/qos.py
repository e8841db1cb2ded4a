"""QoS profiles <-> the YAML rosbag2 stores (``offered_qos_profiles``, metadata version >= 9).

A profile is handled here as a plain dict with the rmw enum integers and durations in
nanoseconds, so this module needs no rclpy; ``clutch_rig.nodes`` converts from/to
``rclpy.qos.QoSProfile``.
"""

from __future__ import annotations

from typing import Any

import yaml

INFINITE_NS = 0x7FFFFFFFFFFFFFFF  # RMW_DURATION_INFINITE

HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all"}
RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 4: "best_available"}
DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 4: "best_available"}
LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 5: "best_available"}
_UNKNOWN = {"history": 3, "reliability": 3, "durability": 3, "liveliness": 4}
_TABLES = {
    "history": HISTORY,
    "reliability": RELIABILITY,
    "durability": DURABILITY,
    "liveliness": LIVELINESS,
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


def _duration(ns: int) -> dict[str, int]:
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def profile_to_node(p: dict[str, Any]) -> dict[str, Any]:
    """One profile dict (rmw integers, durations in ns) -> rosbag2's YAML mapping."""
    out: dict[str, Any] = {}
    out["history"] = HISTORY.get(int(p["history"]), "unknown")
    out["depth"] = int(p["depth"])
    out["reliability"] = RELIABILITY.get(int(p["reliability"]), "unknown")
    out["durability"] = DURABILITY.get(int(p["durability"]), "unknown")
    out["deadline"] = _duration(p["deadline"])
    out["lifespan"] = _duration(p["lifespan"])
    out["liveliness"] = LIVELINESS.get(int(p["liveliness"]), "unknown")
    out["liveliness_lease_duration"] = _duration(p["liveliness_lease_duration"])
    out["avoid_ros_namespace_conventions"] = bool(p["avoid_ros_namespace_conventions"])
    return out


def profiles_to_nodes(profiles: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [profile_to_node(p) for p in profiles]


def profiles_to_yaml(profiles: list[dict[str, Any]]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (a YAML sequence of profiles)."""
    if not profiles:
        return ""
    return yaml.safe_dump(profiles_to_nodes(profiles), sort_keys=False, default_flow_style=False)


def _enum(table: dict[int, str], key: str, value: Any) -> int:
    if isinstance(value, int):
        return value
    for k, v in table.items():
        if v == str(value):
            return k
    return _UNKNOWN[key]


def profiles_from_yaml(text: str) -> list[dict[str, Any]]:
    """Parse ``offered_qos_profiles`` (string or integer enums, any rosbag2 version >= 4)."""
    if not text or not text.strip():
        return []
    nodes = yaml.safe_load(text) or []
    out = []
    for node in nodes:
        p: dict[str, Any] = {k: _enum(t, k, node.get(k, 0)) for k, t in _TABLES.items()}
        p["depth"] = int(node.get("depth", 0))
        for key in _DURATIONS:
            d = node.get(key) or {}
            ns = int(d.get("sec", 0)) * 1_000_000_000 + int(d.get("nsec", 0))
            p[key] = min(ns, INFINITE_NS)
        p["avoid_ros_namespace_conventions"] = bool(
            node.get("avoid_ros_namespace_conventions", False)
        )
        out.append(p)
    return out
