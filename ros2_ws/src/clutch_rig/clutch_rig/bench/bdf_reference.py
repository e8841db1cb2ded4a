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
from typing import Any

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


@dataclass(frozen=True)
class _FourDof:
    """The right-hand sides, Jacobians and shearing torque of the two modes."""

    p: FourDofParams
    force: Callable[[float], float]

    def mu(self, s: float) -> float:
        return max(self.p.mu0 + self.p.mu_slope * s, 0.0)

    def capacity(self, t: float) -> float:
        """Static holding capacity Ns Rm mu_s F(t)."""
        return self.p.NsRm * self.p.mu_static * self.force(t)

    def slide_rhs(self, d: float) -> Callable[[float, np.ndarray], np.ndarray]:
        p = self.p
        J1, J2, J3, J4 = p.J
        c1, c2, c3, c4 = p.c
        k1, k2 = p.k1, p.k2

        def f(t: float, x: np.ndarray) -> np.ndarray:
            th1, th2, th3, th4, w1, w2, w3, w4 = x
            Tc = d * p.NsRm * self.mu(d * (w2 - w3)) * self.force(t)
            return np.array([w1, w2, w3, w4,
                             (p.T1 - k1 * (th1 - th2) - c1 * w1) / J1,
                             (k1 * (th1 - th2) - c2 * w2 - Tc) / J2,
                             (Tc - k2 * (th3 - th4) - c3 * w3) / J3,
                             (k2 * (th3 - th4) - c4 * w4 - p.T4) / J4])
        return f

    def stuck_accel(self, x: np.ndarray) -> float:
        p = self.p
        th1, th2, th3, th4, _w1, w2, _w3, _w4 = x
        return (p.k1 * (th1 - th2) - p.k2 * (th3 - th4) - (p.c[1] + p.c[2]) * w2) / \
            (p.J[1] + p.J[2])

    def stuck_rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        p = self.p
        J1, _J2, _J3, J4 = p.J
        th1, th2, th3, th4, w1, w2, _w3, w4 = x
        a23 = self.stuck_accel(x)
        return np.array([w1, w2, w2, w4, (p.T1 - p.k1 * (th1 - th2) - p.c[0] * w1) / J1, a23,
                         a23, (p.k2 * (th3 - th4) - p.c[3] * w4 - p.T4) / J4])

    def tint(self, x: np.ndarray) -> float:  # eqs 19-20 with the locked acceleration
        p = self.p
        th1, th2, th3, th4, _w1, w2, w3, _w4 = x
        a = self.stuck_accel(x)
        left = -p.J[1] * a + p.k1 * (th1 - th2) - p.c[1] * w2
        right = p.J[2] * a + p.k2 * (th3 - th4) + p.c[2] * w3
        return 0.5 * (left + right)

    def jac_slide(self) -> np.ndarray:
        J1, J2, J3, J4 = self.p.J
        c1, c2, c3, c4 = self.p.c
        k1, k2 = self.p.k1, self.p.k2
        A = np.zeros((8, 8))
        A[:4, 4:] = np.eye(4)
        A[4, 0], A[4, 1], A[4, 4] = -k1 / J1, k1 / J1, -c1 / J1
        A[5, 0], A[5, 1], A[5, 5] = k1 / J2, -k1 / J2, -c2 / J2
        A[6, 2], A[6, 3], A[6, 6] = -k2 / J3, k2 / J3, -c3 / J3
        A[7, 2], A[7, 3], A[7, 7] = k2 / J4, -k2 / J4, -c4 / J4
        return A

    def jac_stuck(self) -> np.ndarray:
        J1, J2, J3, J4 = self.p.J
        c1, c2, c3, c4 = self.p.c
        k1, k2 = self.p.k1, self.p.k2
        Jb = J2 + J3
        A = np.zeros((8, 8))
        A[:4, 4:] = np.eye(4)
        A[2, 5], A[2, 6] = 1.0, 0.0
        A[4, 0], A[4, 1], A[4, 4] = -k1 / J1, k1 / J1, -c1 / J1
        for r in (5, 6):
            A[r, 0], A[r, 1] = k1 / Jb, -k1 / Jb
            A[r, 2], A[r, 3], A[r, 5] = -k2 / Jb, k2 / Jb, -(c2 + c3) / Jb
        A[7, 2], A[7, 3], A[7, 7] = k2 / J4, -k2 / J4, -c4 / J4
        return A


