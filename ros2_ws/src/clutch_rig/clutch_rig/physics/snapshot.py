"""Read-only snapshots of a simulator: :class:`SimState` with one :class:`ElementSnapshot` per
friction element, built by :class:`Snapshotter` from the kernel state.

The real-time node takes one every loop period, so a snapshot is built without the generated
``__init__`` of the frozen dataclasses (its per-field ``object.__setattr__``): the instance is
made with ``object.__new__`` and given its field dictionary at once (neither class has a
``__post_init__``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UnknownElementError
from ..friction import ConstantMu, FrictionModel
from ..network import Network
from ..state import ClutchState
from . import kernel as kn
from .kstate import KernelState

__all__ = ["ElementSnapshot", "SimState", "Snapshotter"]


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


_CLUTCH_STATE = {int(c): c for c in ClutchState}
_SLIPPING, _STUCK = int(ClutchState.SLIPPING), int(ClutchState.STUCK)


class Snapshotter:
    """Builds :class:`SimState` snapshots of one simulator's :class:`KernelState`.

    Everything that does not change between snapshots is worked out once here: the names, the
    offsets of every element's quantities in the kernel's float state ``fst``, the shaft
    difference matrix and the constant friction coefficients. A snapshot then reads the whole
    float state with one ``tolist`` and the modes with another, and builds the element
    snapshots from those lists in one pass (the real-time node takes one every loop period)."""

    def __init__(self, network: Network, coordinate_names: tuple[str, ...],
                 k: KernelState) -> None:
        n = len(coordinate_names)
        self._k = k
        self._coords = coordinate_names
        self._n = n
        ns = len(network.sources)
        ctl = k.ctl

        def at(slot: int, i: int = 0) -> int:
            return int(ctl[slot]) + i

        self._t = at(kn.O_T)
        # q, omega, the source torques and alpha: views of one copy of k.x_u_alpha
        self._w, self._u, self._a = n, 2 * n, 2 * n + k.m
        self._ns = ns
        # per element: name, fst index of omega_a and of omega_b (-1: ground), of its torque
        # while slipping, force, holding torque, shearing torque and direction, and its mu: a
        # float when constant, else the model (called with |slip|)
        self._el: list[tuple[str, int, int, int, int, int, int, int, float | FrictionModel]] = []
        for j, e in enumerate(network.frictions):
            ia = at(kn.O_X, n + network.index(e.a))
            ib = -1 if e.b is None else at(kn.O_X, n + network.index(e.b))
            mu: float | FrictionModel = (float(e.friction.mu) if type(e.friction) is ConstantMu
                                         else e.friction)
            self._el.append((e.name, ia, ib, at(kn.O_U, ns + j), at(kn.O_F, j), at(kn.O_TST, j),
                             at(kn.O_TE, j), at(kn.O_DIR, j), mu))
        sh = network.shafts
        nsh = len(sh)
        # the shafts' stiffness and damping side by side, so that [k * twist; c * twist rate] is
        # one product with [qa - qb; wa - wb] = Dsh @ X (+-1 entries: each row is the one
        # rounded difference, all other terms exact zeros)
        self._shaft_kc = np.array([x.k for x in sh] + [x.c for x in sh], dtype=float)
        Dsh = np.zeros((2 * nsh, 2 * n))
        for i, x in enumerate(sh):
            a = network.index(x.a)
            Dsh[i, a] = Dsh[nsh + i, n + a] = 1.0
            if x.b is not None:
                b = network.index(x.b)
                Dsh[i, b] = Dsh[nsh + i, n + b] = -1.0
        self._Dsh = Dsh
        self._d = np.empty(2 * nsh)
        self._d_k, self._d_c = self._d[:nsh], self._d[nsh:]
        self._shaft_names = tuple(x.name for x in sh)

    def take(self, stuck: frozenset[str]) -> SimState:
        """The snapshot of the kernel state now; every array in it is a copy."""
        k = self._k
        f = k.fst.tolist()
        blk = k.x_u_alpha.copy()
        # shaft torques k * twist + c * twist rate: the same products and sum as element-wise
        # k * (Dsh @ X)[:nsh] + c * (Dsh @ X)[nsh:], through preallocated halves
        d = self._Dsh.dot(k.X, out=self._d)
        np.multiply(d, self._shaft_kc, out=d)
        elems = []
        new, es, cs, setattr_ = object.__new__, ElementSnapshot, _CLUTCH_STATE, object.__setattr__
        for (name, ia, ib, iu, iF, itst, ite, idir, mu), mode in zip(self._el, k.mode.tolist(),
                                                                      strict=True):
            s = f[ia] - (f[ib] if ib >= 0 else 0.0)
            direction = 0
            if mode == _STUCK:
                torque = f[ite]
            elif mode == _SLIPPING:
                torque = f[iu]
                direction = 1 if f[idir] > 0.0 else -1
            else:
                torque = 0.0
            e = new(es)
            setattr_(e, "__dict__", {
                "name": name, "state": cs[mode], "slip": s, "torque": torque, "tst": f[itst],
                "tint": f[ite], "normal_force": f[iF],
                "mu": mu if isinstance(mu, float) else float(mu(abs(s))), "direction": direction})
            elems.append(e)
        w, u, a = self._w, self._u, self._a
        sim_state = new(SimState)
        setattr_(sim_state, "__dict__", {
            "t": f[self._t], "coordinate_names": self._coords, "q": blk[:w], "omega": blk[w:u],
            "alpha": blk[a:], "shaft_names": self._shaft_names,
            "shaft_torque": np.add(self._d_k, self._d_c), "source_torque": blk[u:u + self._ns],
            "elements": tuple(elems), "stuck": stuck})
        return sim_state
