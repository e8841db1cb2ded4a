"""The Fast DDS transport every rig process runs with: one shared-memory configuration.

Messages between processes on one host go through Fast DDS's shared-memory transport: the sender
puts the message in a buffer of its own *segment* and pushes a descriptor of it into the
receiver's listening *port*, a ring of descriptors. Two Fast DDS defaults (SharedMemTransport
descriptor documentation) bound how long a receiver may stall before best-effort messages are
lost, whatever its readers' history depth:

* the port holds 512 descriptors: at the rig's rates (state, friction and /clock at 1 kHz, two
  commands per period) ~0.1 s of the recorder's input;
* the sender's segment holds 512 KiB of messages: the sim's ~0.8 k messages, ~0.3 s. A buffer
  still referenced by a stalled reader's port is reused when the segment is full, and the reader
  finds the descriptor stale.

Measured (SIGSTOP of the recorder while sim, controller and recorder ran): a 0.4 s stall lost a
232 ms run of /clock, state and friction with the defaults; with every port 16384 deep and the
senders' segments 8 MiB nothing was lost through a 1 s stall.

Why *every* rig process gets the deep port, not only the recorder: a port's depth is fixed by
whoever creates it. A sender that writes to a port that does not exist yet (a participant that
has gone, or has not opened it) creates it with the sender's own depth, and a listener that later
gets the same port id opens the existing healthy port as it is (Fast DDS
``SharedMemGlobal::open_port``). A recorder configured for 16384 was seen on a 512-deep port
left by an earlier process; with one configuration for all rig processes any port they create
is deep.

A third default decides what a *dead* receiver costs its senders. A SIGKILLed process leaves its
port behind, its listener marked waiting; each sender's shared-memory watchdog (a Fast DDS thread
waking every second) marks such a port bad once its listener has not moved for the port's
``healthy_check_timeout_ms`` (Fast DDS default 1000), and every push to a bad port then opens the
port afresh (``SharedMemTransport::find_port``, ``open_port_internal``: a new 65536-cell ring
set to zero) until the receiver's lease runs out and its readers are dropped. The rig's ports
wait :data:`SHM_HEALTHY_CHECK_MS` instead, longer than the rig's 3 s leases: a dead recorder's
readers are dropped first, and its port is never reopened (docs/realtime.md, "A SIGKILLed
recorder and the senders' segments"). Like the depth, the timeout is the port creator's.

The user's own configuration wins: with ``FASTDDS_DEFAULT_PROFILES_FILE`` (or the older
``FASTRTPS_DEFAULT_PROFILES_FILE``, or ``FASTDDS_BUILTIN_TRANSPORTS``) set, or another RMW, the
middleware is left alone.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from contextlib import suppress

__all__ = [
    "PUBLISHER_SEGMENT_BYTES",
    "SHM_HEALTHY_CHECK_MS",
    "SHM_PORT_QUEUE",
    "SHM_SEGMENT_BYTES",
    "configurable",
    "participant_rtps",
    "rig_transport",
    "transport_descriptors",
    "use_profile",
]

#: descriptors in every listening port a rig process creates (Fast DDS default 512): ~9 s of the
#: recorder's input at the rig's ~7 kHz (state, friction, joint states and /clock at 1 kHz from
#: the sim, two commands per period, diagnostics), so a dead recorder's port does not fill within
#: its 3 s lease either (16384 did: a full port held the controller's publishes back long enough
#: to fake a command timeout, seen in a clean-clone CI run)
SHM_PORT_QUEUE = 65536
#: how long a listener of a port a rig process creates may sit still before the senders' watchdog
#: marks the port bad [ms] (Fast DDS default 1000). Longer than the 3 s lease of the rig's
#: subscribers (record, live) plus the watchdog's 1 s wake-up, so that a SIGKILLed subscriber's
#: readers are dropped before its port is marked bad: with 1000, every publish after that
#: reopened the port, and the sim's periods took ~8 ms from 1 to 3 s after the recorder's SIGKILL
#: (1345 of those 2000 late; none with 5000, measured); and no longer than what
#: the senders' segments hold of their output (the sim's 32 MiB: ~6 s), since the buffers in a
#: dead port are released only when it is marked bad. By the same code, a live subscriber
#: stalled for less than this no longer has its port regenerated under it (not measured).
SHM_HEALTHY_CHECK_MS = 5000
#: a rig process's shared-memory segment (Fast DDS default 512 KiB): the recorder and the live
#: bridge, which send little (diagnostics; the bridge a user's commands)
SHM_SEGMENT_BYTES = 8 * 2**20
#: the segment of a process that publishes every loop period (the sim, the replay, the shift
#: controller): it must hold what they publish while a SIGKILLed subscriber's dead port keeps
#: every buffer referenced until its lease runs out (the recorder's 3 s); the sim's 8 MiB were
#: full after ~1.5 s, and each publish then cost ~10 ms (docs/realtime.md, "A SIGKILLed recorder
#: and the senders' segments"). Fast DDS allocates it in full in /dev/shm (35 MiB for 32): a
#: container needs --shm-size of 128 MiB or more.
PUBLISHER_SEGMENT_BYTES = 32 * 2**20

_USER_CONFIG = ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE",
                "FASTDDS_BUILTIN_TRANSPORTS")

_DESCRIPTORS = """  <transport_descriptors>
    <transport_descriptor>
      <transport_id>clutch_rig_shm</transport_id>
      <type>SHM</type>
      <segment_size>{segment}</segment_size>
      <port_queue_capacity>{queue}</port_queue_capacity>
      <healthy_check_timeout_ms>{healthy}</healthy_check_timeout_ms>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>clutch_rig_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
