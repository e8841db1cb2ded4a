"""Recorder node: ``record -o PATH.mcap [topics...]`` writes the rig's topics to MCAP.

Without topics it records every ``/clutch_rig/...`` topic and ``/clock``, discovering them by graph
introspection while it runs.  Messages are taken raw (``raw=True``) and written as the serialized
CDR bytes they arrived as; see :mod:`clutch_rig.bag.writer` for what the file contains.  The
subscriptions are polled (every ``--poll-period`` when idle) rather than run by an executor, which
keeps the recorder's CPU cost per message low; the time stamps come from the middleware.

SIGINT / SIGTERM: stop taking new work, drain what the middleware has already received, finalize
the file (summary, statistics, rosbag2 metadata) and exit 0.  A file that cannot be written (no
such directory, not writable, existing file without ``--overwrite``, too little free space, a test
write failing) is refused at start with exit code 2; a write failure while recording ends the run
with a clear error and exit code 3 after finalizing what it can.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import Any

from clutch_rig.bag.qos import INFINITE_NS


# -- rclpy helpers (also used by replay); rclpy is imported inside, on use ------------------
def qos_to_dict(q: Any) -> dict[str, Any]:
    """rclpy QoSProfile -> plain dict (rmw enum integers, durations in ns)."""

    def ns(d: Any) -> int:
        return min(int(d.nanoseconds), INFINITE_NS)

    return {
        "history": int(q.history),
        "depth": int(q.depth),
        "reliability": int(q.reliability),
        "durability": int(q.durability),
        "deadline": ns(q.deadline),
        "lifespan": ns(q.lifespan),
        "liveliness": int(q.liveliness),
        "liveliness_lease_duration": ns(q.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions),
    }


def _duration(ns: int) -> Any:
    from rclpy.duration import Duration, Infinite

    if ns >= INFINITE_NS:
        return Infinite
    return Duration(nanoseconds=max(0, ns))


def dict_to_qos(p: dict[str, Any], min_depth: int = 100) -> Any:
    """A publisher profile offering what was recorded (history/depth are local buffering only)."""
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    reliability = p["reliability"] if p["reliability"] in (1, 2) else 1
    durability = p["durability"] if p["durability"] in (1, 2) else 2
    liveliness = p["liveliness"] if p["liveliness"] in (1, 3) else 1
    depth = max(int(p.get("depth", 0)), min_depth)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy(reliability),
        durability=DurabilityPolicy(durability),
        deadline=_duration(p["deadline"]),
        lifespan=_duration(p["lifespan"]),
        liveliness=LivelinessPolicy(liveliness),
        liveliness_lease_duration=_duration(p["liveliness_lease_duration"]),
        avoid_ros_namespace_conventions=p["avoid_ros_namespace_conventions"],
    )


def request_qos_for_offers(offers: list[Any], depth: int = 1000) -> Any:
    """rosbag2's rule: reliable / transient-local only if every publisher offers it."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = bool(offers) and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    transient = bool(offers) and all(
        o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


def import_message_type(type_name: str) -> Any:
    import importlib

    from clutch_rig.bag.schema import normalize_type_name

    pkg, name = normalize_type_name(type_name)
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


DEFAULT_PREFIX = "/clutch_rig/"
EXTRA_TOPICS = ("/clock",)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="record", description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", required=True, help="output file (.mcap)")
    p.add_argument("topics", nargs="*", help="topics to record (default: all rig topics)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.add_argument(
        "--chunk-interval", type=float, default=0.5,
        help="close the open chunk after this many seconds (default 0.5; a crash loses <= this)",
    )
    p.add_argument("--chunk-size", type=int, default=1024 * 1024, help="chunk size limit [bytes]")
    p.add_argument(
        "--min-free-mb", type=float, default=64.0,
        help="refuse to start below this much free disk space (default 64 MB)",
    )
    p.add_argument(
        "--discovery-period", type=float, default=0.2, help="graph poll period [s] (default 0.2)"
    )
    p.add_argument("--depth", type=int, default=1000, help="subscription history depth")
    p.add_argument(
        "--poll-period", type=float, default=0.002,
        help="sleep between polls of the subscriptions when idle [s] (default 0.002)",
    )
    p.add_argument("--quiet", action="store_true")
    return p


