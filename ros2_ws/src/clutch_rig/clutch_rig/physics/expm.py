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

:func:`vanloan_expm` gives every propagator of :mod:`clutch_rig.assembly` (the full steps and
the partial steps of event location): the same algorithm on the Van Loan matrix's block
structure, only the first block row formed, ~3x cheaper for the 13-DOF shift. :func:`expm` is
the algorithm on any square matrix, here the full Van Loan matrix (:func:`vanloan_matrix`): the
reference the structured one is tested against (``tests/physics/test_vanloan.py``, with scipy
and a long-double reference), and the engine's exponential until 17 Dec 2026. The two round
differently (~1e-16 relative on the 4-DOF matrices, ~2e-12 on the stiff shift's, each as close
to the long-double one); the golden regression judges the cases that amplify this by their
own recorded conditioning (``tests/physics/golden/conditioning.py``, docs/physics.md).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit

__all__ = ["expm", "vanloan_expm", "vanloan_matrix"]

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
def _squarings(alpha: float, m: int) -> int:
    """ell of Al-Mohy and Higham 2009 (eq 5.1) from alpha = |c_{2m+1}| || |A|^(2m+1) ||_1 /
    ||A||_1: the squarings that bring the backward error's leading term to the unit roundoff."""
    if alpha <= 0.0:
        return 0
    e = math.ceil(math.log2(alpha / _U) / (2 * m))
    return e if e > 0 else 0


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
    return _squarings(c * np.max(v) / nrm, m)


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


def vanloan_matrix(A: np.ndarray, B: np.ndarray, h: float) -> np.ndarray:
    """The full Van Loan matrix Z = [[A h, B h, 0, 0], [0, 0, I, 0], [0, 0, 0, 2 I], [0, 0, 0, 0]]
    (size 2r + 3n for A 2r x 2r, B 2r x n) whose first block row :func:`vanloan_expm` gives: for
    tests and for :func:`expm` (the engine never forms it)."""
    r2, n = B.shape
    N = r2 + 3 * n
    Z = np.zeros((N, N))
    Z[:r2, :r2] = A * h + 0.0  # + 0.0: no negative zeros (as Zs h + Zi of the zero Zi)
    Z[:r2, r2:r2 + n] = B * h
    Z[r2:r2 + n, r2 + n:r2 + 2 * n] = np.eye(n)
    Z[r2 + n:r2 + 2 * n, r2 + 2 * n:] = 2.0 * np.eye(n)
    return Z


# The structured form. A matrix of the algebra the Van Loan matrix generates is block upper
# triangular, M = [[X, Y], [0, a0 I + a1 Nn + a2 Nn^2]] with Nn = [[0, I, 0], [0, 0, 2 I],
# [0, 0, 0]] (3n x 3n, Nn^3 = 0): it is kept as its first block row ``T = [X, Y]`` (2r x N) and
# the three scalars ``p = (a0, a1, a2)``. Products, sums and the 1-norm act on these exactly:
#   M M' = [[X X', X Y' + Y (a0' I + a1' Nn + a2' Nn^2)], [0, (a p')]],
# where [P0, P1, P2] Nn = [0, P0, 2 P1] and [P0, P1, P2] Nn^2 = [0, 0, 2 P0] (n-column blocks).


