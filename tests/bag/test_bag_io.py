"""BagWriter / reader on synthetic data: rosbag2 records, time-bounded chunks, truncation."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import yaml

from clutch_rig.bag.reader import BagReadResult, iter_decoded, iter_raw, read_summary
from clutch_rig.bag.writer import BagWriter, RecorderStartError

from . import synthetic
from .bagmaker import TOPICS, synthetic_bag, synthetic_stream


def test_round_trip_values_and_records(tmp_path: Path) -> None:
    bag = tmp_path / "a.mcap"
    counts = synthetic_bag(bag, 1.5)
    n = 0
    for ch, msg, m in iter_decoded(bag):
        n += 1
        if ch.topic == "/clutch_rig/state":
            assert synthetic.values_equal(
                synthetic.powertrain_state(synthetic.index_of(m.sim_time)), m)
        if ch.topic == "/clutch_rig/friction":
            assert synthetic.values_equal(
                synthetic.friction_states(synthetic.index_of(m.sim_time)), m)
        assert msg.publish_time < msg.log_time
    assert n == sum(counts.values())
    s = read_summary(bag)
    assert s.statistics.message_count == n
    assert {ch.topic for ch in s.channels.values()} == set(TOPICS)
    assert all(sc.encoding == "ros2msg" and "/msg/" in sc.name for sc in s.schemas.values())
    assert all(ch.message_encoding == "cdr" and "offered_qos_profiles" in ch.metadata
               and "topic_type_hash" in ch.metadata for ch in s.channels.values())
    res = BagReadResult()
    list(iter_raw(bag, result=res))
    assert res.profile == "ros2" and res.complete
    meta = yaml.safe_load(res.metadata["rosbag2"]["serialized_metadata"])
    info = meta["rosbag2_bagfile_information"]
    assert info["version"] >= 9 and info["message_count"] == n and info["ros_distro"]
    assert info["relative_file_paths"] == ["a.mcap"]
    assert sorted(t["topic_metadata"]["name"] for t in info["topics_with_message_count"]) == \
        sorted(TOPICS)


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_chunks_close_by_time_and_truncated_file_reads(tmp_path: Path) -> None:
    """Chunks reach the file within chunk_interval; a cut file reads up to its last chunk."""
    bag = tmp_path / "live.mcap"
    clock = FakeClock()
    w = BagWriter(bag, min_free_bytes=0, chunk_interval=0.5, chunk_size=64 * 1024 * 1024,
                  clock=clock)
    for topic, (tn, q) in TOPICS.items():
        w.add_channel(topic, tn, [q])
    stream = synthetic_stream(2.0)
    t0 = stream[0][1]
    for topic, log_time, pub, data in stream:
        clock.now = (log_time - t0) / 1e9
        w.write(w.channel_for(topic) or 0, log_time, pub, data)
    # Not closed: what is on disk now is what a SIGKILL would leave.
    cut = tmp_path / "cut.mcap"
    shutil.copyfile(bag, cut)
    res = BagReadResult()
    times = [m.log_time for _s, _c, m in iter_raw(cut, result=res)]
    assert res.truncated and not res.complete
    last = (max(times) - t0) / 1e9
    assert last >= 2.0 - 0.5 - 0.01, f"only {last:.3f} s of 2 s on disk with a 0.5 s interval"
    # Cut inside a chunk as well: still readable, nothing invented.
    size = os.path.getsize(cut)
    with open(cut, "r+b") as f:
        f.truncate(int(size * 0.7))
    res2 = BagReadResult()
    n2 = sum(1 for _ in iter_decoded(cut, result=res2))
    assert res2.truncated and 0 < n2 < len(times)
    assert res2.error
    w.close()
    assert read_summary(bag).statistics.message_count == len(stream)


def test_start_errors(tmp_path: Path) -> None:
    with pytest.raises(RecorderStartError, match="does not exist"):
        BagWriter(tmp_path / "nope" / "x.mcap")
    (tmp_path / "x.mcap").write_bytes(b"keep")
    with pytest.raises(RecorderStartError, match="file exists"):
        BagWriter(tmp_path / "x.mcap", min_free_bytes=0)
    assert (tmp_path / "x.mcap").read_bytes() == b"keep"
    with pytest.raises(RecorderStartError, match="free"):
        BagWriter(tmp_path / "y.mcap", min_free_bytes=10**18)
    assert not (tmp_path / "y.mcap").exists()
    with pytest.raises(RecorderStartError, match="is a directory"):
        BagWriter(tmp_path, min_free_bytes=0)
    if os.path.exists("/dev/full"):
        with pytest.raises(RecorderStartError, match="test write failed"):
            BagWriter("/dev/full", min_free_bytes=0)


def test_free_space_floor_while_recording_is_an_error(tmp_path: Path, monkeypatch) -> None:
    """Running out of disk mid-run stops with RecorderWriteError (the recorder then finalizes
    and exits 3), never silently."""
    from clutch_rig.bag import writer as writer_mod

    clock = FakeClock()
    w = BagWriter(tmp_path / "f.mcap", min_free_bytes=4_000_000, clock=clock)
    for topic, (tn, q) in TOPICS.items():
        w.add_channel(topic, tn, [q])
    stream = synthetic_stream(0.5)
    monkeypatch.setattr(writer_mod, "free_bytes", lambda _d: 100_000)
    with pytest.raises(writer_mod.RecorderWriteError, match="free space"):
        for k, (topic, log_time, pub, data) in enumerate(stream):
            clock.now = k * 1e-3
            w.write(w.channel_for(topic) or 0, log_time, pub, data)
    w.close()
    assert read_summary(tmp_path / "f.mcap").statistics.message_count > 0


def test_not_an_mcap_file_is_not_a_truncated_bag(tmp_path: Path) -> None:
    from clutch_rig.bag import analyze
    from clutch_rig.bag.reader import NotAnMcapFileError

    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not a bag" * 100)
    with pytest.raises(NotAnMcapFileError):
        list(iter_raw(junk))
    assert analyze.main([str(junk), "--out", str(tmp_path / "o")]) == 2
    # Only the magic and the header survived: a (nearly empty) truncated bag, not an error.
    bag = tmp_path / "a.mcap"
    synthetic_bag(bag, 0.2)
    stub = tmp_path / "stub.mcap"
    stub.write_bytes(bag.read_bytes()[:120])
    res = BagReadResult()
    assert list(iter_raw(stub, result=res)) == [] and res.truncated
