"""A command intake: subscriptions that no executor spins, drained in one call or by a thread.

The sim's command subscriptions belong to a node that no executor spins. :meth:`CommandIntake.drain`
takes *every* waiting message of every subscription and hands each to the subscription's
callback as ``callback(msg, info)``, ``info`` being the middleware's message info (a dict with
``publisher_gid``, ``source_timestamp``, ...). The sim's physics thread calls it at the start of
every loop period (two raw takes that find nothing, ~4 us, when no command came). With
:meth:`CommandIntake.start` a thread of its own does it instead, blocked on a wait set holding
just those subscriptions (and a guard condition to stop it), draining whenever any is ready: a
subscriber that has no loop of its own (the sim bench's counter). The sim used to run that
thread; its Python work per command (~0.1 ms of CPU at the rig's 2 kHz of commands, measured)
held the GIL whenever the physics thread let go of it, in every compiled step and every
publish, and the physics thread waited for it (docs/realtime.md, GIL).

Compared with an executor, one wake-up serves a whole burst (a 10 kHz command flood
costs one take, ~2 us, per message, instead of an executor round per message), and compared with
polling the subscriptions from the physics thread before each physics step (20 takes per 1 ms
loop period, ~35 us, even when nothing is sent) it costs nothing while no command arrives.

With a ``budget`` (:class:`~clutch_rig.rig.ingress.IngressBudget`) and ``owner(index)`` (the
publisher in control of subscription ``index``), each subscription's waiting messages are first
taken raw (the CDR bytes, the publisher's GID, the publication sequence number; no decoding), the
batch is admitted by the budget per kind at once, the newest of each kind first, and only the
admitted ones are decoded and delivered; the others are dropped (the budget counts them).
Publication sequence numbers that skip within one publisher are commands the middleware lost (a
KEEP_LAST writer overwrote them unacknowledged): counted through ``lost`` as dropped
(:class:`~clutch_rig.rig.ingress.PublisherSequences`; what a publisher sent before its first
taken message is counted apart, :attr:`CommandIntake.unseen`).

With ``refuse(index, raw, gid, n)`` as well, the ``n`` admitted messages of subscription
``index`` from publishers other than its owner (``raw`` and ``gid``: the CDR bytes and the
publisher of the first of them) are offered to it at once
before anything is read: where it returns True it has dealt with them (the sim counts them as
refused, not in control, when the owner still holds the topic), and only the owner's are decoded
and delivered; False delivers them one by one as without it (e.g. an owner gone, whose topic the
first of them takes over).

With ``skip_unmatched`` an empty take is avoided: a subscription is asked for its matched
publishers first (``get_publisher_count``, 4-8 us against 7-16 us for an empty take after a
0.8 ms sleep, measured in one process) and not taken from while it has none (and had none at the
previous drain), but every :data:`SWEEP_EVERY` drains regardless. The sim's command topics
have no publisher in ``scripts/bench sim``, and the turbine-torque topic has none in the rig
unless a controller commands the torque.

With ``arrivals`` a subscription is taken from only when a message has arrived on it since the
last take (:class:`~.arrival.ArrivalFlags`: rcl's new-message callback, compiled, sets a flag
without Python or the GIL; the flag is cleared before the take, so nothing is missed), and every
:data:`SWEEP_EVERY` drains regardless. A quiet topic then costs one read of its flag instead of
a matched-publisher count or an empty take. Where the callbacks cannot be registered
(:attr:`arrival_error` says why) the intake takes as without it.

The raw take is rclpy's ``take_message``. ``direct=True`` takes through rcl's serialized take by
ctypes instead (:class:`~.rcl_take.DirectTake`, the recorder's), which builds no message-info
dict: a message costs ~1 us less, but every drain pays ~10 us more, the ctypes calls running on
cold caches after the loop's sleep. Measured on this 2-vCPU VM with a drain every 1 ms (median
CPU per drain, interleaved in one process, b6bac8d's intake beside): 2 commands 105-120 us
direct, 99-110 rclpy, 94-106 before; 22 commands 197 / 209 / 198-205 us. It does not pay at the
rig's 2 commands a period and only breaks even under a 20 kHz flood, so the sim keeps rclpy's.
With ``direct=True`` but no librcl loaded it takes through rclpy (``take_error`` says why).

A subscription's ``decode(raw)`` (from ``decoders``) reads an admitted message from its bytes
(the sim's read the two fields it uses, :func:`clutch_rig.rig.commands.decode_pressure`: ~2 us
against ~18 us for rclpy's ``deserialize_message``, which builds three Python message objects);
where it returns None the message is deserialized by rclpy as without one.

With ``batches`` (one per subscription, None: its callback per message), the admitted
messages of a subscription are decoded and handed over as lists instead,
``batch(messages, gid)``, one call per run of consecutive messages of one publisher (after the
owner's topic refused the others': one call a drain): the sim validates, counts and queues a
publisher's batch in one pass (:meth:`clutch_rig.rig.runtime.RigRuntime.submit_pressures`), no
message-info dict built.

The callbacks run in the draining thread: with a thread of its own they must be thread-safe (the
sim's validate a command and queue it in :class:`~clutch_rig.rig.runtime.RigRuntime`, which
applies it before the next physics step).

:func:`bound_sample_memory` keeps the process's memory flat under oversized commands (a 10 MB
element name): by default Fast DDS keeps a reader's sample buffers at the largest size ever
received (the ``PREALLOCATED_WITH_REALLOC`` history memory policy rmw_fastrtps sets), and glibc
raises its mmap threshold after freeing a large block, so the next ones stay on the heap. Both
held 10 MB per 10 MB command. It gives the command readers the ``DYNAMIC`` policy (a sample's
buffer is freed with the sample) through a Fast DDS XML profile named by the topic, keeps
rmw_fastrtps's own policy for every other endpoint, and fixes glibc's mmap threshold at 128 KiB
so that large blocks go back to the system when freed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import tempfile
import threading
from collections.abc import Callable, Sequence
from contextlib import ExitStack, suppress
from typing import Any

from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription

from ..rig.ingress import IngressBudget, PublisherSequences
from .arrival import ArrivalFlags
from .rcl_take import GID, PUBLICATION_SEQUENCE, TAKE_FAILED, DirectTake
from .transport import SHM_SEGMENT_BYTES, configurable, participant_rtps, transport_descriptors

__all__ = ["READER_HISTORY_BOUND", "SWEEP_EVERY", "CommandIntake", "bound_sample_memory"]

#: with ``skip_unmatched``, every this many drains each subscription is taken from whatever its
#: matched publisher count says. A reader holds only samples of publishers matched when they
#: arrived, and the drain after the count falls to 0 still takes (what a publisher sent before it
#: went), so the sweep is for the one case left: a publisher matched, sent and went between two
#: drains. Its commands are then taken (and counted) up to this many periods late, not lost.
SWEEP_EVERY = 100

#: the largest message buffer the direct take keeps between drains [bytes] (commands are ~50)
_KEEP_BUFFER = 64 * 1024

_WAIT_NS = 100_000_000  # 0.1 s: how often the thread re-checks that it should keep running


class CommandIntake:
    """Start with :meth:`start`, stop with :meth:`stop` (joins the thread)."""

    def __init__(self, context: Context, subscriptions: Sequence[Subscription[Any]],
                 name: str = "command-intake",
                 owner: Callable[[int], bytes | None] | None = None,
                 budget: IngressBudget | None = None,
                 decoders: Sequence[Callable[[bytes], Any] | None] | None = None,
                 lost: Callable[[int], None] | None = None, direct: bool = False,
                 refuse: Callable[[int, bytes, bytes | None, int], bool] | None = None,
                 batches: Sequence[Callable[[list[Any], bytes | None], None] | None]
                 | None = None, skip_unmatched: bool = False, arrivals: bool = False,
                 ) -> None:
        handle = context.handle
        if handle is None:
            raise RuntimeError("the context is not initialised")
        self._context = context
        self._handle = handle
        self._subs = list(subscriptions)
        if (owner is None) != (budget is None):
            raise ValueError("a command budget needs the topics' owners, and the other way round")
        self._owner = owner
        self._budget = budget
        self._decoders = list(decoders) if decoders is not None else [None] * len(self._subs)
        if len(self._decoders) != len(self._subs):
            raise ValueError(f"{len(self._decoders)} decoders for {len(self._subs)} subscriptions")
        self._batches = list(batches) if batches is not None else [None] * len(self._subs)
        if len(self._batches) != len(self._subs):
            raise ValueError(f"{len(self._batches)} batch callbacks for {len(self._subs)} "
                             "subscriptions")
        self._skip_unmatched = skip_unmatched
        #: which subscriptions have had a message (None: not asked for; see the module docstring)
        self.arrivals = ArrivalFlags(self._subs) if arrivals else None
        #: why the arrival flags are not in effect, if they were asked for and are not
        self.arrival_error = (self.arrivals.error if self.arrivals is not None
                              and not self.arrivals.ok else None)
        self._flagged = self.arrivals is not None and self.arrivals.ok
        # per subscription: whether it had a matched publisher at the previous drain
        self._had_publisher = [True] * len(self._subs)
        self._drains = 0
        self._stop = threading.Event()
        with handle:
            self._guard = _rclpy.GuardCondition(handle)
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.taken = 0
        self.peak = 0  #: the most messages taken in one pass (what was waiting at a wake-up)
        self._lost = lost
        self._refuse = refuse
        # per subscription: each publisher's sequence numbers (bounded, rig/ingress.py)
        self._seqs = [PublisherSequences() for _ in self._subs]
        self._pointers: list[Any] = [None] * len(self._subs)
        self.direct: DirectTake | None = None
        self.take_error: str | None = None  #: why the intake takes through rclpy, if it does
        if budget is not None and direct:
            try:
                self.direct = DirectTake()
            except (OSError, AttributeError) as exc:  # no rcl library / symbol found
                self.take_error = str(exc)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self.arrivals is not None:
            self.arrivals.close()  # before the node destroys the subscriptions
        if self._context.ok():
            with self._guard:
                self._guard.trigger_guard_condition()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def drain(self) -> int:
        """Take every waiting message now and deliver (or drop) it; returns how many were taken.

        With a budget, a subscription's waiting messages are taken raw first, and admitted
        newest first: what a budget drops after a stall are the oldest commands (the sim keeps
        only the latest value per input anyway); the admitted ones are delivered in order."""
        n = 0
        owner_of, budget = self._owner, self._budget
        self._drains += 1
        sweep = self._drains % SWEEP_EVERY == 0
        arrivals = self.arrivals
        for index, sub in enumerate(self._subs):
            # the flag is cleared here, before the take (a message arriving meanwhile sets it)
            if arrivals is not None and not arrivals.take_due(index) and not sweep:
                continue
            if owner_of is None or budget is None:
                while (taken := self._take(sub, sub.raw)) is not None:
                    n += 1
                    sub.callback(taken[0], taken[1])  # type: ignore[call-arg]
                continue
            batch = (self._take_direct(index, sub) if self.direct is not None
                     else self._take_rclpy(index, sub, sweep))
            if not batch:
                continue
            n += len(batch)
            # the owner cannot change while the batch is admitted (only a delivery changes it)
            owner = owner_of(index)
            mine = [owner is not None and gid == owner for _raw, gid in batch]
            n_in = sum(mine)
            g_in, g_out = budget.grant(index, n_in, len(batch) - n_in)
            if g_in + g_out < len(batch):  # the newest of each kind, in their order
                batch = _newest(batch, mine, n_in, g_in, g_out)
                mine = [owner is not None and gid == owner for _raw, gid in batch]
                n_in = g_in
            if owner is not None and n_in < len(batch) and self._refuse is not None \
                    and self._refuse(index, *next(item for item, m in zip(batch, mine,
                                                                          strict=True)
                                                  if not m), len(batch) - n_in):
                # the others' commands refused at once (the owner holds the topic): only the
                # owner's are read and delivered
                batch = [item for item, m in zip(batch, mine, strict=True) if m]
            decode = self._decoders[index]
            if (deliver := self._batches[index]) is not None and not sub.raw:
                _deliver_runs(batch, decode, sub.msg_type, deliver)
                continue
            for raw, gid in batch:
                if sub.raw:
                    msg = raw
                elif decode is None or (msg := decode(raw)) is None:
                    msg = deserialize_message(raw, sub.msg_type)
                info: Any = {"publisher_gid": {"data": gid}} if gid else {}
                sub.callback(msg, info)  # type: ignore[call-arg]
        self.taken += n
        self.peak = max(self.peak, n)
        return n

    def _take_direct(self, index: int, sub: Subscription[Any]) -> list[tuple[bytes, bytes]]:
        """Every waiting message of ``sub`` as (CDR bytes, publisher GID), one
        ``rcl_take_serialized_message`` each (:class:`~.rcl_take.DirectTake`), no message-info
        dict; each publisher's sequence numbers counted (``lost`` told of the gaps)."""
        direct = self.direct
        assert direct is not None
        take, message, info = direct.take, direct.message, direct.info
        message_ref, info_ref, string_at = direct.message_ref, direct.info_ref, direct.string_at
        info_bytes, see, lost = direct.info_bytes, self._seqs[index].see, self._lost
        batch: list[tuple[bytes, bytes]] = []
        append = batch.append
        with sub.handle:  # held for the whole batch: one lock round per subscription
            pointer = self._pointers[index]
            if pointer is None:  # the rcl_subscription_t, fixed for the subscription's life
                pointer = self._pointers[index] = direct.pointer(sub.handle.pointer)
            while True:
                rc = take(pointer, message_ref, info_ref, None)
                if rc:
                    if rc == TAKE_FAILED:
                        break
                    direct.reset_error()
                    raise RuntimeError(f"taking a command of {sub.topic_name} failed (rcl {rc})")
                gid = bytes(info_bytes[GID])
                if (gap := see(gid, info[PUBLICATION_SEQUENCE])) and lost is not None:
                    lost(gap)
                append((string_at(message.buffer, message.buffer_length), gid))
        if batch and message.buffer_capacity > _KEEP_BUFFER:  # an oversized command grew it
            direct.shrink()
        return batch

    def _take_rclpy(self, index: int, sub: Subscription[Any], sweep: bool = True
                    ) -> list[tuple[bytes, bytes | None]]:
        """:meth:`_take_direct` through rclpy's ``take_message`` (~2 us and a dict a message).

        With ``skip_unmatched``, a subscription that has no matched publisher now and had none
        at the previous drain is not taken from (unless ``sweep``): see :data:`SWEEP_EVERY`."""
        handle = sub.handle
        with handle:
            if self._skip_unmatched and not self._flagged:  # the flag said "something came"
                had = self._had_publisher[index]
                has = self._had_publisher[index] = handle.get_publisher_count() > 0
                if not (has or had or sweep):
                    return []
            take, msg_type = handle.take_message, sub.msg_type
            if (taken := take(msg_type, True)) is None:  # nothing waiting: most periods
                return []
            batch: list[tuple[bytes, bytes | None]] = []
            see, lost = self._seqs[index].see, self._lost
            while taken is not None:
                raw, info = taken
                g = info.get("publisher_gid")
                gid = bytes(g["data"]) if g else None
                if gid is not None:
                    seq = info["publication_sequence_number"]
                    if (gap := see(gid, -1 if seq is None or seq >= 2**63 else int(seq))) \
                            and lost is not None:
                        lost(gap)
                batch.append((raw, gid))
                taken = take(msg_type, True)
        return batch

    @property
    def takes_on_arrival(self) -> bool:
        """Whether a subscription is taken from only when its arrival flag is set (the flags
        asked for and their callbacks registered)."""
        return self._flagged

    @property
    def gaps(self) -> int:
        """Commands the middleware lost between two taken from one publisher (its publication
        sequence numbers skip: a KEEP_LAST writer overwrote them unacknowledged)."""
        return sum(s.gaps for s in self._seqs)

    @property
    def unseen(self) -> int:
        """Commands published before the first one taken from their publisher (its first
        sequence number - 1: sent before this reader matched it, or before the sim began)."""
        return sum(s.unseen for s in self._seqs)

    @staticmethod
    def _take(sub: Subscription[Any], raw: bool) -> tuple[Any, Any] | None:
        with sub.handle:
            return sub.handle.take_message(sub.msg_type, raw)

    def _run(self) -> None:
        try:
            with ExitStack() as stack:
                stack.enter_context(self._handle)
                for sub in self._subs:
                    stack.enter_context(sub.handle)
                stack.enter_context(self._guard)
                ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self._handle)
                while not self._stop.is_set() and self._context.ok():
                    ws.clear_entities()
                    for sub in self._subs:
                        ws.add_subscription(sub.handle)
                    ws.add_guard_condition(self._guard)
                    ws.wait(_WAIT_NS)
                    if self._stop.is_set():
                        return
                    if ws.get_ready_entities("subscription"):
                        self.drain()
        except Exception:  # the context went down under us (shutdown): nothing left to take
            if self._context.ok() and not self._stop.is_set():
                raise


