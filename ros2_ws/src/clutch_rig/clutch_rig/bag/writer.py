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
* zstd chunks (level 1; ``compression`` ``lz4`` or ``none`` on request) with message indexes,
  statistics and summary, plus a ``rosbag2`` metadata record whose ``serialized_metadata`` is the
  rosbag2 ``metadata.yaml`` document; the records themselves are laid out by
  :class:`.mcap_file.McapFile`.

Chunks are closed by size (``chunk_size``, checked once per :meth:`BagWriter.write_batch`, after
the batch is appended: a chunk can exceed ``chunk_size`` by up to one batch, i.e. one recorder
pass) and by time (``chunk_interval``, checked after every batch and by
:meth:`BagWriter.flush_if_due`, which the recorder also calls between its passes); each closed
chunk is handed to the kernel at once. A killed recorder therefore loses the open chunk (at most
``chunk_interval`` of messages), plus what it had not yet written: the messages held back for
log-time order (the recorder's 20 ms window, :class:`LogTimeOrder`) and the pass in flight.
:meth:`BagWriter.write_batch` takes a pass's messages at once (the recorder's path);
:meth:`BagWriter.write` one.
"""

from __future__ import annotations

import bisect
import contextlib
import operator
import os
import stat
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

from ..errors import RecorderStartError, RecorderWriteError
from . import qos as qos_yaml
from . import rosbag2_metadata
from .mcap_file import COMPRESSIONS, McapFile
from .schema import message_definition, schema_name

LIBRARY = "clutch_rig recorder"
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


#: the log time of a held ``(channel_id, log_time, publish_time, data)``
_log_time = operator.itemgetter(1)
_publish_time = operator.itemgetter(2)
#: MCAP times are uint64 nanoseconds (mcap.dev/spec, Message)
_U64 = 1 << 64


def _out_of_range(batch: list[tuple[int, int, int, bytes]]) -> int:
    """How many messages of ``batch`` have a log or publish time MCAP cannot hold (two
    ``min``/``max`` scans; the per-message count only when one is out)."""
    if not batch:
        return 0
    logs = list(map(_log_time, batch))
    pubs = list(map(_publish_time, batch))
    if min(logs) >= 0 and min(pubs) >= 0 and max(logs) < _U64 and max(pubs) < _U64:
        return 0
    return sum(1 for m in batch if not (0 <= m[1] < _U64 and 0 <= m[2] < _U64))


def _bad_first(batch: list[tuple[int, int, int, bytes]]) -> str:
    """The first message of ``batch`` with a time MCAP cannot hold, for the error text."""
    for cid, log_time, publish_time, _data in batch:
        if not (0 <= log_time < _U64 and 0 <= publish_time < _U64):
            return f"{cid}, log time {log_time}, publish time {publish_time}"
    return "none"


class LogTimeOrder:
    """Merges messages taken from several subscriptions into log-time order.

    A recorder takes one subscription after the other, so a pass can take a message of one topic
    that was received after a message of another topic that it only takes in its next pass.
    Messages are pushed as taken and released only once no earlier one can still turn up: those
    received at least ``holdback_ns`` before the start of the current pass (every message the
    middleware had received by then is taken during that pass).  Released messages come out in
    ``(log_time, push order)`` order.

    Held messages are one list of ``(channel_id, log_time, publish_time, data)`` in push order;
    a release sorts it by log time (a stable sort: equal log times keep their push order; what a
    pass adds is one ascending run per subscription after the sorted rest, which the sort merges
    in linear time) and cuts it where the log times pass the limit.
    """

    def __init__(self, holdback_ns: int) -> None:
        if holdback_ns < 0:
            raise ValueError(f"holdback_ns must be >= 0, got {holdback_ns}")
        self.holdback_ns = int(holdback_ns)
        self._held: list[tuple[int, int, int, bytes]] = []

    def __len__(self) -> int:
        return len(self._held)

    def push(self, log_time: int, channel_id: int, publish_time: int, data: bytes) -> None:
        self._held.append((channel_id, log_time, publish_time, data))

    def extend(self, messages: list[tuple[int, int, int, bytes]]) -> None:
        """Push ``(channel_id, log_time, publish_time, data)`` messages, in the order taken."""
        self._held.extend(messages)

    def release(self, pass_start_ns: int | None) -> list[tuple[int, int, int, bytes]]:
        """``(channel_id, log_time, publish_time, data)`` of every message received at or before
        ``pass_start_ns - holdback_ns``, oldest first (``None``: everything held)."""
        held = self._held
        if not held:
            return []
        held.sort(key=_log_time)
        if pass_start_ns is None:
            self._held = []
            return held
        k = bisect.bisect_right(held, pass_start_ns - self.holdback_ns, key=_log_time)
        out = held[:k]
        del held[:k]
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
        compression: str = "zstd",
        compression_level: int | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise RecorderStartError(
                f"compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}")
        self.path = Path(path).absolute()
        self.min_free_bytes = int(min_free_bytes)
        self.chunk_interval = float(chunk_interval)
        self.chunk_size = int(chunk_size)
        self._clock = clock
        self._file = _open_checked(self.path, overwrite, self.min_free_bytes)
        self._mcap = McapFile(self._file, compression, compression_level)
        try:
            self._mcap.start(profile="ros2", library=LIBRARY)
            self._mcap.flush()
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
        self._last_flush = self._clock()
        self._last_space_check = self._last_flush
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
        profiles = list(offered_qos_profiles or [])
        try:
            if sname not in self._schemas:
                text = message_definition(sname)
                self._schemas[sname] = self._mcap.add_schema(sname, "ros2msg",
                                                             text.encode("utf-8"))
            cid = self._mcap.add_channel(topic, "cdr", self._schemas[sname], {
                "offered_qos_profiles": qos_yaml.profiles_to_yaml(profiles),
                "topic_type_hash": type_hash,
            })
        except OSError as exc:
            raise RecorderWriteError(f"writing {self.path} failed: {exc.strerror or exc}") from exc
        self._topics[cid] = rosbag2_metadata.TopicInfo(
            name=topic, type=sname, offered_qos_profiles=profiles, type_description_hash=type_hash
        )
        self._by_topic[topic] = cid
        return cid

    # -- messages --------------------------------------------------------------------------
    def write(self, channel_id: int, log_time: int, publish_time: int, data: bytes) -> None:
        """Append one message; one older than the open chunk's newest closes that chunk first."""
        self.write_batch([(channel_id, int(log_time), int(publish_time), data)])

    def write_batch(self, batch: list[tuple[int, int, int, bytes]]) -> None:
        """Append ``(channel_id, log_time, publish_time, data)`` messages in the order given
        (in log-time order, as :meth:`LogTimeOrder.release` gives them); wherever a log time goes
        back, the open chunk is closed first, so that no chunk ever holds an inversion."""
        mcap = self._mcap
        bad = _out_of_range(batch)
        if bad:
            # write the rest, then refuse: a time outside uint64 cannot be encoded (it would
            # raise struct.error half-way through a message) and loses only itself
            good = [m for m in batch if 0 <= m[1] < _U64 and 0 <= m[2] < _U64]
            if good:
                self.write_batch(good)
            raise RecorderWriteError(
                f"{bad} message(s) not written to {self.path}: log/publish time outside "
                f"0..2**64-1 ns (first: channel {_bad_first(batch)})")
        try:
            done = mcap.add_messages(batch)
            while done < len(batch):  # a message older than the open chunk's newest
                self.order_breaks += 1
                self.flush()
                done += mcap.add_messages(batch[done:])
            if mcap.chunk_bytes >= self.chunk_size:
                self._close_chunk()
        except OSError as exc:
            raise RecorderWriteError(f"writing {self.path} failed: {exc.strerror or exc}") from exc
        self.flush_if_due()

    def flush_if_due(self, now: float | None = None) -> bool:
        """Close the open chunk if it is older than ``chunk_interval``; check free space."""
        now = self._clock() if now is None else now
        flushed = False
        if self._mcap.chunk_messages and now - self._last_flush >= self.chunk_interval:
            self.flush()
            flushed = True
        elif not self._mcap.chunk_messages:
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

    def _close_chunk(self) -> None:
        self._mcap.close_chunk()
        self._mcap.flush()

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the kernel."""
        try:
            self._close_chunk()
        except OSError as exc:
            raise RecorderWriteError(f"writing {self.path} failed: {exc.strerror or exc}") from exc
        self._last_flush = self._clock()

    @property
    def message_counts(self) -> dict[str, int]:
        counts = self._mcap.counts
        return {t.name: counts[cid] for cid, t in self._topics.items()}

    def close(self, custom_data: dict[str, str] | None = None) -> dict[str, int]:
        """Finalize: last chunk, ``rosbag2`` metadata record, summary, statistics; fsync."""
        if self.closed:
            return self.message_counts
        self.closed = True
        mcap = self._mcap
        for cid, topic in self._topics.items():
            topic.message_count = mcap.counts[cid]
        start = max(mcap.message_start, 0)
        meta = rosbag2_metadata.bag_metadata(
            relative_path=self.path.name,
            topics=list(self._topics.values()),
            start_ns=start,
            end_ns=max(mcap.message_end, start),
            custom_data=custom_data,
        )
        try:
            mcap.close_chunk()
            mcap.add_metadata(
                "rosbag2",
                {
                    "serialized_metadata": rosbag2_metadata.serialize(meta),
                    "ros_distro": rosbag2_metadata.ROS_DISTRO,
                },
            )
            mcap.finish()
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
