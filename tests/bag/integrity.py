"""Integrity checks of a recorded rig bag, read with the independent reader (``mcap`` and
``mcap-ros2-support``), not with the project's own bag code (issue 9, items 2 and 3).

* :func:`chunk_order`: log-time order inside every chunk (each chunk record is decompressed
  and walked in file order: what a streaming reader sees);
* :func:`stamp_clock`: every ``header.stamp`` against the latest ``/clock`` before the message,
  per topic;
* :func:`command_accounting`: the command messages in the bag against the sim's own counters
  (``RigDiagnostics.commands_accepted`` / ``commands_rejected`` / ``commands_dropped``).

``python -m tests.bag.integrity BAG`` prints all three (used on the demo bag).
"""

from __future__ import annotations

import bisect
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
STATE = "/clutch_rig/state"
CLOCK = "/clock"
#: what the sim publishes in the same loop period as /clock, with that period's stamp
SIM_TOPICS = (STATE, "/clutch_rig/friction", "/clutch_rig/events", DIAGNOSTICS)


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
class TopicStamps:
    """``header.stamp`` against ``/clock``: by default the newest ``/clock`` *published* before
    the message (source timestamps: one clock, in publication order), and -- reported -- the
    newest one *logged* before it (reception: a reliable ``/clock`` sample the transport had to
    resend holds the later ones back by ~100 ms while best-effort topics flow on)."""

    messages: int  # stamped messages with a /clock published before them
    before_clock: int  # stamped messages published before the first /clock
    ahead_ns: int  # the largest stamp - clock (a stamp in the future of /clock), >= 0
    behind_ns: int  # the largest clock - stamp, >= 0
    behind_p99_ns: int
    log_ahead_ns: int  # the same two against the /clock logged before the message
    log_behind_ns: int
    unanswered: int  # commands stamped later than every recorded state published before them
    first_ns: int  # the smallest and largest stamp
    last_ns: int

    @property
    def worst_ns(self) -> int:
        return max(self.ahead_ns, self.behind_ns)


def _newest_before(times: list[int], values: list[int], t: int) -> int | None:
    k = bisect.bisect_right(times, t)
    return values[k - 1] if k else None


def stamp_clock(path: str | os.PathLike[str]) -> dict[str, TopicStamps]:
    """Per topic, each message's ``header.stamp`` against ``/clock`` (see :class:`TopicStamps`).

    For the command topics it also counts the commands stamped later than the newest state
    published before them: the controller stamps a command with the stamp of the state it
    answers, which it can only have received if it was published before."""
    clocks_pub: list[tuple[int, int]] = []
    clocks_log: list[tuple[int, int]] = []
    stamped: list[tuple[str, int, int, int]] = []  # (topic, publish_time, log_time, stamp)
    for _schema, channel, message, msg in _decoded(path):
        if channel.topic == CLOCK:
            clocks_pub.append((message.publish_time, _ns(msg.clock)))
            clocks_log.append((message.log_time, _ns(msg.clock)))
            continue
        header = getattr(msg, "header", None)
        if header is not None:
            stamped.append((channel.topic, message.publish_time, message.log_time,
                            _ns(header.stamp)))

    def newest(pairs: list[tuple[int, int]]) -> tuple[list[int], list[int]]:
        pairs = sorted(pairs)
        return [t for t, _c in pairs], [c for _t, c in pairs]

    pub_t, pub_c = newest(clocks_pub)
    log_t, log_c = newest(clocks_log)
    state_t, state_s = newest([(p, st) for topic, p, _l, st in stamped if topic == STATE])
    for k in range(1, len(state_s)):
        state_s[k] = max(state_s[k], state_s[k - 1])  # newest sim time published so far
    offsets: dict[str, list[int]] = {}
    log_offsets: dict[str, list[int]] = {}
    before: Counter[str] = Counter()
    unanswered: Counter[str] = Counter()
    for topic, pub, log_time, stamp in stamped:
        if topic in COMMAND_TOPICS:
            answered = _newest_before(state_t, state_s, pub)
            if answered is not None and stamp > answered:
                unanswered[topic] += 1
        clock = _newest_before(pub_t, pub_c, pub)
        if clock is None:
            before[topic] += 1
            continue
        offsets.setdefault(topic, []).append(clock - stamp)
        clock_log = _newest_before(log_t, log_c, log_time)
        if clock_log is not None:
            log_offsets.setdefault(topic, []).append(clock_log - stamp)
    out: dict[str, TopicStamps] = {}
    extremes: dict[str, tuple[int, int]] = {}
    for topic, _p, _l, stamp in stamped:
        lo, hi = extremes.get(topic, (stamp, stamp))
        extremes[topic] = (min(lo, stamp), max(hi, stamp))
    for topic in sorted(set(offsets) | set(before)):
        off = sorted(offsets.get(topic, []))
        loff = log_offsets.get(topic, [])
        out[topic] = TopicStamps(
            messages=len(off),
            before_clock=before[topic],
            ahead_ns=max(0, -off[0]) if off else 0,
            behind_ns=max(0, off[-1]) if off else 0,
            behind_p99_ns=max(0, off[min(len(off) - 1, int(0.99 * len(off)))]) if off else 0,
            log_ahead_ns=max(0, -min(loff)) if loff else 0,
            log_behind_ns=max(0, max(loff)) if loff else 0,
            unanswered=unanswered[topic],
            first_ns=extremes[topic][0],
            last_ns=extremes[topic][1],
        )
    return out


