"""The compiled part of a state snapshot (:class:`~clutch_rig.physics.snapshot.Snapshotter`).

Written once for speed: the real-time node takes a snapshot every 1 ms loop period, right after
its sleep, when every Python object the snapshot touches is out of the CPU caches. Done in
Python, the shaft torques (three numpy calls), the reads of the float state and the modes (two
``tolist``) and the friction coefficient of each element (a call of its friction model) took
~35 us of a snapshot's ~60 us there (7 us warm); here they are one call that writes one small
array, which Python reads with one ``tolist``.

The numbers are the ones the Python form computed, operation for operation: a shaft's twist
``0.0 + q_a - q_b`` (what the former product with a +-1 difference matrix summed: its other terms
exact zeros, so a zero twist is +0.0 as there), ``k * twist + c * rate``; an element's slip
``omega_a - omega_b`` (``omega_a`` against ground); its coefficient by the kernel's
:func:`~clutch_rig.physics.kernel.friction_mu`, the same formulas as the friction models
(:mod:`clutch_rig.friction`, :class:`~clutch_rig.model.table.Table`: the interval of
``bisect_right``, ``ys[i-1] + dy[i] * (x - xs[i-1]) / dx[i]``).
"""

from __future__ import annotations

import numpy as np

from . import kernel as kn
from .jit import jit

__all__ = ["SE_DIR", "SE_F", "SE_MODE", "SE_MU", "SE_SLIP", "SE_TINT", "SE_TORQUE", "SE_TST",
           "SE_W", "SH_A", "SH_B", "SH_C", "SH_K", "fill"]

#: per element in the output, after t and the shaft torques: its values in this order
SE_SLIP, SE_TORQUE, SE_TST, SE_TINT, SE_F, SE_MU, SE_DIR, SE_MODE, SE_W = range(9)
#: columns of the shaft table: fst index of q_a, of q_b (-1: ground); (float) k, c
SH_A, SH_B = 0, 1
SH_K, SH_C = 0, 1


@jit(refcount=False)
def fill(fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray, sh_i: np.ndarray, sh_f: np.ndarray,
         el_i: np.ndarray, el_f: np.ndarray, tab: np.ndarray, out: np.ndarray) -> None:
    """``out`` = [t, shaft torques (one per row of ``sh_i``), then per element the ``SE_W``
    values SE_SLIP ... SE_MODE] of the kernel state now. ``sh_i`` / ``sh_f``: per shaft the fst
    indices of its angles (SH_A, SH_B) and its stiffness and damping (SH_K, SH_C); the elements'
    speeds are the plan's (``el_i`` E_XA / E_XB: indices into X, -1 for ground)."""
    out[0] = fst[ctl[kn.O_T]]
    n = ctl[kn.C_N]
    nsh = sh_i.shape[0]
    for i in range(nsh):
        a, b = sh_i[i, SH_A], sh_i[i, SH_B]
        twist = 0.0 + fst[a]
        rate = 0.0 + fst[a + n]
        if b >= 0:
            twist = twist - fst[b]
            rate = rate - fst[b + n]
        kt = sh_f[i, SH_K] * twist
        ct = sh_f[i, SH_C] * rate
        out[1 + i] = kt + ct
    ox, ou, of = ctl[kn.O_X], ctl[kn.O_U], ctl[kn.O_F]
    otst, ote, odir, omode = ctl[kn.O_TST], ctl[kn.O_TE], ctl[kn.O_DIR], ctl[kn.O_MODE]
    ns = ctl[kn.C_NS]
    stuck, slipping = ctl[kn.C_STUCK], ctl[kn.C_SLIP]
    for j in range(ctl[kn.C_NE]):
        o = 1 + nsh + j * SE_W
        xa, xb = el_i[j, kn.E_XA], el_i[j, kn.E_XB]
        s = fst[ox + xa] - (fst[ox + xb] if xb >= 0 else 0.0)
        mode = ist[omode + j]
        direction = 0.0
        if mode == stuck:
            torque = fst[ote + j]
        elif mode == slipping:
            torque = fst[ou + ns + j]
            direction = 1.0 if fst[odir + j] > 0.0 else -1.0
        else:
            torque = 0.0
        out[o + SE_SLIP] = s
        out[o + SE_TORQUE] = torque
        out[o + SE_TST] = fst[otst + j]
        out[o + SE_TINT] = fst[ote + j]
        out[o + SE_F] = fst[of + j]
        out[o + SE_MU] = kn.friction_mu(el_i, el_f, tab, j, abs(s))
        out[o + SE_DIR] = direction
        out[o + SE_MODE] = mode
