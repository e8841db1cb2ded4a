"""Replay node: ``replay PATH.mcap [--rate R] [--loop]`` republishes a recorded bag.

The node is ``replay`` in the rig's namespace (``/clutch_rig`` unless remapped with
``--ros-args -r __ns:=/other``). Every message is published on its recorded topic (the recorded,
fully qualified name), with the QoS its publishers offered when it was
recorded (``offered_qos_profiles``), as the raw CDR bytes from the file -- so subscribers receive
exactly what was recorded.  Timing follows the recorded ``log_time`` (receive time), scaled by
``1/R``: each message has an absolute deadline ``t0 + (log_time - first_log_time) / R`` on the
monotonic clock and the loop sleeps to it (coarse sleep, then a short spin), so errors do not
accumulate.  ``--loop`` starts over after the last message.  Works on complete and truncated
(crash-cut) bags alike.  A subscription that requests what a publisher does not offer (say a
reliable reader of a best-effort topic) is logged and counted (:mod:`.endpoint_events`).  Bad
arguments, a missing or unreadable bag and a bag with nothing to publish are refused with one line
and exit code 2.
"""

from __future__ import annotations

import argparse
import atexit
import gc
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from clutch_rig.bag.reader import BagReadResult
    from clutch_rig.rig.realtime import WakeupLatency

    from .endpoint_events import EndpointEvents


def _int_in(lo: int, hi: int | None) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(
                f"must be >= {lo}" + (f" and <= {hi}" if hi is not None else "") + f", got {v}")
        return v

    return parse


def build_parser() -> argparse.ArgumentParser:
    from .record import OneLineArgumentParser, nonnegative_float, positive_float

    p = OneLineArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    p.add_argument("bag", help="MCAP file written by the recorder (or any ros2 MCAP bag)")
    p.add_argument("--rate", type=positive_float, default=1.0,
                   help="playback rate factor (default 1)")
    p.add_argument("--loop", action="store_true", help="start over at the end")
    p.add_argument("--topics", nargs="*", default=None, help="only these topics")
    p.add_argument(
        "--delay", type=nonnegative_float, default=0.5,
        help="seconds between creating the publishers and the first message (discovery)",
    )
    p.add_argument(
        "--wait-subscribers", type=_int_in(0, None), default=0, metavar="N",
        help="before starting, wait (up to --wait-timeout) until every topic has N subscribers",
    )
    p.add_argument("--wait-timeout", type=positive_float, default=30.0)
    p.add_argument(
        "--rt-priority", type=_int_in(0, 99), default=0, metavar="N",
        help="run the replay (its timed loop and the middleware threads) with SCHED_FIFO "
             "priority N (1-99; needs root or CAP_SYS_NICE); on a busy machine this is what "
             "keeps the timing within a few ms. Default 0: normal scheduling",
    )
    p.add_argument(
        "--cpu-dma-latency", type=_int_in(-1, None), default=0, metavar="US",
        help="hold a PM QoS CPU wake-up latency request of US microseconds while replaying "
             "(clutch_rig.rig.realtime.WakeupLatency; needs /dev/cpu_dma_latency, root); "
             "-1: none. Default 0",
    )
    p.add_argument("--quiet", action="store_true")
    return p


SPIN_S = 0.0002  # busy-wait only the last 0.2 ms before a deadline (sleep overshoot ~0.1 ms)
#: a publication later than this after its deadline counts as late (log line, /diagnostics)
LATE_S = 0.002


def _sleep_until(deadline: float) -> None:
    """Sleep to an absolute monotonic deadline: kernel sleep, then a short spin.

    Spinning only the last ``SPIN_S`` keeps the process mostly asleep (a process that spins for
    whole periods is the one the scheduler preempts on a busy machine)."""
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return
        if remaining > SPIN_S:
            time.sleep(remaining - SPIN_S)


Log = Callable[[str], None]
Message = tuple[int, str, bytes]  # (log_time ns, topic, CDR bytes)


def _logger(quiet: bool) -> Log:
    def log(msg: str) -> None:
        if not quiet:
            print(f"[replay] {msg}", file=sys.stderr, flush=True)

    return log


