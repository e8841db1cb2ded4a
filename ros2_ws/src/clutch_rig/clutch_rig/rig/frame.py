"""The sim's per-period output written straight from the kernel state: the bytes of
``PowertrainState``, ``FrictionElementStates`` and ``JointState`` without a snapshot object.

Written once for speed (issue 10: the sim node within 15 % of a core, loop work p99 within
0.15 ms). Each 1 ms loop period used to build a :class:`~clutch_rig.engine.SimState` (two
element snapshots, three array copies, ~6 us warm), test it for finiteness (~2 us) and have
three encoders copy its arrays into their buffers (~7 us): about 20 of the period's ~35 us of
warm Python, and twice that right after the period's sleep, when none of it is in the CPU
caches. Here one compiled pass (:func:`_gather`) copies the numbers from the kernel state
(:class:`~clutch_rig.physics.snapshot.LiveValues`) into the three messages by index maps
worked out once from the encoders' :class:`~clutch_rig.rig.cdr_write.Slots`, and tests them on
the way; Python writes the stamps and the phase. The bytes are the encoders' for the same state
(``tests/rig/test_frame.py`` compares them over a whole shift).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ..engine import Simulator
from ..errors import ConfigError, InputValidationError, SolverDivergence
from ..physics import ksnap as ks
from ..physics.jit import jit
from ..physics.snapshot import LiveValues
from ..state import ClutchState
from .cdr_write import (
    ENCAPSULATION,
    FRICTION_FIELDS,
    FrictionElementStatesEncoder,
    JointStateEncoder,
    PowertrainStateEncoder,
    Slots,
    split_stamp,
    stamp_ns,
)

__all__ = ["FrameWriter"]

_HEAD = len(ENCAPSULATION)
_TIME = struct.Struct("<iI")
#: destinations of the float map (column 0)
_STATE, _FRICTION, _JOINTS = 0, 1, 2
#: sources of the float map (column 2)
_XUA, _VALS = 0, 1


@jit(refcount=False)
def _gather(xua: np.ndarray, vals: np.ndarray, st: np.ndarray, fr: np.ndarray,
            js: np.ndarray, fr_u8: np.ndarray, fmap: np.ndarray, fdiv: np.ndarray,
            cmap: np.ndarray, codes: np.ndarray, modes: np.ndarray) -> int:
    """Write the messages' numbers: for each row (destination, float index, source, index) of
    ``fmap``, ``dest[index] = source[index] / fdiv[row]`` (1.0 for a plain copy: exact); for
    each row (byte, values index) of ``cmap`` element j's state code ``codes[mode]`` into
    ``fr_u8`` and its mode into ``modes[j]``. Returns -1 if an entry of ``xua`` or an element's
    transmitted torque is not finite (what the runtime refuses to publish), else 1 if a mode
    changed, else 0."""
    bad = False
    for i in range(xua.shape[0]):
        bad |= (xua[i] - xua[i]) != 0.0  # 0 for a finite x, NaN for inf / NaN
    for i in range(fmap.shape[0]):
        src = fmap[i, 3]
        v = (xua[src] if fmap[i, 2] == 0 else vals[src]) / fdiv[i]
        dst = fmap[i, 0]
        if dst == 0:
            st[fmap[i, 1]] = v
        elif dst == 1:
            fr[fmap[i, 1]] = v
        else:
            js[fmap[i, 1]] = v
    changed = 0
    for j in range(cmap.shape[0]):
        o = cmap[j, 1]
        torque = vals[o - ks.SE_MODE + ks.SE_TORQUE]
        bad |= (torque - torque) != 0.0
        mode = int(vals[o])
        fr_u8[cmap[j, 0]] = codes[mode]
        if modes[j] != mode:
            modes[j] = mode
            changed = 1
    return -1 if bad else changed


def _floats(buf: bytearray) -> np.ndarray:
    return np.frombuffer(buf, dtype="<f8", offset=_HEAD, count=(len(buf) - _HEAD) // 8)


class FrameWriter:
    """The state, friction and joint-state messages of one simulator's :class:`LiveValues`.

    ``state`` / ``friction`` / ``joints``: the :class:`Slots` of the sim's
    :class:`~clutch_rig.rig.cdr_write.PowertrainStateEncoder`,
    :class:`~clutch_rig.rig.cdr_write.FrictionElementStatesEncoder` and
    :class:`~clutch_rig.rig.cdr_write.JointStateEncoder` (positions and velocities); ``codes``
    the message code of each :class:`ClutchState`, ``areas`` each element's piston area (the
    apply pressure is ``normal_force / area``, NaN where the area is 0 or None), ``phase()`` the
    shift phase code of the simulator's state now: asked when an element's mode changed."""

    def __init__(self, live: LiveValues, state: Slots, friction: Slots, joints: Slots,
                 codes: Mapping[ClutchState, int], areas: Sequence[float | None],
                 phase: Callable[[], int]) -> None:
        n, m, ne = live.n, live.m, live.elements
        if len(areas) != ne:
            raise ConfigError(f"{len(areas)} piston areas given for {ne} friction elements")
        self._live, self._phase_of = live, phase
        self._st, self._fr, self._js = (bytearray(s.template) for s in (state, friction, joints))
        self._stamps = ((self._st, state.stamp), (self._fr, friction.stamp),
                        (self._js, joints.stamp))
        self._phase_at = state.u8["phase"]
        rows: list[tuple[int, int, int, int, float]] = []

        def put(dest: int, slots: Slots, name: str, count: int, source: int, first: int,
                divisors: Sequence[float] | None = None) -> None:
            at, have = slots.f64[name]
            if have != count:
                raise ConfigError(f"message field {name} holds {have} values, the state {count}")
            for c in range(count):
                rows.append((dest, (at - _HEAD) // 8 + c, source, first + c,
                             1.0 if divisors is None else divisors[c]))

        put(_STATE, state, "sim_time", 1, _VALS, 0)
        put(_STATE, state, "angle", n, _XUA, 0)
        put(_STATE, state, "angular_velocity", n, _XUA, n)
        put(_STATE, state, "angular_acceleration", n, _XUA, 2 * n + m)
        put(_STATE, state, "shaft_torque", live.shafts, _VALS, 1)
        put(_FRICTION, friction, "sim_time", 1, _VALS, 0)
        put(_JOINTS, joints, "position", n, _XUA, 0)
        put(_JOINTS, joints, "velocity", n, _XUA, n)
        # per element, in FRICTION_FIELDS order: slip, torque, tst, tint, F, F / area, mu
        order = (ks.SE_SLIP, ks.SE_TORQUE, ks.SE_TST, ks.SE_TINT, ks.SE_F, ks.SE_F, ks.SE_MU)
        assert len(order) == len(FRICTION_FIELDS)
        cmap = []
        for j, area in enumerate(areas):
            o = 1 + live.shafts + j * ks.SE_W
            at, have = friction.f64[f"element[{j}]"]
            if have != len(order):
                raise ConfigError(f"friction element [{j}] holds {have} values, not {len(order)}")
            for c, se in enumerate(order):
                div = (area if area else math.nan) if c == 5 else 1.0
                rows.append((_FRICTION, (at - _HEAD) // 8 + c, _VALS, o + se, float(div)))
            cmap.append((friction.u8[f"state[{j}]"], o + ks.SE_MODE))
        self._fmap = np.array([r[:4] for r in rows], dtype=np.int64).reshape(len(rows), 4)
        self._fdiv = np.array([r[4] for r in rows], dtype=float)
        self._cmap = np.array(cmap, dtype=np.int64).reshape(len(cmap), 2)
        size = max(int(c) for c in ClutchState) + 1
        self._codes = np.zeros(size, dtype=np.int64)
        for c in ClutchState:
            self._codes[int(c)] = codes[c]
        self._modes = np.full(ne, -1, dtype=np.int64)  # none known: the first write asks phase
        self._args = (live.x_u_alpha, live.values, _floats(self._st), _floats(self._fr),
                      _floats(self._js), np.frombuffer(self._fr, dtype=np.uint8), self._fmap,
                      self._fdiv, self._cmap, self._codes, self._modes)
        self._phase = -1  # not asked yet

    def write(self) -> tuple[float, int]:
        """Write the messages of the simulator's state now; returns (t, its stamp [ns]).
        :class:`SolverDivergence` for a non-finite state (nothing is written then but numbers
        that are overwritten by the next write)."""
        live = self._live
        live.refresh()
        status = _gather(*self._args)
        t = float(live.values[0])
        if status < 0:
            raise SolverDivergence(f"non-finite state at t = {t:.6f} s")
        if status or self._phase < 0:  # a mode changed, or the first write
            phase = self._phase_of()
            if not 0 <= phase <= 255:
                raise InputValidationError(f"phase code {phase!r} is not a uint8")
            self._st[self._phase_at] = self._phase = phase
        ns = stamp_ns(t)
        sec, nsec = split_stamp(ns)
        pack = _TIME.pack_into
        (st, a), (fr, b), (js, c) = self._stamps
        pack(st, a, sec, nsec)
        pack(fr, b, sec, nsec)
        pack(js, c, sec, nsec)
        return t, ns

    @classmethod
    def of(cls, sim: Simulator, codes: Mapping[ClutchState, int],
           areas: Sequence[float | None], phase: Callable[[], int]) -> FrameWriter:
        """The writer of ``sim``'s messages, laid out as the sim node's encoders lay them out
        (no frame_id; joint states with positions and velocities, no effort)."""
        s = sim.state
        return cls(sim.live_values(),
                   PowertrainStateEncoder(s.coordinate_names, s.shaft_names).slots,
                   FrictionElementStatesEncoder([e.name for e in s.elements]).slots,
                   JointStateEncoder(s.coordinate_names, effort=False).slots,
                   codes, areas, phase)

    @property
    def phase(self) -> int:
        """The phase code written by the last :meth:`write` (-1 before the first)."""
        return self._phase

    def state(self) -> bytes:
        """The serialized PowertrainState of the last :meth:`write`."""
        return bytes(self._st)

    def friction(self) -> bytes:
        """The serialized FrictionElementStates of the last :meth:`write`."""
        return bytes(self._fr)

    def joints(self) -> bytes:
        """The serialized JointState of the last :meth:`write`."""
        return bytes(self._js)
