"""``rcl_take_serialized_message`` through ctypes: one C call per message, no Python objects
but the bytes.

Shared by the recorder (:mod:`.record`: every message's CDR bytes and time stamps) and the sim's
command intake (:mod:`.intake`: also the publisher's GID and the publication sequence number).
Only a copy of librcl / librcutils this process has loaded already (rclpy's) is bound
(:func:`loaded`).
"""

from __future__ import annotations

import ctypes
import os
from typing import Any

__all__ = ["GID", "PUBLICATION_SEQUENCE", "TAKE_FAILED", "DirectTake", "loaded"]

#: rmw_message_info_t (rmw/types.h, Iron and later): int64 source_timestamp, received_timestamp,
#: uint64 publication_sequence_number, reception_sequence_number, then rmw_gid_t
#: {const char *implementation_identifier; uint8_t data[16]}: the index of the publication
#: sequence number among the info's int64 words, and the byte range of the GID's data
PUBLICATION_SEQUENCE = 2
GID = slice(40, 56)
#: the message buffer's size at start [bytes]; rcl grows it for larger messages
INITIAL_CAPACITY = 4096

#: rcl's return code when a subscription has nothing to take (rcl/types.h
#: RCL_RET_SUBSCRIPTION_TAKE_FAILED)
TAKE_FAILED = 401


def loaded(name: str) -> Any:
    """The copy of shared library ``name`` (e.g. ``librcl.so``) this process has already loaded
    (rclpy's): ``dlopen`` with ``RTLD_NOLOAD`` binds a loaded object only, by the path
    /proc/self/maps shows for it (when that file still exists) or by its soname; never a second
    copy, which would be handed the ``rcl_subscription_t`` of the first. Raises OSError when
    none is loaded (the caller then takes through rclpy)."""
    mode = os.RTLD_NOLOAD | os.RTLD_NOW
    candidates: list[str] = []
    try:
        with open("/proc/self/maps") as maps:
            for line in maps:
                path = line.rstrip("\n").partition("/")[2]
                path = "/" + path if path else ""
                base = os.path.basename(path)
                if (base == name or base.startswith(name + ".")) and os.path.exists(path):
                    if path not in candidates:
                        candidates.append(path)
    except OSError:
        pass
    candidates.append(name)  # the soname, as the loader knows the loaded object
    for candidate in candidates:
        try:
            return ctypes.CDLL(candidate, mode=mode)
        except OSError:
            continue
    raise OSError(f"{name} is not loaded in this process")


class DirectTake:
    """``rcl_take_serialized_message`` called through ctypes: a message's CDR bytes and its two
    time stamps, without the dict of six entries (publisher GID, sequence numbers, ...) that
    rclpy's ``take_message`` builds for every message (~1 us of its ~3 us at the rig's rates).

    Only what rcl's ABI has kept since ROS 2 Foxy is relied on: the serialized message is an
    ``rcutils_uint8_array_t`` {buffer, buffer_length, buffer_capacity, allocator} (rcl grows it
    as needed with its allocator), and ``rmw_message_info_t`` begins with ``source_timestamp``
    and ``received_timestamp`` (int64 ns); the info is given 256 bytes, more than the whole
    struct. The command intake (:mod:`.intake`) also reads the publication sequence number
    (``info[PUBLICATION_SEQUENCE]``) and the publisher's GID (``info_bytes[GID]``), at the
    offsets of rmw's ``rmw_message_info_t`` since Iron (RMW_GID_STORAGE_SIZE 16; checked
    against rclpy's own message info by ``tests/ros/test_rig_budget.py``). ``record --take
    rclpy`` uses rclpy's own take instead."""

    def __init__(self) -> None:
        c_void_p, c_size_t, c_int = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int

        class _Allocator(ctypes.Structure):
            _fields_ = [(n, c_void_p) for n in
                        ("allocate", "deallocate", "reallocate", "zero_allocate", "state")]

        class _Array(ctypes.Structure):
            _fields_ = [("buffer", c_void_p), ("buffer_length", c_size_t),
                        ("buffer_capacity", c_size_t), ("allocator", _Allocator)]

        rcl = loaded("librcl.so")
        rcutils = loaded("librcutils.so")
        get_allocator = rcutils.rcutils_get_default_allocator
        get_allocator.argtypes, get_allocator.restype = [], _Allocator
        init = rcutils.rcutils_uint8_array_init
        init.argtypes, init.restype = [c_void_p, c_size_t, c_void_p], c_int
        self._fini = rcutils.rcutils_uint8_array_fini
        self._fini.argtypes, self._fini.restype = [c_void_p], c_int
        self._resize = rcutils.rcutils_uint8_array_resize
        self._resize.argtypes, self._resize.restype = [c_void_p, c_size_t], c_int
        #: clears rcl's thread-local error state after a failed take (rcutils/error_handling.h)
        self.reset_error = rcutils.rcutils_reset_error
        self.reset_error.argtypes, self.reset_error.restype = [], None
        # no argtypes: every argument is passed as a ctypes object already (a c_void_p of the
        # subscription, byref()s, None), which skips ctypes' per-call conversion (~0.4 us)
        self.take = rcl.rcl_take_serialized_message
        self.take.restype = c_int
        self.pointer = c_void_p
        self._allocator = get_allocator()
        self.message = _Array()
        if init(ctypes.byref(self.message), INITIAL_CAPACITY, ctypes.byref(self._allocator)) != 0:
            raise OSError("rcutils_uint8_array_init failed")
        self.message_ref = ctypes.byref(self.message)
        self.info = (ctypes.c_int64 * 32)()  # [0] source, [1] received timestamp
        self.info_ref = ctypes.byref(self.info)
        #: the info's bytes: :data:`GID` slices the publisher's GID out of them
        self.info_bytes = memoryview(self.info).cast("B")
        self.string_at = ctypes.string_at

    def shrink(self, capacity: int = INITIAL_CAPACITY) -> None:
        """Give the message buffer back down to ``capacity`` bytes when a large message grew it
        (rcl only ever grows it): one 10 MB message would otherwise keep 10 MB for good."""
        if self.message.buffer_capacity > capacity and self._resize(self.message_ref,
                                                                    capacity) != 0:
            self.reset_error()
            raise OSError("rcutils_uint8_array_resize failed")

    def close(self) -> None:
        self._fini(self.message_ref)
