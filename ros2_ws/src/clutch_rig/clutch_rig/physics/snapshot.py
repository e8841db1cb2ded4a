"""Read-only snapshots of a simulator: :class:`SimState` with one :class:`ElementSnapshot` per
friction element (built in the real-time loop: see :func:`frozen`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UnknownElementError
from ..network import Network
from ..state import ClutchState

__all__ = ["ElementSnapshot", "SimState", "Snapshotter", "frozen"]


def frozen(cls: type, fields: dict) -> object:
    """An instance of the frozen dataclass ``cls`` (no ``__post_init__``) with the given field
    values, without the per-field ``object.__setattr__`` of the generated ``__init__`` (the
    snapshots of ``Simulator.state`` are built in the real-time loop)."""
    obj: object = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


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
    """Builds :class:`SimState` snapshots of one network's simulator (its static data once)."""

    def __init__(self, network: Network, coordinate_names: tuple[str, ...]) -> None:
        n = len(coordinate_names)
        self._coords = coordinate_names
        self._n = n
        self._ns = len(network.sources)
        self._names = tuple(e.name for e in network.frictions)
        self._side = [(network.index(e.a), -1 if e.b is None else network.index(e.b))
                      for e in network.frictions]
        self._mu = [e.friction for e in network.frictions]
        sh = network.shafts
        self._shaft_k = np.array([x.k for x in sh])
        self._shaft_c = np.array([x.c for x in sh])
        # shaft twists and twist rates [qa - qb; wa - wb] = Dsh @ X: +-1 entries, so each row
        # is the one rounded difference (all other terms are exact zeros)
        nsh = len(sh)
        Dsh = np.zeros((2 * nsh, 2 * n))
        for i, x in enumerate(sh):
            a = network.index(x.a)
            Dsh[i, a] = Dsh[nsh + i, n + a] = 1.0
            if x.b is not None:
                b = network.index(x.b)
                Dsh[i, b] = Dsh[nsh + i, n + b] = -1.0
        self._Dsh = Dsh
        self._nsh = nsh
        self._shaft_names = tuple(x.name for x in sh)

    def take(self, t: float, X: np.ndarray, u: np.ndarray, alpha: np.ndarray, F: np.ndarray,
             tst: np.ndarray, tint_el: np.ndarray, dirs: np.ndarray, modes: np.ndarray,
             stuck: frozenset[str]) -> SimState:
        """The snapshot of the given (kernel) arrays; every array in it is a copy."""
        n, nsh, ns = self._n, self._nsh, self._ns
        Xc = X.copy()
        xl = Xc.tolist()
        d = self._Dsh.dot(Xc)
        st = self._shaft_k * d[:nsh] + self._shaft_c * d[nsh:]
        elems = []
        Fs, tsts, tints = F.tolist(), tst.tolist(), tint_el.tolist()
        dl, ul = dirs.tolist(), u.tolist()
        for j, mode in enumerate(modes.tolist()):
            ia, ib = self._side[j]
            s = xl[n + ia] - (xl[n + ib] if ib >= 0 else 0.0)
            direction = 0
            if mode == _STUCK:
                torque = tints[j]
            elif mode == _SLIPPING:
                torque = ul[ns + j]
                direction = 1 if dl[j] > 0.0 else -1
            else:
                torque = 0.0
            elems.append(frozen(ElementSnapshot, {
                "name": self._names[j], "state": _CLUTCH_STATE[mode], "slip": s,
                "torque": torque, "tst": tsts[j], "tint": tints[j], "normal_force": Fs[j],
                "mu": float(self._mu[j](abs(s))), "direction": direction}))
        return frozen(SimState, {  # type: ignore[return-value]
            "t": t, "coordinate_names": self._coords, "q": Xc[:n], "omega": Xc[n:],
            "alpha": alpha.copy(), "shaft_names": self._shaft_names, "shaft_torque": st,
            "source_torque": u[:ns].copy(), "elements": tuple(elems), "stuck": stuck})