@dataclass(frozen=True)
class _Tolerances:
    rtol: float
    atol: float
    max_step: float


def _segment(eq: _FourDof, mode: str, d: float, t: float, t_end: float, x: np.ndarray,
             tol: _Tolerances) -> Any:
    """One solve_ivp run in ``mode`` from ``t`` until its terminal event (or ``t_end``)."""
    if mode == "slide":
        def ev_slip(t_: float, x_: np.ndarray, d: float = d) -> float:
            return d * (x_[5] - x_[6])
        ev_slip.terminal = True  # type: ignore[attr-defined]
        ev_slip.direction = -1  # type: ignore[attr-defined]
        return solve_ivp(eq.slide_rhs(d), (t, t_end), x, method="BDF", rtol=tol.rtol,
                         atol=tol.atol, events=ev_slip, dense_output=True, jac=eq.jac_slide(),
                         max_step=tol.max_step)

    def ev_break(t_: float, x_: np.ndarray) -> float:
        return abs(eq.tint(x_)) - eq.capacity(t_)
    ev_break.terminal = True  # type: ignore[attr-defined]
    ev_break.direction = 1  # type: ignore[attr-defined]
    return solve_ivp(eq.stuck_rhs, (t, t_end), x, method="BDF", rtol=tol.rtol, atol=tol.atol,
                     events=ev_break, dense_output=True, jac=eq.jac_stuck(),
                     max_step=tol.max_step)


def _switch(eq: _FourDof, mode: str, d: float, t: float, x: np.ndarray
            ) -> tuple[str, float, str]:
    """Eq 17 at the event that ended a segment: (new mode, sliding direction, event kind).
    A lock conserves the momentum of the two locking bodies (``x`` is updated in place)."""
    if mode == "slide":
        J2, J3 = eq.p.J[1], eq.p.J[2]
        x[5] = x[6] = (J2 * x[5] + J3 * x[6]) / (J2 + J3)  # momentum-conserving lock
        T = eq.tint(x)
        if abs(T) <= eq.capacity(t):
            return "stuck", d, "LOCK"
        return "slide", 1.0 if T >= 0 else -1.0, "REVERSAL"  # eq 17: slips on along Tint
    T = eq.tint(x)
    return "slide", 1.0 if T >= 0 else -1.0, "BREAK_AWAY"


def _dense(sols: list[tuple[float, float, Any]]) -> Callable[[np.ndarray], np.ndarray]:
    """The segments' dense outputs as one function of time (NaN outside every segment)."""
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
    return dense


def run_bdf(x0: np.ndarray, t_end: float, force: Callable[[float], float], p: FourDofParams,
            rtol: float = 1e-6, atol: float = 1e-8, max_step: float = np.inf) -> BDFResult:
    eq = _FourDof(p, force)
    tol = _Tolerances(rtol, atol, max_step)
    t = 0.0
    x = np.asarray(x0, dtype=float).copy()
    mode = "slide"
    d = 1.0 if x[5] - x[6] >= 0 else -1.0
    ts, ys, sols = [np.array([0.0])], [x[:, None]], []
    events: list[tuple[float, str]] = []
    nfev = 0
    while t < t_end - 1e-12:
        sol = _segment(eq, mode, d, t, t_end, x, tol)
        nfev += sol.nfev
        ts.append(sol.t[1:])
        ys.append(sol.y[:, 1:])
        sols.append((sol.t[0], sol.t[-1], sol.sol))
        t = float(sol.t[-1])
        x = sol.y[:, -1].copy()
        if sol.status != 1:
            break
        mode, d, kind = _switch(eq, mode, d, t, x)
        events.append((t, kind))
    return BDFResult(np.concatenate(ts), np.concatenate(ys, axis=1), events, _dense(sols), nfev)