def stamps_by_topic(path: str | os.PathLike[str]) -> dict[str, set[int]]:
    """Per topic, the set of stamps [ns] in the bag: ``/clock``'s clock, others' header stamp."""
    out: dict[str, set[int]] = {}
    for _schema, channel, _message, msg in _decoded(path):
        if channel.topic == CLOCK:
            out.setdefault(CLOCK, set()).add(_ns(msg.clock))
        elif getattr(msg, "header", None) is not None:
            out.setdefault(channel.topic, set()).add(_ns(msg.header.stamp))
    return out


def clock_messages(path: str | os.PathLike[str]) -> int:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        raise AssertionError(f"{path}: no summary")
    ids = [c.id for c in summary.channels.values() if c.topic == CLOCK]
    return sum(summary.statistics.channel_message_counts.get(i, 0) for i in ids) \
        if summary.statistics else 0


@dataclass(frozen=True)
class CommandAccounting:
    bag_commands: dict[str, int]  # per command topic, the whole bag
    sim_total: int  # the sim's last diagnostics: accepted + rejected
    first_command_ns: int | None  # publish time of the first command in the bag
    window: tuple[int, int]  # publish times of the two diagnostics messages bounding it
    bag_in_window: int  # recorded commands published inside the window
    sim_in_window: int  # the sim's accepted + rejected + dropped over the same two diagnostics
    in_flight: int  # recorded commands published within one worst transit before either end
    worst_transit_ns: int  # the largest log_time - publish_time of a recorded command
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
    """The commands the recorder logged against the ones the sim took, between two of the sim's
    diagnostics messages: the first one published after the first recorded command (from then
    on the recorder has every command: reliable, in order) and the last one.

    Both sides by source timestamps (publish times: one clock, causal across processes).  The
    sim counts a command when its intake takes it and reports the count in its next diagnostics
    (10 Hz), so the two counts agree up to the commands in flight at the window's two ends --
    published before a diagnostics message, taken by the sim after it.  ``in_flight`` bounds
    those from the data: recorded commands published within one worst transit time (as the
    recorder saw it) before either end.
    """
    diags: list[tuple[int, int]] = []  # (publish_time, accepted + rejected)
    cmds: list[tuple[int, int]] = []  # (publish_time, log_time)
    per_topic: Counter[str] = Counter()
    for _schema, channel, message, msg in _decoded(path):
        if channel.topic in COMMAND_TOPICS:
            cmds.append((message.publish_time, message.log_time))
            per_topic[channel.topic] += 1
        elif channel.topic == DIAGNOSTICS:
            # every command the sim took: accepted, rejected, or dropped beyond its per-period
            # budget (bounded ingress, issue 11)
            diags.append((message.publish_time,
                          int(msg.commands_accepted) + int(msg.commands_rejected)
                          + int(msg.commands_dropped)))
    if not diags:
        raise AssertionError(f"{path}: no diagnostics recorded")
    diags.sort()
    first = min(p for p, _l in cmds) if cmds else None
    start = next((d for d in diags if first is not None and d[0] > first), diags[0])
    end = diags[-1]
    transit = max((lt - p for p, lt in cmds), default=0)
    bag_in = sum(1 for p, _l in cmds if start[0] < p <= end[0])
    in_flight = sum(1 for p, _l in cmds
                    if any(edge - transit < p <= edge for edge in (start[0], end[0])))
    matched = _custom_data(path).get("clutch_rig.all_topics_matched_ns") or ""
    return CommandAccounting(
        bag_commands={t: per_topic[t] for t in COMMAND_TOPICS},
        sim_total=end[1],
        first_command_ns=first,
        window=(start[0], end[0]),
        bag_in_window=bag_in,
        sim_in_window=end[1] - start[1],
        in_flight=in_flight,
        worst_transit_ns=transit,
        all_matched_ns=int(matched) if matched else None,
    )


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m tests.bag.integrity BAG.mcap", file=sys.stderr)
        return 2
    bag = argv[0]
    chunks = chunk_order(bag)
    stamps = stamp_clock(bag)
    acc = command_accounting(bag)
    print(json.dumps({
        "chunks": len(chunks),
        "chunks_with_inversions": sum(c.inversions > 0 for c in chunks),
        "inversions": sum(c.inversions for c in chunks),
        "worst_inversion_ms": max((c.worst_ns for c in chunks), default=0) / 1e6,
        "clock_messages": clock_messages(bag),
        "stamps": {t: {**v.__dict__, "worst_ms": v.worst_ns / 1e6} for t, v in stamps.items()},
        "commands": {**acc.__dict__, "difference": acc.difference},
    }, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
