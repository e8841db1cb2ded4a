"""MCAP writer for the recorder: rosbag2-compatible records, time-bounded chunks, start checks.

What the file holds (the ``ros2`` profile as rosbag2's MCAP storage plugin writes it):

* header profile ``ros2``; one schema per type (``pkg/msg/Type``, encoding ``ros2msg``, the full
  definition with dependencies, see :mod:`.schema`);
* one channel per topic, message encoding ``cdr``, metadata ``offered_qos_profiles`` (rosbag2 YAML)
  and ``topic_type_hash`` (``RIHS01_...``);
* messages with ``log_time`` = receive time and ``publish_time`` = the sender's source timestamp;
  within a chunk in non-decreasing ``log_time`` (a message older than the newest one in the open
  chunk closes that chunk first, so no chunk ever holds an inversion; the recorder merges its
  subscriptions through :class:`LogTimeOrder` so that this is rare);
* zstd chunks with message indexes, statistics and summary, plus a ``rosbag2`` metadata record
  whose ``serialized_metadata`` is the rosbag2 ``metadata.yaml`` document.

Chunks are closed by size (``chunk_size``) and by time (``chunk_interval``, checked on every write
and by :meth:`BagWriter.flush_if_due`, which the recorder also calls from a timer), and each closed
chunk is handed to the kernel at once, so a killed recorder loses at most the open chunk.
"""

from __future__ import annotations

import contextlib
import heapq
import os
import stat
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

from mcap.writer import CompressionType, Writer

from ..errors import RecorderStartError, RecorderWriteError
from . import qos as qos_yaml
from . import rosbag2_metadata
from .schema import message_definition, schema_name

LIBRARY = "clutch_rig recorder (python mcap)"
DEFAULT_MIN_FREE_BYTES = 64 * 1024 * 1024


def free_bytes(directory: Path) -> int:
    st = os.statvfs(directory)
    return st.f_bavail * st.f_frsize


def _open_checked(path: Path, overwrite: bool, min_free_bytes: int) -> BinaryIO:
    parent = path.parent
    if not parent.exists():
        raise RecorderStartError(f"cannot record to {path}: directory {parent} does not exist")
    if not parent.is_dir():
        raise RecorderStartError(f"cannot record to {path}: {parent} is not a directory")
    if path.exists():
        mode = path.stat().st_mode
        if stat.S_ISDIR(mode):
            raise RecorderStartError(f"cannot record to {path}: it is a directory")
        if stat.S_ISREG(mode) and not overwrite:
            raise RecorderStartError(
                f"cannot record to {path}: file exists (pass --overwrite to replace it)"
            )
    if not os.access(parent, os.W_OK) and not path.exists():
        raise RecorderStartError(f"cannot record to {path}: directory {parent} is not writable")
    if path.exists() and stat.S_ISREG(path.stat().st_mode):
        free = free_bytes(parent)
    elif path.exists():
        free = -1  # a device (e.g. /dev/full): the write test below decides
    else:
        free = free_bytes(parent)
    if free >= 0 and free < min_free_bytes:
        raise RecorderStartError(
            f"cannot record to {path}: only {free / 1e6:.1f} MB free on the file system of "
            f"{parent}, need at least {min_free_bytes / 1e6:.1f} MB (--min-free-mb)"
        )
    try:
        return open(path, "wb")
    except OSError as exc:
        raise RecorderStartError(f"cannot record to {path}: {exc.strerror or exc}") from exc


class LogTimeOrder:
    """Merges messages taken from several subscriptions into log-time order.

    A recorder takes one subscription after the other, so a pass can take a message of one topic
    that was received after a message of another topic that it only takes in its next pass.
    Messages are pushed as taken and released only once no earlier one can still turn up: those
    received at least ``holdback_ns`` before the start of the current pass (every message the
    middleware had received by then is taken during that pass).  Released messages come out in
    ``(log_time, push order)`` order.
    """

    def __init__(self, holdback_ns: int) -> None:
        if holdback_ns < 0:
            raise ValueError(f"holdback_ns must be >= 0, got {holdback_ns}")
        self.holdback_ns = int(holdback_ns)
        self._heap: list[tuple[int, int, int, int, bytes]] = []
        self._n = 0

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, log_time: int, channel_id: int, publish_time: int, data: bytes) -> None:
        self._n += 1
        heapq.heappush(self._heap, (log_time, self._n, channel_id, publish_time, data))

    def release(self, pass_start_ns: int | None) -> list[tuple[int, int, int, bytes]]:
        """``(channel_id, log_time, publish_time, data)`` of every message received at or before
        ``pass_start_ns - holdback_ns``, oldest first (``None``: everything held)."""
        heap = self._heap
        out: list[tuple[int, int, int, bytes]] = []
        if pass_start_ns is None:
            limit = None
        else:
            limit = pass_start_ns - self.holdback_ns
        pop = heapq.heappop
        while heap and (limit is None or heap[0][0] <= limit):
            log_time, _n, cid, pub, data = pop(heap)
            out.append((cid, log_time, pub, data))
        return out