"""

_LEASE = """        <discovery_config>
          <leaseDuration><sec>{lease_s}</sec><nanosec>{lease_ns}</nanosec></leaseDuration>
          <leaseAnnouncement><sec>{ann_s}</sec><nanosec>{ann_ns}</nanosec></leaseAnnouncement>
        </discovery_config>
"""

_RTPS = """    <rtps>
      <builtin>
{builtin}      </builtin>
      <userTransports>
        <transport_id>clutch_rig_shm</transport_id>
        <transport_id>clutch_rig_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
"""

_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com">
{descriptors}  <participant profile_name="clutch_rig_participant" is_default_profile="true">
{rtps}  </participant>
</profiles>
"""


def configurable() -> bool:
    """True when this process may configure Fast DDS itself (see the module docstring)."""
    return (os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp"
            and not any(k in os.environ for k in _USER_CONFIG))


def _sec_ns(seconds: float) -> tuple[int, int]:
    whole = math.floor(seconds)
    ns = round((seconds - whole) * 1e9)
    return (whole + 1, 0) if ns >= 1_000_000_000 else (whole, ns)


def transport_descriptors(queue: int = SHM_PORT_QUEUE, segment: int = SHM_SEGMENT_BYTES,
                          healthy_check_ms: int = SHM_HEALTHY_CHECK_MS) -> str:
    """The ``<transport_descriptors>`` element: shared memory (``queue`` deep ports whose
    listeners may sit still ``healthy_check_ms`` before a port is marked bad, a
    ``segment``-byte segment) and UDPv4, Fast DDS's two built-in transports."""
    return _DESCRIPTORS.format(queue=int(queue), segment=int(segment),
                               healthy=int(healthy_check_ms))


def participant_rtps(lease: float | None = None, builtin: str = "") -> str:
    """The participant's ``<rtps>`` element using :func:`transport_descriptors`: ``builtin``
    (XML lines) inside ``<builtin>``, and a participant lease of ``lease`` s announced every third
    of it (``None``: Fast DDS's 20 s)."""
    if lease is not None:
        lease_s, lease_ns = _sec_ns(lease)
        ann_s, ann_ns = _sec_ns(lease / 3.0)
        builtin += _LEASE.format(lease_s=lease_s, lease_ns=lease_ns, ann_s=ann_s, ann_ns=ann_ns)
    return _RTPS.format(builtin=builtin)


def use_profile(xml: str, prefix: str) -> tuple[str, Callable[[], None]]:
    """Write ``xml`` to a private file and point Fast DDS at it (before ``rclpy.init``; the
    middleware reads it again as entities are created, so remove it only when the process ends).
    Returns (path, cleanup)."""
    fd, path = tempfile.mkstemp(prefix=prefix, suffix=".xml")
    with os.fdopen(fd, "w") as fh:
        fh.write(xml)
    os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = path

    def cleanup() -> None:
        with suppress(OSError):
            os.unlink(path)

    return path, cleanup


def rig_transport(lease: float | None = None, queue: int = SHM_PORT_QUEUE,
                  segment: int = SHM_SEGMENT_BYTES) -> tuple[str | None, Callable[[], None]]:
    """Before ``rclpy.init``: this process's participant with the rig's transport (and ``lease``).
    Returns (profile path, or None when the middleware is left alone; cleanup)."""
    if not configurable():
        return None, lambda: None
    xml = _PROFILE.format(descriptors=transport_descriptors(queue, segment),
                          rtps=participant_rtps(lease))
    return use_profile(xml, "clutch_rig_dds_")