# Everything rmw_fastrtps sets by code when it is not told to leave the XML in charge (its
# participant.cpp, publisher.cpp, subscription.cpp: builtin endpoints and every reader and writer
# PREALLOCATED_WITH_REALLOC, data sharing off, synchronous publication), so that with
# RMW_FASTRTPS_USE_QOS_FROM_XML=1 only the command readers differ: DYNAMIC.
_PROFILES = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com">
{descriptors}  <participant profile_name="clutch_rig_participant" is_default_profile="true">
{rtps}  </participant>
  <data_writer profile_name="clutch_rig_writer" is_default_profile="true">
    <qos>
      <publishMode><kind>SYNCHRONOUS</kind></publishMode>
      <data_sharing><kind>OFF</kind></data_sharing>
    </qos>
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </data_writer>
  <data_reader profile_name="clutch_rig_reader" is_default_profile="true">
    <qos><data_sharing><kind>OFF</kind></data_sharing></qos>
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </data_reader>
{readers}</profiles>
"""
_BUILTIN = (
    "        <readerHistoryMemoryPolicy>PREALLOCATED_WITH_REALLOC</readerHistoryMemoryPolicy>\n"
    "        <writerHistoryMemoryPolicy>PREALLOCATED_WITH_REALLOC</writerHistoryMemoryPolicy>\n")
_READER = """  <data_reader profile_name="{topic}">
    <topic>
      <resourceLimitsQos>
        <max_samples>{bound}</max_samples>
        <max_instances>1</max_instances>
        <max_samples_per_instance>{bound}</max_samples_per_instance>
        <allocated_samples>64</allocated_samples>
      </resourceLimitsQos>
    </topic>
    <qos><data_sharing><kind>OFF</kind></data_sharing></qos>
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
  </data_reader>
