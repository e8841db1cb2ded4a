"""``ros2 run clutch_rig live``: the rig's topics served live to Foxglove-compatible viewers.

A WebSocket server (the Foxglove WebSocket protocol, from ``foxglove-sdk``) on
``ws://127.0.0.1:8765`` by default. The node is ``live`` in the rig's namespace, ``/clutch_rig``
unless remapped with the standard remapping::

    ros2 run clutch_rig live --ros-args -r __ns:=/other

Served topics: every topic under the node's namespace, plus ``/clock`` and ``/diagnostics``,
found by graph introspection while it runs (parameter ``topics`` names a fixed set instead;
relative names resolve against the namespace). Each becomes one channel with the same schema as
in the rig's bags -- schema encoding ``ros2msg``, the full definition from
:mod:`clutch_rig.bag.schema` -- and message encoding ``cdr``: the bytes are the serialized
messages as the middleware delivered them (``raw=True``), stamped with the reception time.

Cheap by construction: a topic gets its ROS subscription only while a viewer subscribes to its
channel (so nothing flows, and the sim does not even publish ``/clock``, while nobody watches),
and the subscriptions are not run by an executor but polled: every ``poll_period`` the loop takes
every waiting message of each subscription and hands the bytes to the server, whose own threads
do the WebSocket work. The executor thread serves the parameter services only.

Client publish: a viewer may advertise and publish the command topics ``cmd/apply_pressure``
and ``cmd/turbine_torque`` (under the namespace), with message encoding ``cdr`` or ``json``.
Each message is checked to be a well-formed message of the topic's type and republished on the
ROS topic, where the sim's command gate judges it like any other command. An advertisement of any
other topic or encoding is refused with a log line; a malformed message is dropped with a log line
(at most one a second per client channel, with the count); neither affects anything else.

Parameters (read-only; fixed at start): ``host``, ``port`` (0 = any free port; the log line
``serving ws://HOST:PORT`` names it), ``poll_period`` [s], ``discovery_period`` [s],
``depth`` (each subscription's history: 1000, a second of the 1 kHz state stream kept while
the process is held up; at 200 a 0.5 s stop of live lost 265 ms of states, docs/live.md),
``max_rate`` [Hz] (0, the default: every message; > 0: at most that many of each
best-effort topic, the newest, as a subscription of depth 1 -- the middleware drops the others
before anything is taken; reliable topics such as events and diagnostics stay complete),
``backlog`` (messages the server buffers for each viewer, beyond what the socket holds, before
it drops that viewer's oldest: foxglove-sdk's ``message_backlog_size``; with the SDK's own 1024 a
viewer of the state stream that stopped reading for 10 s lost 3.7 s of it, with the node's 8192
nothing), ``topics``. The command-line options ``--host``/``--port`` override the parameters.
Exit code 2: bad configuration (also ``FOXGLOVE_LOG_LEVEL`` asking foxglove-sdk for more than
warnings: see :func:`sdk_logging`) or the port cannot be bound.

Threads (docs/live.md, Threads): the poll loop (main thread), the executor (services, the 1 Hz
/diagnostics report), Fast DDS's and foxglove-sdk's server threads (the listener callbacks).
After a stall of the process the poll loop re-announces the node's graph entities
(:class:`~clutch_rig.nodes.reannounce.Reannounce`).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import foxglove
import rclpy
from foxglove import Channel, Schema
from foxglove.websocket import (
    Capability,
    ChannelView,
    Client,
    ClientChannel,
    ServerListener,
    WebSocketServer,
)
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ..bag.schema import SchemaError, message_definition, normalize_type_name, schema_name
from ..errors import ConfigError
from ..rig.health import LiveSample, live_health
from ..rig.teardown import exit_deadline
from .diagnostics import DIAGNOSTICS_PERIOD, Diagnostics
from .params import DEFAULT_NAMESPACE
from .qos import RELIABLE
from .qos_events import TakenElsewhere
from .reannounce import Reannounce
from .record import LEASE_S
from .transport import rig_transport

__all__ = ["COMMAND_TOPICS", "LiveNode", "LiveOptions", "main"]

#: the topics a viewer may publish (relative to the namespace) and their types
COMMAND_TOPICS: Mapping[str, str] = {
    "cmd/apply_pressure": "clutch_msgs/msg/ApplyPressureCommand",
    "cmd/turbine_torque": "clutch_msgs/msg/TurbineTorqueCommand",
}
#: served besides the namespace's own topics when no ``topics`` parameter is given
EXTRA_TOPICS = ("/clock", "/diagnostics")
CLIENT_ENCODINGS = ("cdr", "json")
_BAD_INPUT_LOG_PERIOD = 1.0  # s: at most one log line per client channel and period
#: foxglove-sdk's own log levels (env_logger names, as FOXGLOVE_LOG_LEVEL takes them), by how
#: verbose they are; the node lets the SDK log at "warn" and above only (see sdk_logging)
_SDK_LEVELS = {"off": 0, "error": 1, "warn": 2, "info": 3, "debug": 4, "trace": 5}
_SDK_MOST_VERBOSE = "warn"


@dataclass(frozen=True)
class LiveOptions:
    host: str = "127.0.0.1"
    port: int = 8765
    poll_period: float = 0.005
    discovery_period: float = 0.5
    depth: int = 1000
    max_rate: float = 0.0
    backlog: int = 8192
    topics: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.host:
            raise ConfigError("host must not be empty")
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"port must be in 0..65535, got {self.port}")
        for name in ("poll_period", "discovery_period"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= 10.0):
                raise ConfigError(f"{name} must be in (0, 10] s, got {value!r}")
        if self.depth < 1:
            raise ConfigError(f"depth must be >= 1, got {self.depth}")
        if self.backlog < 1:
            raise ConfigError(f"backlog must be >= 1 message, got {self.backlog}")
        if not (math.isfinite(self.max_rate) and self.max_rate >= 0.0):
            raise ConfigError(f"max_rate must be >= 0 Hz (0: every message), got {self.max_rate!r}")


def sdk_logging(env: Mapping[str, str]) -> None:
    """Let foxglove-sdk pass only warnings and errors to Python's ``logging`` (call before
    ``start_server``); ConfigError when ``FOXGLOVE_LOG_LEVEL`` in ``env`` asks for more
    (:func:`check_sdk_log_level`).

    Why: the SDK hands its Rust log records to Python's ``logging`` (pyo3-log), taking the GIL in
    whichever thread logs. Its server threads log while holding a client's lock that
    ``Channel.log`` -- called by the poll loop *with* the GIL held -- waits for (a debug record
    about a client's duplicate subscription is written while its subscriptions are locked): the
    poll loop waits for the lock, the server thread for the GIL, and the node is frozen for good
    (every Python thread, its /diagnostics too) while its process and its DDS participant live on.
    Reproduced with foxglove-sdk 0.30.3 (tests/live/peers/sdk_lock_probe.py; docs/live.md,
    "Threads"). With the SDK's level at warn the debug and info records are dropped on the Rust
    side before any GIL is asked for; the server logs no warning or error under that lock.
    """
    check_sdk_log_level(env)
    foxglove.set_log_level("WARNING")


def check_sdk_log_level(env: Mapping[str, str]) -> None:
    """ConfigError when ``FOXGLOVE_LOG_LEVEL`` (env_logger syntax: ``LEVEL`` or
    ``target=LEVEL``, comma-separated) asks foxglove-sdk for more than warnings and errors, or
    names no level the SDK knows."""
    spec = env.get("FOXGLOVE_LOG_LEVEL")
    if spec is None:
        return
    rules = [r.strip() for r in spec.split("/", 1)[0].split(",") if r.strip()]
    levels = [r.rsplit("=", 1)[-1].strip().lower() for r in rules]
    allowed = [k for k, v in _SDK_LEVELS.items() if v <= _SDK_LEVELS[_SDK_MOST_VERBOSE]]
    bad = [lv for lv in levels if lv not in allowed]
    if bad or not levels:
        raise ConfigError(
            f"FOXGLOVE_LOG_LEVEL={spec!r}: the live node lets foxglove-sdk log at "
            f"{', '.join(allowed)} only (got {', '.join(bad) or 'no level'}): more verbose SDK "
            "logging can deadlock its server threads against the poll loop (docs/live.md, "
            "Threads)")


def _import_type(type_name: str) -> Any:
    pkg, name = normalize_type_name(type_name)
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _request_qos(offers: list[QoSProfile], depth: int) -> QoSProfile:
    """rosbag2's rule: reliable / transient local only where every publisher offers it."""
    reliable = bool(offers) and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                   for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


_INT_BITS = {"byte": (8, False), "octet": (8, False), "char": (8, False),
             "int8": (8, True), "uint8": (8, False), "int16": (16, True), "uint16": (16, False),
             "int32": (32, True), "uint32": (32, False), "int64": (64, True),
             "uint64": (64, False)}


def _primitive(ros_type: str, value: Any, where: str) -> Any:
    """A JSON value checked (and converted) for a primitive ROS field type; ValueError if not."""
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if ros_type in ("float", "double"):
        if number:
            return float(value)
    elif ros_type in _INT_BITS:
        bits, signed = _INT_BITS[ros_type]
        lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
        if number and isinstance(value, int) and lo <= value <= hi:
            return value
    elif ros_type == "boolean":
        if isinstance(value, bool):
            return value
    elif ros_type.startswith(("string", "wstring")):
        if isinstance(value, str):
            return value
    else:
        raise ValueError(f"field {where}: {ros_type} fields cannot be set from JSON")
    raise ValueError(f"field {where}: {value!r} is not a {ros_type}")


def set_fields(msg: Any, values: Any, where: str = "") -> None:
    """Fill a ROS message from a JSON object (nested objects for nested messages). Unknown
    fields, values of the wrong type or range, and array fields raise ValueError."""
    if not isinstance(values, Mapping):
        raise ValueError(f"{where or 'message'}: expected a JSON object")
    fields = msg.get_fields_and_field_types()
    for key, value in values.items():
        if key not in fields:
            raise ValueError(f"no field {where}{key!r} in {type(msg).__name__}")
        current = getattr(msg, key)
        if hasattr(current, "get_fields_and_field_types"):
            set_fields(current, value, f"{where}{key}.")
        else:
            setattr(msg, key, _primitive(fields[key], value, f"{where}{key}"))


@dataclass
class _Served:
    """One served topic: its channel, and its ROS subscription while a viewer subscribes."""

    topic: str
    type_name: str
    msg_type: Any
    channel: Channel
    qos: QoSProfile | None = None  # None: derived from the publishers' offers on subscribing
    subscription: Any = None
    interval: float = 0.0  # s between takes when rate-limited (best-effort topics), else 0
    next_take: float = 0.0


@dataclass
class _Route:
    """A client channel accepted for publishing."""

    topic: str
    type_name: str
    encoding: str
    publisher: Any
    msg_type: Any
    bad: int = 0
    last_log: float = -math.inf


class _Listener(ServerListener):
    """The server's callbacks (foxglove-sdk threads): client publish routing; delegates to the
    node for the ROS side."""

    def __init__(self, node: LiveNode) -> None:
        self.node = node
        self.routes: dict[tuple[int, int], _Route] = {}
        self.lock = threading.Lock()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.node.wake()

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.node.wake()

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        try:
            route = self.node.route_for(channel.topic, channel.encoding, channel.schema_name)
        except ValueError as exc:
            self.node.refused += 1
            self.node.get_logger().warning(
                f"refused client {client.id}'s advertisement of {channel.topic!r} "
                f"({channel.encoding}): {exc}")
            return
        with self.lock:
            self.routes[(client.id, channel.id)] = route
        self.node.get_logger().info(
            f"client {client.id} may publish {route.topic} [{route.type_name}] as "
            f"{route.encoding}")

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        with self.lock:
            self.routes.pop((client.id, client_channel_id), None)

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        key = (client.id, client_channel_id)
        with self.lock:
            route = self.routes.get(key)
        if route is None:  # refused or unknown: the refusal was logged, the data is dropped
            return
        try:
            msg = self.node.decode(route, bytes(data))
        except Exception as exc:  # any malformed input: one line, nothing else changes
            route.bad += 1
            self.node.refused += 1
            now = time.monotonic()
            if now - route.last_log >= _BAD_INPUT_LOG_PERIOD:
                route.last_log = now
                self.node.get_logger().warning(
                    f"dropped a malformed {route.encoding} message from client {client.id} on "
                    f"{route.topic} ({len(data)} bytes; {route.bad} so far): "
                    f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
            return
        try:
            route.publisher.publish(msg)
        except Exception as exc:  # e.g. the context is shutting down: say so, carry on
            self.node.get_logger().warning(f"could not republish on {route.topic}: {exc}")
            return
        self.node.forwarded += 1


class LiveNode(Node):
    def __init__(self, cli_host: str | None = None, cli_port: int | None = None) -> None:
        super().__init__("live", namespace=DEFAULT_NAMESPACE)
        sdk_logging(os.environ)  # before any SDK object: the SDK sets its logging up only once
        ro = ParameterDescriptor  # every parameter is read-only: fixed when the server starts

        def p(name: str, default: Any, text: str) -> Any:
            return self.declare_parameter(
                name, default, ro(description=text, read_only=True)).value

        host = str(p("host", "127.0.0.1", "address the WebSocket server binds"))
        port = int(p("port", 8765, "WebSocket port (0: any free port)"))
        self.options = LiveOptions(
            host=cli_host if cli_host is not None else host,
            port=cli_port if cli_port is not None else port,
            poll_period=float(p("poll_period", 0.005,
                                "s between polls of the subscriptions when idle")),
            discovery_period=float(p("discovery_period", 0.5, "s between graph look-ups")),
            depth=int(p("depth", 1000, "history depth of each subscription (messages kept "
                                       "while the poll loop is held up)")),
            max_rate=float(p("max_rate", 0.0,
                             "Hz: at most this many messages per best-effort topic (the "
                             "newest; 0: every message); reliable topics are always complete")),
            backlog=int(p("backlog", 8192,
                          "messages buffered for each viewer before its oldest are dropped")),
            topics=tuple(str(t) for t in p(
                "topics", [""], "topics to serve (empty: all under the namespace, /clock, "
                "/diagnostics)") if t),
        )
        ns = self.get_namespace()
        if ns == "/":
            self.get_logger().warning(
                "running in the root namespace: serving every topic, and viewers' commands go "
                f"to /cmd/...; the rig runs under {DEFAULT_NAMESPACE} unless remapped")
        self._prefix = ns.rstrip("/") + "/"
        self._explicit = frozenset(self._absolute(t) for t in self.options.topics) or None
        self._polled = TakenElsewhere()  # no executor takes the subscriptions: the poll loop
        self._served: dict[str, _Served] = {}
        self._unservable: set[str] = set()
        self._wake = threading.Event()
        # after a stall past the lease: re-announce the node's graph entities (nodes/reannounce)
        self._reannounce = Reannounce(self, LEASE_S, self.get_logger().warning, "the poll loop",
                                      callback_group=self._polled)
        self.forwarded = 0  # client messages republished on ROS
        self.taken = 0  # ROS messages handed to the server
        self.refused = 0  # viewers' advertisements and messages refused
        self._health = Diagnostics(self, "server")  # /diagnostics at 1 Hz (steady clock)
        self._health_before: LiveSample | None = None
        self.create_timer(DIAGNOSTICS_PERIOD, self._report_health,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self._commands: dict[str, tuple[str, Any, Any]] = {}
        for rel, type_name in COMMAND_TOPICS.items():
            msg_type = _import_type(type_name)
            topic = self._absolute(rel)
            self._commands[topic] = (type_name, msg_type,
                                       self.create_publisher(msg_type, topic, RELIABLE))
            # always advertised, so that a viewer knows the schema it may publish with
            self._serve(topic, type_name, RELIABLE)
        self._listener = _Listener(self)
        try:
            self.server: WebSocketServer = foxglove.start_server(
                name=f"clutch_rig live ({ns})", host=self.options.host, port=self.options.port,
                capabilities=[Capability.ClientPublish], supported_encodings=list(CLIENT_ENCODINGS),
                server_listener=self._listener, message_backlog_size=self.options.backlog)
        except Exception as exc:  # the port is taken, the address is not local, ...
            raise ConfigError(
                f"cannot serve on {self.options.host}:{self.options.port}: {exc}") from exc
        self.url = f"ws://{self.options.host}:{self.server.port}"
        self.get_logger().info(
            f"serving {self.url} (namespace {ns}; viewers may publish "
            f"{', '.join(sorted(self._commands))})")
        layout = shipped_layout()
        if layout is not None:
            self.get_logger().info(
                f"layout: {layout} (in Foxglove: Open connection > Foxglove WebSocket > "
                f"{self.url}, then Layouts > Import from file)")

    # -- names ----------------------------------------------------------------------------------
    def _absolute(self, topic: str) -> str:
        return topic if topic.startswith("/") else self._prefix + topic

    def _wanted(self, topic: str) -> bool:
        if self._explicit is not None:
            return topic in self._explicit
        return topic.startswith(self._prefix) or topic in EXTRA_TOPICS

    # -- client publish (called from the server's threads) --------------------------------------
    def route_for(self, topic: str, encoding: str, schema: str | None) -> _Route:
        """The route for a client's advertisement, or ValueError saying why it is refused."""
        target = self._absolute(topic)
        if target not in self._commands:
            raise ValueError(f"only {', '.join(sorted(self._commands))} may be published")
        if encoding not in CLIENT_ENCODINGS:
            raise ValueError(f"encoding must be one of {', '.join(CLIENT_ENCODINGS)}")
        type_name, msg_type, publisher = self._commands[target]
        try:
            same = not schema or normalize_type_name(schema) == normalize_type_name(type_name)
        except SchemaError:
            same = False
        if not same:
            raise ValueError(f"{target} takes {type_name}, not {schema!r}")
        return _Route(target, type_name, encoding, publisher, msg_type)

    def decode(self, route: _Route, data: bytes) -> Any:
        if route.encoding == "cdr":
            return deserialize_message(data, route.msg_type)
        try:
            values = json.loads(data)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"not JSON: {exc}") from None
        msg = route.msg_type()
        set_fields(msg, values)
        return msg

    # -- ROS side (poll loop thread) ------------------------------------------------------------
    def wake(self) -> None:
        self._wake.set()

    def _serve(self, topic: str, type_name: str, qos: QoSProfile | None) -> None:
        text = message_definition(type_name)
        channel = Channel(topic, message_encoding="cdr", schema=Schema(
            name=schema_name(type_name), encoding="ros2msg", data=text.encode("utf-8")))
        served = _Served(topic, type_name, _import_type(type_name), channel, qos)
        self._served[topic] = served

    def discover(self) -> None:
        """New topics become channels; a channel gets a subscription while it has viewers."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._served or topic in self._unservable or not self._wanted(topic):
                continue
            if not self.get_publishers_info_by_topic(topic):
                continue  # no publisher yet: the QoS to ask for is not known
            type_name = types[0]
            try:
                self._serve(topic, type_name, None)
            except (SchemaError, ImportError, AttributeError) as exc:
                self._unservable.add(topic)
                self.get_logger().warning(f"cannot serve {topic} [{type_name}]: {exc}")
                continue
            self.get_logger().info(f"serving {topic} [{type_name}]")
        for served in self._served.values():
            watched = served.channel.has_sinks()
            if watched and served.subscription is None:
                self._subscribe(served)
            elif not watched and served.subscription is not None:
                self.destroy_subscription(served.subscription)
                served.subscription = None
                self.get_logger().info(f"no viewer for {served.topic}: unsubscribed")

    def _subscribe(self, served: _Served) -> None:
        qos = served.qos
        if qos is None:
            offers = [i.qos_profile for i in self.get_publishers_info_by_topic(served.topic)]
            qos = _request_qos(offers, self.options.depth)
        else:
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.options.depth,
                             reliability=qos.reliability, durability=qos.durability)
        rate = self.options.max_rate
        if rate > 0 and qos.reliability == ReliabilityPolicy.BEST_EFFORT:
            # keep only the newest sample: the middleware drops the rest, nothing to take
            qos.depth = 1
            served.interval = 1.0 / rate
        else:
            served.interval = 0.0
        served.subscription = self.create_subscription(
            served.msg_type, served.topic, _never_called, qos, raw=True,
            callback_group=self._polled)
        self.get_logger().info(
            f"a viewer watches {served.topic}: subscribed ({qos.reliability.name.lower()}, "
            f"{qos.durability.name.lower()})")

    def drain(self) -> int:
        """Take every waiting message of every subscription and hand it to the server."""
        n = 0
        depth = self.options.depth
        now = time.monotonic()
        for served in self._served.values():
            sub = served.subscription
            if sub is None:
                continue
            if served.interval:
                if now < served.next_take:
                    continue
                served.next_take = max(served.next_take + served.interval, now)
            handle, msg_type, log = sub.handle, sub.msg_type, served.channel.log
            for _ in range(depth):
                with handle:
                    taken = handle.take_message(msg_type, True)
                if taken is None:
                    break
                data, info = taken
                log(data, log_time=info["received_timestamp"])
                n += 1
        self.taken += n
        return n

    def run(self, stop: threading.Event) -> None:
        """The poll loop, until ``stop`` is set or the context shuts down."""
        period = self.options.poll_period
        next_discovery = 0.0
        due = time.monotonic()  # when the loop meant to be back at its top
        while not stop.is_set() and self.context.ok():
            now = time.monotonic()
            self._reannounce.after(now - due, now)
            if now >= next_discovery or self._wake.is_set():
                self._wake.clear()
                self.discover()
                next_discovery = now + self.options.discovery_period
            if self.drain() == 0:
                if any(s.subscription is not None for s in self._served.values()):
                    due = time.monotonic() + period
                    time.sleep(period)
                else:  # nothing to take: wait for a viewer or the next look-up
                    wait = max(0.0, next_discovery - time.monotonic())
                    due = time.monotonic() + wait
                    self._wake.wait(wait)
            else:
                due = time.monotonic()

    def _report_health(self) -> None:
        now = LiveSample(served=self.taken, forwarded=self.forwarded, refused=self.refused,
                         channels=len(self._served))
        self._health.publish(live_health(now, self._health_before),
                             self.get_clock().now().to_msg())
        self._health_before = now

    def close(self) -> None:
        self.server.stop()


def shipped_layout() -> str | None:
    """The installed Foxglove layout (``share/clutch_rig/layouts/clutch_rig.json``), if any."""
    from pathlib import Path

    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory("clutch_rig")) / "layouts" / "clutch_rig.json"
    except Exception:  # not installed through colcon (e.g. run from the source tree)
        return None
    return str(path) if path.is_file() else None


def _never_called(_msg: Any) -> None:  # the subscriptions are polled, never executed
    return None


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="live", description=__doc__.splitlines()[0])
    ap.add_argument("--host", default=None, help="bind address (default: parameter host, "
                    "127.0.0.1)")
    ap.add_argument("--port", type=int, default=None,
                    help="WebSocket port (default: parameter port, 8765; 0: any free port)")
    return ap


def main(argv: list[str] | None = None) -> int:
    raw_argv = sys.argv if argv is None else ["live", *argv]
    args = build_parser().parse_args(remove_ros_args(raw_argv)[1:])
    stop = threading.Event()

    def on_signal(_signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    _profile, cleanup = rig_transport(lease=LEASE_S)  # read by the middleware until the end
    rclpy.init(args=raw_argv, signal_handler_options=SignalHandlerOptions.NO)
    code = 0
    try:
        try:
            node = LiveNode(cli_host=args.host, cli_port=args.port)
        except ConfigError as exc:
            print(f"[live] error: {exc}", file=sys.stderr, flush=True)
            return 2
        executor = SingleThreadedExecutor()  # parameter services only: subscriptions are polled
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor,), name="services", daemon=True)
        spinner.start()
        try:
            node.run(stop)
        finally:
            node.get_logger().info(
                f"stopping: {node.taken} messages served, {node.forwarded} client commands "
                "republished")
            node.close()
            executor.shutdown(timeout_sec=2.0)
            spinner.join(timeout=2.0)
            exit_deadline(code, "live")  # every client is closed: the teardown cannot hang
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
        cleanup()
    return code


def _spin(executor: SingleThreadedExecutor) -> None:
    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except Exception:  # the context went down under it at shutdown
        if executor.context.ok():
            raise


if __name__ == "__main__":
    sys.exit(main())
