"""The per-process caches a sweep's shifts share (powertrain/): the converter's turbine-torque
table and the libyaml parse of at13.yaml give what a fresh computation gives."""

from __future__ import annotations

import dataclasses

import yaml

from clutch_rig.powertrain.config import at13_path, load_at13_dict
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.powertrain.torque_converter import StaticTorqueConverter, _converter_table


def _converter() -> StaticTorqueConverter:
    return build_shift(ShiftOptions()).model.converter


def test_converter_table_cached_equals_a_fresh_solve() -> None:
    tc = _converter()
    speeds = [0.0, 50.0, 150.0, 300.0]
    first = tc.table(speeds)
    hits = _converter_table.cache_info().hits
    again = tc.table(speeds)
    assert _converter_table.cache_info().hits == hits + 1
    fresh = tuple(tc.operating_point(w).turbine_torque for w in speeds)
    assert first == again and first[1] == fresh  # the same root solves, bit for bit


def test_another_converter_gets_its_own_table() -> None:
    """A cache key is the whole frozen converter: one with 10 % more engine torque is a miss and
    gives more turbine torque at each of these speeds (the static balance the converter solves,
    T_engine(w_p) = (w_p / K(SR))^2 with T_turbine = TR(SR) (w_p / K(SR))^2: more engine torque
    at a given turbine speed settles at a higher pump speed and torque)."""
    tc = _converter()
    stronger = dataclasses.replace(tc, engine_torque=tuple(1.1 * t for t in tc.engine_torque))
    speeds = [0.0, 50.0, 150.0]
    base, more = tc.table(speeds)[1], stronger.table(speeds)[1]
    assert all(m > b for m, b in zip(more, base, strict=True))


def test_libyaml_parse_equals_the_pure_python_one() -> None:
    assert load_at13_dict() == yaml.safe_load(at13_path().read_text())


def test_parse_kept_per_file_version_and_never_shared_with_callers(tmp_path) -> None:
    """The parse is kept per (device, inode, size, mtime): a caller's changes to what it got do
    not reach the next caller, and a rewritten file is parsed again."""
    import os

    from clutch_rig.powertrain.config import load_at13

    p = tmp_path / "at13.yaml"
    p.write_text(at13_path().read_text())
    first = load_at13_dict(p)
    first["parameters"]["C1_t_ramp"] = -1.0  # the caller's own copy
    assert load_at13_dict(p) == yaml.safe_load(at13_path().read_text())
    base = dict(load_at13(p).network.parameters)["C1_t_ramp"]
    assert base == 1.28  # configs/at13.yaml (the paper's final ramp, 1.28 s)
    doc = yaml.safe_load(p.read_text())
    doc["parameters"]["C1_t_ramp"] = base + 0.25
    p.write_text(yaml.safe_dump(doc))
    st = p.stat()
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))  # a later version
    assert dict(load_at13(p).network.parameters)["C1_t_ramp"] == base + 0.25
