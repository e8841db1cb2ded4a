"""A scipy ``solve_ivp(method="BDF")`` reference of the same network model (benchmarks, tests).

Same assembled equations as the engine (:mod:`clutch_rig.assembly`: per lock configuration
``alpha = acc_x X + acc_u u``, exact constraint torques ``Tint = tint_x X + tint_u u``), the same
inputs ``u(t, X)`` (speed-table sources, sliding friction ``dir * capacity(mu(|slip|), F)``), and
the same switching rule, but integrated by BDF between events that ``solve_ivp`` locates on its
dense output: LOCK (``dir * slip`` falls through 0), BREAK_AWAY (``Tst - |Tint|`` falls through
0), OPEN / CLOSE (normal force through 0).  At each event the run restarts in the new
configuration (speeds projected M-orthogonally, as the engine does).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ..assembly import Configuration, assemble
from ..engine import initial_state
from ..network import Network, SpeedTable
from ..state import ClutchState, EventKind

__all__ = ["BdfResult", "solve_bdf"]

OPEN, SLIPPING, STUCK = ClutchState.OPEN, ClutchState.SLIPPING, ClutchState.STUCK


@dataclass(frozen=True)
class BdfResult:
    events: tuple[tuple[float, str, EventKind], ...]   # (time, element, kind)
    X: np.ndarray
    t_grid: np.ndarray      # the requested output times (t_eval) reached
    X_grid: np.ndarray      # (len(t_grid), 2n) states there
    t: float
    nfev: int
    restarts: int
    wall: float


class _Run:
    """The switching state of one reference run: modes, sliding directions, the configuration."""

    def __init__(self, net: Network) -> None:
        self.asm = asm = assemble(net)
        self.n, self.ns = asm.n, asm.n_sources
        self.elems = elems = net.frictions
        self.ia = [net.index(e.a) for e in elems]
        self.ib = [-1 if e.b is None else net.index(e.b) for e in elems]
        self.src = [(j, net.index(s.node), s.gain, s.model, isinstance(s.model, SpeedTable))
                    for j, s in enumerate(net.sources)]
        X = initial_state(asm)
        self.mode = [SLIPPING] * len(elems)
        self.dirs = [1.0] * len(elems)
        stuck0 = set(net.initial.stuck)
        for j, e in enumerate(elems):
            s = self.slip(X, j)
            if e.force(0.0) <= 0:
                self.mode[j] = OPEN
            elif e.name in stuck0:
                self.mode[j] = STUCK
            else:
                self.dirs[j] = 1.0 if s >= 0 else -1.0
        self.cfg = self.cfg_of()
        self.X0 = self.project(X, self.cfg)

    def cfg_of(self) -> Configuration:
        return self.asm.configuration(frozenset(e.name for j, e in enumerate(self.elems)
                                                if self.mode[j] == STUCK))

    def project(self, X: np.ndarray, c: Configuration) -> np.ndarray:
        return np.concatenate([X[:self.n], c.proj @ X[self.n:]])

    def slip(self, Xv: np.ndarray, j: int) -> float:
        n, ib = self.n, self.ib[j]
        return float(Xv[n + self.ia[j]] - (Xv[n + ib] if ib >= 0 else 0.0))

    def inputs(self, t: float, Xv: np.ndarray) -> np.ndarray:
        n, ns, dirs = self.n, self.ns, self.dirs
        u = np.zeros(self.asm.m)
        for j, node, gain, model, speed in self.src:
            u[j] = gain * (model(Xv[n + node]) if speed else model(t))
        for j, e in enumerate(self.elems):
            if self.mode[j] == SLIPPING:
                F = e.force(t)
                sd = dirs[j] * self.slip(Xv, j)
                u[ns + j] = dirs[j] * e.geometry.capacity(e.friction(max(sd, 0.0)), F, dirs[j])
        return u

    def tint_tst(self, t: float, Xv: np.ndarray, c: Configuration
                 ) -> list[tuple[int, float, float]]:
        u = self.inputs(t, Xv)
        lam = c.tint_x @ Xv + c.tint_u @ u
        out = []
        for k, j in enumerate(c.stuck_order):
            e = self.elems[j]
            d = 1.0 if lam[k] >= 0 else -1.0
            out.append((j, float(lam[k]), e.geometry.capacity(e.static_mu, e.force(t), d)))
        return out

    def event_functions(self, c: Configuration) -> tuple[list[Any], list[tuple[EventKind, int]]]:
        """The terminal event functions of the current modes, and (kind, element) of each."""
        evs: list[Any] = []
        kinds: list[tuple[EventKind, int]] = []
        for j, e in enumerate(self.elems):
            if self.mode[j] == SLIPPING:
                kinds.append((EventKind.LOCK, j))
                evs.append(lambda tt, Xv, j=j: self.dirs[j] * self.slip(Xv, j))
            if self.mode[j] == STUCK:
                def fb(tt: float, Xv: np.ndarray, j: int = j, c: Configuration = c) -> float:
                    for jj, lam, tst in self.tint_tst(tt, Xv, c):
                        if jj == j:
                            return tst - abs(lam)
                    return 1.0
                kinds.append((EventKind.BREAK_AWAY, j))
                evs.append(fb)
            kinds.append((EventKind.CLOSE if self.mode[j] == OPEN else EventKind.OPEN, j))
            evs.append(lambda tt, Xv, e=e: e.force(tt) - 1e-9)
        for f, (kind, _) in zip(evs, kinds, strict=True):
            f.terminal = True
            f.direction = 1.0 if kind is EventKind.CLOSE else -1.0
        return evs, kinds

    def apply(self, kind: EventKind, j: int, t: float, X: np.ndarray
              ) -> tuple[np.ndarray, EventKind | None]:
        """Switch element j at its located event; the state (projected on a lock) and the event
        recorded (None for a lock attempt that neither locks nor reverses)."""
        mode, dirs = self.mode, self.dirs
        if kind is EventKind.OPEN:
            mode[j] = OPEN
            return X, EventKind.OPEN
        if kind is EventKind.CLOSE:
            mode[j] = SLIPPING
            dirs[j] = 1.0 if self.slip(X, j) >= 0 else -1.0
            return X, EventKind.CLOSE
        if kind is EventKind.BREAK_AWAY:
            lam = next(lm for jj, lm, _ in self.tint_tst(t, X, self.cfg) if jj == j)
            mode[j] = SLIPPING
            dirs[j] = 1.0 if lam >= 0 else -1.0
            return X, EventKind.BREAK_AWAY
        # LOCK: a lock attempt (locks, or reverses the sliding direction)
        mode[j] = STUCK
        trial = self.cfg_of()
        Xp = self.project(X, trial)
        lam, tst = {jj: (lm, ts) for jj, lm, ts in self.tint_tst(t, Xp, trial)}[j]
        if abs(lam) <= tst:
            return Xp, EventKind.LOCK
        mode[j] = SLIPPING
        nd = 1.0 if lam >= 0 else -1.0
        reversed_ = nd != dirs[j]
        dirs[j] = nd
        return X, EventKind.REVERSAL if reversed_ else None


def _grid_part(t_eval: np.ndarray | None, sol: Any, t: float) -> np.ndarray | None:
    """The requested output times inside this segment (the event time itself belongs to the
    next segment when the segment ended at an event)."""
    if t_eval is None or sol.sol is None:
        return None
    t_hi = float(sol.t[-1])
    sel = t_eval[(t_eval >= t) & (t_eval < t_hi)] if sol.status == 1 else t_eval[
        (t_eval >= t) & (t_eval <= t_hi)]
    return sel if sel.size else None


def solve_bdf(net: Network, t_end: float, rtol: float = 1e-6, atol: float = 1e-8,
              max_step: float = np.inf, max_restarts: int = 5000,
              t_eval: np.ndarray | None = None) -> BdfResult:
    run = _Run(net)
    n = run.n
    X = run.X0
    t = 0.0
    events: list[tuple[float, str, EventKind]] = []
    nfev = 0
    restarts = 0
    grid_t: list[np.ndarray] = []
    grid_x: list[np.ndarray] = []
    t_wall = time.perf_counter()
    while t < t_end - 1e-12 and restarts < max_restarts:
        c = run.cfg
        acc_x, acc_u = c.acc_x, c.acc_u

        def rhs(tt: float, Xv: np.ndarray, acc_x: np.ndarray = acc_x,
                acc_u: np.ndarray = acc_u) -> np.ndarray:
            return np.concatenate([Xv[n:], acc_x @ Xv + acc_u @ run.inputs(tt, Xv)])

        jac = np.zeros((2 * n, 2 * n))
        jac[:n, n:] = np.eye(n)
        jac[n:, :] = acc_x
        evs, kinds = run.event_functions(c)
        sol = solve_ivp(rhs, (t, t_end), X, method="BDF", rtol=rtol, atol=atol, jac=jac,
                        events=evs, max_step=max_step, dense_output=t_eval is not None)
        nfev += int(sol.nfev)
        restarts += 1
        sel = _grid_part(t_eval, sol, t)
        if sel is not None:
            grid_t.append(sel)
            grid_x.append(sol.sol(sel).T)
        if sol.status != 1:
            t = float(sol.t[-1])
            X = sol.y[:, -1]
            break
        # earliest event
        te_best, which = math.inf, -1
        for i, te in enumerate(sol.t_events):
            if len(te) and te[0] < te_best:
                te_best, which = float(te[0]), i
        t = te_best
        kind, j = kinds[which]
        X, ev = run.apply(kind, j, t, sol.y_events[which][0].copy())
        if ev is not None:
            events.append((t, run.elems[j].name, ev))
        run.cfg = run.cfg_of()
        X = run.project(X, run.cfg)
    wall = time.perf_counter() - t_wall
    tg = np.concatenate(grid_t) if grid_t else np.zeros(0)
    xg = np.vstack(grid_x) if grid_x else np.zeros((0, 2 * n))
    return BdfResult(tuple(events), X, tg, xg, t, nfev, restarts, wall)
