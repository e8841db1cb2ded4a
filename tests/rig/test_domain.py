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


def _segment(d: Path, name: str, age: float, size: int = 4096) -> Path:
    seg = d / f"fastdds_{name}"
    seg.write_bytes(b"\0" * size)
    lock = d / f"fastdds_{name}_el"
    lock.touch()
    t = os.stat(lock).st_mtime - age
    os.utime(lock, (t, t))
    return seg


def test_dead_segments_are_removed_and_live_ones_kept(shm: Path) -> None:
    """clear_dead_segments removes a data segment whose lock file no process holds (its owner is
    gone) with the lock file, and keeps one whose lock is held (as a live Fast DDS participant
    holds its segment's ``_el``), one whose lock file is younger than SEGMENT_MIN_AGE_S (just
    created, maybe not locked yet), one without a lock file, and the ports."""
    dead = _segment(shm, "00a870d0cf915a9a", age=60, size=11534880)
    live = _segment(shm, "019bde03cb67927f", age=60)
    young = _segment(shm, "01506bb6afd256b9", age=1)
    bare = shm / "fastdds_1000a0f4468cdc0c"
    bare.write_bytes(b"\0")
    _port(shm, 5, 11, 512)
    fd = os.open(str(live) + "_el", os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    try:
        assert dm.clear_dead_segments() == (1, 11534880)
    finally:
        os.close(fd)
    assert not dead.exists() and not Path(str(dead) + "_el").exists()
    assert live.exists() and young.exists() and bare.exists()
    assert dm.leftover_ports(5)
    # its owner gone (the lock released): the formerly live one goes, the young one stays
    assert dm.clear_dead_segments() == (1, 4096)
    assert not live.exists() and young.exists()
    assert dm.clear_dead_segments(min_age=0.0) == (1, 4096)
    assert not young.exists() and bare.exists()


def _age(path: Path, seconds: float) -> None:
    t = os.stat(path).st_mtime - seconds
    os.utime(path, (t, t))


def test_dead_ports_of_every_domain_are_cleared_unless_recent_or_listened(shm: Path) -> None:
    """clear_dead_ports clears each domain whose leftover ports have no listener, and leaves a
    domain with a live listener or with a port file younger than SEGMENT_MIN_AGE_S."""
    for domain in (2, 4, 6):
        _port(shm, domain, 11, 512)
        port = shm / f"fastdds_port{7400 + 250 * domain + 11}"
        Path(f"{port}_el").touch()
        if domain != 6:  # domain 6's port was just created
            _age(port, 60)
            _age(Path(f"{port}_el"), 60)
    fd = _listen(shm, 4, 11)
    try:
        assert dm.clear_dead_ports() == 1
    finally:
        os.close(fd)
    assert not dm.leftover_ports(2) and dm.leftover_ports(4) and dm.leftover_ports(6)
