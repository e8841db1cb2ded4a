"""free_domain_id's choice of a ROS domain (clutch_rig/bench/domain.py): a domain whose leftover
shared-memory ports are shallower than the rig's is taken only when no other is free."""

from __future__ import annotations

from pathlib import Path

import pytest

from clutch_rig.bench import domain as dm


def _port(d: Path, domain: int, k: int, depth: int) -> None:
    # the file size of a port of ``depth`` descriptors (sizes of real Fast DDS port files on this
    # machine: 512 -> 52400 bytes, 65536 -> 1352880: a 42160-byte header, 20 bytes a descriptor)
    (d / f"fastdds_port{7400 + 250 * domain + k}").write_bytes(b"\0" * (42160 + 20 * depth))


def test_port_depth_of_real_port_file_sizes() -> None:
    assert [dm.port_depth(s) for s in (52400, 369840, 1352880)] == [512, 16384, 65536]


def test_shallow_ports_are_the_last_resort(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(dm, "SHM_DIR", str(tmp_path))
    monkeypatch.setattr(dm, "domain_in_use", lambda d: False)
    for domain in range(1, 233):  # every domain has ports left: all 512-deep but domain 7's
        _port(tmp_path, domain, 11, 65536 if domain == 7 else 512)
    assert dm.shallow_ports(3) and not dm.shallow_ports(7)
    assert {dm.free_domain_id() for _ in range(20)} == {7}
    (tmp_path / f"fastdds_port{7400 + 250 * 9 + 11}").unlink()  # a clean domain comes first
    assert {dm.free_domain_id() for _ in range(20)} == {9}
