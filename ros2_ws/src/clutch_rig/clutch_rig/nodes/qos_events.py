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
the endpoint. An endpoint created in a :class:`TakenElsewhere` callback group belongs to its node
(graph introspection lists it there) but no executor waits on it or on its event handlers: a
thread of the node takes its messages itself (the sim's command intake, the controller's inputs).
Their QoS event handlers are then served by a :class:`PolledEvents`: an executor waiting on a
subscription's event handler is woken by every message of that subscription (rmw_fastrtps signals
the subscription's listener), which cost the shift controller ~20 % of a core for its 1 kHz
``/clock``. ``PolledEvents.poll()`` looks at the handlers without waiting (call it a few times per
second): a QoS event is a status that stays set until read, so nothing is missed, it is reported
up to a poll period late.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable
from contextlib import ExitStack
from typing import Any, Protocol

from rclpy.callback_groups import CallbackGroup
from rclpy.context import Context
from rclpy.event_handler import (
    EventHandler,
    IncompatibleTypeInfo,
    PublisherEventCallbacks,
    QoSOfferedIncompatibleQoSInfo,
    QoSPublisherMatchedInfo,
    QoSRequestedIncompatibleQoSInfo,
    SubscriptionEventCallbacks,
    qos_policy_name_from_kind,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

__all__ = ["PolledEvents", "QosEventLog", "TakenElsewhere"]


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

    def publisher(self, topic: str,
                  matched: Callable[[int], None] | None = None) -> PublisherEventCallbacks:
        """Callbacks for a publisher of ``topic``; ``matched(n)`` (if given) is told the number
        of subscriptions it reaches whenever one matches or goes."""

        def qos(info: QoSOfferedIncompatibleQoSInfo) -> None:
            policy = qos_policy_name_from_kind(info.last_policy_kind)
            self._record(topic, info.total_count_change,
                         f"QoS mismatch on {topic}: a subscription requests a {policy} policy "
                         "this publisher does not offer; it receives nothing from here")

        def type_(info: IncompatibleTypeInfo) -> None:
            self._record(topic, info.total_count_change,
                         f"type mismatch on {topic}: a subscription expects another message type")

        def match(info: QoSPublisherMatchedInfo) -> None:
            assert matched is not None
            matched(info.current_count)

        return PublisherEventCallbacks(incompatible_qos=qos, incompatible_type=type_,
                                       matched=None if matched is None else match)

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


class TakenElsewhere(CallbackGroup):
    """A callback group no executor runs: its entities are never added to an executor's wait set.

    rclpy's executors gather a node's entities through ``Executor.can_execute``, which asks the
    entity's callback group (:meth:`CallbackGroup.can_execute`); this group always says no. The
    entities stay the node's own (created, listed and destroyed with it); whoever created them
    takes their messages or events (:class:`~clutch_rig.nodes.intake.CommandIntake`,
    :class:`PolledEvents`)."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        return None


class PolledEvents:
    """Event handlers served by :meth:`poll`, which waits for nothing (no wake-up per message).

    ``PolledEvents(context)``; :meth:`adopt` takes an entity's event handlers (create the entity
    in a :class:`TakenElsewhere` group so that no executor waits on them too), :meth:`poll` runs
    the callbacks of the ready ones (thread-safe)."""

    def __init__(self, context: Context) -> None:
        self._context = context
        self._handlers: list[EventHandler] = []
        self._lock = threading.Lock()

    def adopt(self, entity: Any) -> None:
        with self._lock:
            self._handlers.extend(entity.event_handlers)

    def poll(self) -> None:
        """Run the callback of every handler whose event is pending, without waiting."""
        handle = self._context.handle
        with self._lock:
            if not self._handlers or handle is None or not self._context.ok():
                return
            try:
                with ExitStack() as stack:
                    stack.enter_context(handle)
                    for h in self._handlers:
                        stack.enter_context(h)
                    ws = _rclpy.WaitSet(0, 0, 0, 0, 0, len(self._handlers), handle)
                    for h in self._handlers:
                        h.add_to_wait_set(ws)
                    ws.wait(0)
                    ready = [h for h in self._handlers if h.is_ready(ws)]
                    taken = [(h, h.take_data()) for h in ready]
            except (_rclpy.RCLError, _rclpy.InvalidHandle):  # shutdown under the poll
                if self._context.ok():
                    raise
                return
        for h, data in taken:
            if data:
                h.callback(data)
