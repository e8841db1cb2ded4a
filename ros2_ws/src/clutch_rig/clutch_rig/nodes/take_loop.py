"""Every waiting message of a subscription taken in one compiled loop: rcl's serialized take,
called from numba code, the CDR bytes copied into one buffer and each message's publisher GID
and publication sequence number into arrays; no Python object per message.

Why it is compiled (a hot path, written once for speed): under a command flood the sim's intake
takes ~20 messages a loop period, and through rclpy each cost ~5 us of the physics thread (the
take, the message-info dict, the GID's bytes, the sequence bookkeeping; measured with
``scripts/bench rig --flood --sim-probe``: 97 us a drain plus 5.3 us a command). A loop of rcl
calls through ctypes from Python was no cheaper (nodes/intake.py). Here the loop is one
compiled call per subscription, and the caller reads what it needs from the arrays: bytes
objects only for the messages it admits. The call keeps the GIL: it is short, and a physics
thread that let go of the GIL would wait to get it back whenever another thread took it.

``python -m clutch_rig.nodes.take_loop`` compiles the loop into numba's cache ahead of the first
sim (``scripts/setup`` runs it after each build), binding both names to ``memmove`` for the
compilation: the loop is not called there. The C functions are bound by address in each process
(:func:`~clutch_rig.physics.jit.c_function`; numba's on-disk cache keeps their names only):
``rcl_take_serialized_message`` of the librcl this process has loaded (rclpy's,
:func:`~.rcl_take.loaded`) and libc's ``memmove``, under names of this module's own. The
structures are :class:`~.rcl_take.DirectTake`'s: the serialized message {buffer, buffer_length,
buffer_capacity, ...} read as three uint64 words, the message info as int64 words (the
publication sequence number ``info[PUBLICATION_SEQUENCE]``) and bytes (the GID ``info[GID]``),
at the offsets ``tests/ros/test_rig_budget.py`` checks against rclpy's own.
"""

from __future__ import annotations

import ctypes
import sys
import time
from typing import Any

import numpy as np

from ..physics.jit import bind_c_function, c_function, jit
from .rcl_take import GID, PUBLICATION_SEQUENCE, TAKE_FAILED, DirectTake

__all__ = ["CompiledTake"]

_TAKE = "clutch_rig_rcl_take_serialized_message"
_COPY = "clutch_rig_memmove"
# rcl_ret_t rcl_take_serialized_message(subscription, serialized message, message info,
# allocation); void *memmove(dst, src, n): pointers passed as int64 addresses
_rcl_take = c_function(_TAKE, "int32", "int64", "int64", "int64", "int64")
_memmove = c_function(_COPY, "int64", "int64", "int64", "int64")

#: the loop's own returns besides rcl's codes: the buffer cannot hold the message just taken
#: (it waits in rcl's message buffer), or the slots are full
_NO_ROOM, _NO_SLOT = -1, -2
_GID0, _GID_LEN = GID.start, GID.stop - GID.start
#: the loop's state, one int64 array (one array argument: each costs the call ~1 us to unpack):
#: the addresses of rcl's serialized message and message info, of the byte buffer and the GID
#: rows, the buffer's size, the slots, slots and bytes used, two words of scratch; then each
#: slot's offset, length and sequence number, ``cap`` of each
(S_MSG, S_INFO, S_OUT, S_OUT_SIZE, S_GIDS, S_CAP, S_N, S_POS, S_W0, S_W1, S_HEAD) = range(11)

#: the byte buffer kept between drains, and the slots at start
INITIAL_BYTES = 64 * 1024
INITIAL_SLOTS = 256


@jit()
def _take_all(sub: int, st: np.ndarray) -> int:
    """Take messages into slots ``st[S_N]``, ... (bytes from ``st[S_POS]`` on) until rcl has
    none (returns its code) or there is no room (:data:`_NO_ROOM`, :data:`_NO_SLOT`); the slots
    and bytes used are left in ``st``. Every read of rcl's structures is a copy by memmove."""
    n, pos, cap = st[S_N], st[S_POS], st[S_CAP]
    here = st.ctypes.data
    rc = _NO_SLOT
    while n < cap:
        rc = _rcl_take(sub, st[S_MSG], st[S_INFO], 0)
        if rc != 0:
            break
        _memmove(here + 8 * S_W0, st[S_MSG], 16)  # the message's buffer and length
        length = st[S_W1]
        if pos + length > st[S_OUT_SIZE]:
            rc = _NO_ROOM
            break
        _memmove(st[S_OUT] + pos, st[S_W0], length)
        _memmove(st[S_GIDS] + _GID_LEN * n, st[S_INFO] + _GID0, _GID_LEN)
        _memmove(here + 8 * (S_HEAD + 2 * cap + n), st[S_INFO] + 8 * PUBLICATION_SEQUENCE, 8)
        st[S_HEAD + n] = pos
        st[S_HEAD + cap + n] = length
        pos += length
        n += 1
        rc = _NO_SLOT
    st[S_N], st[S_POS] = n, pos
    return rc


