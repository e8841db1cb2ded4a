"""Recorder node: ``record -o PATH.mcap [topics...]`` writes the rig's topics to MCAP.

The node is ``record`` in the rig's namespace (``/clutch_rig`` unless remapped with
``--ros-args -r __ns:=/other``). Without topics it records every topic under its namespace,
``/clock``, ``/rosout`` and ``/diagnostics``.  The rig's own topics (:data:`KNOWN_TOPICS`, relative
to the namespace: the sim's state, friction, events and diagnostics, the two command topics,
``/clock``, ``/rosout``) are subscribed at start with their known types and a QoS
that matches what the rig's publishers offer, so nothing is lost while discovery catches up;
graph introspection adds any other topic while it runs.  Once every known topic has a matched
publisher the recorder logs ``all N rig topics matched`` (and ``matched TOPIC: K publisher(s)``
whenever a count changes, ``first message on TOPIC`` once per topic): starters wait for that line
before they start the shift.  Messages are taken raw and written as the serialized CDR bytes they
arrived as, merged across topics into log-time order (:class:`clutch_rig.bag.writer.LogTimeOrder`);
see :mod:`clutch_rig.bag.writer` for what the file contains.  The time stamps come from the
middleware.

Cost (issue 11: within 10 % of a core at the rig's ~5 100 messages/s, joint_states at the
sim's default 100 Hz, params/sim.yaml): the subscriptions are polled every ``--poll-period``
(50 ms) rather than run by an executor (no wake-up per message);
a pass takes everything waiting, one ``rcl_take_serialized_message`` per message through ctypes
(:class:`DirectTake`, without the dict rclpy builds per message; ``--take rclpy`` is rclpy's
take), and hands the pass to the log-time merge and the bag as one list; the bag lays out each
message with one ``struct`` pack and compresses whole chunks (zstd level 1). What is left per
message is mostly Fast DDS's shared-memory receive thread, woken once per message
(``scripts/bench recorder`` prints the recorder's CPU per thread).

Incompatible QoS or types on any of its subscriptions are logged and counted
(:mod:`.endpoint_events`, polled at the discovery period); the counts go into the bag's
rosbag2 ``custom_data``.

Fast DDS (unless configured by XML already): the recorder's participant gets a shared-memory
receive port ``--shm-port-queue`` messages deep (65536; Fast DDS's 512 filled in ~0.1 s at the
rig's rates, and a recorder stalled longer lost best-effort messages whatever its readers' depth)
and a participant lease of ``--lease`` s (3; Fast DDS's 20 s kept the rig's writers serving a
SIGKILLed recorder for 20 s), see :func:`deep_receive_port`. After a stall of the process
beyond that lease the recording loop re-announces the node, so that peers list it again
(:class:`~clutch_rig.nodes.reannounce.Reannounce`).

SIGINT / SIGTERM: stop taking new work, drain what the middleware has already received (for at
most ``FINAL_DRAIN_S`` while publishers go on publishing), finalize
the file (summary, statistics, rosbag2 metadata) and exit 0.  Bad arguments and a file that cannot
be written (no such directory, not writable, existing file without ``--overwrite``, too little free
space, a test write failing) are refused at start with one line and exit code 2; a write failure
while recording ends the run with a clear error and exit code 3 after finalizing what it can.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NoReturn

from clutch_rig.bag.qos import INFINITE_NS
from clutch_rig.nodes.rcl_take import TAKE_FAILED as _TAKE_FAILED
from clutch_rig.nodes.rcl_take import DirectTake
from clutch_rig.nodes.rcl_take import loaded as _loaded  # noqa: F401 (the tests' name)
from clutch_rig.nodes.transport import SHM_PORT_QUEUE, rig_transport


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



NODE = "record"
#: recorded besides the topics under the node's namespace (found by discovery)
EXTRA_TOPICS = ("/clock", "/rosout", "/diagnostics")


@dataclass(frozen=True)
class KnownTopic:
    """A rig topic subscribed at start: its type and the QoS kind its publishers offer."""

    name: str  # relative to the node's namespace, or absolute
    type_name: str
    qos: str  # "sensor" (best effort), "reliable", "latched" (reliable, transient local),
    # "rosout", "clock" (offered reliable, read best effort: requested_profile)

    def resolved(self, namespace: str) -> KnownTopic:
        if self.name.startswith("/"):
            return self
        return KnownTopic(f"{namespace.rstrip('/')}/{self.name}", self.type_name, self.qos)


#: the rig's topics (nodes/sim.py, nodes/shift_controller.py, nodes/qos.py) plus /clock, /rosout
KNOWN_TOPICS = (
    KnownTopic("state", "clutch_msgs/msg/PowertrainState", "sensor"),
    KnownTopic("friction", "clutch_msgs/msg/FrictionElementStates", "sensor"),
    KnownTopic("events", "clutch_msgs/msg/StickSlipEvent", "latched"),
    KnownTopic("diagnostics", "clutch_msgs/msg/RigDiagnostics", "latched"),
    KnownTopic("cmd/apply_pressure", "clutch_msgs/msg/ApplyPressureCommand",
               "reliable"),
    KnownTopic("cmd/turbine_torque", "clutch_msgs/msg/TurbineTorqueCommand",
               "reliable"),
    KnownTopic("/clock", "rosgraph_msgs/msg/Clock", "clock"),
    KnownTopic("/rosout", "rcl_interfaces/msg/Log", "rosout"),
)

#: how long a taken message is held back for messages of other topics received before it
HOLDBACK_NS = 20_000_000
#: after a stop request, the longest the recorder goes on taking messages before it finalizes [s]
FINAL_DRAIN_S = 1.0


def offered_profile(kind: str) -> Any:
    """What the rig's publisher of a known topic offers (channel metadata if the graph has none)."""
    from rclpy.qos import QoSProfile, qos_profile_rosout_default, qos_profile_sensor_data

    from .qos import LATCHED, RELIABLE

    return {"sensor": qos_profile_sensor_data, "reliable": RELIABLE, "latched": LATCHED,
            "clock": QoSProfile(depth=10), "rosout": qos_profile_rosout_default}[kind]


