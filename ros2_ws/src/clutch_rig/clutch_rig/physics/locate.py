"""Event location inside a flagged step, as pure functions over event functions.

The kernel flags a step whose end (or Hermite interpolant) shows a candidate; the engine gives,
per candidate, an event function of the time ``tau`` into the step (negative before the event,
>= 0 at and after it): for OPEN / CLOSE the normal force itself, for LOCK / BREAK_AWAY the
(signed) slip or ``|Tint| - Tst`` with its time derivative, evaluated on exact partial steps.
:func:`event_roots` returns the located crossing time of every candidate that has one;
:func:`earliest` the first instant and the candidates that happen there (within ``tol``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..state import EventKind
from .events import find_root, hermite_argmax, hermite_first_root, newton_bracket

__all__ = ["Candidate", "earliest", "event_roots"]

#: value and time derivative of an event function at tau
EventFn = Callable[[float], tuple[float, float]]


@dataclass(frozen=True)
class Candidate:
    """One flagged candidate with its event function(s). ``force`` (OPEN / CLOSE): value only;
    ``fg`` (LOCK / BREAK_AWAY): value and derivative. ``disarmed``: a lock of an element just
    broken away or reversed (its slip sits at ~0, maybe a hair on the old side)."""

    kind: EventKind
    element: int
    force: Callable[[float], float] | None = None
    fg: EventFn | None = None
    disarmed: bool = False


def _force_root(f: Callable[[float], float], h: float, tol: float, max_iter: int
                ) -> float | None:
    glo = f(0.0)
    if glo >= 0.0:
        return 0.0
    ghi = f(h)
    if ghi < 0.0:
        return None
    return find_root(f, 0.0, h, glo, ghi, tol, max_iter)


def _crossing_root(c: Candidate, h: float, tol: float, max_iter: int) -> float | None:
    fg = c.fg
    assert fg is not None
    g0, dg0 = fg(0.0)
    lo = 0.0
    if g0 >= 0.0 and c.disarmed:
        # a re-crossing later in the step is what was flagged
        lo = min(0.5 * h, max(1e3 * tol, 1e-4 * h))
        g_lo, _ = fg(lo)
        if g_lo < 0.0:
            g0 = g_lo
        else:
            lo = 0.0
    if g0 >= 0.0:
        return 0.0
    g1, dg1 = fg(h)
    g1_full = g1
    hi = h
    if g1 < 0.0:
        # interior crossing flagged by the Hermite check: test the cubic's maximum
        s_m = hermite_argmax(g0, dg0 * h, g1, dg1 * h)
        if s_m is None:
            return None
        gm, _ = fg(s_m * h)
        if gm < 0.0:
            return None
        hi, g1 = s_m * h, gm
    guess = hermite_first_root(g0, dg0 * h, g1_full, dg1 * h, hi / h) * h
    return newton_bracket(fg, lo, hi, g0, g1, guess, tol, max_iter,
                          exact=(c.kind == EventKind.LOCK))


def event_roots(cands: Sequence[Candidate], h: float, tol: float, max_iter: int
                ) -> list[tuple[float, EventKind, int]]:
    """(tau, kind, element) of every candidate whose event happens within the step [0, h]."""
    roots: list[tuple[float, EventKind, int]] = []
    for c in cands:
        if c.force is not None:
            tau = _force_root(c.force, h, tol, max_iter)
        else:
            tau = _crossing_root(c, h, tol, max_iter)
        if tau is not None:
            roots.append((tau, c.kind, c.element))
    return roots


def earliest(roots: Sequence[tuple[float, EventKind, int]], tol: float
             ) -> tuple[float, dict[EventKind, list[int]]]:
    """The first event time and the elements per kind whose events fall within ``tol`` of it."""
    tau_star = min(r[0] for r in roots)
    by_kind: dict[EventKind, list[int]] = {k: [] for k in
                                           (EventKind.LOCK, EventKind.BREAK_AWAY, EventKind.OPEN,
                                            EventKind.CLOSE)}
    for tau, k, j in roots:
        if tau <= tau_star + tol:
            by_kind[k].append(j)
    return tau_star, by_kind
