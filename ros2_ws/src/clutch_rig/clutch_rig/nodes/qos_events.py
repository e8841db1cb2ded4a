"""QoS incompatibility events: logged and counted on every endpoint of a node.

A best-effort publisher and a reliable subscription (or a volatile writer and a transient-local
reader, ...) never match, and by default nobody says so. :class:`QosEventLog` hands out the
event callbacks for each publisher and subscription a node creates::

    qos_log = QosEventLog(node.get_logger())
    node.create_publisher(Msg, "state", qos, event_callbacks=qos_log.publisher("state"))
    node.create_subscription(Msg, "cmd", cb, qos, event_callbacks=qos_log.subscription("cmd"))

and then logs one warning per event (topic, which side, the offending policy, the count so far)
and counts them: :attr:`QosEventLog.incompatible` (all endpoints), :meth:`QosEventLog.counts`
(per topic). Incompatible message types on a topic are logged and counted the same way.

The callbacks run where rclpy runs event handlers: in the executor that spins the node owning
the endpoint. For a node no executor spins (the sim's command-intake node), hand its endpoints'
handlers to a spun node with :func:`adopt_event_handlers`, or, for a subscription of a high-rate
topic, to a :class:`PolledEvents`: an executor waiting on a subscription's event handler is woken
by every message of that subscription (rmw_fastrtps signals the subscription's listener), which
cost the shift controller ~20 % of a core for its 1 kHz ``/clock``. ``PolledEvents.poll()``
looks at the handlers without waiting (call it a few times per second): a QoS event is a
status that stays set until read, so nothing is missed, it is reported up to a poll period late.
"""

from __future__ import annotations

import threading
from collections import Counter
from typing import Any, Protocol

import rclpy
from rclpy.context import Context
from rclpy.event_handler import (
    IncompatibleTypeInfo,
    PublisherEventCallbacks,
    QoSOfferedIncompatibleQoSInfo,
    QoSRequestedIncompatibleQoSInfo,
    SubscriptionEventCallbacks,
    qos_policy_name_from_kind,
)
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

__all__ = ["PolledEvents", "QosEventLog", "adopt_event_handlers"]


class _Logger(Protocol):
    def warning(self, message: str) -> Any: ...


class QosEventLog:
    """Thread-safe counters of incompatibility events, and their callbacks."""

    def __init__(self, logger: _Logger) -> None:
        self._logger = logger
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()

    @property
    def incompatible(self) -> int:
        """QoS and type incompatibilities seen so far on all endpoints."""
        with self._lock:
            return sum(self._counts.values())

    def counts(self) -> dict[str, int]:
        """Per topic (as passed to :meth:`publisher` / :meth:`subscription`)."""
        with self._lock:
            return dict(self._counts)

    def _record(self, topic: str, change: int, text: str) -> None:
        with self._lock:
            self._counts[topic] += max(change, 1)
            total = self._counts[topic]
        self._logger.warning(f"{text} ({total} on {topic} so far)")

    def publisher(self, topic: str) -> PublisherEventCallbacks:
        """Callbacks for a publisher of ``topic``."""

        def qos(info: QoSOfferedIncompatibleQoSInfo) -> None:
            policy = qos_policy_name_from_kind(info.last_policy_kind)
            self._record(topic, info.total_count_change,
                         f"QoS mismatch on {topic}: a subscription requests a {policy} policy "
                         "this publisher does not offer; it receives nothing from here")

        def type_(info: IncompatibleTypeInfo) -> None:
            self._record(topic, info.total_count_change,
                         f"type mismatch on {topic}: a subscription expects another message type")

        return PublisherEventCallbacks(incompatible_qos=qos, incompatible_type=type_)

    def subscription(self, topic: str) -> SubscriptionEventCallbacks:
        """Callbacks for a subscription of ``topic``."""

        def qos(info: QoSRequestedIncompatibleQoSInfo) -> None:
            policy = qos_policy_name_from_kind(info.last_policy_kind)
            self._record(topic, info.total_count_change,
                         f"QoS mismatch on {topic}: a publisher offers an incompatible {policy} "
                         "policy; nothing it sends is received here")

        def type_(info: IncompatibleTypeInfo) -> None:
            self._record(topic, info.total_count_change,
                         f"type mismatch on {topic}: a publisher sends another message type")

        return SubscriptionEventCallbacks(incompatible_qos=qos, incompatible_type=type_)


def adopt_event_handlers(entity: Any, spun: Node) -> None:
    """Add the event handlers of ``entity`` (a publisher or subscription of a node that no
    executor spins) to ``spun``, a node an executor spins, so that their callbacks run. They stay
    listed on their own node too, which destroys them with the entity."""
    for handler in entity.event_handlers:
        spun.add_waitable(handler)


class PolledEvents:
    """Event handlers served by :meth:`poll` (no wait: no wake-up per message of their topic).

    ``PolledEvents(context, name)`` creates a node ``name`` that holds the handlers only;
    :meth:`adopt` hands it an entity's handlers, :meth:`poll` runs a ready one (thread-safe),
    :meth:`destroy` removes the node."""

    def __init__(self, context: Context, name: str, namespace: str = "/clutch_rig") -> None:
        self._node = rclpy.create_node(name, namespace=namespace, context=context,
                                       start_parameter_services=False,
                                       enable_rosout=False)
        self._executor = SingleThreadedExecutor(context=context)
        self._executor.add_node(self._node)
        self._lock = threading.Lock()

    def adopt(self, entity: Any) -> None:
        adopt_event_handlers(entity, self._node)

    def poll(self) -> None:
        """Run one ready handler, if any, without waiting (events are rare: one per poll is
        plenty; a backlog is worked off over the next polls)."""
        with self._lock:
            try:
                self._executor.spin_once(timeout_sec=0.0)
            except _rclpy.RCLError:  # the context went down under the poll (shutdown)
                if self._node.context.ok():
                    raise

    def destroy(self) -> None:
        self._executor.shutdown(timeout_sec=0.0)
        self._node.destroy_node()