def requested_profile(kind: str, depth: int) -> Any:
    """The recorder's subscription for a known topic: compatible with the rig's publisher, and
    latched topics (events, diagnostics, /rosout) also deliver what was published before.

    ``/clock`` is read best effort, as the state and friction streams and as rclpy's and
    rclcpp's time sources read it (rclcpp's ``ClockQoS``): the sim's ``/clock`` writer stays
    reliable for subscribers that ask for it, but a reliable reader cost that writer ~55 us of
    every 1 ms period on the sim's physics thread (``publish_raw`` p50 ~108 us with one reliable
    and one best-effort reader against ~52 us with two best-effort ones, docs/realtime.md), and
    a best-effort reader also matches a best-effort ``/clock`` publisher. Over shared memory
    it loses a sample only as the state stream would (a stall beyond the readers' depth)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = kind not in ("sensor", "clock")
    latched = kind in ("latched", "rosout")
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(depth, 5000) if kind == "reliable" else depth,  # commands: 0.4 s of 12 kHz
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


#: sleep between two passes over the subscriptions [s]: a batch of ~50 messages per 1 kHz topic.
#: A pass costs ~0.2 ms of CPU even when nothing is waiting (ten takes after a sleep, with cold
#: caches): 1 % of a core at 20 ms, 0.4 % at 50 ms (benchmarks/recorder_bench.py); the readers'
#: --depth of 1000 holds 1 s of a 1 kHz topic, so the period costs 5 % of the stall margin.
POLL_PERIOD = 0.05
#: the recorder participant's lease [s]: how long the rig's writers go on serving a recorder that
#: died without saying goodbye (SIGKILL, a crash) before they drop it (Fast DDS default 20 s)
LEASE_S = 3.0


def deep_receive_port(queue: int, lease: float = LEASE_S) -> tuple[str | None, Any]:
    """Call before ``rclpy.init``: this process's Fast DDS participant with the rig's transport
    (:mod:`.transport`), its shared-memory listening port ``queue`` messages deep, and a
    participant lease of ``lease`` s (announced every third of it).

    Every message another process on this host sends the recorder passes through that one port
    before the middleware's receive thread moves it into the readers' histories; at the rig's
    rates Fast DDS's 512 descriptors are ~0.1 s.

    The lease: a recorder killed without leaving the domain keeps its readers matched by the
    rig's writers until its participant's lease runs out (Fast DDS default 20 s); all that time
    they go on writing into its port. With the port deeper than the lease's worth of messages
    (65536 > 3 s x ~7 kHz) the dead port never fills before the writers drop it.

    Returns (profile path or None, cleanup). Leaves the middleware alone when it is not
    Fast DDS or when Fast DDS is configured by XML already (the user's file wins)."""
    return rig_transport(lease=lease, queue=queue)


class OneLineArgumentParser(argparse.ArgumentParser):
    """argparse that reports a bad command line in one line (``[prog] error: ...``), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"[{self.prog}] error: {message} (see --help)\n")


def parse_command_line(parser: argparse.ArgumentParser, raw_argv: list[str]) -> Any:
    """Parse ``raw_argv`` (with ``argv[0]``) after removing the ROS arguments; malformed
    ``--ros-args`` are a one-line error with exit code 2 like any other bad argument."""
    from rclpy.utilities import remove_ros_args

    try:
        own = remove_ros_args(raw_argv)[1:]
    except Exception as exc:  # rclpy's RCLInvalidROSArgsError
        text = str(exc).strip() or type(exc).__name__
        parser.error(f"bad ROS arguments: {text.split(', at ')[0].splitlines()[0]}")
    return parser.parse_args(own)


def positive_float(text: str) -> float:
    v = _float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    v = _float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(prog="record", description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", required=True, help="output file (.mcap)")
    p.add_argument("topics", nargs="*", help="topics to record (default: all rig topics)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.add_argument(
        "--chunk-interval", type=positive_float, default=0.5,
        help="close the open chunk after this many seconds (default 0.5; a crash loses <= this)",
    )
    p.add_argument("--chunk-size", type=positive_int, default=1024 * 1024,
                   help="chunk size limit [bytes]")
    p.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd",
                   help="chunk compression (default zstd, level 1)")
    p.add_argument("--take", choices=("direct", "rclpy"), default="direct",
                   help="how messages are taken: rcl's serialized take through ctypes "
                        "(default) or rclpy's take_message")
    p.add_argument(
        "--min-free-mb", type=nonnegative_float, default=64.0,
        help="refuse to start below this much free disk space (default 64 MB)",
    )
    p.add_argument("--discovery-period", type=positive_float, default=0.2,
                   help="graph poll period [s] (default 0.2)")
    p.add_argument("--depth", type=positive_int, default=1000, help="subscription history depth")
    p.add_argument(
        "--poll-period", type=positive_float, default=POLL_PERIOD,
        help="sleep between passes over the subscriptions [s] (default "
             f"{POLL_PERIOD:g}; each reader holds --depth messages meanwhile)",
    )
    p.add_argument("--shm-port-queue", type=positive_int, default=SHM_PORT_QUEUE,
                   help="depth of the shared-memory port messages reach the recorder through "
                        f"(default {SHM_PORT_QUEUE}; Fast DDS's own is 512)")
    p.add_argument("--lease", type=positive_float, default=LEASE_S,
                   help="participant lease [s]: how long the rig serves a recorder that died "
                        f"without leaving (default {LEASE_S:g}; Fast DDS's own is 20)")
    p.add_argument("--quiet", action="store_true")
    return p


def _wanted(topic: str, explicit: set[str] | None, prefix: str) -> bool:
    if explicit is not None:
        return topic in explicit
    return topic.startswith(prefix) or topic in EXTRA_TOPICS


class _Stream:
    """One recorded topic: its subscription, channel (registered at its first message) and the
    number of publishers its subscription has matched."""

    __slots__ = ("cid", "known", "publishers", "qos_kind", "sub", "topic", "type_name")

    def __init__(self, topic: str, type_name: str, sub: Any, qos_kind: str | None) -> None:
        self.topic = topic
        self.type_name = type_name
        self.sub = sub
        self.qos_kind = qos_kind
        self.known = qos_kind is not None
        self.cid: int | None = None
        self.publishers = 0


def main(argv: list[str] | None = None) -> int:
    raw_argv = sys.argv if argv is None else ["record", *argv]
    parser = build_parser()
    args = parse_command_line(parser, raw_argv)
    explicit = {t if t.startswith("/") else "/" + t for t in args.topics} or None
    if explicit is not None:
        from rclpy.exceptions import InvalidTopicNameException
        from rclpy.validate_full_topic_name import validate_full_topic_name

        for topic in sorted(explicit):
            try:
                validate_full_topic_name(topic)
            except InvalidTopicNameException as exc:
                parser.error(f"invalid topic name {topic!r}: {str(exc).splitlines()[0]}")

    def log(msg: str) -> None:
        if not args.quiet or msg.startswith(("warning", "error")):
            print(f"[record] {msg}", file=sys.stderr, flush=True)

    stop: dict[str, Any] = {"requested": False, "signal": None}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["requested"] = True
        stop["signal"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    profile, cleanup_profile = deep_receive_port(args.shm_port_queue, args.lease)
    if profile is not None:
        log(f"Fast DDS: shared-memory receive port {args.shm_port_queue} deep, participant "
            f"lease {args.lease:g} s")
    try:
        return _run(args, raw_argv, explicit, log, stop)
    finally:
        cleanup_profile()


def _error(text: str) -> None:
    print(f"[record] error: {text}", file=sys.stderr, flush=True)


def _run(args: Any, raw_argv: list[str], explicit: set[str] | None,
         log: Callable[[str], None], stop: dict[str, Any]) -> int:
    """Start ROS and the bag (exit 2 if either cannot start), record until ``stop``, finalize."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from clutch_rig.bag.writer import BagWriter, RecorderStartError
    from clutch_rig.rig.teardown import exit_deadline

    from .params import DEFAULT_NAMESPACE

    try:
        rclpy.init(args=raw_argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # malformed --ros-args
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        _error(f"cannot start ROS: {reason}")
        return 2
    try:
        writer = BagWriter(
            args.output,
            overwrite=args.overwrite,
            min_free_bytes=int(args.min_free_mb * 1e6),
            chunk_interval=args.chunk_interval,
            chunk_size=args.chunk_size,
            compression=args.compression,
        )
    except RecorderStartError as exc:
        _error(str(exc))
        rclpy.try_shutdown()
        return 2
    rec = Recorder(args, explicit, log, rclpy.create_node(NODE, namespace=DEFAULT_NAMESPACE),
                   writer)
    log(f"writing {writer.path}" + (f" (topics {sorted(explicit)})" if explicit else ""))
    try:
        rec.subscribe_known()
    except Exception as exc:
        _error(f"cannot subscribe to the rig's topics: {exc}")
        stop["requested"] = True
        rec.failure = str(exc)
    try:
        rec.run(stop)
    except Exception as exc:  # a write, a take or a registration failed
        rec.failure = str(exc).strip().splitlines()[0] if str(exc).strip() else repr(exc)
        rec.write_held()
    code = rec.finish()  # the bag is closed: a forced exit from here on loses nothing
    exit_deadline(code, "record")
    rclpy.try_shutdown()
    return code


class Recorder:
    """One recording: the node's subscriptions (polled, never run by an executor), their
    messages merged into log-time order and written to the bag in batches, discovery of further
    topics, the matched-topics report, /diagnostics.

    Per pass (every ``--poll-period`` while idle) :meth:`drain` takes everything each
    subscription holds -- one ``take`` per message, the tuple the bag needs built right there --
    and hands the pass to :class:`~clutch_rig.bag.writer.LogTimeOrder` and
    :meth:`~clutch_rig.bag.writer.BagWriter.write_batch` as one list: no per-message method
    calls beyond the take and the bag's one ``struct`` pack."""

    def __init__(self, args: Any, explicit: set[str] | None, log: Callable[[str], None],
                 node: Any, writer: Any) -> None:
        from clutch_rig.bag.writer import LogTimeOrder

        from .diagnostics import Diagnostics
        from .endpoint_events import EndpointEvents
        from .reannounce import Reannounce

        self.args = args
        self.explicit = explicit
        self.log = log
        self.node = node
        self.writer = writer
        self.prefix = node.get_namespace().rstrip("/") + "/"
        self.health = Diagnostics(node, "bag")  # /diagnostics at 1 Hz
        self.health_before: Any = None
        self.health_next = 0.0
        self.taken = 0
        self.all_matched = False
        self.matched_ns: int | None = None
        self.events = EndpointEvents(log)
        # after a stall past the lease: re-announce the node's graph entities (nodes/reannounce)
        self.reannounce = Reannounce(node, args.lease, lambda m: log(f"warning: {m}"),
                                     "the recording loop")
        self.failure: str | None = None
        self.streams: list[_Stream] = []
        self.by_topic: dict[str, _Stream | None] = {}
        self.order = LogTimeOrder(HOLDBACK_NS)
        self.known = [k for k in (t.resolved(node.get_namespace()) for t in KNOWN_TOPICS)
                      if _wanted(k.name, explicit, self.prefix)]
        self.direct: DirectTake | None = None
        self._take = self._take_rclpy
        if args.take == "direct":
            try:
                self.direct = DirectTake()
                self._take = self._take_direct
                log("taking messages through rcl_take_serialized_message (ctypes)")
            except (OSError, AttributeError) as exc:  # no rcl library / symbol found
                log(f"warning: taking messages through rclpy ({exc})")
        else:
            log("taking messages through rclpy's take_message (--take rclpy)")

    # -- subscriptions ----------------------------------------------------------------------
    def subscribe(self, topic: str, type_name: str, qos: Any, kind: str | None) -> None:
        from .endpoint_events import NO_DEFAULT_SUBSCRIPTION_EVENTS

        msg_type = import_message_type(type_name)
        sub = self.node.create_subscription(msg_type, topic, _never_called, qos, raw=True,
                                            event_callbacks=NO_DEFAULT_SUBSCRIPTION_EVENTS)
        self.events.watch_subscription(sub, topic)
        st = _Stream(topic, type_name, sub, kind)
        self.streams.append(st)
        self.by_topic[topic] = st
        self.log(f"recording {topic} [{type_name}] ({qos.reliability.name.lower()}"
                 f"{', transient local' if qos.durability.name == 'TRANSIENT_LOCAL' else ''})")

    def subscribe_known(self) -> None:
        for k in self.known:
            self.subscribe(k.name, k.type_name, requested_profile(k.qos, self.args.depth), k.qos)

    def register(self, st: _Stream) -> int:
        """The topic's channel, at its first message: the offered QoS as the graph shows it."""
        from clutch_rig.bag.schema import installed_type_hash

        infos = [i for i in self.node.get_publishers_info_by_topic(st.topic)
                 if i.topic_type == st.type_name]
        if infos:
            offers = [qos_to_dict(i.qos_profile) for i in infos]
            hashes = [str(i.topic_type_hash) for i in infos]
            type_hash = next((h for h in hashes if h.startswith("RIHS")), "")
        else:  # the graph has not caught up: what the rig's publisher of this topic offers
            offers = [qos_to_dict(offered_profile(st.qos_kind))] if st.qos_kind else []
            type_hash = ""
        st.cid = self.writer.add_channel(st.topic, st.type_name, offers,
                                         type_hash or installed_type_hash(st.type_name))
        self.log(f"first message on {st.topic}")
        return st.cid

    def discover(self) -> None:
        """Subscribe to every wanted topic the graph shows with a publisher (its QoS known)."""
        node = self.node
        for topic, types in node.get_topic_names_and_types():
            if topic in self.by_topic or not _wanted(topic, self.explicit, self.prefix):
                continue
            infos = node.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # no publisher yet: its QoS is not known
            type_name = types[0]
            if len(types) > 1:
                self.log(f"warning: {topic} has several types {types}; recording {type_name}")
            infos = [i for i in infos if i.topic_type == type_name] or infos
            try:
                qos = request_qos_for_offers([i.qos_profile for i in infos],
                                             depth=self.args.depth)
                self.subscribe(topic, type_name, qos, None)
            except Exception as exc:
                self.log(f"warning: cannot record {topic} ({type_name}): {exc}")
                self.by_topic[topic] = None

    def check_matched(self) -> bool:
        """Log publisher-count changes of the known topics; True once all have one."""
        for st in self.streams:
            if not st.known:
                continue
            n = st.sub.get_publisher_count()
            if n != st.publishers:
                st.publishers = n
                self.log(f"matched {st.topic}: {n} publisher(s)")
        self.all_matched = all(st.publishers > 0 for st in self.streams if st.known)
        if self.all_matched and self.matched_ns is None:
            self.matched_ns = time.time_ns()
            self.log(f"all {len(self.known)} rig topics matched")
        return self.all_matched

    # -- messages ---------------------------------------------------------------------------
    def _take_rclpy(self, st: _Stream, out: list[tuple[int, int, int, bytes]]) -> int:
        """Append ``(channel, log_time, publish_time, data)`` of up to ``--depth`` messages of
        ``st`` to ``out``; returns how many. ``log_time`` is the middleware's reception
        timestamp, so when the recorder takes a message does not change it."""
        sub = st.sub
        msg_type = sub.msg_type
        depth = self.args.depth
        append = out.append
        cid = st.cid
        k = 0
        handle = sub.handle
        with handle:  # the handle stays valid while in use
            take = handle.take_message
            while k < depth:
                taken = take(msg_type, True)
                if taken is None:
                    break
                data, info = taken
                if cid is None:
                    cid = self.register(st)
                append((cid, info["received_timestamp"], info["source_timestamp"], data))
                k += 1
        return k

    def _take_direct(self, st: _Stream, out: list[tuple[int, int, int, bytes]]) -> int:
        """:meth:`_take_rclpy` through :class:`DirectTake`."""
        direct = self.direct
        assert direct is not None
        take, message, info = direct.take, direct.message, direct.info
        message_ref, info_ref, string_at = direct.message_ref, direct.info_ref, direct.string_at
        depth = self.args.depth
        append = out.append
        cid = st.cid
        k = 0
        handle = st.sub.handle
        with handle:  # the handle stays valid while in use
            pointer = direct.pointer(handle.pointer)  # the rcl_subscription_t
            while k < depth:
                rc = take(pointer, message_ref, info_ref, None)
                if rc:
                    if rc == _TAKE_FAILED:
                        break
                    direct.reset_error()
                    raise RuntimeError(f"taking a message of {st.topic} failed (rcl {rc})")
                if cid is None:
                    cid = self.register(st)
                append((cid, info[1], info[0], string_at(message.buffer, message.buffer_length)))
                k += 1
        return k

    def drain(self, pass_start: int) -> tuple[int, bool]:
        """Take every message the middleware holds for each subscription, then write, in log-time
        order, those no other subscription can still precede (:class:`LogTimeOrder`). Returns
        the number taken and whether a subscription had ``--depth`` waiting (more may be).

        The subscriptions are polled instead of run through an rclpy executor: a wait-set
        round trip per message is most of rclpy's per-message cost."""
        taken: list[tuple[int, int, int, bytes]] = []
        capped = False
        depth = self.args.depth
        try:
            for st in self.streams:
                if self._take(st, taken) == depth:
                    capped = True
        finally:  # a take that fails keeps what this pass took before it
            if taken:
                self.taken += len(taken)
                self.order.extend(taken)
        self.writer.write_batch(self.order.release(pass_start))
        return len(taken), capped

    # -- the loop ---------------------------------------------------------------------------
    def run(self, stop: dict[str, Any]) -> None:
        """Record until ``stop["requested"]``, then :meth:`final_drain`."""
        from .diagnostics import DIAGNOSTICS_PERIOD

        next_discovery = 0.0
        period = self.args.discovery_period
        last = time.monotonic()  # the last pass's start
        while not stop["requested"]:
            now = time.monotonic()
            # a pass takes ms and sleeps poll_period: what the gap since the last pass's start
            # has beyond that is a stall of the process (or of this loop), wherever it came
            self.reannounce.after(now - last - self.args.poll_period, now)
            last = now
            if now >= next_discovery:
                self.events.poll()
                self.discover()
                # until every known topic is matched, look four times as often
                next_discovery = now + (period if self.check_matched() else period / 4)
            # one pass per poll period takes a batch (the readers' histories hold
            # --depth messages each): a pass per message cost a wake-up per message
            if not self.drain(time.time_ns())[1]:
                time.sleep(self.args.poll_period)
            if now >= self.health_next:
                self.report_health()
                self.health_next = now + DIAGNOSTICS_PERIOD
        self.final_drain()

    def final_drain(self) -> None:
        """Take what the middleware has already received, then write everything held. A
        publisher that goes on publishing never leaves the subscriptions idle: at most
        FINAL_DRAIN_S after the stop request the recorder finalizes anyway."""
        idle_since = stop_at = time.monotonic()
        while (time.monotonic() - idle_since < 0.2
               and time.monotonic() - stop_at < FINAL_DRAIN_S):
            if self.drain(time.time_ns())[0]:
                idle_since = time.monotonic()
            else:
                time.sleep(0.01)
        self.writer.write_batch(self.order.release(None))

    def write_held(self) -> None:
        """After a failure: write every message :class:`LogTimeOrder` holds (all topics), so
        that what was taken is in the bag; a second write failure is only logged."""
        from clutch_rig.bag.writer import RecorderWriteError

        held = self.order.release(None)
        if not held:
            return
        try:
            self.writer.write_batch(held)
        except (RecorderWriteError, OSError) as exc:
            self.log(f"warning: {len(held)} held message(s) not written: {exc}")

    def report_health(self) -> None:
        from clutch_rig.rig.health import RecorderSample, recorder_health

        now = RecorderSample(
            messages=self.taken, topics=len(self.streams), known_matched=self.all_matched,
            write_error=self.failure or "", qos_incompatible=sum(self.events.summary().values()))
        self.health.publish(recorder_health(now, self.health_before),
                            self.node.get_clock().now().to_msg())
        self.health_before = now

    def finish(self) -> int:
        """Finalize the bag (rosbag2 custom data: when all rig topics matched, the incompatible
        endpoints seen, the chunks closed early for order) and release the node. Returns the exit
        code: 0, or 3 after a write failure."""
        from clutch_rig.bag.writer import RecorderWriteError

        self.events.poll()
        incompatible = self.events.summary()
        writer = self.writer
        try:
            counts = writer.close(custom_data={
                "clutch_rig.all_topics_matched_ns": str(self.matched_ns or ""),
                "clutch_rig.incompatible_endpoints": json.dumps(incompatible, sort_keys=True),
                "clutch_rig.chunks_closed_for_order": str(writer.order_breaks),
            })
            self.log(f"closed {writer.path}: {sum(counts.values())} messages " + str(counts))
            if incompatible:
                self.log(f"warning: incompatible endpoints seen: {incompatible}")
        except RecorderWriteError as exc:
            self.failure = self.failure or str(exc)
        code = 0
        if self.failure is not None:
            _error(self.failure)
            code = 3
            self.report_health()  # ERROR: the write failure
            self.health.wait_for_all_acked(1.0)
        self.events.close()
        self.node.destroy_node()
        if self.direct is not None:
            self.direct.close()
        return code


def _never_called(_msg: Any, _info: Any) -> None:  # the subscriptions are polled
    return None


if __name__ == "__main__":
    sys.exit(main())
