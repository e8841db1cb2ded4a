"""free_domain_id's choice of a ROS domain (clutch_rig/bench/domain.py): a domain whose leftover
shared-memory ports are shallower than the rig's is taken only when no other is free."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

import pytest

from clutch_rig.bench import domain as dm


def _port(d: Path, domain: int, k: int, depth: int) -> None:
    # the file size of a port of ``depth`` descriptors (sizes of real Fast DDS port files on this
    # machine: 512 -> 52400 bytes, 65536 -> 1352880: a 42160-byte header, 20 bytes a descriptor)
    (d / f"fastdds_port{7400 + 250 * domain + k}").write_bytes(b"\0" * (42160 + 20 * depth))


def test_port_depth_of_real_port_file_sizes() -> None:
    assert [dm.port_depth(s) for s in (52400, 369840, 1352880)] == [512, 16384, 65536]


def _listen(d: Path, domain: int, k: int) -> int:
    """Hold the port's ``_el`` lock as a live Fast DDS listener does (an exclusive flock)."""
    fd = os.open(d / f"fastdds_port{7400 + 250 * domain + k}_el", os.O_CREAT | os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


@pytest.fixture
def shm(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setattr(dm, "SHM_DIR", str(tmp_path))
    monkeypatch.setattr(dm, "domain_in_use", lambda d: False)
    return tmp_path


def test_dead_ports_of_the_chosen_domain_are_cleared(shm: Path) -> None:
    for domain in range(1, 233):  # every domain has a dead 512-deep port (no listener lock)
        _port(shm, domain, 11, 512)
        (shm / f"fastdds_port{7400 + 250 * domain + 11}_el").touch()
        (shm / f"sem.fastdds_port{7400 + 250 * domain + 11}_mutex").touch()
    chosen = dm.free_domain_id()
    assert not dm.leftover_ports(chosen)
    n = 7400 + 250 * chosen + 11
    assert not any((shm / f).exists() for f in (f"fastdds_port{n}_el",
                                                f"sem.fastdds_port{n}_mutex"))
    # one domain cleared, the others left as they were
    assert sum(dm.leftover_ports(d) for d in range(1, 233)) == 231


def test_a_port_with_a_live_listener_is_never_removed(shm: Path) -> None:
    fds = []
    for domain in range(1, 233):  # every domain has a live listener on a 512-deep port
        _port(shm, domain, 11, 65536 if domain == 7 else 512)
        fds.append(_listen(shm, domain, 11))
    try:
        assert not dm.clear_leftover_ports(3)
        assert dm.leftover_ports(3)
        # no domain can be cleared: the one whose ports are as deep as the rig's comes next
        assert {dm.free_domain_id() for _ in range(20)} == {7}
        assert all(dm.leftover_ports(d) for d in range(1, 233))
    finally:
        for fd in fds:
            os.close(fd)


def test_a_clean_domain_comes_first(shm: Path) -> None:
    for domain in range(1, 233):
        if domain != 9:
            _port(shm, domain, 11, 512)
    assert {dm.free_domain_id() for _ in range(20)} == {9}
    assert sum(dm.leftover_ports(d) for d in range(1, 233)) == 231  # nothing was cleared
