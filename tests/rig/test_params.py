"""The nodes' parameter checks without a running node: parameter files found in the arguments,
node-name matching as rcl does it, value coercion, nearest names (issue 9 item 5)."""

from __future__ import annotations

from pathlib import Path

import pytest

from clutch_rig.errors import ConfigError
from clutch_rig.nodes.params import (
    Param,
    _coerce,
    _matches,
    check_files_address_node,
    check_parameter_files,
    nearest,
    one_of,
    parameter_files,
    positive,
    rcl_error_line,
)

SIM = "/clutch_rig/sim"


def test_parameter_files_only_inside_ros_args() -> None:
    argv = ["sim", "--params-file", "not-ros.yaml", "--ros-args", "-p", "a:=1", "--params-file",
            "a.yaml", "--", "--params-file", "app.yaml", "--ros-args", "--params-file", "b.yaml"]
    assert parameter_files(argv) == [Path("a.yaml"), Path("b.yaml")]
    with pytest.raises(ConfigError, match="needs a file name"):
        parameter_files(["sim", "--ros-args", "--params-file"])


@pytest.mark.parametrize(("pattern", "ok"), [
    (SIM, True), ("clutch_rig/sim", True), ("/**", True), ("/**/sim", True),
    ("/clutch_rig/*", True), ("/*", False), ("/clutch_rig/sim2", False), ("/sim", False),
    ("/**/shift_controller", False),
])
def test_node_name_matching(pattern: str, ok: bool) -> None:
    assert _matches(pattern, SIM) is ok


def test_files_must_exist_parse_and_address_the_node(tmp_path: Path) -> None:
    good = tmp_path / "good.yaml"
    good.write_text("clutch_rig:\n  sim:\n    ros__parameters:\n      duration: 1.0\n")
    other = tmp_path / "other.yaml"
    other.write_text("/clutch_rig/shift_controller:\n  ros__parameters:\n    friction: positive\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [\n")
    flat = tmp_path / "flat.yaml"
    flat.write_text("duration: 1.0\n")
    check_parameter_files(["sim", "--ros-args", "--params-file", str(good)])
    check_files_address_node(["sim", "--ros-args", "--params-file", str(good)], SIM)
    with pytest.raises(ConfigError, match="does not address node /clutch_rig/sim"):
        check_files_address_node(["sim", "--ros-args", "--params-file", str(other)], SIM)
    with pytest.raises(ConfigError, match="not valid YAML"):
        check_parameter_files(["sim", "--ros-args", "--params-file", str(bad)])
    with pytest.raises(ConfigError, match="ros__parameters"):
        check_parameter_files(["sim", "--ros-args", "--params-file", str(flat)])
    with pytest.raises(ConfigError, match="No such file"):
        check_parameter_files(["sim", "--ros-args", "--params-file", str(tmp_path / "nope")])


def test_values_coerced_or_refused_in_one_line() -> None:
    rate = Param("publish_rate", 1000.0, check=positive)
    assert _coerce(rate, 500) == 500.0 and type(_coerce(rate, 500)) is float
    for bad, text in [(True, "got a bool"), ("500", "quoted number"), ([1.0], "got a list"),
                      (0.0, "must be a positive number"), (-1, "must be a positive number")]:
        with pytest.raises(ConfigError, match=text) as info:
            _coerce(rate, bad)
        assert "\n" not in str(info.value)
    assert _coerce(Param("n", 0), 3) == 3
    with pytest.raises(ConfigError, match="expected an integer, got a float"):
        _coerce(Param("n", 0), 3.0)
    mode = Param("timeout_behaviour", "profile", check=one_of("profile", "release", "hold"))
    with pytest.raises(ConfigError, match="must be one of profile, release, hold"):
        _coerce(mode, "freeze")
    huge = "x" * 1_000_000
    with pytest.raises(ConfigError) as info:
        _coerce(mode, huge)
    assert len(str(info.value)) < 200


def test_nearest_name_and_rcl_error_line() -> None:
    names = ["physics_dt", "publish_rate", "duration"]
    assert nearest("phyiscs_dt", names) == "; did you mean physics_dt?"
    assert nearest("zzz", names) == ""
    err = RuntimeError("failed to initialize rcl: Couldn't parse params file: 'x'. Error: bad, "
                       "at /project/src/parser.c:271, at /project/src/rcl/arguments.c:415\nmore")
    assert rcl_error_line(err) == "failed to initialize rcl: Couldn't parse params file: 'x'. " \
                                  "Error: bad"
