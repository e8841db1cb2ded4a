"""The shipped Foxglove layout references only real rig topics and real message fields, labels
enumerations with the message constants, picks friction elements by name and array entries by the
index the at13 model really has; it is installed under ``share/clutch_rig/layouts/``."""

from __future__ import annotations

import json
import re
from functools import cache
from pathlib import Path
from typing import Any

import pytest

from clutch_rig.bag.schema import find_msg_file, normalize_type_name

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "ros2_ws" / "src" / "clutch_rig" / "layouts" / "clutch_rig.json"
INSTALLED = REPO / "ros2_ws" / "install" / "clutch_rig" / "share" / "clutch_rig" / "layouts"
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


def _constants(type_name: str) -> dict[str, int]:
    pkg, name = normalize_type_name(type_name)
    out = {}
    for line in find_msg_file(pkg, name).read_text().splitlines():
        m = re.match(r"\s*u?int\d+\s+([A-Z_0-9]+)\s*=\s*(\d+)", line.split("#", 1)[0])
        if m:
            out[m.group(1)] = int(m.group(2))
    return out


@cache
def _at13_names() -> dict[str, tuple[str, ...]]:
    """The parallel arrays' names the sim publishes for the at13 model (nodes/sim.py fills
    coordinate_names and shaft_names from the Simulator's state)."""
    from clutch_rig.engine import Simulator, SolverOptions
    from clutch_rig.rig.model import build_rig_model

    model = build_rig_model("at13", "positive", True, 1e-4)
    state = Simulator(model.network, SolverOptions(dt=1e-4, record=False)).state
    return {"angular_velocity": tuple(state.coordinate_names),
            "angle": tuple(state.coordinate_names),
            "angular_acceleration": tuple(state.coordinate_names),
            "shaft_torque": tuple(state.shaft_names)}


def _check_label(value: str, label: str) -> None:
    """Enumerations: every ``N=NAME`` in the label is a constant of the field's message (``NAME``
    or ``<FIELD>_NAME``) with value N, and there is at least one. Indexed parallel arrays: the
    label is the name at that index in the at13 model."""
    topic, _, rest = value.partition(".")
    field = re.sub(r"(\[[^\]]*\]|\{[^}]*\})", "", rest.rsplit(".", 1)[-1])
    owner = TOPIC_TYPES[topic]
    for part in rest.split(".")[:-1]:
        owner = _fields(owner)[re.sub(r"(\[[^\]]*\]|\{[^}]*\})", "", part)]
    consts = _constants(owner)
    if field in ("phase", "state", "kind"):
        pairs = re.findall(r"(\d+)=([A-Z_0-9]+)", label)
        assert pairs, f"{value!r}: label {label!r} names no constants"
        for number, name in pairs:
            key = name if name in consts else f"{field.upper()}_{name}"
            assert consts.get(key) == int(number), f"{value!r}: {number}={name} is not a constant"
    index = re.search(r"\.([a-z_]+)\[(\d+)\]$", value)
    if index:
        names = _at13_names()[index.group(1)]
        assert names[int(index.group(2))] == label, f"{value!r} is {names[int(index.group(2))]}"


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
            _check_label(p["value"], p["label"])
            # friction elements are messages: picked by name, never by position
            assert ".elements[" not in p["value"] or ".elements[:]{name==" in p["value"], p
            n_paths += 1
        if "topicPath" in cfg:
            assert cfg["topicPath"] in TOPIC_TYPES, pid
    assert n_paths >= 15


def test_layout_is_installed() -> None:
    """setup.py installs it as data (share/clutch_rig/layouts/), not as Python package data."""
    installed = INSTALLED / "clutch_rig.json"
    assert installed.is_file(), "not installed: run scripts/setup"
    assert installed.read_text() == LAYOUT.read_text(), "stale install: run scripts/setup"
    package = REPO / "ros2_ws" / "src" / "clutch_rig" / "clutch_rig" / "layouts"
    assert not package.exists(), "the layout is no Python package data"


def test_checker_can_fail() -> None:
    with pytest.raises(AssertionError):
        _check_path("/clutch_rig/friction.elements[:]{name==\"C1\"}.slip_sped")
    with pytest.raises(AssertionError):
        _check_path("/clutch_rig/nope.phase")
    # the old 1-based phase labels, a mislabelled index, an element state with no constants
    with pytest.raises(AssertionError):
        _check_label("/clutch_rig/state.phase", "phase (1=SECOND_GEAR 2=TORQUE)")
    with pytest.raises(AssertionError):
        _check_label("/clutch_rig/state.phase", "phase (1=2nd 2=torque 3=inertia 4=3rd)")
    with pytest.raises(AssertionError):
        _check_label("/clutch_rig/state.angular_velocity[6]", "differential")
    with pytest.raises(AssertionError):
        _check_label("/clutch_rig/friction.elements[:]{name==\"C1\"}.state", "C1 state")
