"""Compiled matrix exponential: scaling and squaring with a diagonal Padé approximant.

The selection of Al-Mohy and Higham, "A new scaling and squaring algorithm for the matrix
exponential", SIAM J. Matrix Anal. Appl. 31(3), 2009 (Algorithm 5.1), with exact 1-norms of
the powers (the matrices are small): the degree m in (3, 5, 7, 9, 13) and the scaling 2^-s
come from d_k = ||A^k||_1^(1/k) (k = 4 ... 10) and the theta_m bounds, plus ell extra squarings
from the leading term of the backward error; then the [m/m] approximant (Higham 2005, eqs
2.3-2.4: U odd, V even part, r = (V - U)^-1 (V + U)) is squared s times. Choosing s from the
d_k rather than from ||A||_1 matters here: the engine's Van Loan matrices of stiff networks
(the 13-DOF shift, ||A||_1 up to ~1e6) are strongly non-normal, and the 1-norm rule of Higham
2005 over-scales them (up to 18 squarings, 1.5e-6 relative error against scipy); with this
selection the engine's matrices agree with ``scipy.linalg.expm`` (the same algorithm family) to
~1e-16 relative for the 4-DOF network and ~3e-12 for the stiff shift
(``tests/physics/test_expm.py``, the golden regression).

Used for every propagator of :mod:`clutch_rig.assembly` (the full steps and the partial steps of
event location), and written to be callable from the kernel.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit

__all__ = ["expm"]

# Higham 2005, Table 2.3 / Al-Mohy and Higham 2009, Table 3.1: theta_m, m = 3, 5, 7, 9
_THETA = np.array([1.495585217958292e-2, 2.539398330063230e-1, 9.504178996162932e-1,
                   2.097847961257068e0])
# Al-Mohy and Higham 2009, Table 3.1: theta_13 (the lower degrees' values are the same)
_THETA13 = 4.25
_U = 2.0 ** -53


def _lead(m: int) -> float:
    """|c_{2m+1}| = (m!)^2 / ((2m)! (2m + 1)!): leading coefficient of exp - r_m."""
    return math.factorial(m) ** 2 / (math.factorial(2 * m) * math.factorial(2 * m + 1))


_C = np.array([_lead(m) for m in (3, 5, 7, 9, 13)])
# Padé [m/m] numerator coefficients b_0..b_m of exp (Higham 2005, section 2)
_B3 = np.array([120.0, 60.0, 12.0, 1.0])
_B5 = np.array([30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0])
_B7 = np.array([17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0])
_B9 = np.array([17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0,
                2162160.0, 110880.0, 3960.0, 90.0, 1.0])
_B13 = np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                 1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
                 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0])


@jit()
def _norm1(A: np.ndarray) -> float:
    best = 0.0
    for j in range(A.shape[1]):
        s = 0.0
        for i in range(A.shape[0]):
            s += abs(A[i, j])
        if s > best:
            best = s
    return best


@jit()
def _combine(P: np.ndarray, c: np.ndarray, k0: int, eye: float) -> np.ndarray:
    """sum_i c[k0 + 2 i] P[i] (+ ``eye`` I): the polynomial parts of U and V in one pass."""
    n = P.shape[1]
    out = np.zeros((n, n))
    for q in range(P.shape[0]):
        b = c[k0 + 2 * q]
        for i in range(n):
            for j in range(n):
                out[i, j] += b * P[q, i, j]
    for i in range(n):
        out[i, i] += eye
    return out


@jit()
def _uv(A: np.ndarray, b: np.ndarray, A2: np.ndarray, A4: np.ndarray, A6: np.ndarray
        ) -> tuple[np.ndarray, np.ndarray]:
    """U (odd part) and V (even part) of the [m/m] approximant, m = len(b) - 1, from the powers
    A^2, A^4 and A^6 the degree selection has formed (``A2 @ A2``, ``A2 @ A4``): reused, not
    formed again (three 64 x 64 products of the 13-DOF shift's ~15; the same products, so the
    same numbers). The lower degrees' A^6 and beyond are ``A^4 @ A^2`` (another rounding than
    ``A2 @ A4``), formed here as they always were."""
    n = A.shape[0]
    m = b.shape[0] - 1
    if m < 13:
        # A^2, A^4, ..., A^(m - 1)
        P = np.empty((m // 2, n, n))
        P[0] = A2
        for k in range(1, m // 2):
            P[k] = A4 if k == 1 else P[k - 1] @ A2
        U = A @ _combine(P, b, 3, b[1])
        V = _combine(P, b, 2, b[0])
        return U, V
    P = np.empty((3, n, n))
    P[0] = A2
    P[1] = A4
    P[2] = A6
    W = A6 @ _combine(P, b, 9, 0.0) + _combine(P, b, 3, b[1])
    U = A @ W
    V = A6 @ _combine(P, b, 8, 0.0) + _combine(P, b, 2, b[0])
    return U, V


@jit()
def _ell(A: np.ndarray, m: int, c: float, nrm: float) -> int:
    """Extra squarings of Al-Mohy and Higham 2009 (eq 5.1, ell): from the leading term
    |c_{2m+1}| || |A|^(2m+1) ||_1 / ||A||_1 of the approximant's backward error."""
    if nrm == 0.0:
        return 0
    n = A.shape[0]
    B = np.abs(A)
    v = np.ones(n)  # 1^T |A|^k: its largest entry is || |A|^k ||_1 (non-negative powers)
    for _ in range(2 * m + 1):
        v = v @ B
    alpha = c * np.max(v) / nrm
    if alpha <= 0.0:
        return 0
    e = math.ceil(math.log2(alpha / _U) / (2 * m))
    return e if e > 0 else 0


