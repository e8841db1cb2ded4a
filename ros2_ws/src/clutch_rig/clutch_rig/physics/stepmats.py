"""The kernel's fused step matrices of a propagator (built once per propagator and kept with it)."""

from __future__ import annotations

import numpy as np

from ..assembly import Configuration, Propagator

__all__ = ["fused"]


def fused(prop: Propagator, cfg: Configuration, quad: bool, paper: bool, rows: np.ndarray,
          m: int, key: object) -> tuple[np.ndarray, np.ndarray]:
    """Step matrices of a propagator of configuration ``cfg``, acting on z = [X0; u0; u_mid; u1]
    (cached in ``prop.aux[key]``; ``key`` names the hold, the Tint method and ``rows``):

    * ``Fz``: [X1; alpha1; Tint1] = Fz @ z -- the predictor ``P X0 + Q1 u0`` and the corrector
      of the hold (``Rc [u0; um; u1]`` if ``quad``, else ``Q2 (u1 - u0)``) in one product, with
      the exact accelerations ``acc_x X1 + acc_u u1`` and (exact Tint, not ``paper``) constraint
      torques ``tint_x X1 + tint_u u1`` at the step end;
    * ``Fp``: [predicted speeds; mid-step speeds] = Fp @ [X0; u0] at the input-relevant state
      ``rows`` (the predictor state ``Xp`` and the midpoint ``(X0 + Xp) / 2`` of the hold).

    The same linear maps as the step written out, evaluated in one mat-vec each (they differ
    from it by floating-point reassociation only). Both are stored transposed: the kernel's
    mat-vec runs column by column (``kernel.matvec_t``)."""
    f = prop.aux.get(key)
    if f is not None:
        return f  # type: ignore[return-value]
    n2 = prop.P.shape[0]
    if quad:
        R = prop.Rc
        Fx = np.hstack([prop.P, prop.Q1 + R[:, :m], R[:, m:]])
    else:
        Fx = np.hstack([prop.P, prop.Q1 - prop.Q2, np.zeros_like(prop.Q2), prop.Q2])
    blocks = [Fx, cfg.acc_x @ Fx]
    blocks[1][:, n2 + 2 * m:] += cfg.acc_u
    if cfg.stuck_order and not paper:
        Ft = cfg.tint_x @ Fx
        Ft[:, n2 + 2 * m:] += cfg.tint_u
        blocks.append(Ft)
    nr = len(rows)
    Fp = np.zeros((2 * nr, n2 + m))
    Fp[:nr] = np.hstack([prop.P, prop.Q1])[rows]
    Fp[nr:] = 0.5 * Fp[:nr]
    Fp[nr + np.arange(nr), rows] += 0.5
    out = (np.ascontiguousarray(np.vstack(blocks).T), np.ascontiguousarray(Fp.T))
    prop.aux[key] = out
    return out
