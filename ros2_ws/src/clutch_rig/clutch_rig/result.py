"""Simulation results: typed arrays, transition events, energy terms; NPZ + JSON serialisation.

``SimulationResult.save(dir)`` writes

* ``result.npz`` with arrays ``t`` (N,) s; ``q`` (N, n) rad; ``omega`` (N, n) rad/s; ``alpha``
  (N, n) rad/s^2; ``shaft_torque`` (N, n_shafts) Nm (k (th_a - th_b) + c (w_a - w_b), acting on b);
  ``source_torque`` (N, n_sources) Nm; per friction element (N, n_elements): ``element_state``
  (:class:`~clutch_rig.state.ClutchState` codes 0 OPEN, 1 SLIPPING, 2 STUCK; bags carry the
  message codes instead), ``slip`` (w_a - w_b, rad/s), ``element_torque`` (transmitted a->b,
  Nm), ``tst`` (holding torque, Nm), ``tint`` (shearing / constraint torque while stuck, NaN
  otherwise, Nm), ``normal_force`` (N), ``mu`` (sliding coefficient); energy (N,) J:
  ``kinetic``, ``potential``, ``input_work``, ``viscous_dissipation``, ``friction_dissipation``,
  ``lock_loss``; name arrays ``coordinate_names``, ``shaft_names``, ``element_names``,
  ``source_names``;
* ``events.json``: the list of transitions {time, element, kind, tint, tst} (``tint`` is null
  when there is no shearing torque, e.g. at a CLOSE of an open element);
* ``summary.json``: network name, duration, sample count, event count, energy-balance error.

Both JSON files are strict JSON (:mod:`clutch_rig.jsonio`): a missing or non-finite value is null.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .jsonio import write_json
from .state import ClutchState, EventKind

__all__ = ["Deferred", "EnergyTerms", "SimulationResult", "TransitionEvent"]


@dataclass(frozen=True)
class TransitionEvent:
    time: float
    element: str
    kind: EventKind
    tint: float
    tst: float

    def to_dict(self) -> dict[str, Any]:
        return {"time": self.time, "element": self.element, "kind": self.kind.value,
                "tint": self.tint, "tst": self.tst}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> TransitionEvent:
        """Inverse of :meth:`to_dict` after a JSON round trip (null torques read back as NaN)."""
        return TransitionEvent(float(d["time"]), str(d["element"]), EventKind(d["kind"]),
                               _float_or_nan(d["tint"]), _float_or_nan(d["tst"]))


def _float_or_nan(v: Any) -> float:
    return math.nan if v is None else float(v)


@dataclass(frozen=True)
class EnergyTerms:
    """Cumulative energy terms (J) at every sample; the balance is
    input_work = (kinetic + potential - initial) + viscous + friction + lock_loss."""

    kinetic: np.ndarray
    potential: np.ndarray
    input_work: np.ndarray
    viscous_dissipation: np.ndarray
    friction_dissipation: np.ndarray
    lock_loss: np.ndarray

    @property
    def residual(self) -> np.ndarray:
        stored = self.kinetic + self.potential - self.kinetic[0] - self.potential[0]
        return self.input_work - stored - self.viscous_dissipation - \
            self.friction_dissipation - self.lock_loss

    @property
    def relative_error(self) -> float:
        """max |residual| / energy scale (max of input work, stored and dissipated energy)."""
        scale = max(float(np.max(np.abs(self.input_work))),
                    float(np.max(self.kinetic + self.potential)),
                    float(np.max(self.friction_dissipation + self.viscous_dissipation)), 1e-300)
        return float(np.max(np.abs(self.residual)) / scale)


class Deferred:
    """An array of a result computed when it is first read, from data the deferred object
    holds itself (arrays of the result and copied parameters: nothing that changes later)."""

    def full(self) -> np.ndarray:
        raise NotImplementedError


_ARRAYS = ("t", "q", "omega", "alpha", "shaft_torque", "source_torque", "element_state", "slip",
           "element_torque", "tst", "tint", "normal_force", "mu")
_ENERGY = ("kinetic", "potential", "input_work", "viscous_dissipation", "friction_dissipation",
           "lock_loss")


@dataclass(frozen=True)
class SimulationResult:
    """A recorded run.  ``mu`` may be built lazily: the constructor takes an array or a
    :class:`Deferred` (``mu_data``); the property computes it on first read and keeps it."""

    network_name: str
    coordinate_names: tuple[str, ...]
    shaft_names: tuple[str, ...]
    element_names: tuple[str, ...]
    source_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    shaft_torque: np.ndarray
    source_torque: np.ndarray
    element_state: np.ndarray
    slip: np.ndarray
    element_torque: np.ndarray
    tst: np.ndarray
    tint: np.ndarray
    normal_force: np.ndarray
    mu_data: np.ndarray | Deferred = field(repr=False)
    energy: EnergyTerms
    events: tuple[TransitionEvent, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)
    _built: dict[str, np.ndarray] = field(default_factory=dict, init=False, repr=False,
                                          compare=False)

    # -- lazily built arrays ------------------------------------------------------------------
    def _array(self, name: str, data: np.ndarray | Deferred) -> np.ndarray:
        if not isinstance(data, Deferred):
            return data
        a = self._built.get(name)
        if a is None:
            a = self._built[name] = data.full()
        return a

    @property
    def mu(self) -> np.ndarray:
        """(N, n_elements) sliding coefficient at |slip|."""
        return self._array("mu", self.mu_data)

    # -- convenience -------------------------------------------------------------------------
    def coord(self, name: str) -> int:
        return self.coordinate_names.index(name)

    def element(self, name: str) -> int:
        return self.element_names.index(name)

    def shaft(self, name: str) -> int:
        return self.shaft_names.index(name)

    def events_of(self, element: str | None = None, kind: EventKind | None = None
                  ) -> list[TransitionEvent]:
        return [e for e in self.events if (element is None or e.element == element)
                and (kind is None or e.kind == kind)]

    def stick_slip(self, element: str, gap: float = 0.03) -> dict[str, Any]:
        """Stick-slip statistics of one element: first lock, final lock (if stuck at the end),
        span = final - first lock, break-away count after the first lock; and the *main burst*:
        the events after the first lock up to the first lock followed by ``gap`` seconds
        without a transition (``burst_end``, ``burst_span``, ``burst_break_aways``)."""
        locks = self.events_of(element, EventKind.LOCK)
        breaks = self.events_of(element, EventKind.BREAK_AWAY)
        if not locks:
            return {"first_lock": None, "final_lock": None, "span": None,
                    "break_aways": len(breaks), "locks": 0, "stuck_at_end": False,
                    "burst_end": None, "burst_span": None, "burst_break_aways": 0}
        first = locks[0].time
        breaks_after = [b for b in breaks if b.time >= first]
        stuck_at_end = bool(self.element_state[-1, self.element(element)] == ClutchState.STUCK)
        final = locks[-1].time
        evs = [e for e in self.events_of(element) if e.time >= first]
        burst_end = None
        t_last = float(self.t[-1])
        for i, e in enumerate(evs):
            if e.kind is not EventKind.LOCK:
                continue
            nxt = evs[i + 1].time if i + 1 < len(evs) else t_last
            if nxt - e.time >= gap:
                burst_end = e.time
                break
        return {"first_lock": first, "final_lock": final if stuck_at_end else None,
                "span": (final - first) if stuck_at_end else None,
                "break_aways": len(breaks_after), "locks": len(locks),
                "stuck_at_end": stuck_at_end, "burst_end": burst_end,
                "burst_span": None if burst_end is None else burst_end - first,
                "burst_break_aways": sum(1 for b in breaks_after
                                         if burst_end is not None and b.time < burst_end)}

    def summary(self) -> dict[str, Any]:
        return {
            "network": self.network_name, "t_start": float(self.t[0]), "t_end": float(self.t[-1]),
            "samples": int(self.t.size), "events": [e.to_dict() for e in self.events],
            "energy_balance_relative_error": self.energy.relative_error,
            "stick_slip": {name: self.stick_slip(name) for name in self.element_names},
            "meta": self.meta,
        }

    # -- serialisation -------------------------------------------------------------------------
    def save(self, directory: str | Path) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {k: getattr(self, k) for k in _ARRAYS}
        arrays.update({k: getattr(self.energy, k) for k in _ENERGY})
        for k in ("coordinate_names", "shaft_names", "element_names", "source_names"):
            arrays[k] = np.array(getattr(self, k), dtype=str)
        np.savez_compressed(d / "result.npz", **arrays)
        write_json(d / "events.json", [e.to_dict() for e in self.events])
        write_json(d / "summary.json", self.summary())
        return d

    @staticmethod
    def load(directory: str | Path) -> SimulationResult:
        d = Path(directory)
        with np.load(d / "result.npz") as z:
            a = {k: z[k] for k in z.files}
        events = tuple(TransitionEvent.from_dict(e)
                       for e in json.loads((d / "events.json").read_text()))
        meta = json.loads((d / "summary.json").read_text()).get("meta", {})
        return SimulationResult(
            network_name=str(json.loads((d / "summary.json").read_text())["network"]),
            coordinate_names=tuple(str(s) for s in a["coordinate_names"]),
            shaft_names=tuple(str(s) for s in a["shaft_names"]),
            element_names=tuple(str(s) for s in a["element_names"]),
            source_names=tuple(str(s) for s in a["source_names"]),
            energy=EnergyTerms(*(a[k] for k in _ENERGY)), events=events, meta=meta,
            mu_data=a["mu"], **{k: a[k] for k in _ARRAYS if k != "mu"})