def _load(bag: str, topics: list[str] | None, log: Log
          ) -> tuple[list[Message], BagReadResult] | None:
    """The bag's messages in log-time order and what was read; None (said in one line) when the
    bag cannot be read or holds nothing to publish."""
    from clutch_rig.bag.reader import BagReadResult, NotAnMcapFileError, iter_raw

    try:
        res = BagReadResult()
        messages = [
            (m.log_time, ch.topic, m.data)
            for _s, ch, m in iter_raw(bag, topics=topics, result=res)
        ]
    except OSError as exc:
        print(f"[replay] error: cannot read {bag}: {exc.strerror or exc}", file=sys.stderr)
        return None
    except NotAnMcapFileError as exc:
        print(f"[replay] error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return None
    if res.truncated:
        log(f"bag is truncated ({res.error or 'no footer'}); replaying the {len(messages)} "
            "messages before the cut")
    if not messages:
        which = f" on the topics {topics}" if topics else ""
        print(f"[replay] error: no messages in {bag}{which}", file=sys.stderr)
        return None
    messages.sort(key=lambda x: x[0])
    return messages, res


class _StopFlag:
    """Set by SIGINT / SIGTERM; the waiting and playback loops poll it."""

    def __init__(self) -> None:
        self.set = False
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, _signum: int, _frame: Any) -> None:
        self.set = True


def _set_priority(priority: int, log: Log) -> None:
    """SCHED_FIFO ``priority`` for this thread (0: none). Before rclpy.init: the middleware's
    threads inherit the policy of this thread."""
    if priority <= 0:
        return
    from clutch_rig.rig.realtime import sched_fifo

    reason = sched_fifo(priority)
    if reason is None:
        log(f"SCHED_FIFO priority {priority}")
    else:
        log(f"warning: cannot use SCHED_FIFO priority {priority} ({reason}); normal scheduling")


def _request_wakeup(latency_us: int, log: Log) -> WakeupLatency | None:
    """A held PM QoS CPU wake-up latency request (-1: none; a refused one is logged)."""
    from clutch_rig.rig.realtime import WakeupLatency

    wakeup = None
    if latency_us < 0:
        return wakeup
    try:
        wakeup = WakeupLatency.request(latency_us)
        log(f"holding a {latency_us} us CPU wake-up latency request (PM QoS)")
    except OSError as exc:
        log(f"no CPU wake-up latency request ({WakeupLatency.DEVICE}: {exc.strerror})")
    return wakeup


def _start_health(node: Any, events: EndpointEvents, counts: dict[str, float]
                  ) -> tuple[threading.Event, threading.Thread]:
    """The /diagnostics thread: once a second, the playback loop's ``counts`` as the replay's
    health. Returns its stop event and the thread."""
    import rclpy

    from clutch_rig.rig.health import ReplaySample, replay_health

    from .diagnostics import DIAGNOSTICS_PERIOD, Diagnostics

    health = Diagnostics(node, "playback")
    health_stop = threading.Event()

    def report_health() -> None:
        before = None
        while not health_stop.wait(DIAGNOSTICS_PERIOD) and rclpy.ok():
            now = ReplaySample(published=int(counts["published"]), late=int(counts["late"]),
                               late_max=float(counts["late_max"]),
                               qos_incompatible=sum(events.summary().values()))
            try:
                health.publish(replay_health(now, before), node.get_clock().now().to_msg())
            except Exception:  # the context went down under the thread (shutdown)
                return
            before = now

    health_thread = threading.Thread(target=report_health, name="diagnostics", daemon=True)
    health_thread.start()
    return health_stop, health_thread


def _offered_qos(channel: Any) -> Any:
    """The QoS the channel's publishers offered when it was recorded (depth 100 if unknown)."""
    from clutch_rig.bag.qos import profiles_from_yaml

    from .record import dict_to_qos

    profiles = profiles_from_yaml(channel.metadata.get("offered_qos_profiles", ""))
    if profiles:
        return dict_to_qos(profiles[0])
    from rclpy.qos import QoSProfile

    return QoSProfile(depth=100)


def _publishers(node: Any, res: BagReadResult, messages: list[Message], events: EndpointEvents,
                log: Log) -> dict[str, Any]:
    """One publisher per recorded topic that has messages and an importable type."""
    from .endpoint_events import NO_DEFAULT_PUBLISHER_EVENTS
    from .record import import_message_type

    publishers: dict[str, Any] = {}
    used = {topic for _t, topic, _d in messages}
    for ch in res.channels.values():
        if ch.topic not in used or ch.topic in publishers:
            continue
        schema = res.schemas.get(ch.schema_id)
        if schema is None:
            continue
        try:
            msg_type = import_message_type(schema.name)
        except Exception as exc:
            log(f"warning: skipping {ch.topic}: type {schema.name} not importable ({exc})")
            continue
        qos = _offered_qos(ch)
        publishers[ch.topic] = node.create_publisher(
            msg_type, ch.topic, qos, event_callbacks=NO_DEFAULT_PUBLISHER_EVENTS)
        events.watch_publisher(publishers[ch.topic], ch.topic)
        log(f"publishing {ch.topic} [{schema.name}] ({qos.reliability.name.lower()})")
    return publishers


