"""An independent scipy ``solve_ivp(method="BDF")`` implementation of the 4-DOF equations with
the paper's switching (eqs 1-7, 17, 19-20), for benchmarking and cross-checking the engine.

Sliding: eqs 1-4 with Tc = d * Ns Rm mu F(t), d the sliding direction.  Stuck (stichon): eqs 5-7,
2 and 3 move as one body.  Switching follows eq 17, with the zero-slip and |Tint| = Tst crossings
found by solve_ivp's event location (terminal events, then a restart in the new mode) instead of
the paper's per-step tolerance test (a per-step test inside a BDF right-hand side chatters and
is much slower; event restarts are the *favourable* way to run BDF here).  Tint is eqs 19-20
(mean of the left / right balances) with the current locked acceleration, which is what the
paper's previous-step value tends to as the step shrinks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["BDFResult", "FourDofParams", "run_bdf"]


@dataclass(frozen=True)
class FourDofParams:
    J: tuple[float, float, float, float] = (0.2, 0.1, 0.1, 3.0)
    k1: float = 20600.0
    k2: float = 4840.0
    c: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    NsRm: float = 10 * 2 * (0.0635**3 - 0.051**3) / (3 * (0.0635**2 - 0.051**2))
    mu0: float = 0.13
    mu_slope: float = 0.0
    mu_static: float = 0.13
    T1: float = 200.0
    T4: float = 180.0


@dataclass(frozen=True)
class BDFResult:
    t: np.ndarray
    y: np.ndarray  # (8, N): th1..th4, w1..w4
    events: list[tuple[float, str]]
    sol: Callable[[np.ndarray], np.ndarray]
    nfev: int


def run_bdf(x0: np.ndarray, t_end: float, force: Callable[[float], float], p: FourDofParams,
            rtol: float = 1e-6, atol: float = 1e-8, max_step: float = np.inf) -> BDFResult:
    J1, J2, J3, J4 = p.J
    c1, c2, c3, c4 = p.c
    k1, k2 = p.k1, p.k2

    def mu(s: float) -> float:
        return max(p.mu0 + p.mu_slope * s, 0.0)

    def slide_rhs(d: float) -> Callable[[float, np.ndarray], np.ndarray]:
        def f(t: float, x: np.ndarray) -> np.ndarray:
            th1, th2, th3, th4, w1, w2, w3, w4 = x
            Tc = d * p.NsRm * mu(d * (w2 - w3)) * force(t)
            return np.array([w1, w2, w3, w4,
                             (p.T1 - k1 * (th1 - th2) - c1 * w1) / J1,
                             (k1 * (th1 - th2) - c2 * w2 - Tc) / J2,
                             (Tc - k2 * (th3 - th4) - c3 * w3) / J3,
                             (k2 * (th3 - th4) - c4 * w4 - p.T4) / J4])
        return f

    def stuck_accel(x: np.ndarray) -> float:
        th1, th2, th3, th4, _w1, w2, _w3, _w4 = x
        return (k1 * (th1 - th2) - k2 * (th3 - th4) - (c2 + c3) * w2) / (J2 + J3)

    def stuck_rhs(t: float, x: np.ndarray) -> np.ndarray:
        th1, th2, th3, th4, w1, w2, _w3, w4 = x
        a23 = stuck_accel(x)
        return np.array([w1, w2, w2, w4, (p.T1 - k1 * (th1 - th2) - c1 * w1) / J1, a23, a23,
                         (k2 * (th3 - th4) - c4 * w4 - p.T4) / J4])

    def tint(x: np.ndarray) -> float:  # eqs 19-20 with the locked acceleration
        th1, th2, th3, th4, _w1, w2, w3, _w4 = x
        a = stuck_accel(x)
        left = -J2 * a + k1 * (th1 - th2) - c2 * w2
        right = J3 * a + k2 * (th3 - th4) + c3 * w3
        return 0.5 * (left + right)

    def jac_slide(d: float) -> np.ndarray:
        A = np.zeros((8, 8))
        A[:4, 4:] = np.eye(4)
        A[4, 0], A[4, 1], A[4, 4] = -k1 / J1, k1 / J1, -c1 / J1
        A[5, 0], A[5, 1], A[5, 5] = k1 / J2, -k1 / J2, -c2 / J2
        A[6, 2], A[6, 3], A[6, 6] = -k2 / J3, k2 / J3, -c3 / J3
        A[7, 2], A[7, 3], A[7, 7] = k2 / J4, -k2 / J4, -c4 / J4
        return A

    Jb = J2 + J3
    jac_stuck = np.zeros((8, 8))
    jac_stuck[:4, 4:] = np.eye(4)
    jac_stuck[2, 5], jac_stuck[2, 6] = 1.0, 0.0
    jac_stuck[4, 0], jac_stuck[4, 1], jac_stuck[4, 4] = -k1 / J1, k1 / J1, -c1 / J1
    for r in (5, 6):
        jac_stuck[r, 0], jac_stuck[r, 1] = k1 / Jb, -k1 / Jb
        jac_stuck[r, 2], jac_stuck[r, 3], jac_stuck[r, 5] = -k2 / Jb, k2 / Jb, -(c2 + c3) / Jb
    jac_stuck[7, 2], jac_stuck[7, 3], jac_stuck[7, 7] = k2 / J4, -k2 / J4, -c4 / J4

    t = 0.0
    x = np.asarray(x0, dtype=float).copy()
    mode = "slide"
    d = 1.0 if x[5] - x[6] >= 0 else -1.0
    ts, ys, sols = [np.array([0.0])], [x[:, None]], []
    events: list[tuple[float, str]] = []
    nfev = 0
    while t < t_end - 1e-12:
        if mode == "slide":
            def ev_slip(t_: float, x_: np.ndarray, d: float = d) -> float:
                return d * (x_[5] - x_[6])
            ev_slip.terminal = True  # type: ignore[attr-defined]
            ev_slip.direction = -1  # type: ignore[attr-defined]
            sol = solve_ivp(slide_rhs(d), (t, t_end), x, method="BDF", rtol=rtol, atol=atol,
                            events=ev_slip, dense_output=True, jac=jac_slide(d),
                            max_step=max_step)
        else:
            def ev_break(t_: float, x_: np.ndarray) -> float:
                return abs(tint(x_)) - p.NsRm * p.mu_static * force(t_)
            ev_break.terminal = True  # type: ignore[attr-defined]
            ev_break.direction = 1  # type: ignore[attr-defined]
            sol = solve_ivp(stuck_rhs, (t, t_end), x, method="BDF", rtol=rtol, atol=atol,
                            events=ev_break, dense_output=True, jac=jac_stuck,
                            max_step=max_step)
        nfev += sol.nfev
        ts.append(sol.t[1:])
        ys.append(sol.y[:, 1:])
        sols.append((sol.t[0], sol.t[-1], sol.sol))
        t = float(sol.t[-1])
        x = sol.y[:, -1].copy()
        if sol.status != 1:
            break
        if mode == "slide":
            x[5] = x[6] = (J2 * x[5] + J3 * x[6]) / (J2 + J3)  # momentum-conserving lock
            T = tint(x)
            if abs(T) <= p.NsRm * p.mu_static * force(t):
                mode = "stuck"
                events.append((t, "LOCK"))
            else:
                d = 1.0 if T >= 0 else -1.0  # eq 17: slips on in the direction of Tint
                events.append((t, "REVERSAL"))
        else:
            T = tint(x)
            d = 1.0 if T >= 0 else -1.0
            mode = "slide"
            events.append((t, "BREAK_AWAY"))
        # step off the event so it does not re-trigger at the restart
    tt = np.concatenate(ts)
    yy = np.concatenate(ys, axis=1)

    def dense(tq: np.ndarray) -> np.ndarray:
        tq = np.atleast_1d(tq)
        out = np.empty((8, tq.size))
        for i, ti in enumerate(tq):
            for a, b, s in sols:
                if a <= ti <= b:
                    out[:, i] = s(ti)
                    break
            else:
                out[:, i] = math.nan
        return out

    return BDFResult(tt, yy, events, dense, nfev)
