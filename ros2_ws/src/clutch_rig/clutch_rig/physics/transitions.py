"""Transition resolution: the element modes before a located event instant -> the modes after it
and the transition events, as one function (:func:`resolve`).

The rule is :func:`clutch_rig.state.next_state`; what it needs of the physics -- the exact
constraint torques, normal forces and holding torques of the elements in a trial lock
configuration -- comes from the caller's ``evaluate`` (the engine evaluates the joint
configuration with the state projected onto it). Several elements locking at the same instant
are resolved together: the trial stuck set is accepted when every member satisfies
``|Tint| <= Tst``; otherwise the worst violator (largest |Tint| / Tst) slips in the direction
of its Tint (REVERSAL if that direction is new, BREAK_AWAY if it was stuck before) and the rest
are re-checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import SolverDivergence
from ..result import TransitionEvent
from ..state import ClutchState, EventKind, next_state

__all__ = ["Evaluation", "Instant", "Outcome", "SameInstant", "resolve"]

OPEN, SLIPPING, STUCK = int(ClutchState.OPEN), int(ClutchState.SLIPPING), int(ClutchState.STUCK)


@dataclass(frozen=True)
class Evaluation:
    """The stuck elements of a trial configuration (in constraint order) with their exact
    constraint torques, and every element's normal force and holding torque there."""

    order: tuple[int, ...]
    tint: np.ndarray
    F: np.ndarray
    tst: np.ndarray


@dataclass(frozen=True)
class Outcome:
    """Modes, sliding directions and arming after the instant, and the events (unsorted)."""

    modes: np.ndarray
    dirs: np.ndarray
    armed: np.ndarray
    stuck: frozenset[int]
    events: tuple[TransitionEvent, ...]


@dataclass(frozen=True)
class Instant:
    """What was located at time ``t``: the element sets per event kind, the speeds, and the
    constraint and holding torques just before (``tint_now`` of the stuck elements by name)."""

    t: float
    w: np.ndarray
    lock: Sequence[int]
    brk: Sequence[int]
    opened: Sequence[int]
    closed: Sequence[int]
    tint_now: dict[str, float]
    tst_now: np.ndarray


def _sign(x: float) -> float:
    return 1.0 if x >= 0 else -1.0


def _direct(at: Instant, names: Sequence[str], side: Sequence[tuple[int, int]], modes: np.ndarray,
            dirs: np.ndarray, armed: np.ndarray, ev: list[TransitionEvent]) -> list[int]:
    """OPEN, CLOSE and BREAK_AWAY, which need no joint check; returns the elements to try to
    lock (the located locks and the closes at zero slip)."""
    t, w = at.t, at.w
    lock = list(at.lock)
    for j in at.opened:
        ev.append(TransitionEvent(t, names[j], EventKind.OPEN,
                                  at.tint_now.get(names[j], math.nan), 0.0))
        modes[j] = OPEN
    for j in at.closed:
        ia, ib = side[j]
        s = w[ia] - (w[ib] if ib >= 0 else 0.0)
        ev.append(TransitionEvent(t, names[j], EventKind.CLOSE, math.nan, 0.0))
        modes[j] = SLIPPING
        dirs[j] = _sign(s)
        armed[j] = 1
        if abs(s) <= 1e-12 * max(1.0, float(np.max(np.abs(w)))):
            lock.append(j)
    for j in at.brk:
        tb = at.tint_now.get(names[j], 0.0)
        ev.append(TransitionEvent(t, names[j], EventKind.BREAK_AWAY, tb, float(at.tst_now[j])))
        modes[j] = SLIPPING
        dirs[j] = _sign(tb)
        armed[j] = 0
    return lock


def _worst(e: Evaluation) -> tuple[int, int]:
    """(element, constraint index) of the largest |Tint| / Tst among the stuck elements that
    :func:`next_state` lets go, or (-1, -1)."""
    worst, kw, ratio = -1, -1, 1.0
    for k, j in enumerate(e.order):
        tk = float(e.tint[k])
        st = next_state(ClutchState.STUCK, 0.0, tk, e.tst[j] * (1 + 1e-12), e.F[j])
        if st is not ClutchState.STUCK:
            r = abs(tk) / max(e.tst[j], 1e-300)
            if r > ratio or worst < 0:
                worst, kw, ratio = j, k, r
    return worst, kw


def resolve(at: Instant, names: Sequence[str], side: Sequence[tuple[int, int]],
            modes: np.ndarray, dirs: np.ndarray, armed: np.ndarray,
            evaluate: Callable[[np.ndarray, np.ndarray, frozenset[int]], Evaluation]
            ) -> Outcome:
    """The modes after the instant ``at`` from the modes before it (the inputs are not
    changed). ``evaluate(modes, dirs, stuck)`` gives the physics of a trial configuration."""
    modes, dirs, armed = modes.copy(), dirs.copy(), armed.copy()
    ev: list[TransitionEvent] = []
    lock = _direct(at, names, side, modes, dirs, armed, ev)
    prev_stuck = {j for j in range(len(modes)) if modes[j] == STUCK}
    trial = prev_stuck | set(lock)
    while True:
        for j in trial:
            modes[j] = STUCK
        e = evaluate(modes, dirs, frozenset(trial))
        worst, k = _worst(e)
        if worst < 0:
            break
        tk = float(e.tint[k])
        newdir = _sign(tk)
        trial.discard(worst)
        modes[worst] = SLIPPING if e.F[worst] > 0.0 else OPEN
        if worst in prev_stuck:
            ev.append(TransitionEvent(at.t, names[worst], EventKind.BREAK_AWAY, tk,
                                      float(e.tst[worst])))
        elif newdir != dirs[worst]:
            ev.append(TransitionEvent(at.t, names[worst], EventKind.REVERSAL, tk,
                                      float(e.tst[worst])))
        armed[worst] = 0
        dirs[worst] = newdir
    for k, j in enumerate(e.order):
        if j not in prev_stuck:
            ev.append(TransitionEvent(at.t, names[j], EventKind.LOCK, float(e.tint[k]),
                                      float(e.tst[j])))
    return Outcome(modes, dirs, armed, frozenset(trial), tuple(ev))


class SameInstant:
    """Counts the transitions resolved at one instant in a row: a repeated transition at the
    same time (a lock that slipped through a moment ago) is a retry, and more than ``limit``
    of them is Zeno chatter (:class:`SolverDivergence`)."""

    def __init__(self, limit: int = 100) -> None:
        self.limit = limit
        self.clear()

    def clear(self) -> None:
        self.t, self.count = math.nan, 0

    def note(self, t: float) -> None:
        """One more transition at ``t``."""
        if t == self.t:
            self.count += 1
            if self.count > self.limit:
                raise SolverDivergence(
                    f"more than {self.limit} transitions at t={t:.9g} s (Zeno chatter)")
        else:
            self.t, self.count = t, 0

    def retry(self, t: float) -> bool:
        """Whether a transition at ``t`` repeats one resolved at that instant."""
        return self.count > 0 and t == self.t
