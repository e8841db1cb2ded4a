"""The nodes' parameter checks without a running node: parameter files found in the arguments,
node-name matching as rcl does it, value coercion, nearest names (issue 9 item 5); descriptors,
ranges and the namespace from the arguments (issue 13)."""

from __future__ import annotations

from pathlib import Path

import pytest

from clutch_rig.errors import ConfigError
from clutch_rig.nodes.params import (
    DEFAULT_NAMESPACE,
    Param,
    _coerce,
    _matches,
    check_files_address_node,
    check_parameter_files,
    descriptor,
    namespace_from_args,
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


def test_descriptor_carries_description_range_and_read_only() -> None:
    d = descriptor(Param("physics_dt", 1e-4, "physics step [s]", positive, (1e-7, 1e-2)))
    assert d.description == "physics step [s]" and d.read_only
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (
        1e-7, 1e-2)
    assert not d.integer_range
    d = descriptor(Param("command_budget", 50, "commands per period", None, (1, 100), live=True))
    assert not d.read_only
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, 100)
    assert not descriptor(Param("model", "at13", "which model")).floating_point_range
    with pytest.raises(TypeError, match="only a number has a range"):
        Param("model", "at13", "", None, (0, 1))


def test_values_outside_the_range_refused_in_one_line() -> None:
    spec = Param("command_timeout", 0.5, "", None, (0.0, 3600.0), live=True)
    assert _coerce(spec, 3600) == 3600.0  # bounds included
    with pytest.raises(ConfigError, match=r"command_timeout must be within \[0, 3600\], got "
                                          r"3600\.5"):
        _coerce(spec, 3600.5)


def test_every_sim_and_controller_parameter_is_described() -> None:
    from clutch_rig.nodes.shift_controller import CONTROLLER_PARAMS
    from clutch_rig.nodes.sim import SIM_PARAMS

    for spec in (*SIM_PARAMS, *CONTROLLER_PARAMS):
        assert spec.description, spec.name
        if type(spec.default) in (int, float):
            assert spec.range is not None, spec.name
            _coerce(spec, spec.default)  # the default is within its own range and check
    live = {s.name for s in SIM_PARAMS if s.live}
    assert {"command_timeout", "timeout_behaviour", "max_pressure", "min_turbine_torque",
            "max_turbine_torque", "diagnostics_rate"} <= live
    assert not {"model", "physics_dt", "publish_rate", "real_time_factor"} & live


@pytest.mark.parametrize(("argv", "ns"), [
    (["sim"], DEFAULT_NAMESPACE),
    (["sim", "--ros-args", "-r", "__ns:=/other"], "/other"),
    (["sim", "--ros-args", "--remap", "sim:__ns:=/a/b/"], "/a/b"),
    (["sim", "--ros-args", "-r", "shift_controller:__ns:=/x"], DEFAULT_NAMESPACE),
    (["sim", "-r", "__ns:=/not_ros_args"], DEFAULT_NAMESPACE),
    (["sim", "--ros-args", "-r", "__ns:=/"], "/"),
])
def test_namespace_from_the_arguments(argv: list[str], ns: str) -> None:
    assert namespace_from_args(argv, "sim") == ns