def _wait_for_subscribers(publishers: dict[str, Any], n: int, timeout: float, stop: _StopFlag,
                          log: Log) -> None:
    t_end = time.monotonic() + timeout
    while not stop.set and time.monotonic() < t_end:
        if all(p.get_subscription_count() >= n for p in publishers.values()):
            break
        time.sleep(0.05)
    else:
        if not stop.set:
            log(f"warning: not every topic has {n} subscribers; starting anyway")


def _play(messages: list[Message], publishers: dict[str, Any], rate: float, loop: bool,
          stop: _StopFlag, counts: dict[str, float], log: Log) -> tuple[int, float, int]:
    """Publish every message at its deadline (once, or until stopped with ``loop``); returns
    (published, worst lateness s, number later than LATE_S)."""
    first = messages[0][0]
    span = (messages[-1][0] - first) / 1e9 / rate
    log(f"replaying {len(messages)} messages over {span:.2f} s at rate {rate:g}"
        + (" (looping)" if loop else ""))
    published = 0
    late_max = 0.0
    n_late = 0
    gc.collect()
    gc.freeze()  # the bag's messages stay alive: keep the collector from scanning them
    gc.disable()  # no collector pauses inside the timed loop (the loop allocates little)
    while not stop.set:
        t0 = time.monotonic() + 0.01
        for log_time, topic, data in messages:
            if stop.set:
                break
            deadline = t0 + (log_time - first) / 1e9 / rate
            _sleep_until(deadline)
            late = time.monotonic() - deadline
            late_max = max(late_max, late)
            n_late += late > LATE_S
            publishers[topic].publish(data)
            published += 1
            counts["published"], counts["late"], counts["late_max"] = published, n_late, late_max
        if not loop:
            break
    gc.enable()
    return published, late_max, n_late


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ..rig.teardown import exit_deadline
    from .endpoint_events import EndpointEvents
    from .params import DEFAULT_NAMESPACE
    from .record import parse_command_line
    from .transport import PUBLISHER_SEGMENT_BYTES, rig_transport

    raw_argv = sys.argv if argv is None else ["replay", *argv]
    args = parse_command_line(build_parser(), raw_argv)
    log = _logger(args.quiet)
    loaded = _load(args.bag, args.topics, log)
    if loaded is None:
        return 2
    messages, res = loaded
    stop = _StopFlag()
    _set_priority(args.rt_priority, log)
    wakeup = _request_wakeup(args.cpu_dma_latency, log)
    # the middleware reads it until the process ends; the sim's output needs the sim's segment
    _profile, cleanup = rig_transport(segment=PUBLISHER_SEGMENT_BYTES)
    atexit.register(cleanup)
    try:
        rclpy.init(args=raw_argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # malformed --ros-args
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"[replay] error: cannot start ROS: {reason}", file=sys.stderr, flush=True)
        if wakeup is not None:
            wakeup.release()
        return 2
    node = rclpy.create_node("replay", namespace=DEFAULT_NAMESPACE)
    events = EndpointEvents(log)
    # the playback loop's counters, read once a second by the /diagnostics thread
    counts = {"published": 0, "late": 0, "late_max": 0.0}
    health_stop, health_thread = _start_health(node, events, counts)
    publishers = _publishers(node, res, messages, events, log)
    messages = [m for m in messages if m[1] in publishers]
    events.start(0.2)
    if not messages:
        print("[replay] error: no topic of the bag can be published here", file=sys.stderr)
        health_stop.set()
        events.close()
        node.destroy_node()
        rclpy.try_shutdown()
        return 2

    if args.wait_subscribers:
        _wait_for_subscribers(publishers, args.wait_subscribers, args.wait_timeout, stop, log)
    time.sleep(max(0.0, args.delay))
    published, late_max, n_late = _play(messages, publishers, args.rate, args.loop, stop, counts,
                                        log)
    log(f"published {published} messages; worst lateness {late_max * 1e3:.2f} ms, "
        f"{n_late} later than {LATE_S * 1e3:g} ms")
    time.sleep(0.3)  # let reliable data drain
    health_stop.set()
    health_thread.join(timeout=2.0)
    incompatible = events.summary()
    if incompatible:
        log(f"warning: incompatible endpoints seen: {incompatible}")
    events.close()
    if wakeup is not None:
        wakeup.release()
    exit_deadline(0, "replay")  # everything is sent: the teardown cannot hang the exit
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
