"""An MCAP file written chunk by chunk, with the per-message work reduced to one ``struct`` pack.

:class:`McapFile` lays out what the MCAP specification (mcap.dev/spec) prescribes for a chunked,
indexed file: magic, Header; Schema and Channel records in the data section as they are
registered (always before the chunk holding their first message); Chunk records, each followed by
one MessageIndex per channel in it; Metadata; DataEnd; the summary (schemas, channels,
statistics, chunk indexes, metadata indexes, summary offsets); Footer with the summary CRC; magic.

Why not :class:`mcap.writer.Writer`: it builds a ``Message`` dataclass and writes each field of
it through ``BytesIO`` seeks (~8 us a message here, most of the recorder's Python time at the
rig's ~5 100 messages/s with joint_states at 100 Hz). Here a message is one 31-byte head (``struct.pack``) and its payload
appended to the open chunk's list of parts, and its index entry two integers on a list; the
chunk is joined, CRC'd and compressed once when it closes. The rare records (header, schema,
channel, chunk, metadata, summary) are encoded by the ``mcap`` package's own record classes.
The result is read back by the independent ``mcap`` reader in the tests (CRCs validated).

Compression: zstd at level 1 by default: ~0.8 us a message against ~2.9 us at the zstd default
level 3, for a ratio within 1 % of it on the rig's messages (``benchmarks/recorder_bench.py``);
``lz4`` and ``none`` are the other chunk compressions MCAP readers know.
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from collections.abc import Callable, Sequence
from typing import BinaryIO

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

__all__ = ["COMPRESSIONS", "MAGIC", "McapFile"]

MAGIC = b"\x89MCAP0\r\n"
#: opcode, record length, channel id, sequence, log time, publish time: a Message record's head
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_HEAD = _MESSAGE_HEAD.size  # 31
_FIXED = _HEAD - 9  # the head's bytes counted in the record length (all but opcode and length)
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel id, entries' byte length
_FOOTER_PREFIX = struct.Struct("<BQQQ")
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


def _record(rec: McapRecord) -> bytes:
    rb = RecordBuilder()
    rec.write(rb)
    return bytes(rb.end())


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
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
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
        self._write(MAGIC)
        self._write(_record(Header(profile=profile, library=library)))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._write(_record(schema))
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str]) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata))
        if channel.id > 0xFFFF:
            raise ValueError("more than 65535 channels")
        self._channels.append(channel)
        self.counts.append(0)
        self._write(_record(channel))
        return channel.id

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
            append(pack(5, _FIXED + size, cid, seq & 0xFFFFFFFF, log_time, publish_time))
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
        """Write the open chunk (compressed) and its message indexes; no-op if it is empty."""
        if not self.chunk_messages:
            return
        data = b"".join(self._parts)
        compressed = self._compress(data)
        start = self._chunk_start
        end = self._chunk_end
        name = "" if self.compression == "none" else self.compression
        chunk = _record(Chunk(compression=name, data=compressed, message_start_time=start,
                              message_end_time=end, uncompressed_crc=zlib.crc32(data),
                              uncompressed_size=len(data)))
        chunk_offset = self._pos
        self._write(chunk)
        index_start = self._pos
        offsets: dict[int, int] = {}
        for cid in sorted(self._index):
            entries = _u64_bytes(self._index[cid])
            offsets[cid] = self._pos
            self._write(_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + len(entries), cid,
                                         len(entries)))
            self._write(entries)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_offset,
            chunk_length=len(chunk), message_index_offsets=offsets,
            message_index_length=self._pos - index_start, compression=name,
            compressed_size=len(compressed), uncompressed_size=len(data)))
        self._reset_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        rec = _record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(rec),
                                                    name=name))
        self._write(rec)

    def finish(self) -> None:
        """Close the open chunk, then DataEnd, the summary, the footer and the closing magic."""
        self.close_chunk()
        self._write(_record(DataEnd(data_section_crc=0)))
        summary_start = self._pos
        rb = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: int, records: list[Schema] | list[Channel] | list[Statistics]
                  | list[ChunkIndex] | list[MetadataIndex]) -> None:
            if not records:
                return
            first = rb.count
            for r in records:
                r.write(rb)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + first,
                                        group_length=rb.count - first))

        stats = Statistics(
            message_count=sum(self.counts), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=max(self.message_start, 0),
            message_end_time=max(self.message_end, 0),
            channel_message_counts={c.id: self.counts[c.id] for c in self._channels
                                    if self.counts[c.id]})
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offsets_start = summary_start + rb.count
        for g in groups:
            g.write(rb)
        summary = bytes(rb.end())
        crc = zlib.crc32(_FOOTER_PREFIX.pack(Opcode.FOOTER, 20, summary_start, offsets_start),
                         zlib.crc32(summary))
        self._write(summary)
        self._write(_record(Footer(summary_start=summary_start,
                                   summary_offset_start=offsets_start, summary_crc=crc)))
        self._write(MAGIC)
