"""Schema text (ros2msg with dependencies) and rosbag2 QoS YAML: pure, no ROS graph."""

from __future__ import annotations

import re

import pytest
import yaml
from mcap_ros2._dynamic import generate_dynamic

from clutch_rig.bag import qos
from clutch_rig.bag.schema import (
    SEPARATOR,
    SchemaError,
    field_dependencies,
    installed_type_hash,
    message_definition,
    schema_name,
)

TYPES = [
    "clutch_msgs/msg/PowertrainState",
    "clutch_msgs/msg/FrictionElementStates",
    "clutch_msgs/msg/StickSlipEvent",
    "clutch_msgs/msg/RigDiagnostics",
    "clutch_msgs/msg/ApplyPressureCommand",
    "clutch_msgs/msg/TurbineTorqueCommand",
    "rosgraph_msgs/msg/Clock",
]


@pytest.mark.parametrize("type_name", TYPES)
def test_definition_complete_and_parses(type_name: str) -> None:
    text = message_definition(type_name)
    assert len(SEPARATOR) == 80 and set(SEPARATOR) == {"="}
    blocks = text.split(SEPARATOR + "\n")
    # Every block after the first starts with "MSG: pkg/Type" (no /msg/ infix, like the fields).
    names = [b.splitlines()[0] for b in blocks[1:]]
    assert all(re.fullmatch(r"MSG: [a-z_]+/[A-Z][A-Za-z0-9]*", n) for n in names), names
    assert len(names) == len(set(names)), "a dependency appears twice"
    # Every non-primitive field type of every block is defined in the text.
    defined = {schema_name(type_name).replace("/msg/", "/")} | {n[5:] for n in names}
    pkgs = [type_name.split("/")[0]] + [n[5:].split("/")[0] for n in names]
    for pkg, block in zip(pkgs, blocks, strict=True):
        body = "\n".join(ln for ln in block.splitlines() if not ln.startswith("MSG: "))
        for dep in field_dependencies(pkg, body):
            assert f"{dep[0]}/{dep[1]}" in defined, (dep, type_name)
    # The independent parser accepts it and builds decoders for the type and its dependencies.
    decoders = generate_dynamic(type_name, text)
    assert type_name in decoders
    # Separator lines are exactly 80 '=' (no other run of '=' lines).
    assert all(len(ln) == 80 for ln in text.splitlines() if set(ln) == {"="})


def test_known_dependencies() -> None:
    text = message_definition("clutch_msgs/msg/FrictionElementStates")
    assert "MSG: std_msgs/Header" in text
    assert "MSG: builtin_interfaces/Time" in text
    assert "MSG: clutch_msgs/FrictionElementState" in text
    assert text.startswith("# States of all friction elements")


def test_unknown_type_is_an_error() -> None:
    with pytest.raises(SchemaError):
        message_definition("clutch_msgs/msg/NoSuchType")


def test_installed_hash() -> None:
    h = installed_type_hash("clutch_msgs/msg/PowertrainState")
    assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", h)


def test_qos_yaml_round_trip() -> None:
    inf = qos.INFINITE_NS
    p = {"history": 1, "depth": 7, "reliability": 1, "durability": 1, "deadline": 2_500_000_000,
         "lifespan": inf, "liveliness": 1, "liveliness_lease_duration": inf,
         "avoid_ros_namespace_conventions": False}
    text = qos.profiles_to_yaml([p])
    node = yaml.safe_load(text)[0]
    assert node["history"] == "keep_last" and node["reliability"] == "reliable"
    assert node["durability"] == "transient_local" and node["liveliness"] == "automatic"
    assert node["deadline"] == {"sec": 2, "nsec": 500_000_000}
    assert node["lifespan"] == {"sec": 9223372036, "nsec": 854775807}
    assert qos.profiles_from_yaml(text) == [p]
    # Older rosbag2 (integer enums) parses too.
    old = text.replace("keep_last", "1").replace("reliable", "1")
    assert qos.profiles_from_yaml(old)[0]["reliability"] == 1
