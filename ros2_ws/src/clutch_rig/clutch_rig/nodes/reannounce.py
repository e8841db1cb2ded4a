"""Re-announcing a node's ROS graph entities after its process stalled past its lease.

The live node and the recorder run a short participant lease (3 s, announced every third of
it) so that the rig's writers stop serving them soon after they die; every other rig process
keeps Fast DDS's 20 s. After a stall of such a process longer than its lease (SIGSTOP, a
starved machine), its peers drop the participant and find it again at its next announcement,
and its topics and messages come back by themselves. Its ROS graph information
(``ros_discovery_info``, which names its nodes) does not: the process's writer of it still
counts those peers as up to date, since on its side their 20 s lease never ran out (unequal
leases, eProsima/Fast-DDS#155). From then on the peers see the node's topics but not the node
(``ros2 node list``), until it creates or destroys an endpoint. :class:`Reannounce` does that
(a subscription created and destroyed at once) when the node's loop finds it ran a third of
the lease or more late, and again one lease later (docs/live.md, "A stall longer than the
lease"; tests/live/test_live_node.py, tests/ros/test_record_stall.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from std_msgs.msg import Empty

__all__ = ["Reannounce"]

#: the subscription whose creation and destruction re-announce the node (never published to)
TOPIC = "~/_graph_refresh"


def _never_called(_msg: Any) -> None:  # the subscription is destroyed before any message
    pass


class Reannounce:
    """``after(late, now)``, called from the node's loop with how many seconds ``late`` it came
    back to its top: from a stall of a third of ``lease`` on, logs ``warn`` once and
    re-announces the node at once and again one lease later (times ``now``, monotonic s)."""

    def __init__(self, node: Any, lease: float, warn: Callable[[str], object], loop: str,
                 callback_group: Any = None) -> None:
        self.node = node
        self.lease = lease
        self.stall_s = lease / 3.0  # the announcement period: peers may have missed one
        self.warn = warn
        self.loop = loop
        self.callback_group = callback_group
        self.count = 0  # re-announcements made
        self._at: list[float] = []

    def after(self, late: float, now: float) -> None:
        if late >= self.stall_s:
            self.warn(f"{self.loop} ran {late:.1f} s late (the process stalled): peers may "
                      f"have dropped this participant (lease {self.lease:g} s); re-announcing "
                      "its graph entities")
            self._at = [now, now + self.lease + self.stall_s]
        while self._at and now >= self._at[0]:
            self._at.pop(0)
            self.node.destroy_subscription(self.node.create_subscription(
                Empty, TOPIC, _never_called, 1, callback_group=self.callback_group))
            self.count += 1
