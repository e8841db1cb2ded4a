"""Integrity checks of a recorded rig bag, read with the independent reader (``mcap`` and
``mcap-ros2-support``), not with the project's own bag code (issue 9, items 2 and 3).

* :func:`chunk_order`: log-time order inside every chunk (each chunk record is decompressed
  and walked in file order: what a streaming reader sees);
* :func:`stamp_clock`: every ``header.stamp`` against the latest ``/clock`` at the message's
  log time;
* :func:`command_accounting`: the command messages in the bag against the sim's own counters
  (``RigDiagnostics.commands_accepted`` / ``commands_rejected``).

``python -m tests.bag.integrity BAG`` prints all three (used on the demo bag).
"""

from __future__ import annotations

import json
import os
import sys
from collections import Counter
from dataclasses import dataclass
from typing import Any

from mcap.reader import make_reader
from mcap.records import Chunk, Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

COMMAND_TOPICS = ("/clutch_rig/cmd/apply_pressure", "/clutch_rig/cmd/turbine_torque")
DIAGNOSTICS = "/clutch_rig/diagnostics"
CLOCK = "/clock"


@dataclass(frozen=True)
class ChunkOrder:
    index: int
    messages: int
    inversions: int  # messages whose log_time is below an earlier one's in the same chunk
    worst_ns: int  # the largest such step back


def chunk_order(path: str | os.PathLike[str]) -> list[ChunkOrder]:
    out: list[ChunkOrder] = []
    with open(path, "rb") as f:
        for rec in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
            if not isinstance(rec, Chunk):
                continue
            newest, n, inversions, worst = -1, 0, 0, 0
            for inner in breakup_chunk(rec, validate_crc=True):
                if not isinstance(inner, Message):
                    continue
                n += 1
                if inner.log_time < newest:
                    inversions += 1
                    worst = max(worst, newest - inner.log_time)
                newest = max(newest, inner.log_time)
            out.append(ChunkOrder(len(out), n, inversions, worst))
    return out


def _decoded(path: str | os.PathLike[str]) -> Any:
    f = open(path, "rb")
    try:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        yield from reader.iter_decoded_messages(log_time_order=True)
    finally:
        f.close()


def _ns(t: Any) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


@dataclass(frozen=True)
class StampCheck:
    clock_messages: int
    checked: int  # stamped messages with a /clock before them
    before_clock: int  # stamped messages logged before the first /clock
    outside: int  # checked messages more than the tolerance away from /clock
    worst_ns: int  # the largest |stamp - clock|
    worst_by_topic: dict[str, int]


def stamp_clock(path: str | os.PathLike[str], tolerance_ns: int) -> StampCheck:
    """Each message with a ``header.stamp`` against the newest ``/clock`` logged at or before
    its log time (the clock a replay with ``--clock`` would have published by then)."""
    clock: int | None = None
    n_clock = checked = before = outside = 0
    worst: dict[str, int] = {}
    for _schema, channel, _message, msg in _decoded(path):
        if channel.topic == CLOCK:
            clock = _ns(msg.clock)
            n_clock += 1
            continue
        header = getattr(msg, "header", None)
        if header is None:
            continue
        if clock is None:
            before += 1
            continue
        checked += 1
        off = abs(_ns(header.stamp) - clock)
        outside += off > tolerance_ns
        worst[channel.topic] = max(worst.get(channel.topic, 0), off)
    return StampCheck(n_clock, checked, before, outside, max(worst.values(), default=0), worst)


@dataclass(frozen=True)
class CommandAccounting:
    bag_commands: dict[str, int]  # per command topic, the whole bag
    sim_total: int  # the sim's last diagnostics: accepted + rejected
    first_command_ns: int | None  # log time of the first command in the bag
    window_start_ns: int  # log time of the diagnostics message that opens the window
    bag_in_window: int  # commands logged after window_start_ns up to the last diagnostics
    sim_in_window: int  # the sim's accepted + rejected over the same diagnostics interval
    all_matched_ns: int | None  # the recorder's "all rig topics matched" time, from custom_data

    @property
    def difference(self) -> int:
        return self.bag_in_window - self.sim_in_window


def _custom_data(path: str | os.PathLike[str]) -> dict[str, str]:
    import yaml

    with open(path, "rb") as f:
        for rec in StreamReader(f).records:
            if isinstance(rec, Metadata) and rec.name == "rosbag2":
                doc = yaml.safe_load(rec.metadata["serialized_metadata"])
                return dict(doc["rosbag2_bagfile_information"].get("custom_data") or {})
    return {}


def command_accounting(path: str | os.PathLike[str]) -> CommandAccounting:
    """The commands the recorder logged against the ones the sim took, over the window from the
    first diagnostics message *published* after the first recorded command to the last
    diagnostics message (both ends by the recorder's log time).

    The sim counts a command when its intake takes it, and publishes the count in its next
    diagnostics (10 Hz); the recorder logs the same command when it receives it.  So over a
    window between two diagnostics messages the counts agree up to the commands in flight at
    the window's ends: none at the end of a run that finishes (the controller only answers
    state messages, and the last diagnostics follows the last state), a few at its start.
    """
    diags: list[tuple[int, int, int]] = []  # (log_time, publish_time, accepted + rejected)
    cmds: list[int] = []
    per_topic: Counter[str] = Counter()
    for _schema, channel, message, msg in _decoded(path):
        if channel.topic in COMMAND_TOPICS:
            cmds.append(message.log_time)
            per_topic[channel.topic] += 1
        elif channel.topic == DIAGNOSTICS:
            diags.append((message.log_time, message.publish_time,
                          int(msg.commands_accepted) + int(msg.commands_rejected)))
    if not diags:
        raise AssertionError(f"{path}: no diagnostics recorded")
    first = min(cmds) if cmds else None
    start = next((d for d in diags if first is not None and d[1] > first), diags[0])
    end = max(diags, key=lambda d: d[0])
    bag_in = sum(1 for t in cmds if start[0] < t <= end[0])
    matched = _custom_data(path).get("clutch_rig.all_topics_matched_ns") or ""
    return CommandAccounting(
        bag_commands={t: per_topic[t] for t in COMMAND_TOPICS},
        sim_total=end[2],
        first_command_ns=first,
        window_start_ns=start[0],
        bag_in_window=bag_in,
        sim_in_window=end[2] - start[2],
        all_matched_ns=int(matched) if matched else None,
    )


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m tests.bag.integrity BAG.mcap", file=sys.stderr)
        return 2
    bag = argv[0]
    chunks = chunk_order(bag)
    stamps = stamp_clock(bag, 1_000_000)
    acc = command_accounting(bag)
    print(json.dumps({
        "chunks": len(chunks),
        "chunks_with_inversions": sum(c.inversions > 0 for c in chunks),
        "inversions": sum(c.inversions for c in chunks),
        "worst_inversion_ms": max((c.worst_ns for c in chunks), default=0) / 1e6,
        "stamps": {**stamps.__dict__, "worst_ms": stamps.worst_ns / 1e6},
        "commands": {**acc.__dict__, "difference": acc.difference},
    }, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