class BagWriter:
    """Writes serialized CDR messages into a rosbag2-compatible MCAP file."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        min_free_bytes: int = DEFAULT_MIN_FREE_BYTES,
        chunk_interval: float = 0.5,
        chunk_size: int = 1024 * 1024,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path).absolute()
        self.min_free_bytes = int(min_free_bytes)
        self.chunk_interval = float(chunk_interval)
        self._clock = clock
        self._file = _open_checked(self.path, overwrite, self.min_free_bytes)
        self._writer = Writer(
            self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD
        )
        try:
            self._writer.start(profile="ros2", library=LIBRARY)
            self._writer.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:
            with contextlib.suppress(OSError):
                self._file.close()
            raise RecorderStartError(
                f"cannot record to {self.path}: test write failed: {exc.strerror or exc}"
            ) from exc
        self._is_regular = stat.S_ISREG(os.fstat(self._file.fileno()).st_mode)
        self._schemas: dict[str, int] = {}
        self._topics: dict[int, rosbag2_metadata.TopicInfo] = {}
        self._by_topic: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._last_flush = self._clock()
        self._last_space_check = self._last_flush
        self._unflushed = 0
        self._chunk_max_log = -1  # newest log_time in the open chunk (an upper bound)
        self.order_breaks = 0  # chunks closed early so that a late message starts a new one
        self.closed = False

    # -- channels --------------------------------------------------------------------------
    def channel_for(self, topic: str) -> int | None:
        return self._by_topic.get(topic)

    def add_channel(
        self,
        topic: str,
        type_name: str,
        offered_qos_profiles: list[dict[str, Any]] | None = None,
        type_hash: str = "",
    ) -> int:
        """Register a topic (and its type's schema once); returns the channel id."""
        if topic in self._by_topic:
            return self._by_topic[topic]
        sname = schema_name(type_name)
        if sname not in self._schemas:
            text = message_definition(sname)
            self._schemas[sname] = self._writer.register_schema(
                name=sname, encoding="ros2msg", data=text.encode("utf-8")
            )
        profiles = list(offered_qos_profiles or [])
        cid = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=self._schemas[sname],
            metadata={
                "offered_qos_profiles": qos_yaml.profiles_to_yaml(profiles),
                "topic_type_hash": type_hash,
            },
        )
        self._topics[cid] = rosbag2_metadata.TopicInfo(
            name=topic, type=sname, offered_qos_profiles=profiles, type_description_hash=type_hash
        )
        self._by_topic[topic] = cid
        self._seq[cid] = 0
        return cid

    # -- messages --------------------------------------------------------------------------
    def write(self, channel_id: int, log_time: int, publish_time: int, data: bytes) -> None:
        """Append one message; one older than the open chunk's newest closes that chunk first."""
        if log_time < self._chunk_max_log:
            self.order_breaks += 1
            self.flush()
        if log_time > self._chunk_max_log:
            self._chunk_max_log = log_time
        seq = self._seq[channel_id] + 1
        self._seq[channel_id] = seq
        try:
            self._writer.add_message(
                channel_id=channel_id,
                log_time=int(log_time),
                data=data,
                publish_time=int(publish_time),
                sequence=seq & 0xFFFFFFFF,
            )
        except OSError as exc:
            raise RecorderWriteError(f"writing {self.path} failed: {exc.strerror or exc}") from exc
        self._topics[channel_id].message_count += 1
        if self._start_ns is None or log_time < self._start_ns:
            self._start_ns = int(log_time)
        if log_time > self._end_ns:
            self._end_ns = int(log_time)
        self._unflushed += 1
        self.flush_if_due()

    def flush_if_due(self, now: float | None = None) -> bool:
        """Close the open chunk if it is older than ``chunk_interval``; check free space."""
        now = self._clock() if now is None else now
        flushed = False
        if self._unflushed and now - self._last_flush >= self.chunk_interval:
            self.flush()
            flushed = True
        elif not self._unflushed:
            self._last_flush = now
        if self._is_regular and now - self._last_space_check >= 1.0:
            self._last_space_check = now
            free = free_bytes(self.path.parent)
            if free < self.min_free_bytes // 4:
                raise RecorderWriteError(
                    f"free space on {self.path.parent} fell to {free / 1e6:.1f} MB "
                    f"(floor {self.min_free_bytes / 4e6:.1f} MB): stopping the recording"
                )
        return flushed

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the kernel."""
        try:
            self._writer.flush()
        except OSError as exc:
            raise RecorderWriteError(f"writing {self.path} failed: {exc.strerror or exc}") from exc
        self._unflushed = 0
        self._chunk_max_log = -1
        self._last_flush = self._clock()

    @property
    def message_counts(self) -> dict[str, int]:
        return {t.name: t.message_count for t in self._topics.values()}

    def close(self, custom_data: dict[str, str] | None = None) -> dict[str, int]:
        """Finalize: last chunk, ``rosbag2`` metadata record, summary, statistics; fsync."""
        if self.closed:
            return self.message_counts
        self.closed = True
        start = self._start_ns or 0
        meta = rosbag2_metadata.bag_metadata(
            relative_path=self.path.name,
            topics=list(self._topics.values()),
            start_ns=start,
            end_ns=self._end_ns or start,
            custom_data=custom_data,
        )
        try:
            self._writer.add_metadata(
                "rosbag2",
                {
                    "serialized_metadata": rosbag2_metadata.serialize(meta),
                    "ros_distro": rosbag2_metadata.ROS_DISTRO,
                },
            )
            self._writer.finish()
            self._file.flush()
            if self._is_regular:
                os.fsync(self._file.fileno())
        except OSError as exc:
            msg = f"finalizing {self.path} failed: {exc.strerror or exc}"
            raise RecorderWriteError(msg) from exc
        finally:
            with contextlib.suppress(OSError):
                self._file.close()
        return self.message_counts