def _wanted(topic: str, explicit: set[str] | None) -> bool:
    if explicit is not None:
        return topic in explicit
    return topic.startswith(DEFAULT_PREFIX) or topic in EXTRA_TOPICS


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    from clutch_rig.bag.schema import installed_type_hash
    from clutch_rig.bag.writer import BagWriter, RecorderStartError, RecorderWriteError

    raw_argv = sys.argv if argv is None else ["record", *argv]
    args = build_parser().parse_args(remove_ros_args(raw_argv)[1:])
    explicit = {t if t.startswith("/") else "/" + t for t in args.topics} or None

    def log(msg: str) -> None:
        if not args.quiet:
            print(f"[record] {msg}", file=sys.stderr, flush=True)

    try:
        writer = BagWriter(
            args.output,
            overwrite=args.overwrite,
            min_free_bytes=int(args.min_free_mb * 1e6),
            chunk_interval=args.chunk_interval,
            chunk_size=args.chunk_size,
        )
    except RecorderStartError as exc:
        print(f"[record] error: {exc}", file=sys.stderr, flush=True)
        return 2

    stop: dict[str, Any] = {"requested": False, "signal": None}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["requested"] = True
        stop["signal"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    rclpy.init(args=raw_argv, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("clutch_rig_recorder")
    failure: dict[str, str | None] = {"error": None}
    subs: dict[str, Any] = {}
    active: list[tuple[int, Any]] = []  # (channel id, subscription)

    def ignore(_msg: Any, _info: Any) -> None:  # never called: subscriptions are polled
        return None

    def discover() -> None:
        for topic, types in node.get_topic_names_and_types():
            if topic in subs or not _wanted(topic, explicit):
                continue
            infos = node.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # no publisher yet: its QoS is not known
            type_name = types[0]
            if len(types) > 1:
                log(f"warning: {topic} has several types {types}; recording {type_name}")
            infos = [i for i in infos if i.topic_type == type_name] or infos
            try:
                msg_type = import_message_type(type_name)
                hashes = [str(i.topic_type_hash) for i in infos]
                type_hash = next((h for h in hashes if h.startswith("RIHS")), "")
                cid = writer.add_channel(
                    topic,
                    type_name,
                    [qos_to_dict(i.qos_profile) for i in infos],
                    type_hash or installed_type_hash(type_name),
                )
            except Exception as exc:
                log(f"warning: cannot record {topic} ({type_name}): {exc}")
                subs[topic] = None
                continue
            qos = request_qos_for_offers([i.qos_profile for i in infos], depth=args.depth)
            sub = node.create_subscription(msg_type, topic, ignore, qos, raw=True)
            subs[topic] = sub
            active.append((cid, sub))
            log(f"recording {topic} [{type_name}] ({qos.reliability.name.lower()})")

    def drain() -> int:
        """Take every message the middleware holds for each subscription and write it.

        The subscriptions are polled instead of run through an rclpy executor: a wait-set
        round trip per message is most of rclpy's per-message cost.  ``log_time`` is the
        middleware's reception timestamp, so the poll period does not affect it."""
        n = 0
        write = writer.write
        for cid, sub in active:
            handle = sub.handle
            for _ in range(args.depth):
                with handle:
                    taken = handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                data, info = taken
                write(cid, info["received_timestamp"], info["source_timestamp"], data)
                n += 1
        return n

    log(f"writing {writer.path}" + (f" (topics {sorted(explicit)})" if explicit else ""))
    next_discovery = 0.0
    try:
        while not stop["requested"]:
            now = time.monotonic()
            if now >= next_discovery:
                discover()
                next_discovery = now + args.discovery_period
            if drain() == 0:
                time.sleep(args.poll_period)
            writer.flush_if_due()
        # Stop requested: take what the middleware has already received, then finalize.
        idle_since = time.monotonic()
        while time.monotonic() - idle_since < 0.2:
            if drain():
                idle_since = time.monotonic()
            else:
                time.sleep(0.01)
    except RecorderWriteError as exc:
        failure["error"] = str(exc)
    code = 0
    try:
        counts = writer.close()
        log(f"closed {writer.path}: {sum(counts.values())} messages " + str(counts))
    except RecorderWriteError as exc:
        failure["error"] = failure["error"] or str(exc)
    if failure["error"] is not None:
        print(f"[record] error: {failure['error']}", file=sys.stderr, flush=True)
        code = 3
    node.destroy_node()
    rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
