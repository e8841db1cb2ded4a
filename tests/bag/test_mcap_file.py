"""The recorder's own MCAP layout (clutch_rig/bag/mcap_file.py) read back by the independent
``mcap`` reader: every compression, batches with a step back in time, message indexes that point
at their messages (MCAP specification, mcap.dev/spec: Message Index records hold
``(log_time, offset)`` of each message of one channel in the preceding chunk, offsets into the
chunk's uncompressed records)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk

from clutch_rig.bag.writer import BagWriter, RecorderStartError
from tests.bag.integrity import chunk_order

MS = 1_000_000


def _messages(n: int) -> list[tuple[str, int, int, bytes]]:
    """(topic, log_time, publish_time, data): two topics interleaved, sizes 0 .. 300 bytes."""
    out = []
    for k in range(n):
        topic = "/clutch_rig/state" if k % 3 else "/clock"
        out.append((topic, 10**18 + k * MS, 10**18 + k * MS - 5, bytes([k % 251]) * (k % 301)))
    return out


def _write(path: Path, msgs: list[tuple[str, int, int, bytes]], batch: int,
           **kw: object) -> BagWriter:
    w = BagWriter(path, min_free_bytes=0, chunk_interval=1e9, **kw)  # type: ignore[arg-type]
    cids = {t: w.add_channel(t, "clutch_msgs/msg/PowertrainState" if t != "/clock"
                             else "rosgraph_msgs/msg/Clock") for t in ("/clock",
                                                                        "/clutch_rig/state")}
    rows = [(cids[t], lt, pt, d) for t, lt, pt, d in msgs]
    for i in range(0, len(rows), batch):
        w.write_batch(rows[i:i + batch])
    w.close()
    return w


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_every_compression_reads_back_exactly(tmp_path: Path, compression: str) -> None:
    path = tmp_path / f"{compression}.mcap"
    msgs = _messages(5000)
    _write(path, msgs, batch=137, compression=compression, chunk_size=200_000)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        got = [(c.topic, m.log_time, m.publish_time, m.data)
               for _s, c, m in reader.iter_messages(log_time_order=False)]
    assert got == msgs
    assert summary.statistics.message_count == len(msgs)
    assert len(summary.chunk_indexes) > 3  # closed by size
    want = "" if compression == "none" else compression
    assert {ci.compression for ci in summary.chunk_indexes} == {want}
    seqs: dict[int, list[int]] = {}
    with open(path, "rb") as f:
        for _s, c, m in make_reader(f).iter_messages(log_time_order=False):
            seqs.setdefault(c.id, []).append(m.sequence)
    assert all(s == list(range(1, len(s) + 1)) for s in seqs.values())  # per channel, from 1
    assert all(c.inversions == 0 for c in chunk_order(path))  # CRCs validated there


def test_message_indexes_point_at_their_messages(tmp_path: Path) -> None:
    path = tmp_path / "idx.mcap"
    _write(path, _messages(3000), batch=100, chunk_size=100_000)
    checked = 0
    chunk: Chunk | None = None
    with open(path, "rb") as f:
        for rec in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
            if isinstance(rec, Chunk):
                chunk = rec
            elif isinstance(rec, MessageIndex):
                assert chunk is not None
                data = zstandard.ZstdDecompressor().decompress(
                    chunk.data, max_output_size=chunk.uncompressed_size)
                for log_time, offset in rec.records:
                    opcode, _length, channel, _seq, logged = struct.unpack_from(
                        "<BQHIQ", data, offset)
                    assert (opcode, channel, logged) == (5, rec.channel_id, log_time)
                    checked += 1
    assert checked == 3000


def test_a_step_back_inside_a_batch_starts_a_new_chunk(tmp_path: Path) -> None:
    path = tmp_path / "back.mcap"
    msgs = _messages(10)
    late = ("/clock", msgs[2][1] - 1, 0, b"late")
    w = _write(path, [*msgs[:6], late, *msgs[6:]], batch=100)
    assert w.order_breaks == 1
    chunks = chunk_order(path)
    assert [c.messages for c in chunks] == [6, 5] and all(c.inversions == 0 for c in chunks)
    with open(path, "rb") as f:
        chunk_recs = [r for r in StreamReader(f, emit_chunks=True).records
                      if isinstance(r, Chunk)]
    assert [sum(1 for _ in breakup_chunk(c)) for c in chunk_recs] == [6, 5]


def test_unknown_compression_is_refused(tmp_path: Path) -> None:
    with pytest.raises(RecorderStartError, match="compression must be one of"):
        BagWriter(tmp_path / "x.mcap", min_free_bytes=0, compression="gzip")
    assert not (tmp_path / "x.mcap").exists()


def test_summary_section_as_the_spec_lays_it_out(tmp_path: Path) -> None:
    """MCAP specification (mcap.dev/spec), "Summary Section", "Summary Offset", "Footer":
    every Summary Offset points at a group of records of its opcode that starts at
    ``group_start`` and is ``group_length`` bytes long; the offsets follow the groups and start
    at ``summary_offset_start``; ``summary_crc`` is the CRC-32 of the bytes from
    ``summary_start`` through ``summary_offset_start`` of the Footer (i.e. the file without its
    last 4 + 8 bytes: the CRC and the closing magic). Read with the independent ``mcap``
    stream reader."""
    import zlib

    from mcap.records import (
        ChunkIndex,
        DataEnd,
        Footer,
        MetadataIndex,
        Statistics,
        SummaryOffset,
    )

    path = tmp_path / "summary.mcap"
    _write(path, _messages(3000), batch=100, chunk_size=50_000)
    raw = path.read_bytes()
    with path.open("rb") as f:
        records = list(StreamReader(f, validate_crcs=True).records)
    footer = records[-1]
    assert isinstance(footer, Footer) and isinstance(records[-2], SummaryOffset)
    assert footer.summary_crc == zlib.crc32(raw[footer.summary_start:-12])
    assert sum(isinstance(r, DataEnd) for r in records) == 1
    offsets = [r for r in records if isinstance(r, SummaryOffset)]
    assert offsets[0].group_start == footer.summary_start
    ends = [o.group_start + o.group_length for o in offsets]
    assert ends[-1] == footer.summary_offset_start
    assert [o.group_start for o in offsets[1:]] == ends[:-1]  # contiguous groups
    for o in offsets:
        group = raw[o.group_start:o.group_start + o.group_length]
        k = 0
        while k < len(group):  # "Records": opcode u8, length u64, content
            assert group[k] == o.group_opcode, (o, k)
            k += 9 + struct.unpack_from("<Q", group, k + 1)[0]
        assert k == len(group)
    assert [o.group_opcode for o in offsets] == [0x03, 0x04, 0x0B, 0x08, 0x0D]
    stats = next(r for r in records if isinstance(r, Statistics))
    chunk_indexes = [r for r in records if isinstance(r, ChunkIndex)]
    assert stats.message_count == 3000 and stats.chunk_count == len(chunk_indexes) > 3
    assert stats.channel_count == 2 and stats.schema_count == 2 and stats.metadata_count == 1
    assert stats.channel_message_counts == {1: 1000, 2: 2000}  # /clock: every 3rd (_messages)
    assert stats.message_start_time == 10**18 and stats.message_end_time == 10**18 + 2999 * MS
    for ci in chunk_indexes:  # the index points at its chunk and its message indexes
        assert raw[ci.chunk_start_offset] == 0x06
        assert all(raw[off] == 0x07 for off in ci.message_index_offsets.values())
        assert (ci.chunk_start_offset + ci.chunk_length
                == min(ci.message_index_offsets.values()))
    meta = next(r for r in records if isinstance(r, MetadataIndex))
    assert raw[meta.offset] == 0x0C and meta.name == "rosbag2"
