"""Event location as pure functions (the engine calls them at an event candidate only).

Cubic Hermite interpolation of an event function over a step (values and scaled slopes at both
ends), its interior maximum and first root, and the bracketed root finders that refine a crossing
time on exact partial steps to the event tolerance.

The three cubic functions are compiled (:mod:`.jit`): the first root's bisection evaluates the
cubic ~56 times per located event, ~20 us in Python. Compiled, they return the same numbers bit
for bit (the same IEEE double operations in the same order; numba fuses no multiply-adds).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from .jit import jit

__all__ = ["cubic", "find_root", "hermite_argmax", "hermite_first_root", "newton_bracket"]


@jit()
def cubic(y0: float, m0: float, y1: float, m1: float) -> tuple[float, float, float, float]:
    """Coefficients (a, b, c, d) of the Hermite cubic a s^3 + b s^2 + c s + d on [0, 1]."""
    return (2 * y0 + m0 - 2 * y1 + m1, -3 * y0 - 2 * m0 + 3 * y1 - m1, m0, y0)


@jit()
def hermite_argmax(y0: float, m0: float, y1: float, m1: float) -> float | None:
    """Location in (0, 1) of the interior maximum of the Hermite cubic, if any."""
    a, b, c, _ = cubic(y0, m0, y1, m1)
    best, arg = -math.inf, None
    if abs(a) < 1e-300:
        if b < 0:
            s = -c / (2 * b)
            if 0 < s < 1:
                return s
        return None
    disc = 4 * b * b - 12 * a * c
    if disc < 0:
        return None
    r = math.sqrt(disc)
    for s in ((-2 * b + r) / (6 * a), (-2 * b - r) / (6 * a)):
        if 0 < s < 1:
            v = ((a * s + (b)) * s + c) * s + y0
            if 6 * a * s + 2 * b < 0 and v > best:
                best, arg = v, s
    return arg


@jit()
def hermite_first_root(y0: float, m0: float, y1: float, m1: float, s_hi: float) -> float:
    """First sign change (from y0 < 0) of the Hermite cubic in (0, s_hi] by bisection; the
    linear interpolant if the cubic does not change sign there."""
    a, b, c, d = cubic(y0, m0, y1, m1)
    # the cubic is evaluated inline, ((a s + b) s + c) s + d
    lo, hi = 0.0, s_hi
    if ((a * hi + b) * hi + c) * hi + d < 0.0:
        return s_hi * (-y0) / (y1 - y0) if y1 != y0 else 0.5 * s_hi
    # the first crossing may precede another: scan coarsely, then bisect
    for i in range(1, 9):
        s = s_hi * i / 8
        if ((a * s + b) * s + c) * s + d >= 0.0:
            hi = s
            break
        lo = s
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        if ((a * mid + b) * mid + c) * mid + d >= 0.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def newton_bracket(fg: Callable[[float], tuple[float, float]], a: float, b: float, fa: float,
                    fb: float, x: float, tol: float, max_iter: int, exact: bool = True) -> float:
    """Safeguarded Newton on a bracket (fa < 0 <= fb); returns a point within tol of the root
    (an evaluated one when Newton has converged).  With ``exact=False`` the derivative is only
    an estimate: it is used for the first step, then secants through evaluated points."""
    if not (a < x < b):
        x = 0.5 * (a + b)
    prev: tuple[float, float] | None = None
    for _ in range(max_iter):
        gx, dgx = fg(x)
        if gx >= 0.0:
            b, fb = x, gx
        else:
            a, fa = x, gx
        if not exact and prev is not None and prev[0] != x and prev[1] != gx:
            dgx = (gx - prev[1]) / (x - prev[0])
        prev = (x, gx)
        if dgx != 0.0 and math.isfinite(dgx):
            xn = x - gx / dgx
        else:
            xn = a - fa * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if abs(xn - x) <= tol:
            return x
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        if b - a <= tol:
            return b
        x = xn
    return b


def find_root(f: Callable[[float], float], lo: float, hi: float, glo: float, ghi: float,
               tol: float, max_iter: int) -> float:
    """First point >= the root of a sign change glo < 0 <= ghi, within tol (secant/bisection)."""
    a, fa, b, fb = lo, glo, hi, ghi
    x_prev, f_prev = a, fa
    x_cur, f_cur = b, fb
    for _ in range(max_iter):
        if b - a <= tol:
            break
        # secant through the two latest points, safeguarded by the bracket
        denom = f_cur - f_prev
        x = x_cur - f_cur * (x_cur - x_prev) / denom if denom != 0.0 else 0.5 * (a + b)
        if not (a < x < b) or abs(x - x_cur) < 0.25 * tol:
            x = x if a < x < b else 0.5 * (a + b)
        fx = f(x)
        if fx >= 0.0:
            b, fb = x, fx
        else:
            a, fa = x, fx
        x_prev, f_prev, x_cur, f_cur = x_cur, f_cur, x, fx
        if b - a > tol and abs(x_cur - x_prev) < 0.5 * tol:
            # converged from one side: probe just past it to close the bracket
            probe = min(a + tol * 0.5, b) if fx < 0.0 else max(b - tol * 0.5, a)
            fp = f(probe)
            if fp >= 0.0:
                b, fb = probe, fp
            else:
                a, fa = probe, fp
            x_prev, f_prev, x_cur, f_cur = x_cur, f_cur, probe, fp
    return b