class CompiledTake:
    """The compiled take loop over one :class:`~.rcl_take.DirectTake`'s structures.

    :meth:`take` returns how many messages it took; :meth:`gids` (16 bytes each),
    :meth:`seqs` and :meth:`raw` give them, valid until the next call."""

    def __init__(self, direct: DirectTake) -> None:
        self.direct = direct
        bind_c_function(_TAKE, ctypes.cast(direct.take, ctypes.c_void_p).value or 0)
        bind_c_function(_COPY, ctypes.cast(ctypes.memmove, ctypes.c_void_p).value or 0)
        self.out = np.empty(INITIAL_BYTES, dtype=np.uint8)
        self._gids = np.empty((INITIAL_SLOTS, _GID_LEN), dtype=np.uint8)
        self._st = np.zeros(S_HEAD + 3 * INITIAL_SLOTS, dtype=np.int64)
        st = self._st
        st[S_MSG] = ctypes.addressof(direct.message)
        st[S_INFO] = ctypes.addressof(direct.info)
        st[S_CAP] = INITIAL_SLOTS
        self._point()

    def _point(self) -> None:
        st = self._st
        st[S_OUT], st[S_OUT_SIZE] = self.out.ctypes.data, len(self.out)
        st[S_GIDS] = self._gids.ctypes.data

    def _grow_slots(self) -> None:
        old, cap, n = self._st, int(self._st[S_CAP]), int(self._st[S_N])
        new_cap = 2 * cap
        st = np.zeros(S_HEAD + 3 * new_cap, dtype=np.int64)
        st[:S_HEAD] = old[:S_HEAD]
        st[S_CAP] = new_cap
        for part in range(3):
            st[S_HEAD + part * new_cap:S_HEAD + part * new_cap + n] = \
                old[S_HEAD + part * cap:S_HEAD + part * cap + n]
        gids = np.empty((new_cap, _GID_LEN), dtype=np.uint8)
        gids[:n] = self._gids[:n]
        self._st, self._gids = st, gids
        self._point()

    def take(self, subscription: int) -> int:
        """Every message waiting in the rcl subscription at address ``subscription`` (the
        caller holds its handle); raises RuntimeError when rcl fails."""
        st = self._st
        st[S_N] = st[S_POS] = 0
        while True:
            rc = _take_all(subscription, st)
            if rc == TAKE_FAILED:  # nothing more waiting
                return int(st[S_N])
            if rc == _NO_SLOT:
                self._grow_slots()
                st = self._st
            elif rc == _NO_ROOM:  # the message taken last is still in rcl's buffer: move it
                n, pos = int(st[S_N]), int(st[S_POS])
                if n == int(st[S_CAP]):
                    self._grow_slots()
                    st = self._st
                msg = self.direct.message
                length = int(msg.buffer_length)
                out = np.empty(max(2 * len(self.out), pos + length), dtype=np.uint8)
                out[:pos] = self.out[:pos]
                self.out = out
                self._point()
                ctypes.memmove(out.ctypes.data + pos, msg.buffer, length)
                cap = int(st[S_CAP])
                self._gids[n] = np.frombuffer(bytes(self.direct.info_bytes[GID]), np.uint8)
                st[S_HEAD + n], st[S_HEAD + cap + n] = pos, length
                st[S_HEAD + 2 * cap + n] = self.direct.info[PUBLICATION_SEQUENCE]
                st[S_N], st[S_POS] = n + 1, pos + length
            else:
                self.direct.reset_error()
                raise RuntimeError(f"taking a command failed (rcl {rc})")

    def gids(self, k: int) -> np.ndarray:
        """The publishers' GIDs of the ``k`` messages taken (k x 16 uint8, a view)."""
        return self._gids[:k]

    def seqs(self, k: int) -> np.ndarray:
        """Their publication sequence numbers (a view)."""
        cap = int(self._st[S_CAP])
        return self._st[S_HEAD + 2 * cap:S_HEAD + 2 * cap + k]

    def places(self, k: int) -> tuple[list[int], list[int]]:
        """Their (offsets, lengths) in :attr:`out`."""
        cap = int(self._st[S_CAP])
        st = self._st
        return st[S_HEAD:S_HEAD + k].tolist(), st[S_HEAD + cap:S_HEAD + cap + k].tolist()

    def raw(self, i: int) -> bytes:
        """Message ``i``'s CDR bytes."""
        cap = int(self._st[S_CAP])
        o = int(self._st[S_HEAD + i])
        return self.out[o:o + int(self._st[S_HEAD + cap + i])].tobytes()

    def gid(self, i: int) -> bytes:
        return self._gids[i].tobytes()

    def shrink(self) -> None:
        """Give back what an oversized message grew (the byte buffer, rcl's message buffer):
        memory stays flat under 10 MB commands."""
        if len(self.out) > INITIAL_BYTES:
            self.out = np.empty(INITIAL_BYTES, dtype=np.uint8)
            self._point()
        if self.direct.message.buffer_capacity > INITIAL_BYTES:
            self.direct.shrink()

    @staticmethod
    def usable() -> Any:
        """None when compiled code can call C here (numba's JIT on), else why not."""
        from ..physics.jit import jit_enabled

        return None if jit_enabled() else "numba's JIT is disabled (NUMBA_DISABLE_JIT)"


def compile_ahead() -> None:
    """Compile :func:`_take_all` for the arrays :class:`CompiledTake` passes (or load it from
    the cache) without calling it: both C names bound to ``memmove`` (a process that takes
    binds them again, to rcl and libc, before its first call)."""
    address = ctypes.cast(ctypes.memmove, ctypes.c_void_p).value or 0
    bind_c_function(_TAKE, address)
    bind_c_function(_COPY, address)
    args = (0, np.zeros(S_HEAD, dtype=np.int64))
    from ..physics.jit import jit_enabled

    if jit_enabled():
        _take_all.compile(tuple(_take_all.typeof_pyval(a) for a in args))


def main() -> int:
    t0 = time.perf_counter()
    compile_ahead()
    print(f"command take loop ready in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
