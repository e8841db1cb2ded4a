"""Peer process: subscribes raw to topics and saves what arrived (bytes + times) to a pickle.

    raw_listener.py OUT.pkl TOPIC=TYPE[:reliable] ... [--idle S] [--max S] [--each N --distinct K]

Each received message is stored as ``(topic, received_timestamp_ns, source_timestamp_ns, bytes)``;
``OUT.pkl.qos.json`` gets the reliability / durability the topic's publishers offered.
It stops ``--idle`` seconds after the last message (once one arrived), after ``--max`` seconds,
once ``--distinct`` different payloads have each arrived ``--each`` times (a looping replay seen
round N times, however long its start took), or on SIGINT/SIGTERM, then writes OUT.pkl and exits
0 (1 if nothing arrived).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pickle
import signal
import sys
import time
from typing import Any

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from clutch_rig.rig.teardown import exit_deadline


class Rounds:
    """With ``each`` > 0: done once ``distinct`` payloads have each arrived ``each`` times."""

    def __init__(self, each: int, distinct: int) -> None:
        self.each, self.distinct = each, distinct
        self.times: dict[bytes, int] = {}
        self.full = 0  # payloads that arrived ``each`` times

    @property
    def done(self) -> bool:
        return self.each > 0 and self.full >= self.distinct

    def note(self, data: bytes) -> None:
        if self.each <= 0:
            return
        k = self.times[data] = self.times.get(data, 0) + 1
        if k == self.each:
            self.full += 1


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("topics", nargs="+")
    ap.add_argument("--idle", type=float, default=2.0)
    ap.add_argument("--max", type=float, default=60.0)
    ap.add_argument("--each", type=int, default=0,
                    help="with --distinct: stop once that many payloads arrived this many times")
    ap.add_argument("--distinct", type=int, default=0)
    ap.add_argument("--rt-priority", type=int, default=0,
                    help="SCHED_FIFO priority for this process (0: normal scheduling)")
    args = ap.parse_args()
    if args.rt_priority > 0:  # before rclpy.init: the middleware threads inherit it
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
        except OSError as exc:
            print(f"cannot use SCHED_FIFO: {exc}", file=sys.stderr)
    stop = {"flag": False}

    def on_signal(*_a: Any) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("raw_listener")
    got: list[tuple[str, int, int, bytes]] = []
    rounds = Rounds(args.each, args.distinct)
    last = {"t": None}
    offered: dict[str, list[dict[str, int]]] = {}
    subs: list[tuple[Any, Any]] = []

    for spec in args.topics:
        topic, rest = spec.split("=", 1)
        type_name, _, rel = rest.partition(":")
        pkg, _, name = type_name.split("/")
        msg_type = getattr(importlib.import_module(f"{pkg}.msg"), name)
        qos = QoSProfile(
            depth=1000,
            reliability=ReliabilityPolicy.RELIABLE if rel == "reliable"
            else ReliabilityPolicy.BEST_EFFORT,
        )

        def cb(data: bytes, info: dict[str, Any], topic: str = topic) -> None:
            got.append((topic, info["received_timestamp"], info["source_timestamp"], data))
            if topic not in offered:  # the publishers' offered QoS, while they exist
                offered[topic] = [
                    {"reliability": int(i.qos_profile.reliability),
                     "durability": int(i.qos_profile.durability)}
                    for i in node.get_publishers_info_by_topic(topic)
                ]
            last["t"] = time.monotonic()
            rounds.note(data)

        subs.append((node.create_subscription(msg_type, topic, cb, qos, raw=True), cb))
    print("READY", flush=True)
    t_end = time.monotonic() + args.max
    # Poll the subscriptions (cheaper than an executor round trip per message, so this process
    # disturbs the timing it measures less); reception times come from the middleware.
    while not stop["flag"] and time.monotonic() < t_end:
        n = 0
        for sub, cb in subs:
            while True:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                cb(*taken)
                n += 1
        if not n:
            time.sleep(0.001)
        if last["t"] is not None and time.monotonic() - last["t"] > args.idle:
            break
        if rounds.done:
            break
    with open(args.out, "wb") as f:
        pickle.dump(got, f)
    with open(args.out + ".qos.json", "w") as f:
        json.dump(offered, f)
    exit_deadline(0 if got else 1, "raw_listener")  # the result is out: the teardown cannot hang
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if got else 1


if __name__ == "__main__":
    sys.exit(main())
