"""Read-only snapshots of a simulator: :class:`SimState` with one :class:`ElementSnapshot` per
friction element, built by :class:`Snapshotter` from the kernel state.

The real-time node takes one every loop period, so a snapshot is built without the generated
``__init__`` of the frozen dataclasses (its per-field ``object.__setattr__``): the instance is
made with ``object.__new__`` and given its field dictionary at once (neither class has a
``__post_init__``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import UnknownElementError
from ..network import Network
from ..state import ClutchState
from . import kernel as kn
from . import ksnap as ks
from .input_plan import InputPlan
from .kstate import KernelState

__all__ = ["ElementSnapshot", "LiveValues", "SimState", "Snapshotter"]


@dataclass(frozen=True)
class ElementSnapshot:
    """One friction element at the snapshot time.

    ``direction``: the sliding direction, +1 or -1 while SLIPPING (the sign of the slip
    omega_a - omega_b that the friction torque opposes: ``torque = direction * capacity``), 0
    while STUCK or OPEN. It is the sign of ``slip`` except just after a break-away, reversal
    or close, while |slip| is still within ``SolverOptions.arm_slip`` of 0 (there the slip may
    sit a hair on the old side; the direction is the one the element was set to slide in)."""

    name: str
    state: ClutchState
    slip: float
    torque: float  # transmitted a -> b (Nm)
    tst: float  # holding torque (Nm)
    tint: float  # shearing / constraint torque while stuck (NaN otherwise)
    normal_force: float  # N
    mu: float  # sliding coefficient at the current slip
    direction: int = 0  # +1 / -1 sliding direction while SLIPPING, 0 while STUCK or OPEN


@dataclass(frozen=True)
class SimState:
    """Read-only snapshot of the simulator (copies of the arrays)."""

    t: float
    coordinate_names: tuple[str, ...]
    q: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    shaft_names: tuple[str, ...]
    shaft_torque: np.ndarray
    source_torque: np.ndarray
    elements: tuple[ElementSnapshot, ...]
    stuck: frozenset[str]

    def element(self, name: str) -> ElementSnapshot:
        for e in self.elements:
            if e.name == name:
                return e
        raise UnknownElementError(f"unknown friction element {name!r}")


@dataclass(frozen=True)
class LiveValues:
    """A simulator's state as numbers, for a loop that reads them every period and builds no
    objects (the sim node's 1 kHz output, :class:`clutch_rig.rig.frame.FrameWriter`).

    ``x_u_alpha`` is a *live, read-only* view of the kernel state: q (``n``), omega (``n``),
    the input vector u (``m``: the sources' torques, then the elements' sliding torques) and
    alpha (``n``), as the next :meth:`SimState` would copy them; it changes with every step.
    ``refresh()`` writes ``values``: t, the ``shafts`` shaft torques, then per element (of
    ``elements``) the :data:`~clutch_rig.physics.ksnap.SE_W` numbers at the
    :mod:`~clutch_rig.physics.ksnap` ``SE_*`` offsets (its mode is the kernel's: a
    :class:`~clutch_rig.state.ClutchState` value) -- what a snapshot's elements are built from,
    the same numbers."""

    x_u_alpha: np.ndarray
    values: np.ndarray
    n: int
    m: int
    shafts: int
    elements: int
    refresh: Callable[[], None]


_CLUTCH_STATE = {int(c): c for c in ClutchState}


class Snapshotter:
    """Builds :class:`SimState` snapshots of one simulator's :class:`KernelState`.

    Everything that does not change between snapshots is worked out once here: the names, the
    shafts' angle indices and coefficients, the element records' layout. A snapshot then copies
    X, u and alpha at once, has the compiled :func:`~clutch_rig.physics.ksnap.fill` write t, the
    shaft torques and every element's numbers into one small array, and builds the element
    snapshots from one ``tolist`` of it (the real-time node takes one every loop period)."""

    def __init__(self, network: Network, coordinate_names: tuple[str, ...],
                 k: KernelState, plan: InputPlan) -> None:
        n = len(coordinate_names)
        self._k = k
        self._plan = plan
        self._coords = coordinate_names
        self._n = n
        self._ns = len(network.sources)
        # q, omega, the source torques and alpha: views of one copy of k.x_u_alpha
        self._w, self._u, self._a = n, 2 * n, 2 * n + k.m
        self._names = tuple(e.name for e in network.frictions)
        sh = network.shafts
        ox = int(k.ctl[kn.O_X])
        self._sh_i = np.array([[ox + network.index(x.a),
                                -1 if x.b is None else ox + network.index(x.b)] for x in sh],
                              dtype=np.int64).reshape(len(sh), 2)
        self._sh_f = np.array([[x.k, x.c] for x in sh], dtype=float).reshape(len(sh), 2)
        self._nsh = len(sh)
        self._size = 1 + self._nsh + ks.SE_W * len(self._names)
        self._shaft_names = tuple(x.name for x in sh)

    def live(self) -> LiveValues:
        """The kernel state's :class:`LiveValues` (a new ``values`` buffer of its own)."""
        k, p = self._k, self._plan
        out = np.zeros(self._size)
        args = (k.fst, k.ist, k.ctl, self._sh_i, self._sh_f, p.el_i, p.el_f, p.tab, out)
        fill = ks.fill
        view = k.x_u_alpha.view()
        view.flags.writeable = False
        return LiveValues(view, out, self._n, k.m, self._nsh, len(self._names),
                          lambda: fill(*args))

    def take(self, stuck: frozenset[str]) -> SimState:
        """The snapshot of the kernel state now; every array in it is a copy."""
        k, p = self._k, self._plan
        blk = k.x_u_alpha.copy()
        out = np.empty(self._size)
        ks.fill(k.fst, k.ist, k.ctl, self._sh_i, self._sh_f, p.el_i, p.el_f, p.tab, out)
        v = out.tolist()
        nsh = self._nsh
        elems = []
        new, es, cs, setattr_ = object.__new__, ElementSnapshot, _CLUTCH_STATE, object.__setattr__
        o = 1 + nsh
        for name in self._names:
            e = new(es)
            setattr_(e, "__dict__", {
                "name": name, "state": cs[int(v[o + ks.SE_MODE])], "slip": v[o + ks.SE_SLIP],
                "torque": v[o + ks.SE_TORQUE], "tst": v[o + ks.SE_TST],
                "tint": v[o + ks.SE_TINT], "normal_force": v[o + ks.SE_F],
                "mu": v[o + ks.SE_MU], "direction": int(v[o + ks.SE_DIR])})
            elems.append(e)
            o += ks.SE_W
        w, u, a = self._w, self._u, self._a
        sim_state = new(SimState)
        setattr_(sim_state, "__dict__", {
            "t": v[0], "coordinate_names": self._coords, "q": blk[:w], "omega": blk[w:u],
            "alpha": blk[a:], "shaft_names": self._shaft_names,
            "shaft_torque": out[1:1 + nsh], "source_torque": blk[u:u + self._ns],
            "elements": tuple(elems), "stuck": stuck})
        return sim_state
