"""The shipped Foxglove layout references only real rig topics and real message fields."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

import clutch_rig
from clutch_rig.bag.schema import find_msg_file, normalize_type_name

LAYOUT = Path(clutch_rig.__file__).parent / "layouts" / "clutch_rig.json"
TOPIC_TYPES = {
    "/clutch_rig/state": "clutch_msgs/PowertrainState",
    "/clutch_rig/friction": "clutch_msgs/FrictionElementStates",
    "/clutch_rig/events": "clutch_msgs/StickSlipEvent",
    "/clutch_rig/diagnostics": "clutch_msgs/RigDiagnostics",
}


def _fields(type_name: str) -> dict[str, str]:
    pkg, name = normalize_type_name(type_name)
    out = {}
    for line in find_msg_file(pkg, name).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        parts = line.split()
        if len(parts) >= 2 and "=" not in line:
            base = re.sub(r"\[.*\]$", "", parts[0])
            out[parts[1]] = base if "/" in base else f"{pkg}/{base}"
    return out


def _check_path(value: str) -> None:
    topic, _, rest = value.partition(".")
    assert topic in TOPIC_TYPES, f"unknown topic in {value!r}"
    type_name = TOPIC_TYPES[topic]
    for part in rest.split("."):
        field = re.sub(r"(\[[^\]]*\]|\{[^}]*\})", "", part)
        for filt in re.findall(r"\{([a-z_]+)==", part):
            assert filt in _fields(_fields(type_name)[field]), (value, filt)
        fields = _fields(type_name)
        assert field in fields, f"{value!r}: no field {field!r} in {type_name}"
        type_name = fields[field]


def _leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def test_layout_is_consistent() -> None:
    doc = json.loads(LAYOUT.read_text())
    panels = doc["configById"]
    assert sorted(_leaves(doc["layout"])) == sorted(panels)
    n_paths = 0
    for pid, cfg in panels.items():
        for p in cfg.get("paths", []):
            _check_path(p["value"])
            n_paths += 1
        if "topicPath" in cfg:
            assert cfg["topicPath"] in TOPIC_TYPES, pid
    assert n_paths >= 15


def test_checker_can_fail() -> None:
    with pytest.raises(AssertionError):
        _check_path("/clutch_rig/friction.elements[:]{name==\"C1\"}.slip_sped")
    with pytest.raises(AssertionError):
        _check_path("/clutch_rig/nope.phase")
