"""QoS- and type-incompatibility events of endpoints whose node no executor spins.

The recorder polls its subscriptions and the replay publishes from its own timed loop, so the
event handlers rclpy attaches to their endpoints would never run (rclpy's default handlers only
log when the node is spun).  Waiting on the events does not help either: with Fast DDS an event
of a subscription wakes its wait set whenever *data* arrives on it (measured: an executor thread
waiting on the incompatible-QoS events of the recorder's subscriptions cost ~25 % of a core at
the rig's ~5 kHz of messages).  So :class:`EndpointEvents` polls the events instead: every
:meth:`EndpointEvents.poll` takes the status of each watched event (``rcl_take_event``, ~1 us,
resetting its change count), from the owner's own loop at its discovery period or from a
background thread every ``period`` seconds (:meth:`EndpointEvents.start`).  Each new event is
logged in one line and counted per topic.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.event_handler import (
    PublisherEventCallbacks,
    QoSPublisherEventType,
    QoSSubscriptionEventType,
    SubscriptionEventCallbacks,
    UnsupportedEventTypeError,
    qos_policy_name_from_kind,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

__all__ = ["NO_DEFAULT_PUBLISHER_EVENTS", "NO_DEFAULT_SUBSCRIPTION_EVENTS", "EndpointEvents"]

#: pass as ``event_callbacks`` so rclpy adds no handlers of its own (they would never run)
NO_DEFAULT_SUBSCRIPTION_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)
NO_DEFAULT_PUBLISHER_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)

_TEXT = {
    ("subscription", "qos"): "a publisher offers what this subscription cannot match ({policy}); "
                             "nothing of it is received",
    ("subscription", "type"): "a publisher uses another message type; nothing of it is received",
    ("publisher", "qos"): "a subscription requests what this publisher does not offer "
                          "({policy}); it receives nothing",
    ("publisher", "type"): "a subscription uses another message type; it receives nothing",
}


@dataclass(frozen=True)
class _Watched:
    topic: str
    side: str  # "subscription" | "publisher"
    kind: str  # "qos" | "type"
    handle: Any  # rclpy's EventHandle


def _policy(status: Any) -> str:
    try:
        return qos_policy_name_from_kind(status.last_policy_kind)
    except (ValueError, AttributeError):
        return "unknown policy"


class EndpointEvents:
    """Incompatible-QoS and incompatible-type events of subscriptions and publishers.

    ``summary()`` maps ``"<topic> qos"`` / ``"<topic> type"`` to the number of incompatible
    endpoints seen on that topic."""

    def __init__(self, log: Callable[[str], None]) -> None:
        self._log = log
        self._watched: list[_Watched] = []
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _watch(self, parent: Any, topic: str, side: str, kind: str, event_type: Any) -> None:
        try:
            with parent:
                handle: Any = _rclpy.EventHandle(parent, event_type)
        except UnsupportedEventTypeError:  # the middleware does not report this event
            return
        with self._lock:
            self._watched.append(_Watched(topic, side, kind, handle))

    def watch_subscription(self, sub: Any, topic: str) -> None:
        self._watch(sub.handle, topic, "subscription", "qos",
                    QoSSubscriptionEventType.RCL_SUBSCRIPTION_REQUESTED_INCOMPATIBLE_QOS)
        self._watch(sub.handle, topic, "subscription", "type",
                    QoSSubscriptionEventType.RCL_SUBSCRIPTION_INCOMPATIBLE_TYPE)

    def watch_publisher(self, pub: Any, topic: str) -> None:
        self._watch(pub.handle, topic, "publisher", "qos",
                    QoSPublisherEventType.RCL_PUBLISHER_OFFERED_INCOMPATIBLE_QOS)
        self._watch(pub.handle, topic, "publisher", "type",
                    QoSPublisherEventType.RCL_PUBLISHER_INCOMPATIBLE_TYPE)

    def poll(self) -> int:
        """Take every watched event's status; log and count the new ones. Returns how many."""
        new = 0
        with self._lock:
            watched = list(self._watched)
        for w in watched:
            with w.handle:
                status = w.handle.take_event()
            change = int(getattr(status, "total_count_change", 0) or 0) if status else 0
            if change <= 0:
                continue
            new += change
            key = f"{w.topic} {w.kind}"
            with self._lock:
                self._counts[key] += change
                total = self._counts[key]
            text = _TEXT[(w.side, w.kind)].format(policy=_policy(status))
            self._log(f"warning: incompatible {'QoS' if w.kind == 'qos' else 'type'} on "
                      f"{w.topic}: {text} ({total} such endpoint(s) so far)")
        return new

    def start(self, period: float) -> None:
        """Poll from a background thread every ``period`` seconds (for owners whose own loop
        must not be interrupted, such as the replay's timed publishing)."""
        def run() -> None:
            while not self._stop.wait(period):
                self.poll()

        self._thread = threading.Thread(target=run, name="endpoint-events", daemon=True)
        self._thread.start()

    def summary(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)

    def close(self) -> None:
        """A last poll, then release the event handles (before their endpoints go)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.poll()
        with self._lock:
            watched, self._watched = self._watched, []
        for w in watched:
            w.handle.destroy_when_not_in_use()