@jit()
def _smul(Ta: np.ndarray, pa: np.ndarray, Tb: np.ndarray, pb: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """The product of two structured matrices (first block rows ``Ta``, ``Tb``; lower-block
    polynomials ``pa``, ``pb``): one (2r x 2r) by (2r x N) product and elementwise block
    shifts."""
    r2 = Ta.shape[0]
    n = (Ta.shape[1] - r2) // 3
    out = np.ascontiguousarray(Ta[:, :r2]) @ Tb
    b0, b1, b2 = pb[0], pb[1], pb[2]
    if b0 != 0.0 or b1 != 0.0 or b2 != 0.0:
        for i in range(r2):
            for j in range(n):
                y0 = Ta[i, r2 + j]
                y1 = Ta[i, r2 + n + j]
                y2 = Ta[i, r2 + 2 * n + j]
                out[i, r2 + j] += b0 * y0
                out[i, r2 + n + j] += b0 * y1 + b1 * y0
                out[i, r2 + 2 * n + j] += b0 * y2 + 2.0 * b1 * y1 + 2.0 * b2 * y0
    p = np.empty(3)
    p[0] = pa[0] * b0
    p[1] = pa[0] * b1 + pa[1] * b0
    p[2] = pa[0] * b2 + pa[1] * b1 + pa[2] * b0
    return out, p


@jit()
def _snorm1(T: np.ndarray, p: np.ndarray) -> float:
    """||M||_1 of the full matrix (the column sums in the row order of :func:`_norm1`: the
    first block row's entries, then the lower block's, a0 I + a1 Nn + a2 Nn^2)."""
    r2 = T.shape[0]
    n = (T.shape[1] - r2) // 3
    a0, a1, a2 = abs(p[0]), abs(p[1]), abs(p[2])
    best = 0.0
    for j in range(T.shape[1]):
        s = 0.0
        for i in range(r2):
            s += abs(T[i, j])
        if j >= r2 + 2 * n:
            s += 2.0 * a2
            s += 2.0 * a1
            s += a0
        elif j >= r2 + n:
            s += a1
            s += a0
        elif j >= r2:
            s += a0
        if s > best:
            best = s
    return best


@jit()
def _sell(T: np.ndarray, p: np.ndarray, m: int, c: float, nrm: float) -> int:
    """:func:`_ell` of the structured matrix: 1^T |M|^k by vector-matrix products on the
    blocks (|M| = [[|X|, |Y|], [0, |a0| I + |a1| Nn + |a2| Nn^2]]), in loops over two buffers
    (no allocation per power)."""
    if nrm == 0.0:
        return 0
    r2 = T.shape[0]
    N = T.shape[1]
    n = (N - r2) // 3
    M = np.abs(T)
    a0, a1, a2 = abs(p[0]), abs(p[1]), abs(p[2])
    v = np.ones(N)
    w = np.empty(N)
    for _ in range(2 * m + 1):
        for j in range(N):
            w[j] = 0.0
        for i in range(r2):
            vi = v[i]
            for j in range(N):
                w[j] += vi * M[i, j]
        for j in range(n):
            u0 = v[r2 + j]
            u1 = v[r2 + n + j]
            u2 = v[r2 + 2 * n + j]
            w[r2 + j] += a0 * u0
            w[r2 + n + j] += a1 * u0 + a0 * u1
            w[r2 + 2 * n + j] += 2.0 * a2 * u0 + 2.0 * a1 * u1 + a0 * u2
        v, w = w, v
    return _squarings(c * np.max(v) / nrm, m)


@jit()
def _scombine(PT: np.ndarray, Pp: np.ndarray, c: np.ndarray, k0: int, eye: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_combine` of structured matrices (first block rows ``PT[q]``, polynomials
    ``Pp[q]``)."""
    r2, N = PT.shape[1], PT.shape[2]
    out = np.zeros((r2, N))
    p = np.zeros(3)
    for q in range(PT.shape[0]):
        b = c[k0 + 2 * q]
        for i in range(r2):
            for j in range(N):
                out[i, j] += b * PT[q, i, j]
        for k in range(3):
            p[k] += b * Pp[q, k]
    for i in range(r2):
        out[i, i] += eye
    p[0] += eye
    return out, p


@jit()
def _sadd(Ta: np.ndarray, pa: np.ndarray, Tb: np.ndarray, pb: np.ndarray, sign: float
          ) -> tuple[np.ndarray, np.ndarray]:
    return Ta + sign * Tb, pa + sign * pb


@jit()
def _suv(T1: np.ndarray, p1: np.ndarray, b: np.ndarray, T2: np.ndarray, p2: np.ndarray,
         T4: np.ndarray, p4: np.ndarray, T6: np.ndarray, p6: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_uv` of the structured matrix: the first block rows of U and V (their lower blocks
    are not needed: the approximant's is known, see :func:`vanloan_expm`)."""
    r2, N = T1.shape
    m = b.shape[0] - 1
    if m < 13:
        k2 = m // 2
        PT = np.empty((k2, r2, N))
        Pp = np.empty((k2, 3))
        PT[0], Pp[0] = T2, p2
        for k in range(1, k2):
            if k == 1:
                PT[1], Pp[1] = T4, p4
            else:
                t, q = _smul(PT[k - 1], Pp[k - 1], T2, p2)
                PT[k], Pp[k] = t, q
        wT, wp = _scombine(PT, Pp, b, 3, b[1])
        UT, _ = _smul(T1, p1, wT, wp)
        VT, _ = _scombine(PT, Pp, b, 2, b[0])
        return UT, VT
    PT = np.empty((3, r2, N))
    Pp = np.empty((3, 3))
    PT[0], Pp[0] = T2, p2
    PT[1], Pp[1] = T4, p4
    PT[2], Pp[2] = T6, p6
    hT, hp = _scombine(PT, Pp, b, 9, 0.0)
    gT, gp = _smul(T6, p6, hT, hp)
    lT, lp = _scombine(PT, Pp, b, 3, b[1])
    WT, Wp = _sadd(gT, gp, lT, lp, 1.0)
    UT, _ = _smul(T1, p1, WT, Wp)
    hT, hp = _scombine(PT, Pp, b, 8, 0.0)
    gT, gp = _smul(T6, p6, hT, hp)
    lT, lp = _scombine(PT, Pp, b, 2, b[0])
    VT, _ = _sadd(gT, gp, lT, lp, 1.0)
    return UT, VT


@jit()
def vanloan_expm(A: np.ndarray, B: np.ndarray, h: float) -> np.ndarray:
    """The first block row [Phi, G0, G1, G2] (2r x (2r + 3n)) of e^Z, Z the Van Loan matrix
    :func:`vanloan_matrix` ``(A, B, h)`` (A 2r x 2r, B 2r x n; neither is changed).

    Why it is written this way: Z is block upper triangular, [[A h, [B h, 0, 0]], [0, Nn]] with
    the lower 3n x 3n block Nn = [[0, I, 0], [0, 0, 2 I], [0, 0, 0]] nilpotent (Nn^3 = 0), and
    every power of Z, every Padé polynomial in it, the approximant and its squares stay in that
    form, [[X, Y], [0, a0 I + a1 Nn + a2 Nn^2]] (Van Loan 1978, "Computing integrals involving
    the matrix exponential", IEEE TAC 23(3): the block-triangular identity that gives the
    integrals as blocks of e^Z). Only the first block row is needed and only it is formed: each
    product is a (2r x 2r) by (2r x N) one (~(2r)^2 N flops against N^3 for the full matrix:
    ~7x fewer for the 13-DOF shift, r <= 11, n = 13), the lower block is three scalars. The
    algorithm is :func:`expm`'s, step for step: the 1-norms of the powers of the *full* matrix
    (which the blocks give exactly) choose the same degree and scaling, the same polynomial
    evaluation, then the solve by block back-substitution and the squarings on the blocks. The
    approximant's lower block is e^{Nn 2^-s} = I + 2^-s Nn + 2^-2s Nn^2 / 2 exactly (the [m/m]
    Padé approximant agrees with exp to order 2m > 2, and Nn^3 = 0), so it is used in closed
    form. The rounding differs from :func:`expm`'s (other products): they agree to ~1e-16
    relative on the 4-DOF matrices and to 1.8e-12 on the stiff shift's, where each is within
    ~2e-12 / 3e-12 of an extended-precision reference (``tests/physics/test_vanloan.py``)."""
    r2, n = B.shape
    N = r2 + 3 * n
    if r2 == 0:
        return np.zeros((0, N))
    T1 = np.zeros((r2, N))
    for i in range(r2):
        for j in range(r2):
            T1[i, j] = A[i, j] * h
        for j in range(n):
            T1[i, r2 + j] = B[i, j] * h
    p1 = np.zeros(3)
    p1[1] = 1.0
    nrm = _snorm1(T1, p1)
    if not math.isfinite(nrm):
        return np.full((r2, N), np.nan)
    T2, p2 = _smul(T1, p1, T1, p1)
    T4, p4 = _smul(T2, p2, T2, p2)
    T6, p6 = _smul(T2, p2, T4, p4)
    d4 = _snorm1(T4, p4) ** 0.25
    d6 = _snorm1(T6, p6) ** (1.0 / 6.0)
    eta1 = max(d4, d6)
    s = 0
    if eta1 <= _THETA[0] and _sell(T1, p1, 3, _C[0], nrm) == 0:
        UT, VT = _suv(T1, p1, _B3, T2, p2, T4, p4, T6, p6)
    elif eta1 <= _THETA[1] and _sell(T1, p1, 5, _C[1], nrm) == 0:
        UT, VT = _suv(T1, p1, _B5, T2, p2, T4, p4, T6, p6)
    else:
        T8, p8 = _smul(T4, p4, T4, p4)
        d8 = _snorm1(T8, p8) ** 0.125
        eta3 = max(d6, d8)
        if eta3 <= _THETA[2] and _sell(T1, p1, 7, _C[2], nrm) == 0:
            UT, VT = _suv(T1, p1, _B7, T2, p2, T4, p4, T6, p6)
        elif eta3 <= _THETA[3] and _sell(T1, p1, 9, _C[3], nrm) == 0:
            UT, VT = _suv(T1, p1, _B9, T2, p2, T4, p4, T6, p6)
        else:
            T10, p10 = _smul(T4, p4, T6, p6)
            d10 = _snorm1(T10, p10) ** 0.1
            eta5 = min(eta3, max(d8, d10))
            if eta5 > _THETA13:
                s = math.ceil(math.log2(eta5 / _THETA13))
            c = 0.5 ** s
            Ts, ps = T1 * c, p1 * c
            s += _sell(Ts, ps, 13, _C[4], _snorm1(Ts, ps))
            # as in expm: scaling by a power of two is exact
            c = 0.5 ** s
            c2 = c * c
            UT, VT = _suv(T1 * c, p1 * c, _B13, T2 * c2, p2 * c2, T4 * c2 ** 2,
                          p4 * c2 ** 2, T6 * c2 ** 3, p6 * c2 ** 3)
    c = 0.5 ** s
    # R = (V - U)^-1 (V + U) by blocks: R22 = e^{c Nn} (closed form, see above), then
    # Q11 [R11, R12] = [P11, P12 - Q12 R22] with Q = V - U, P = V + U; P12 - Q12 R22 is formed
    # from U and Q directly (2 U0, 2 U1 - c Q0, 2 U2 - 2 c Q1 - c^2 Q0: P - Q = 2 U exactly),
    # not as the difference of P and Q, which would cancel ~|V|-sized parts
    Q = VT - UT
    P = VT + UT
    c2 = c * c
    for i in range(r2):
        for j in range(n):
            q0 = Q[i, r2 + j]
            q1 = Q[i, r2 + n + j]
            P[i, r2 + j] = 2.0 * UT[i, r2 + j]
            P[i, r2 + n + j] = 2.0 * UT[i, r2 + n + j] - c * q0
            P[i, r2 + 2 * n + j] = 2.0 * UT[i, r2 + 2 * n + j] - (2.0 * c * q1 + c2 * q0)
    R = np.ascontiguousarray(np.linalg.solve(np.ascontiguousarray(Q[:, :r2]), P))
    e = np.empty(3)
    e[0] = 1.0
    e[1] = c
    e[2] = 0.5 * c2
    for _ in range(s):
        R, e = _smul(R, e, R, e)
    return R
