"""Keep freed memory in a process that runs many simulations, so that the next one reuses it.

A recorded 13-DOF shift writes ~9 MB of samples into a fresh recording buffer and its result
copies a similar amount. glibc serves blocks that large with ``mmap`` and gives them back to the
system on ``free``, so every simulation of a sweep touched ~22 MB of new pages: ~5 700 page
faults (the kernel zeroing each page) per point, measured with ``getrusage`` in a loop of
recorded nominal shifts. With the thresholds below the blocks come from the heap and stay there
when freed: 4-5 faults a point, and ~12-18 % less CPU per recorded shift in the same
measurement (alternated processes on a loaded 2-vCPU VM).

:func:`keep_freed_memory` raises glibc's ``M_MMAP_THRESHOLD`` and ``M_TRIM_THRESHOLD``
(``mallopt(3)``) for the whole process. It is meant for processes that exist to run simulations
(the atlas's pool and Dask workers); the process's memory then stays at its peak (a few tens of
MB for the atlas's points) instead of shrinking between points. Elsewhere (another C library,
no ``mallopt``) it does nothing and says so.
"""

from __future__ import annotations

import ctypes
import ctypes.util

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_memory"]

#: blocks up to this size come from the heap (glibc's dynamic threshold stops at 32 MiB)
MMAP_THRESHOLD = 256 * 2**20
#: free memory at the heap's top kept up to this much before it is returned to the system
TRIM_THRESHOLD = 512 * 2**20
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h

_done: bool | None = None


def keep_freed_memory() -> bool:
    """Set the thresholds once per process; True when they are in effect (glibc's ``mallopt``
    accepted both), False when this C library has no such setting."""
    global _done
    if _done is None:
        _done = False
        name = ctypes.util.find_library("c")
        try:
            libc = ctypes.CDLL(name) if name else None
            mallopt = libc.mallopt if libc is not None else None
        except (OSError, AttributeError):
            mallopt = None
        if mallopt is not None:
            mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
            mallopt.restype = ctypes.c_int
            _done = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
                mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _done
