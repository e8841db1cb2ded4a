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


def solve_bdf(net: Network, t_end: float, rtol: float = 1e-6, atol: float = 1e-8,
              max_step: float = np.inf, max_restarts: int = 5000,
              t_eval: np.ndarray | None = None) -> BdfResult:
    asm = assemble(net)
    n = asm.n
    ns = asm.n_sources
    elems = net.frictions
    ia = [net.index(e.a) for e in elems]
    ib = [-1 if e.b is None else net.index(e.b) for e in elems]
    src = [(j, net.index(s.node), s.gain, s.model, isinstance(s.model, SpeedTable))
           for j, s in enumerate(net.sources)]
    X = initial_state(asm)
    mode = [SLIPPING] * len(elems)
    dirs = [1.0] * len(elems)
    stuck0 = set(net.initial.stuck)
    for j, e in enumerate(elems):
        s = X[n + ia[j]] - (X[n + ib[j]] if ib[j] >= 0 else 0.0)
        if e.force(0.0) <= 0:
            mode[j] = OPEN
        elif e.name in stuck0:
            mode[j] = STUCK
        else:
            dirs[j] = 1.0 if s >= 0 else -1.0

    def cfg_of() -> Configuration:
        return asm.configuration(frozenset(e.name for j, e in enumerate(elems)
                                           if mode[j] == STUCK))

    cfg = cfg_of()
    X = np.concatenate([X[:n], cfg.proj @ X[n:]])

    def slip(Xv: np.ndarray, j: int) -> float:
        return float(Xv[n + ia[j]] - (Xv[n + ib[j]] if ib[j] >= 0 else 0.0))

    def inputs(t: float, Xv: np.ndarray) -> np.ndarray:
        u = np.zeros(asm.m)
        for j, node, gain, model, speed in src:
            u[j] = gain * (model(Xv[n + node]) if speed else model(t))
        for j, e in enumerate(elems):
            if mode[j] == SLIPPING:
                F = e.force(t)
                sd = dirs[j] * slip(Xv, j)
                u[ns + j] = dirs[j] * e.geometry.capacity(e.friction(max(sd, 0.0)), F, dirs[j])
        return u

    def tint_tst(t: float, Xv: np.ndarray, c: Configuration) -> list[tuple[int, float, float]]:
        u = inputs(t, Xv)
        lam = c.tint_x @ Xv + c.tint_u @ u
        out = []
        for k, j in enumerate(c.stuck_order):
            e = elems[j]
            d = 1.0 if lam[k] >= 0 else -1.0
            out.append((j, float(lam[k]), e.geometry.capacity(e.static_mu, e.force(t), d)))
        return out

    t = 0.0
    events: list[tuple[float, str, EventKind]] = []
    nfev = 0
    restarts = 0
    grid_t: list[np.ndarray] = []
    grid_x: list[np.ndarray] = []
    t_wall = time.perf_counter()
    while t < t_end - 1e-12 and restarts < max_restarts:
        c = cfg
        acc_x, acc_u = c.acc_x, c.acc_u

        def rhs(tt: float, Xv: np.ndarray, acc_x: np.ndarray = acc_x,
                acc_u: np.ndarray = acc_u) -> np.ndarray:
            return np.concatenate([Xv[n:], acc_x @ Xv + acc_u @ inputs(tt, Xv)])

        jac = np.zeros((2 * n, 2 * n))
        jac[:n, n:] = np.eye(n)
        jac[n:, :] = acc_x
        evs = []
        kinds: list[tuple[EventKind, int]] = []
        for j, e in enumerate(elems):
            if mode[j] == SLIPPING:
                kinds.append((EventKind.LOCK, j))
                evs.append(lambda tt, Xv, j=j: dirs[j] * slip(Xv, j))
            if mode[j] == STUCK:
                def fb(tt: float, Xv: np.ndarray, j: int = j, c: Configuration = c) -> float:
                    for jj, lam, tst in tint_tst(tt, Xv, c):
                        if jj == j:
                            return tst - abs(lam)
                    return 1.0
                kinds.append((EventKind.BREAK_AWAY, j))
                evs.append(fb)
            if mode[j] == OPEN:
                kinds.append((EventKind.CLOSE, j))
                evs.append(lambda tt, Xv, e=e: e.force(tt) - 1e-9)
            else:
                kinds.append((EventKind.OPEN, j))
                evs.append(lambda tt, Xv, e=e: e.force(tt) - 1e-9)
        for f, (kind, _) in zip(evs, kinds, strict=True):
            f.terminal = True  # type: ignore[attr-defined]
            f.direction = 1.0 if kind is EventKind.CLOSE else -1.0  # type: ignore[attr-defined]
        sol = solve_ivp(rhs, (t, t_end), X, method="BDF", rtol=rtol, atol=atol, jac=jac,
                        events=evs, max_step=max_step, dense_output=t_eval is not None)
        nfev += int(sol.nfev)
        restarts += 1
        if t_eval is not None and sol.sol is not None:
            t_hi = float(sol.t[-1])
            sel = t_eval[(t_eval >= t) & (t_eval < t_hi)] if sol.status == 1 else t_eval[
                (t_eval >= t) & (t_eval <= t_hi)]
            if sel.size:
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
        X = sol.y_events[which][0].copy()
        kind, j = kinds[which]
        e = elems[j]
        if kind is EventKind.OPEN:
            mode[j] = OPEN
            events.append((t, e.name, EventKind.OPEN))
        elif kind is EventKind.CLOSE:
            mode[j] = SLIPPING
            s = slip(X, j)
            dirs[j] = 1.0 if s >= 0 else -1.0
            events.append((t, e.name, EventKind.CLOSE))
        elif kind is EventKind.BREAK_AWAY:
            lam = next(lm for jj, lm, _ in tint_tst(t, X, cfg) if jj == j)
            mode[j] = SLIPPING
            dirs[j] = 1.0 if lam >= 0 else -1.0
            events.append((t, e.name, EventKind.BREAK_AWAY))
        else:  # LOCK: a lock attempt (locks, or reverses the sliding direction)
            mode[j] = STUCK
            trial = cfg_of()
            Xp = np.concatenate([X[:n], trial.proj @ X[n:]])
            res = dict((jj, (lm, ts)) for jj, lm, ts in tint_tst(t, Xp, trial))
            lam, tst = res[j]
            if abs(lam) <= tst:
                X = Xp
                events.append((t, e.name, EventKind.LOCK))
            else:
                mode[j] = SLIPPING
                nd = 1.0 if lam >= 0 else -1.0
                if nd != dirs[j]:
                    events.append((t, e.name, EventKind.REVERSAL))
                dirs[j] = nd
                # step just past the zero so the event does not re-fire at once
        cfg = cfg_of()
        X = np.concatenate([X[:n], cfg.proj @ X[n:]])
    wall = time.perf_counter() - t_wall
    tg = np.concatenate(grid_t) if grid_t else np.zeros(0)
    xg = np.vstack(grid_x) if grid_x else np.zeros((0, 2 * n))
    return BdfResult(tuple(events), X, tg, xg, t, nfev, restarts, wall)
