"""The kernel's fused step matrices of a propagator (built once per propagator and kept with it)."""

from __future__ import annotations

import numpy as np

from ..assembly import Assembly, Configuration, Propagator, _expm_parts, propagator
from .expm import expm

__all__ = ["fused", "partial_fused"]


def fused(prop: Propagator, cfg: Configuration, quad: bool, paper: bool, rows: np.ndarray,
          m: int, key: object | None) -> tuple[np.ndarray, np.ndarray]:
    """Step matrices of a propagator of configuration ``cfg``, acting on z = [X0; u0; u_mid; u1]
    (cached in ``prop.aux[key]`` unless ``key`` is None; ``key`` names the hold, the Tint
    method and ``rows``):

    * ``Fz``: [X1; alpha1; Tint1] = Fz @ z -- the predictor ``P X0 + Q1 u0`` and the corrector
      of the hold (``Rc [u0; um; u1]`` if ``quad``, else ``Q2 (u1 - u0)``) in one product, with
      the exact accelerations ``acc_x X1 + acc_u u1`` and (exact Tint, not ``paper``) constraint
      torques ``tint_x X1 + tint_u u1`` at the step end;
    * ``Fp``: [predicted speeds; mid-step speeds] = Fp @ [X0; u0] at the input-relevant state
      ``rows`` (the predictor state ``Xp`` and the midpoint ``(X0 + Xp) / 2`` of the hold).

    The same linear maps as the step written out, evaluated in one mat-vec each (they differ
    from it by floating-point reassociation only). Both are stored transposed: the kernel's
    mat-vec runs column by column (``kernel.matvec_t``)."""
    f = prop.aux.get(key) if key is not None else None
    if f is not None:
        return f  # type: ignore[return-value]
    n2 = prop.P.shape[0]
    if quad:
        R = prop.Rc
        Fx = np.hstack([prop.P, prop.Q1 + R[:, :m], R[:, m:]])
    else:
        Fx = np.hstack([prop.P, prop.Q1 - prop.Q2, np.zeros_like(prop.Q2), prop.Q2])
    out = _assemble(Fx, prop.P, prop.Q1, cfg, paper, rows, m, n2)
    if key is not None:
        prop.aux[key] = out
    return out


def partial_fused(asm: Assembly, cfg: Configuration, h: float, quad: bool, paper: bool,
                  rows: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`fused` of ``propagator(asm, cfg, h, cache=False)`` without building the
    :class:`Propagator` (a partial step of event location, used once): the same products and
    element-wise operations on the same arrays, written into place instead of stacked, so the
    matrices are the same bit for bit (``tests/physics/test_partial_fused.py``)."""
    n, r = asm.n, cfg.dof
    if r == 0 or h == 0.0:
        return fused(propagator(asm, cfg, h, cache=False), cfg, quad, paper, rows, m, None)
    T = cfg.T
    Zs, Zi, T2 = _expm_parts(asm, cfg)
    E = expm(Zs * h + Zi)
    M1 = T2 @ np.hstack([E[:2 * r, r:2 * r] @ T.T, E[:2 * r, 2 * r:]])  # (2n, 4n)
    G0 = M1[:, n:2 * n]
    n2 = 2 * n
    Fx = np.empty((n2, n2 + 3 * m))
    Fx[:, :n] = -(G0 @ asm.K)
    Fx[:, n:n2] = M1[:, :n]
    Fx[:n, :n] += np.eye(n)
    Q1, Q2, Q3 = G0 @ asm.S, M1[:, 2 * n:3 * n] @ asm.S, M1[:, 3 * n:] @ asm.S
    if quad:  # Q1 + Rc[:, :m], Rc[:, m:] of the propagator's quadratic-hold corrector
        Fx[:, n2:n2 + m] = Q1 + (-3.0 * Q2 + 2.0 * Q3)
        Fx[:, n2 + m:n2 + 2 * m] = 4.0 * Q2 - 4.0 * Q3
        Fx[:, n2 + 2 * m:] = -Q2 + 2.0 * Q3
    else:
        Fx[:, n2:n2 + m] = Q1 - Q2
        Fx[:, n2 + m:n2 + 2 * m] = 0.0
        Fx[:, n2 + 2 * m:] = Q2
    return _assemble(Fx, Fx[:, :n2], Q1, cfg, paper, rows, m, n2)


def _assemble(Fx: np.ndarray, P: np.ndarray, Q1: np.ndarray, cfg: Configuration, paper: bool,
              rows: np.ndarray, m: int, n2: int) -> tuple[np.ndarray, np.ndarray]:
    """Fz (transposed) from the step map Fx, and Fp (transposed) from P, Q1."""
    blocks = [Fx, cfg.acc_x @ Fx]
    blocks[1][:, n2 + 2 * m:] += cfg.acc_u
    if cfg.stuck_order and not paper:
        Ft = cfg.tint_x @ Fx
        Ft[:, n2 + 2 * m:] += cfg.tint_u
        blocks.append(Ft)
    nr = len(rows)
    Fp = np.zeros((2 * nr, n2 + m))
    Fp[:nr] = np.hstack([P, Q1])[rows]
    Fp[nr:] = 0.5 * Fp[:nr]
    Fp[nr + np.arange(nr), rows] += 0.5
    return np.ascontiguousarray(np.vstack(blocks).T), np.ascontiguousarray(Fp.T)
