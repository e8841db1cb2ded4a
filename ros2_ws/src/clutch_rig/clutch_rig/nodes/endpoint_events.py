"""QoS- and type-incompatibility events of endpoints whose node no executor spins.

The recorder polls its subscriptions and the replay publishes from its own timed loop, so the
event handlers rclpy attaches to their endpoints would never run (rclpy's default handlers only
log when the node is spun).  :class:`EndpointEvents` creates the handlers itself on a private
node that a one-thread executor spins in the background: it sleeps in ``rcl_wait`` and costs
nothing until an event arrives, the endpoints' own message path is untouched.  Each event is
logged in one line and counted per topic.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.event_handler import (
    EventHandler,
    PublisherEventCallbacks,
    QoSPublisherEventType,
    QoSSubscriptionEventType,
    SubscriptionEventCallbacks,
    UnsupportedEventTypeError,
    qos_policy_name_from_kind,
)
from rclpy.executors import SingleThreadedExecutor

__all__ = ["NO_DEFAULT_PUBLISHER_EVENTS", "NO_DEFAULT_SUBSCRIPTION_EVENTS", "EndpointEvents"]

#: pass as ``event_callbacks`` so rclpy adds no handlers of its own (they would never run)
NO_DEFAULT_SUBSCRIPTION_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)
NO_DEFAULT_PUBLISHER_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)


def _policy(event: Any) -> str:
    try:
        return qos_policy_name_from_kind(event.last_policy_kind)
    except (ValueError, AttributeError):
        return "unknown policy"


class EndpointEvents:
    """Incompatible-QoS and incompatible-type events of subscriptions and publishers.

    ``counts`` maps ``"<topic> qos"`` / ``"<topic> type"`` to the number of incompatible
    endpoints seen (the middleware's total count for that endpoint)."""

    def __init__(self, node: Any, log: Callable[[str], None]) -> None:
        self._log = log
        self._node = rclpy.create_node(
            f"{node.get_name()}_events", namespace=node.get_namespace(), context=node.context,
            enable_rosout=False, start_parameter_services=False,
        )
        self._group = self._node.default_callback_group
        self._handlers: list[EventHandler] = []
        self._lock = threading.Lock()
        self.counts: Counter[str] = Counter()
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._spin, name="endpoint-events", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception:  # context shut down under the executor: nothing more to report
            return

    def _add(self, parent: Any, event_type: Any, callback: Callable[[Any], None]) -> None:
        try:
            handler = EventHandler(callback_group=self._group, callback=callback,
                                   event_type=event_type, parent_impl=parent)
        except UnsupportedEventTypeError:  # the middleware does not report this event
            return
        self._handlers.append(handler)
        self._node.add_waitable(handler)

    def _count(self, key: str, total: int) -> int:
        with self._lock:
            self.counts[key] = max(self.counts[key], int(total))
            return self.counts[key]

    def watch_subscription(self, sub: Any, topic: str) -> None:
        def on_qos(event: Any) -> None:
            n = self._count(f"{topic} qos", event.total_count)
            self._log(f"warning: incompatible QoS on {topic}: a publisher offers what this "
                      f"subscription cannot match ({_policy(event)}); nothing of it is received "
                      f"({n} such publisher(s) so far)")

        def on_type(event: Any) -> None:
            n = self._count(f"{topic} type", event.total_count)
            self._log(f"warning: incompatible type on {topic}: a publisher uses another type; "
                      f"nothing of it is received ({n} so far)")

        self._add(sub.handle, QoSSubscriptionEventType.RCL_SUBSCRIPTION_REQUESTED_INCOMPATIBLE_QOS,
                  on_qos)
        self._add(sub.handle, QoSSubscriptionEventType.RCL_SUBSCRIPTION_INCOMPATIBLE_TYPE, on_type)

    def watch_publisher(self, pub: Any, topic: str) -> None:
        def on_qos(event: Any) -> None:
            n = self._count(f"{topic} qos", event.total_count)
            self._log(f"warning: incompatible QoS on {topic}: a subscription requests what this "
                      f"publisher does not offer ({_policy(event)}); it receives nothing "
                      f"({n} such subscription(s) so far)")

        def on_type(event: Any) -> None:
            n = self._count(f"{topic} type", event.total_count)
            self._log(f"warning: incompatible type on {topic}: a subscription uses another "
                      f"type; it receives nothing ({n} so far)")

        self._add(pub.handle, QoSPublisherEventType.RCL_PUBLISHER_OFFERED_INCOMPATIBLE_QOS, on_qos)
        self._add(pub.handle, QoSPublisherEventType.RCL_PUBLISHER_INCOMPATIBLE_TYPE, on_type)

    def summary(self) -> dict[str, int]:
        with self._lock:
            return dict(self.counts)

    def close(self) -> None:
        """Stop the executor thread and destroy the handlers (before their endpoints go)."""
        self._executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=2.0)
        for handler in self._handlers:
            self._node.remove_waitable(handler)
            handler.destroy()
        self._handlers.clear()
        self._node.destroy_node()
