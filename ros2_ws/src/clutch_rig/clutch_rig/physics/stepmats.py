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

import numpy as np

from ..assembly import Assembly, Configuration, Propagator, _expm_parts
from .expm import expm
from .kernel import y_layout

__all__ = ["fused", "partial_fused"]


def fused(asm: Assembly, prop: Propagator, cfg: Configuration, quad: bool, paper: bool,
          rows: np.ndarray, m: int, key: object | None) -> tuple[np.ndarray, np.ndarray]:
    """Step matrices of a propagator of configuration ``cfg`` (cached in ``prop.aux[key]``
    unless ``key`` is None; ``key`` names the hold, the Tint method and ``rows``), acting on
    ``z = [qr0; v0; u0; u_mid; u1]`` and, through their last ``n`` columns, on ``qb``:

    * ``Fz``: ``[qr1; v1; Tint1; slip1; 0; alpha1; 0] = Fz @ [z; qb]`` (the rows of
      :func:`clutch_rig.physics.kernel.y_layout`) -- the exponential step with the quadratic (or
      linear) hold, the exact constraint torques (exact Tint, not ``paper``), the raw slip speed
      of every element (side a minus side b) and the exact step-end accelerations (full
      coordinates);
    * ``Fp``: ``[predicted speeds; mid-step speeds; 0] = Fp @ [qr0; v0; u0; qb]`` at the
      input-relevant full-state ``rows`` (the predictor with u frozen, and the midpoint of it
      and the start), zero rows to a multiple of 8.

    Both are stored transposed: the kernel's mat-vec runs column by column."""
    f = prop.aux.get(key) if key is not None else None
    if f is not None:
        return f  # type: ignore[return-value]
    out = _reduced(asm, cfg, prop.vanloan, quad, paper, rows, m)
    if key is not None:
        prop.aux[key] = out
    return out


def partial_fused(asm: Assembly, cfg: Configuration, h: float, quad: bool, paper: bool,
                  rows: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`fused` of ``propagator(asm, cfg, h, cache=False)`` without building the
    :class:`Propagator` (a partial step of event location, used once): the same exponential,
    the same products, so the matrices are the same bit for bit
    (``tests/physics/test_partial_fused.py``)."""
    r = cfg.dof
    if r == 0 or h == 0.0:
        return _reduced(asm, cfg, None, quad, paper, rows, m)
    Zs, Zi = _expm_parts(asm, cfg)
    return _reduced(asm, cfg, expm(Zs * h + Zi)[:2 * r], quad, paper, rows, m)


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
             rows: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Fz, Fp (transposed) from the Van Loan rows ``V`` = E[:2r] (None: the identity step of
    h = 0, or no free coordinate).

    Written out block by block, not as one product of precomputed maps: that form (two
    products a matrix) moved the golden Fig 13 case's speeds by 1.7e-9 of their scale, beyond
    the regression's 1e-9 (the case amplifies rounding), while this one reproduces it."""
    n, r = asm.n, cfg.dof
    r2 = 2 * r
    if V is None:
        Phi_v = np.eye(r2)[:, r:]
        G0 = G1 = G2 = np.zeros((r2, n))
    else:
        Phi_v = V[:, r:r2]
        G0, G1, G2 = V[:, r2:r2 + n], V[:, r2 + n:r2 + 2 * n], V[:, r2 + 2 * n:]
    # y = Phi [0; v0] + G0 (S u0 - K q0) + G1 S b + G2 S c, q0 = qb + T qr0; qr1 = qr0 + y_z
    GK = G0 @ asm.K
    Q1, Q2, Q3 = G0 @ asm.S, G1 @ asm.S, G2 @ asm.S
    ncol = r2 + 3 * m + n
    Fx = np.empty((r2, ncol))
    Fx[:, :r] = -(GK @ cfg.T)
    Fx[:r, :r] += np.eye(r)
    Fx[:, r:r2] = Phi_v
    c = r2
    if quad:  # u(s) = u0 + b s + c s^2, b = 4 um - 3 u0 - u1, c = 2 (u0 + u1) - 4 um
        Fx[:, c:c + m] = Q1 + (-3.0 * Q2 + 2.0 * Q3)
        Fx[:, c + m:c + 2 * m] = 4.0 * Q2 - 4.0 * Q3
        Fx[:, c + 2 * m:c + 3 * m] = -Q2 + 2.0 * Q3
    else:
        Fx[:, c:c + m] = Q1 - Q2
        Fx[:, c + m:c + 2 * m] = 0.0
        Fx[:, c + 2 * m:c + 3 * m] = Q2
    Fx[:, c + 3 * m:] = -GK  # the angles at the call's start (constant over the call)
    L, Lq, Lu, T2 = _maps(asm, cfg, paper)
    Fo = L @ Fx
    Fo[:, c + 2 * m:c + 3 * m] += Lu
    Fo[:, c + 3 * m:] += Lq
    # the predictor (u frozen at u0) on [qr0; v0; u0; qb], and its midpoint with the start
    Pp = np.hstack([Fx[:, :r2], Q1, Fx[:, c + 3 * m:]])
    nr = len(rows)
    Sel = T2[rows]
    Selq = np.zeros((nr, n))
    qrows = np.flatnonzero(rows < n)
    Selq[qrows, rows[qrows]] = 1.0
    Fp = np.zeros((-(-2 * nr // 8) * 8, r2 + m + n))  # rows padded to a multiple of 8
    Fp[:nr] = Sel @ Pp
    Fp[:nr, r2 + m:] += Selq
    Fp[nr:2 * nr] = 0.5 * Fp[:nr]
    Fp[nr:2 * nr, :r2] += 0.5 * Sel
    Fp[nr:2 * nr, r2 + m:] += 0.5 * Selq
    Fz = np.vstack([Fx, Fo])
    return np.ascontiguousarray(Fz.T), np.ascontiguousarray(Fp.T)