@jit()
def expm(A: np.ndarray) -> np.ndarray:
    """e^A of a square float matrix (``A`` is not changed)."""
    A = np.ascontiguousarray(A)
    nrm = _norm1(A)
    if not math.isfinite(nrm):
        return np.full(A.shape, np.nan)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A2 @ A4
    d4 = _norm1(A4) ** 0.25
    d6 = _norm1(A6) ** (1.0 / 6.0)
    eta1 = max(d4, d6)
    s = 0
    if eta1 <= _THETA[0] and _ell(A, 3, _C[0], nrm) == 0:
        U, V = _uv(A, _B3, A2, A4, A6)
    elif eta1 <= _THETA[1] and _ell(A, 5, _C[1], nrm) == 0:
        U, V = _uv(A, _B5, A2, A4, A6)
    else:
        A8 = A4 @ A4
        d8 = _norm1(A8) ** 0.125
        eta3 = max(d6, d8)
        if eta3 <= _THETA[2] and _ell(A, 7, _C[2], nrm) == 0:
            U, V = _uv(A, _B7, A2, A4, A6)
        elif eta3 <= _THETA[3] and _ell(A, 9, _C[3], nrm) == 0:
            U, V = _uv(A, _B9, A2, A4, A6)
        else:
            d10 = _norm1(A4 @ A6) ** 0.1
            eta5 = min(eta3, max(d8, d10))
            if eta5 > _THETA13:
                s = math.ceil(math.log2(eta5 / _THETA13))
            As = A * (0.5 ** s)
            s += _ell(As, 13, _C[4], _norm1(As))
            # the powers of A 2^-s are those of A times 2^-2s, 2^-4s, 2^-6s: scaling by a power
            # of two is exact (short of subnormal entries), in the products' every term and sum
            c = 0.5 ** s
            U, V = _uv(A * c, _B13, A2 * (c * c), A4 * (c * c) ** 2, A6 * (c * c) ** 3)
    R = np.ascontiguousarray(np.linalg.solve(V - U, V + U))
    for _ in range(s):
        R = R @ R
    return R
