"""The kernel's fused step matrices of a propagator (built once per propagator and kept with it).

The kernel steps in the configuration's reduced coordinates: between events the state moves
only along the admissible speeds ``omega = T v`` (T orthonormal, r columns), so a kernel call
keeps ``Xr = [qr; v]`` (2r numbers) with ``q = qb + T qr`` from the angles ``qb`` at the call's
start, and the full state is formed only for what reads it (a recorded sample, the divergence
guard, the call's end). The step matrices below act on the reduced state and give every output
the step needs in one product; the angles ``qb`` enter through a constant the kernel computes
once per call from the last ``n`` rows of each (transposed) matrix.
"""

from __future__ import annotations

import functools

import numpy as np

from ..assembly import Assembly, Configuration, Propagator, _expm_parts
from .expm import vanloan_expm
from .jit import jit
from .kernel import y_layout

__all__ = ["fused", "partial_fused"]


def fused(asm: Assembly, prop: Propagator, cfg: Configuration, quad: bool, paper: bool,
          rows: np.ndarray, m: int, key: object | None,
          act: tuple[int, ...] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Step matrices of a propagator of configuration ``cfg`` (cached in ``prop.aux`` under
    ``(key, act)`` unless ``key`` is None; ``key`` names the hold, the Tint method and
    ``rows``), acting on ``z = [qr0; v0; u0; u_mid; u1]`` and, through their last ``n``
    columns, on ``qb``:

    * ``Fz``: ``[qr1; v1; Tint1; slip1; 0; alpha1; 0] = Fz @ [z; qb]`` (the rows of
      :func:`clutch_rig.physics.kernel.y_layout`) -- the exponential step with the quadratic (or
      linear) hold, the exact constraint torques (exact Tint, not ``paper``), the raw slip speed
      of every element (side a minus side b) and the exact step-end accelerations (full
      coordinates);
    * ``Fp``: the predicted and mid-step speeds, ``Fp @ [qr0; v0; u0; qb]``, at the
      input-relevant full-state ``rows`` (the predictor with u frozen, and the midpoint of it
      and the start), each row's end value followed by its midpoint value, zero rows to a
      multiple of 8.

    With ``act`` (the active inputs of the modes, :func:`clutch_rig.physics.kernel.
    active_inputs`; None: all), u0, u_mid and u1 in z are those inputs only: the rows of the
    others are left out (:func:`_assemble_out`).
    Both are stored transposed: the kernel's mat-vec runs column by column."""
    ck = (key, act)
    f = prop.aux.get(ck) if key is not None else None
    if f is not None:
        return f  # type: ignore[return-value]
    out = _reduced(asm, cfg, prop.vanloan, quad, paper, rows, m, act)
    if key is not None:
        prop.aux[ck] = out
    return out


def partial_fused(asm: Assembly, cfg: Configuration, h: float, quad: bool, paper: bool,
                  rows: np.ndarray, m: int, act: tuple[int, ...] | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`fused` of ``propagator(asm, cfg, h, cache=False)`` without building the
    :class:`Propagator` (a partial step of event location, used once): the same exponential,
    the same products, so the matrices are the same bit for bit
    (``tests/physics/test_partial_fused.py``)."""
    r = cfg.dof
    if r == 0 or h == 0.0:
        return _reduced(asm, cfg, None, quad, paper, rows, m, act)
    A, B = _expm_parts(asm, cfg)
    return _reduced(asm, cfg, vanloan_expm(A, B, h), quad, paper, rows, m, act)


def _maps(asm: Assembly, cfg: Configuration, paper: bool) -> tuple[np.ndarray, ...]:
    """Per configuration (cached): the output map ``L`` from the reduced step-end state to the
    constraint torques, slips and accelerations (in the kernel's row order, zero rows where it
    pads), with its ``qb`` part ``Lq`` and input part ``Lu`` (the u1 columns), and the lift
    ``T2`` = blockdiag(T, T) of the reduced state."""
    name = "kernel-maps-paper" if paper else "kernel-maps"
    got = cfg._parts.get(name)
    if got is not None:
        return got
    n, T = asm.n, cfg.T
    r = T.shape[1]
    T2 = np.zeros((2 * n, 2 * r))
    T2[:n, :r] = T
    T2[n:, r:] = T
    ne = asm.D.shape[1]
    k = len(cfg.stuck_order)
    ys, ya, ny = y_layout(n, r, k, paper, ne)
    r2 = 2 * r
    # the rows after [q_r; v]: Tint (if exact), slips, alpha, at their offsets less 2r
    Xm = np.zeros((ny - r2, 2 * n))  # full-state maps
    Lu = np.zeros((ny - r2, asm.m))
    if ys > r2:
        Xm[:ys - r2], Lu[:ys - r2] = cfg.tint_x, cfg.tint_u
    Xm[ya - r2:ya - r2 + n], Lu[ya - r2:ya - r2 + n] = cfg.acc_x, cfg.acc_u
    L = Xm @ T2
    # raw slip omega_a - omega_b = -D[:, j] . omega (D: e_b - e_a per element)
    L[ys - r2:ys - r2 + ne, r:] = -(asm.D.T @ T)
    Lq = np.ascontiguousarray(Xm[:, :n])
    out = (L, Lq, Lu, T2)
    cfg._parts[name] = out
    return out


def _reduced(asm: Assembly, cfg: Configuration, V: np.ndarray | None, quad: bool, paper: bool,
             rows: np.ndarray, m: int, act: tuple[int, ...] | None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Fz, Fp (transposed) from the Van Loan rows ``V`` = E[:2r] (None: the identity step of
    h = 0, or no free coordinate), in one compiled call (:func:`_reduced_k`) on the
    configuration's cached maps."""
    L, Lq, Lu, T2 = _maps(asm, cfg, paper)
    Sel, Selq = _selection(asm, cfg, T2, rows)
    if V is None:
        V = _identity_rows(asm, cfg)
    return _reduced_k(V, asm.K, asm.S, cfg.T, L, Lq, Lu, Sel, Selq, quad, m, _keep(m, act))


@functools.lru_cache(maxsize=256)
def _keep(m: int, act: tuple[int, ...] | None) -> np.ndarray:
    """Per input: its position among the active ones ``act`` (None: all), -1 if left out
    (cached; never written after)."""
    keep = np.arange(m, dtype=np.int64)
    if act is not None:
        keep[:] = -1
        keep[list(act)] = np.arange(len(act))
    return keep


def _identity_rows(asm: Assembly, cfg: Configuration) -> np.ndarray:
    """The Van Loan rows of the identity step (Phi = I, G0 = G1 = G2 = 0; cached)."""
    got = cfg._parts.get("kernel-identity-rows")
    if got is not None:
        return got[0]
    r2, n = 2 * cfg.dof, asm.n
    V = np.zeros((r2, r2 + 3 * n))
    V[:, :r2] = np.eye(r2)
    cfg._parts["kernel-identity-rows"] = (V,)
    return V


@jit()
def _mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B, every entry summed over k strictly in order, (((0 + a_0 b_0) + a_1 b_1) + ...):
    the same numbers on every machine, whatever its BLAS kernel (numpy's products of these
    small blocks go to the BLAS, whose summation order and fused multiply-adds depend on the
    CPU the library picked its kernel for)."""
    p, q = A.shape
    s = B.shape[1]
    out = np.zeros((p, s))
    for i in range(p):
        for k in range(q):
            a = A[i, k]
            for j in range(s):
                out[i, j] += a * B[k, j]
    return out


@jit()
def _reduced_k(V: np.ndarray, K: np.ndarray, S: np.ndarray, T: np.ndarray, L: np.ndarray,
               Lq: np.ndarray, Lu: np.ndarray, Sel: np.ndarray, Selq: np.ndarray, quad: bool,
               m: int, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The step matrices of the Van Loan rows ``V`` = [Phi, G0, G1, G2] (2r x (2r + 3n)).

    Written block by block, not as one product of precomputed maps: that form (two products a
    matrix) moved the golden Fig 13 case's speeds by 1.7e-9 of their scale, beyond the
    regression's 1e-9 (the case amplifies rounding). Compiled as one call because a partial
    step of event location builds these for every Newton iterate: as numpy products and two
    compiled passes it cost ~36 us for the 4-DOF network, most of it in the ~10 calls' own
    overhead. y = Phi [0; v0] + G0 (S u0 - K q0) + G1 S b + G2 S c, q0 = qb + T qr0;
    qr1 = qr0 + y_z."""
    r2 = V.shape[0]
    r = r2 // 2
    n = K.shape[0]
    G0 = V[:, r2:r2 + n]
    GK = _mm(G0, K)
    Fx, Pp = _assemble_fx(GK, _mm(GK, T), V[:, r:r2], _mm(G0, S), _mm(V[:, r2 + n:r2 + 2 * n], S),
                          _mm(V[:, r2 + 2 * n:r2 + 3 * n], S), quad)
    return _assemble_out(Fx, _mm(L, Fx), Lq, Lu, _mm(Sel, Pp), Sel, Selq, m, keep)


def _selection(asm: Assembly, cfg: Configuration, T2: np.ndarray, rows: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Per configuration and input-relevant rows (cached): the rows of the lift ``T2`` and of
    the angles' identity that the predictor reads."""
    name = "kernel-sel-" + rows.tobytes().hex()
    got = cfg._parts.get(name)
    if got is not None:
        return got[0], got[1]
    n = asm.n
    Sel = T2[rows]
    Selq = np.zeros((len(rows), n))
    qrows = np.flatnonzero(rows < n)
    Selq[qrows, rows[qrows]] = 1.0
    cfg._parts[name] = (Sel, Selq)
    return Sel, Selq


@jit()
def _assemble_fx(GK: np.ndarray, GKT: np.ndarray, Phi_v: np.ndarray, Q1: np.ndarray,
                 Q2: np.ndarray, Q3: np.ndarray, quad: bool) -> tuple[np.ndarray, np.ndarray]:
    """Fx = [-(GK T) + [I 0; 0 0], Phi_v, hold columns of Q1..Q3, -GK] (the step of [qr; v] on
    [qr0; v0; u0; u_mid; u1; qb]) and the predictor's Pp = [Fx[:, :2r], Q1, -GK]. The hold:
    quadratic, u(s) = u0 + b s + c s^2 with b = 4 um - 3 u0 - u1, c = 2 (u0 + u1) - 4 um:
    [Q1 + (-3 Q2 + 2 Q3), 4 Q2 - 4 Q3, -Q2 + 2 Q3]; linear: [Q1 - Q2, 0, Q2]."""
    r2, n = GK.shape
    r = r2 // 2
    m = Q1.shape[1]
    c = r2
    Fx = np.empty((r2, r2 + 3 * m + n))
    Pp = np.empty((r2, r2 + m + n))
    for i in range(r2):
        for j in range(r):
            # + 1.0 on the diagonal of the angles' block, + 0.0 off it (as np.eye added it:
            # the same signed zeros)
            Fx[i, j] = -GKT[i, j] + (1.0 if (i == j) else 0.0) if i < r else -GKT[i, j]
        for j in range(r):
            Fx[i, r + j] = Phi_v[i, j]
        for j in range(m):
            q1, q2, q3 = Q1[i, j], Q2[i, j], Q3[i, j]
            if quad:
                Fx[i, c + j] = q1 + (-3.0 * q2 + 2.0 * q3)
                Fx[i, c + m + j] = 4.0 * q2 - 4.0 * q3
                Fx[i, c + 2 * m + j] = -q2 + 2.0 * q3
            else:
                Fx[i, c + j] = q1 - q2
                Fx[i, c + m + j] = 0.0
                Fx[i, c + 2 * m + j] = q2
            Pp[i, r2 + j] = q1
        for j in range(n):
            Fx[i, c + 3 * m + j] = -GK[i, j]
            Pp[i, r2 + m + j] = -GK[i, j]
        for j in range(r2):
            Pp[i, j] = Fx[i, j]
    return Fx, Pp


@jit()
def _kept_rows(ncol: int, c: int, m: int, keep: np.ndarray, blocks: int) -> np.ndarray:
    """The row of a transposed step matrix that column j of its untransposed form becomes, -1
    for a column left out: the first ``c`` columns (the reduced state) as they are, then
    ``blocks`` blocks of ``m`` input columns each, of which the inputs with ``keep`` >= 0 stay
    (at their position ``keep`` in the block), then the rest (the angles qb)."""
    ma = 0
    for k in range(m):
        if keep[k] >= 0:
            ma += 1
    out = np.empty(ncol, dtype=np.int64)
    for j in range(ncol):
        if j < c:
            out[j] = j
        elif j < c + blocks * m:
            b, k = (j - c) // m, (j - c) % m
            out[j] = c + b * ma + keep[k] if keep[k] >= 0 else -1
        else:
            out[j] = j - blocks * (m - ma)
    return out


@jit()
def _assemble_out(Fx: np.ndarray, Fo: np.ndarray, Lq: np.ndarray, Lu: np.ndarray,
                  SP: np.ndarray, Sel: np.ndarray, Selq: np.ndarray, m: int, keep: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Fz.T and Fp.T from Fx, Fo = L Fx (its u1 columns + Lu, its qb columns + Lq), and the
    predictor rows SP = Sel Pp (:func:`_assemble_p`). Of the input columns only those of the
    inputs with ``keep`` >= 0 (their position among the kept ones) are written."""
    r2, ncol = Fx.shape
    no = Fo.shape[0]
    c = r2
    rz = _kept_rows(ncol, c, m, keep, 3)
    FzT = np.empty((int(np.sum(rz >= 0)), r2 + no))
    for i in range(r2):
        for j in range(ncol):
            if rz[j] >= 0:
                FzT[rz[j], i] = Fx[i, j]
    for i in range(no):
        for j in range(ncol):
            if rz[j] < 0:
                continue
            v = Fo[i, j]
            if c + 2 * m <= j < c + 3 * m:
                v = v + Lu[i, j - c - 2 * m]
            elif j >= c + 3 * m:
                v = v + Lq[i, j - c - 3 * m]
            FzT[rz[j], r2 + i] = v
    return FzT, _assemble_p(SP, Sel, Selq, r2, m, keep)


@jit()
def _assemble_p(SP: np.ndarray, Sel: np.ndarray, Selq: np.ndarray, r2: int, m: int,
                keep: np.ndarray) -> np.ndarray:
    """Fp.T from the predictor rows SP = Sel Pp (+ Selq on the qb columns; each followed by its
    midpoint row: half of it + half of Sel on the reduced state's columns + half of Selq -- the
    order of the plan's predicted-speed vector, see input_plan.InputPlan), zero columns to a
    multiple of 8; the u0 columns of the inputs with ``keep`` >= 0 only."""
    nr = SP.shape[0]
    npc = SP.shape[1]
    rp = _kept_rows(npc, r2, m, keep, 1)
    FpT = np.zeros((int(np.sum(rp >= 0)), -(-2 * nr // 8) * 8))
    for j in range(npc):
        o = rp[j]
        if o < 0:
            continue
        for i in range(nr):
            v = SP[i, j]
            if j >= r2 + m:
                v = v + Selq[i, j - r2 - m]
            FpT[o, 2 * i] = v
            h = 0.5 * v
            if j < r2:
                h = h + 0.5 * Sel[i, j]
            elif j >= r2 + m:
                h = h + 0.5 * Selq[i, j - r2 - m]
            FpT[o, 2 * i + 1] = h
    return FpT
