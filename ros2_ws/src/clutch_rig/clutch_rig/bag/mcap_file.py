"""An MCAP file written chunk by chunk, with the per-message work reduced to one ``struct`` pack.

Written from the MCAP specification (https://mcap.dev/spec; section names below are the spec's).
:class:`McapFile` lays out a chunked, indexed file as "File Structure" and "Summary Section"
describe it: Magic, Header; Schema and Channel records in the data section as they are
registered (always before the chunk holding their first message); Chunk records, each followed by
one Message Index per channel in it; Metadata; Data End; the summary section (Schema, Channel,
Statistics, Chunk Index, Metadata Index groups, then the Summary Offset records that locate each
group); Footer; Magic. Every record is "opcode uint8, length uint64, content" ("Records"); the
fields of each are encoded here from the spec's field tables ("Serialization": little-endian
integers; String = uint32 byte length + UTF-8; Bytes and Array = uint32 byte length + contents,
except the Chunk's records, uint64; Map = uint32 byte length + key/value pairs). CRCs are CRC-32
(zlib's, the polynomial the spec names): the Chunk's ``uncompressed_crc`` over its uncompressed
records, the Footer's ``summary_crc`` over the summary section through the Footer's
``summary_offset_start``; Data End's ``data_section_crc`` is 0 ("not available").

Why not :class:`mcap.writer.Writer`: it builds a ``Message`` dataclass and writes each field of
it through ``BytesIO`` seeks (~8 us a message here, most of the recorder's Python time at the
rig's ~5 100 messages/s with joint_states at 100 Hz, params/sim.yaml). Here a message is one
31-byte head (``struct.pack``) and its payload appended to the open chunk's list of parts, and
its index entry two integers on a list; the chunk is joined, CRC'd and compressed once when it
closes. Schema and Channel records are encoded once and written twice (data section and
summary, as the spec's "Summary Section" allows: copies of the data section's records). The
result is read back by the independent ``mcap`` reader in the tests (CRCs validated).

Compression: zstd at level 1 by default: ~0.8 us a message against ~2.9 us at the zstd default
level 3, for a ratio within 1 % of it on the rig's messages (``benchmarks/recorder_bench.py``);
``lz4`` and ``none`` are the other chunk compressions MCAP readers know ("Chunk":
``compression`` is "zstd", "lz4" or "" for none).
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from collections.abc import Callable, Iterable, Sequence
from typing import BinaryIO

__all__ = ["COMPRESSIONS", "MAGIC", "McapFile"]

#: "Magic": 0x89 "MCAP" 0x30 "\r\n", at the start and the end of the file
MAGIC = b"\x89MCAP0\r\n"

# "Opcodes" (the spec's table)
OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

_RECORD_HEAD = struct.Struct("<BQ")  # "Records": opcode, content length
#: a Message record's head: opcode, length, channel_id u16, sequence u32, log_time, publish_time
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_HEAD = _MESSAGE_HEAD.size  # 31
_FIXED = _HEAD - _RECORD_HEAD.size  # the head's bytes counted in the record length
#: "Message Index": record head, channel_id u16, byte length of the (log_time, offset) array
_INDEX_HEAD = struct.Struct("<BQHI")
#: "Chunk" up to its records: message_start_time, message_end_time, uncompressed_size,
#: uncompressed_crc u32 (then compression String, records uint64-prefixed)
_CHUNK_TIMES = struct.Struct("<QQQI")
#: "Chunk Index" before its message_index_offsets map: start and end time, chunk start offset,
#: chunk length
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQ")
#: "Statistics" before its channel_message_counts map: message_count u64, schema_count u16,
#: channel, attachment, metadata, chunk counts u32, message start and end time
_STATS_HEAD = struct.Struct("<QHIIIIQQ")
#: "Footer": record head, summary_start, summary_offset_start (the summary CRC follows)
_FOOTER_HEAD = struct.Struct("<BQQQ")
_FOOTER_CONTENT = 8 + 8 + 4
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_U16_U64 = struct.Struct("<HQ")  # one entry of a Map<uint16, uint64>
_SUMMARY_OFFSET = struct.Struct("<BQQ")  # group_opcode, group_start, group_length
_LITTLE = sys.byteorder == "little"
#: chunk compressions (the names a Chunk record carries)
COMPRESSIONS = ("zstd", "lz4", "none")


def _compressor(compression: str, level: int | None) -> Callable[[bytes], bytes]:
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdCompressor(level=1 if level is None else level).compress
    if compression == "lz4":
        import lz4.frame

        return lambda data: bytes(lz4.frame.compress(data))
    if compression == "none":
        return bytes
    raise ValueError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")


# -- "Serialization" ----------------------------------------------------------------------------
def _string(text: str) -> bytes:
    raw = text.encode("utf-8")
    return _U32.pack(len(raw)) + raw


def _prefixed(content: bytes) -> bytes:
    """Bytes, Array or Map: a uint32 byte length, then the content."""
    return _U32.pack(len(content)) + content


def _string_map(entries: dict[str, str]) -> bytes:
    return _prefixed(b"".join(_string(k) + _string(v) for k, v in entries.items()))


def _u16_u64_map(entries: Iterable[tuple[int, int]]) -> bytes:
    return _prefixed(b"".join(_U16_U64.pack(k, v) for k, v in entries))


def _record(opcode: int, *fields: bytes) -> bytes:
    content = b"".join(fields)
    return _RECORD_HEAD.pack(opcode, len(content)) + content


def _u64_bytes(values: list[int]) -> bytes:
    a = array("Q", values)
    if not _LITTLE:
        a.byteswap()
    return a.tobytes()


class McapFile:
    """Writes MCAP records to ``out`` (an open binary file); nothing is flushed to the kernel but
    by :meth:`flush`. :meth:`add_messages` appends to the open chunk, :meth:`close_chunk` writes
    it; offsets are counted here (``out`` may be a device that cannot ``tell``)."""

    def __init__(self, out: BinaryIO, compression: str = "zstd",
                 level: int | None = None) -> None:
        self._out = out
        self.compression = compression
        self._compress = _compressor(compression, level)
        self._pos = 0
        # the summary's groups, each as the encoded records it will hold
        self._schema_records: list[bytes] = []
        self._channel_records: list[bytes] = []
        self._chunk_index_records: list[bytes] = []
        self._metadata_index_records: list[bytes] = []
        #: per channel id (index): messages written so far (the last sequence number)
        self.counts: list[int] = [0]
        self.message_start = -1
        self.message_end = -1
        self._reset_chunk()

    # -- low level --------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._out.write(data)
        self._pos += len(data)

    def _reset_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._index: dict[int, list[int]] = {}  # channel -> [log_time, offset, log_time, ...]
        self.chunk_bytes = 0  # uncompressed records in the open chunk
        self.chunk_messages = 0
        self._chunk_start = -1
        self._chunk_end = -1  # the newest log time in the open chunk

    def flush(self) -> None:
        self._out.flush()

    # -- records ----------------------------------------------------------------------------
    def start(self, profile: str, library: str) -> None:
        """Magic and "Header" (profile, library)."""
        self._write(MAGIC + _record(OP_HEADER, _string(profile), _string(library)))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A "Schema" record (id u16 > 0, name, encoding, data); returns its id."""
        sid = len(self._schema_records) + 1
        if sid > 0xFFFF:
            raise ValueError("more than 65535 schemas")
        rec = _record(OP_SCHEMA, _U16.pack(sid), _string(name), _string(encoding),
                      _prefixed(data))
        self._schema_records.append(rec)
        self._write(rec)
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str]) -> int:
        """A "Channel" record (id u16, schema_id u16, topic, message_encoding, metadata map);
        returns its id."""
        cid = len(self._channel_records) + 1
        if cid > 0xFFFF:
            raise ValueError("more than 65535 channels")
        rec = _record(OP_CHANNEL, _U16.pack(cid), _U16.pack(schema_id), _string(topic),
                      _string(message_encoding), _string_map(metadata))
        self._channel_records.append(rec)
        self.counts.append(0)
        self._write(rec)
        return cid

    def add_messages(self, batch: Sequence[tuple[int, int, int, bytes]]) -> int:
        """Append ``(channel_id, log_time, publish_time, data)`` messages to the open chunk in the
        order given, as long as their log times do not go back (below the previous one, or the
        newest in the open chunk); returns how many were appended (``len(batch)`` unless one went
        back: the caller closes the chunk and appends the rest to a new one)."""
        parts = self._parts
        append = parts.append
        index = self._index
        counts = self.counts
        pack = _MESSAGE_HEAD.pack
        offset = self.chunk_bytes
        newest = self._chunk_end
        n = 0
        for cid, log_time, publish_time, data in batch:
            if log_time < newest:
                break
            newest = log_time
            seq = counts[cid] + 1
            counts[cid] = seq
            size = len(data)
            append(pack(OP_MESSAGE, _FIXED + size, cid, seq & 0xFFFFFFFF, log_time, publish_time))
            append(data)
            entries = index.get(cid)
            if entries is None:
                entries = index[cid] = []
            entries.append(log_time)
            entries.append(offset)
            offset += _HEAD + size
            n += 1
        if n == 0:
            if not self.chunk_messages and batch:
                # an empty chunk accepts any log time >= -1 (its newest): only a negative one,
                # which no MCAP time can be, gets here; returning 0 would loop the caller forever
                raise ValueError(f"log time {batch[0][1]} is not a uint64 (MCAP spec: Message)")
            return 0
        first = batch[0][1]
        self.chunk_bytes = offset
        if not self.chunk_messages:
            self._chunk_start = first
        self.chunk_messages += n
        self._chunk_end = newest
        if self.message_start < 0 or first < self.message_start:
            self.message_start = first
        if newest > self.message_end:
            self.message_end = newest
        return n

    def close_chunk(self) -> None:
        """Write the open chunk and, after it, one "Message Index" per channel in it (the
        ``(log_time, offset)`` of each of its messages, offsets into the uncompressed records);
        keep its "Chunk Index" for the summary. No-op if the chunk is empty."""
        if not self.chunk_messages:
            return
        records = b"".join(self._parts)
        compressed = self._compress(records)
        name = "" if self.compression == "none" else self.compression
        fields = (_CHUNK_TIMES.pack(self._chunk_start, self._chunk_end, len(records),
                                    zlib.crc32(records))
                  + _string(name) + _U64.pack(len(compressed)))
        chunk_start = self._pos
        self._write(_RECORD_HEAD.pack(OP_CHUNK, len(fields) + len(compressed)) + fields)
        self._write(compressed)
        chunk_length = self._pos - chunk_start
        index_offsets: list[tuple[int, int]] = []
        for cid in sorted(self._index):
            entries = _u64_bytes(self._index[cid])
            index_offsets.append((cid, self._pos))
            self._write(_INDEX_HEAD.pack(OP_MESSAGE_INDEX, 2 + 4 + len(entries), cid,
                                         len(entries)) + entries)
        self._chunk_index_records.append(_record(
            OP_CHUNK_INDEX,
            _CHUNK_INDEX_HEAD.pack(self._chunk_start, self._chunk_end, chunk_start,
                                   chunk_length),
            _u16_u64_map(index_offsets),
            _U64.pack(self._pos - chunk_start - chunk_length),  # message_index_length
            _string(name),
            _U64.pack(len(compressed)), _U64.pack(len(records))))
        self._reset_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A "Metadata" record (name, metadata map) and its "Metadata Index" for the summary
        (offset, length, name)."""
        rec = _record(OP_METADATA, _string(name), _string_map(data))
        self._metadata_index_records.append(_record(
            OP_METADATA_INDEX, _U64.pack(self._pos), _U64.pack(len(rec)), _string(name)))
        self._write(rec)

    def _statistics(self) -> bytes:
        """The "Statistics" record; its times are 0 when no message was written."""
        per_channel = [(cid, n) for cid, n in enumerate(self.counts) if cid and n]
        return _record(OP_STATISTICS, _STATS_HEAD.pack(
            sum(self.counts), len(self._schema_records), len(self._channel_records),
            0, len(self._metadata_index_records), len(self._chunk_index_records),
            max(self.message_start, 0), max(self.message_end, 0)), _u16_u64_map(per_channel))

    def finish(self) -> None:
        """Close the open chunk; then "Data End", the summary section, "Footer" and Magic.

        The summary is its groups (each one kind of record, none empty), then one "Summary
        Offset" per group (group_opcode, group_start, group_length: absolute file offsets).
        The Footer's summary_crc covers the summary section and the Footer's own fields before
        the CRC (opcode, length, summary_start, summary_offset_start)."""
        self.close_chunk()
        self._write(_record(OP_DATA_END, _U32.pack(0)))
        summary_start = self._pos
        groups = [(OP_SCHEMA, self._schema_records), (OP_CHANNEL, self._channel_records),
                  (OP_STATISTICS, [self._statistics()]),
                  (OP_CHUNK_INDEX, self._chunk_index_records),
                  (OP_METADATA_INDEX, self._metadata_index_records)]
        section: list[bytes] = []
        offsets: list[bytes] = []
        at = summary_start
        for opcode, records in groups:
            if not records:
                continue
            group = b"".join(records)
            offsets.append(_record(OP_SUMMARY_OFFSET, _SUMMARY_OFFSET.pack(opcode, at,
                                                                           len(group))))
            section.append(group)
            at += len(group)
        summary = b"".join(section + offsets)
        footer_head = _FOOTER_HEAD.pack(OP_FOOTER, _FOOTER_CONTENT, summary_start, at)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(summary + footer_head + _U32.pack(crc) + MAGIC)