"""
#: the most samples a command reader holds: beyond it the reader refuses samples, so a reliable
#: publisher is held back (its publish blocks, then fails) instead of the sim queueing them
READER_HISTORY_BOUND = 4096
_M_MMAP_THRESHOLD = -3  # glibc mallopt parameter


def _newest(batch: list[Any], mine: list[bool], n_in: int, g_in: int, g_out: int) -> list[Any]:
    """The last ``g_in`` items of ``batch`` whose ``mine`` is true and the last ``g_out`` of
    the others (``n_in`` items are mine), in batch order."""
    n = len(batch)
    if n_in == 0:
        return batch[n - g_out:] if g_out else []
    if n_in == n:
        return batch[n - g_in:] if g_in else []
    ours = [i for i in range(n) if mine[i]]
    theirs = [i for i in range(n) if not mine[i]]
    keep = sorted((ours[len(ours) - g_in:] if g_in else [])
                  + (theirs[len(theirs) - g_out:] if g_out else []))
    return [batch[i] for i in keep]


def _deliver_runs(batch: Sequence[tuple[bytes, bytes | None]],
                  decode: Callable[[bytes], Any] | None, msg_type: Any,
                  deliver: Callable[[list[Any], bytes | None], None]) -> None:
    """The decoded messages of ``batch`` to ``deliver(messages, gid)``, one call per run of
    consecutive messages of one publisher (in order: normally the whole batch, the owner's)."""
    if not batch:
        return
    run_gid = batch[0][1]
    msgs: list[Any] = []
    append = msgs.append
    for raw, gid in batch:
        if gid != run_gid:
            deliver(msgs, run_gid)
            msgs, run_gid = [], gid
            append = msgs.append
        if decode is None or (msg := decode(raw)) is None:
            msg = deserialize_message(raw, msg_type)
        append(msg)
    deliver(msgs, run_gid)


def _gid(info: Any) -> bytes | None:
    gid = info.get("publisher_gid")
    return bytes(gid["data"]) if gid else None


def bound_sample_memory(topics: Sequence[str], segment: int = SHM_SEGMENT_BYTES
                        ) -> Callable[[], None]:
    """Call before ``rclpy.init``: readers of ``topics`` (fully qualified ROS names) free each
    sample's buffer with the sample; the participant gets the rig's transport (:mod:`.transport`)
    with a ``segment``-byte shared-memory segment.
    Returns a cleanup. Does nothing to the middleware
    configuration when it is not Fast DDS or the user configures Fast DDS by XML already.
    The cleanup removes the profile file: call it when the process ends (Fast DDS reads the file
    again as entities are created)."""
    libc_name = ctypes.util.find_library("c")
    if libc_name is not None:
        with suppress(OSError, AttributeError):
            ctypes.CDLL(libc_name).mallopt(_M_MMAP_THRESHOLD, 128 * 1024)
    if not configurable() or "RMW_FASTRTPS_USE_QOS_FROM_XML" in os.environ:
        return lambda: None
    fd, path = tempfile.mkstemp(prefix="clutch_rig_dds_", suffix=".xml")
    with os.fdopen(fd, "w") as fh:
        readers = "".join(_READER.format(topic=t, bound=READER_HISTORY_BOUND) for t in topics)
        fh.write(_PROFILES.format(descriptors=transport_descriptors(segment=segment),
                                  rtps=participant_rtps(builtin=_BUILTIN), readers=readers))
    os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = path
    os.environ["RMW_FASTRTPS_USE_QOS_FROM_XML"] = "1"

    def cleanup() -> None:
        with suppress(OSError):
            os.unlink(path)

    return cleanup
