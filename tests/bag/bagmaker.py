"""Write synthetic rig bags with the project's BagWriter, encoded by mcap-ros2-support.

No rclpy: the CDR bytes come from ``mcap_ros2._dynamic.serialize_dynamic`` built from the same
schema text the recorder stores, so the pure bag tests exercise writer, reader and analysis.
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

from mcap_ros2._dynamic import serialize_dynamic

from clutch_rig.bag.schema import message_definition
from clutch_rig.bag.writer import BagWriter

from . import synthetic

INF = 0x7FFFFFFFFFFFFFFF
SENSOR = {
    "history": 1, "depth": 5, "reliability": 2, "durability": 2, "deadline": INF,
    "lifespan": INF, "liveliness": 1, "liveliness_lease_duration": INF,
    "avoid_ros_namespace_conventions": False,
}
RELIABLE = {**SENSOR, "depth": 10, "reliability": 1}

TOPICS = {
    "/clutch_rig/state": ("clutch_msgs/msg/PowertrainState", SENSOR),
    "/clutch_rig/friction": ("clutch_msgs/msg/FrictionElementStates", SENSOR),
    "/clutch_rig/events": ("clutch_msgs/msg/StickSlipEvent", RELIABLE),
    "/clutch_rig/diagnostics": ("clutch_msgs/msg/RigDiagnostics", RELIABLE),
}


def encoder(type_name: str) -> Any:
    return serialize_dynamic(type_name, message_definition(type_name))[type_name]


def synthetic_stream(
    duration: float, start_ns: int = 1_800_000_000 * 10**9, jitter_ns: int = 0, seed: int = 1
) -> list[tuple[str, int, int, bytes]]:
    """``(topic, log_time, publish_time, cdr)`` for a synthetic run of ``duration`` seconds."""
    rng = random.Random(seed)
    enc = {topic: encoder(tn) for topic, (tn, _q) in TOPICS.items()}
    out: list[tuple[str, int, int, bytes]] = []
    ev_k = 0
    n = round(duration / synthetic.DT)
    for i in range(n):
        pub = start_ns + round(i * synthetic.DT * 1e9)
        t = i * synthetic.DT

        def put(topic: str, value: dict[str, Any], pub: int = pub) -> None:
            lag = 80_000 + (rng.randrange(jitter_ns) if jitter_ns else 0)
            out.append((topic, pub + lag, pub, enc[topic](value)))

        put("/clutch_rig/state", synthetic.powertrain_state(i))
        put("/clutch_rig/friction", synthetic.friction_states(i))
        if i % 100 == 0:
            put("/clutch_rig/diagnostics", synthetic.diagnostics(i // 100))
        while synthetic.event(ev_k)["sim_time"] <= t:
            put("/clutch_rig/events", synthetic.event(ev_k))
            ev_k += 1
    return out


def write_bag(path: Path, stream: list[tuple[str, int, int, bytes]], **kw: Any) -> dict[str, int]:
    writer = BagWriter(path, min_free_bytes=0, **kw)
    for topic, (type_name, qos) in TOPICS.items():
        writer.add_channel(topic, type_name, [qos], "")
    for topic, log_time, pub, data in stream:
        writer.write(writer.channel_for(topic) or 0, log_time, pub, data)
    return writer.close()


def synthetic_bag(path: Path, duration: float = 2.0, **kw: Any) -> dict[str, int]:
    return write_bag(path, synthetic_stream(duration), **kw)
