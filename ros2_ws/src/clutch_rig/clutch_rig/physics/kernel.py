"""The compiled stepping kernel: the engine's steps between events, over plain arrays.

Written once for speed (numba nopython, cached, see :mod:`.jit`); ``NUMBA_DISABLE_JIT=1`` runs
this same source interpreted. Compiled without array reference counting (``jit(refcount=False)``:
the atomic count updates of every slice were over half of a step), so no function here allocates
or returns an array: the engine owns every array it passes in. The engine
(:mod:`clutch_rig.engine`) enters it for every step and comes back only at an event candidate, a
step that is not a full grid step, a full recording buffer, the divergence guard, or after
``max_steps`` (progress / ``before_step`` callbacks).

One step (``step_once``) is the engine's exponential-integrator step: the predicted speeds the
inputs depend on (``Fp @ [Xr0; u0; qb]``), the inputs at the step end and midpoint
(``eval_inputs``: time programs, tables, friction laws and capacities of :mod:`.input_plan`), the
fused product ``[Xr1; Tint1; slips1; alpha1] = Fz @ [Xr0; u0; u_mid; u1; qb]`` (reduced
coordinates, rows in the order of :func:`y_layout`; of u only the modes' active inputs,
:func:`active_inputs`), the holding torques, and the event guards
(slip sign change or Hermite dip, |Tint| - Tst sign change or Hermite peak, normal force sign);
without a candidate the step is accepted (state, sample, divergence check every 128 steps).

Layouts (offsets in ``ctl``, built by :func:`layout`):

* ``fst`` float state: t, X = [q; omega], u, alpha, alpha_prev, F, tst, tint_vec (stuck order),
  tint_el (per element, NaN unless stuck), dirs, gmem (previous |Tint| - Tst of stuck elements);
  X is the full state as Python reads it between calls;
* ``ist`` int state: steps taken, recorded rows, modes, armed flags, gmem-valid flags, the
  lazy accelerations' flags, whether the kept reduced state (O_RV) and constants (O_CK) hold;
* ``wk`` work: the reduced state [qr; v] (O_XR), its angles qb (O_QB), the call's constants,
  the slips, the trial's products and inputs, scratch rows;
* ``rec`` one row per sample: t, X, u, u_mid, modes, F, tst, tint_el.

The codes in this module (status, candidate kinds, layout slots, program opcodes) are the
kernel's interface; the element-state codes come in through ``ctl`` (so the compiled cache never
holds a stale copy of :class:`clutch_rig.state.ClutchState`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .jit import jit

# ---- return status of run / step_once
ACCEPTED, DONE, MAXSTEPS, PARTIAL, EVENT, FULL, DIVERGED, NONFINITE = range(8)
# ---- event candidates (kind, element) written to the work array
CAND_LOCK, CAND_BREAK, CAND_OPEN, CAND_CLOSE = range(4)

# ---- ctl slots (int64)
(C_OPEN, C_SLIP, C_STUCK, C_QUAD, C_PAPER, C_RECORD, C_DEP, C_N, C_M, C_NE, C_NS, C_NROWS,
 C_K, C_REC_W, C_R, C_YS, C_YA, C_NP, C_MA,
 O_T, O_X, O_U, O_A, O_AP, O_F, O_TST, O_TV, O_TE, O_DIR, O_GM, O_FST_END,
 O_NSTEP, O_NREC, O_MODE, O_ARM, O_GMH, O_LAZY, O_RV, O_CK, O_IST_END,
 O_Z, O_Y, O_WV, O_U1, O_UM, O_F1, O_TST1, O_TI1, O_STK, O_CAND, O_XR, O_QB, O_C, O_CP, O_SL,
 O_XF, O_AS, O_XP, O_WK_END,
 C_STACK, C_SIZE) = range(61)
# ctl[C_SIZE:C_SIZE + m]: the active inputs of the current modes, ctl[C_MA] of them (see
# active_inputs)
# ---- the lazy accelerations of one kernel call (ist[O_LAZY + ...], see _settle)
L_AOK, L_APOK, L_ZC, L_ZP, L_YA, L_USE, L_SIZE = range(7)
NZBUF = 3  # z buffers: the trial's, the current state's, the previous state's
# ---- fpar slots
P_ARM, P_ELIMIT, P_SLIMIT, P_SIZE = range(4)
# ---- element int columns
(E_IA, E_IB, E_XA, E_XB, E_COL, E_PA, E_PB, E_QA, E_QB, E_MU_KIND, E_MU_TAB, E_MU_LEN,
 E_GEOM, E_PROG, E_PROG_LEN, E_NI) = range(16)
# ---- element float columns
(EF_AREA, EF_MU_S, EF_MU_A, EF_MU_B, EF_CF, EF_BAND_R, EF_BAND_BETA, EF_BAND_E, EF_HOLD_E,
 EF_HOLD_A, EF_HOLD_EP, EF_HOLD_EM, EF_F_CONST, EF_NF) = range(14)
# friction law kinds, geometry kinds
MU_CONST, MU_LINEAR, MU_TABLE = range(3)
GEOM_CLUTCH, GEOM_BAND = range(2)
# ---- source int / float columns; source kinds
S_KIND, S_POS, S_POSM, S_TAB, S_TAB_LEN, S_PROG, S_PROG_LEN, S_NI = range(8)
SF_GAIN, SF_BASE, S_NF = range(3)
SRC_FIXED, SRC_SPEED, SRC_TIME = range(3)
# ---- profile program opcodes (post-order, evaluated on a stack); prog_i = [op, int arg]
OP_CONST, OP_TABLE, OP_RAMP, OP_SINE, OP_BURST, OP_FLUCT, OP_SUM, OP_STEP, OP_CLIP = range(9)
PROG_NF = 5

TWO_PI = 2.0 * math.pi


def _pad8(k: int) -> int:
    return (k + 7) // 8 * 8


def y_layout(n: int, r: int, k: int, paper: bool, ne: int) -> tuple[int, int, int]:
    """Rows of the step product y = Fz @ [z; qb] (physics.stepmats builds Fz in this order):
    [q_r; v] (2r), Tint (k, none with the paper's estimate), the element slips (ne), zeros to a
    multiple of 8, alpha (n), zeros to a multiple of 8. Returns (slips' offset, alpha's offset,
    rows). The padding: a step's product (the rows before alpha) and the predictor's are loops
    over whole 8-wide vectors; a row count 8k + 7 ran its last 7 rows scalar (measured: 23 rows
    x 35 columns 166 ns, 24 rows 129 ns; 12 x 27 81 ns, 16 x 27 68 ns)."""
    ys = 2 * r + (0 if paper else k)
    ya = _pad8(ys + ne)
    return ys, ya, ya + _pad8(n)


def active_inputs(ns: int, modes: Sequence[int], slip: int) -> tuple[int, ...]:
    """The inputs a step's products read in these element modes: every source (u[:ns]) and the
    friction torque u[ns + j] of each sliding element j. A stuck or open element's torque is
    exactly 0 at the step's start, midpoint and end, so its columns are left out of the step
    matrices (:func:`clutch_rig.physics.stepmats.fused`) and of z: the products then skip
    only terms a * 0.0, and every sum is the same bit for bit (the golden regression's 476
    arrays are equal), with up to 3 ne fewer columns (6 of the 13-DOF shift's 35 in 2nd and
    3rd gear: -23 ns of a ~170 ns pair of products, measured)."""
    return tuple(range(ns)) + tuple(ns + j for j, md in enumerate(modes) if md == slip)


def layout(n: int, m: int, ne: int, ns: int, nrows: int, stack: int) -> np.ndarray:
    """The ``ctl`` array of a network's sizes (the element-state codes and flags are filled in
    by the engine), followed by the list of active inputs (all of them until the engine sets
    the modes' list, :func:`active_inputs`)."""
    ctl = np.zeros(C_SIZE + m, dtype=np.int64)
    ctl[C_N], ctl[C_M], ctl[C_NE], ctl[C_NS], ctl[C_NROWS] = n, m, ne, ns, nrows
    ctl[C_MA] = m
    ctl[C_SIZE:] = np.arange(m)
    ctl[C_STACK] = stack
    ctl[C_NP] = _pad8(2 * nrows)  # the predictor's rows computed (the engine narrows it)
    n2 = 2 * n
    o = 0
    for slot, size in ((O_T, 1), (O_X, n2), (O_U, m), (O_A, n), (O_AP, n), (O_F, ne),
                       (O_TST, ne), (O_TV, ne), (O_TE, ne), (O_DIR, ne), (O_GM, ne)):
        ctl[slot] = o
        o += size
    ctl[O_FST_END] = o
    o = 0
    for slot, size in ((O_NSTEP, 1), (O_NREC, 1), (O_MODE, ne), (O_ARM, ne), (O_GMH, ne),
                       (O_LAZY, L_SIZE), (O_RV, 1), (O_CK, 1)):
        ctl[slot] = o
        o += size
    ctl[O_IST_END] = o
    o = 0
    ny = y_layout(n, n, ne, False, ne)[2]  # the most rows of Fz (r <= n, k <= ne)
    nw = _pad8(2 * nrows)  # predicted and mid-step speeds, padded (see y_layout)
    for slot, size in ((O_Z, NZBUF * (n2 + 3 * m)), (O_Y, ny), (O_WV, nw), (O_U1, m),
                       (O_UM, m), (O_F1, ne), (O_TST1, ne), (O_TI1, ne), (O_STK, stack),
                       (O_CAND, 2 * ne + 2), (O_XR, n2), (O_QB, _pad8(n)), (O_C, ny),
                       (O_CP, nw), (O_SL, ne), (O_XF, n2), (O_AS, ny), (O_XP, 2 * _pad8(n))):
        ctl[slot] = o
        o += size
    ctl[O_WK_END] = o
    ctl[C_REC_W] = 1 + n2 + 2 * m + 4 * ne
    return ctl


# ------------------------------------------------------------------------ inputs ---------------

@jit(inline=True, refcount=False)
def lookup(tab: np.ndarray, off: int, ln: int, x: float) -> float:
    """Clamped linear table (rows xs, ys, dy, dx of ``tab`` from ``off``); an interval of zero
    width (a step of a piecewise-linear profile) takes the value at its right end.

    The interval is the one of ``bisect_right`` (xs[i-1] <= x < xs[i]): the uniform-grid guess
    is probed first (O(1) for the uniform tables of the torque converter and the vehicle), then
    the rest is bisected -- the same interval for any guess, so the same value. The guess's
    scale (ln - 1) / (x1 - x0) is kept in the table's first dy entry, which no interval reads
    (:mod:`.input_plan`): a product instead of a division in each of a 13-DOF step's ~12
    lookups (-3 % of a shift's ``advance``, measured; the values bit for bit the same)."""
    x0 = tab[0, off]
    x1 = tab[0, off + ln - 1]
    if x <= x0:
        return tab[1, off]
    if x >= x1:
        return tab[1, off + ln - 1]
    # the answer lo = first index with xs > x lies in [1, ln - 1]; probe the uniform-grid guess
    # and its left neighbour, then bisect what is left (nothing, on a uniform grid)
    g = (x - x0) * tab[2, off]
    i = int(g) + 1 if g == g else 1
    if i < 1:
        i = 1
    elif i > ln - 1:
        i = ln - 1
    lo, hi = 1, ln - 1
    if tab[0, off + i] <= x:
        lo = i + 1
    else:
        hi = i
        if tab[0, off + i - 1] <= x:
            lo = i
        else:
            hi = i - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if x < tab[0, off + mid]:
            hi = mid
        else:
            lo = mid + 1
    i = lo
    i += off
    d = tab[3, i]
    if d == 0.0:
        return tab[1, i]
    return tab[1, i - 1] + tab[2, i] * (x - tab[0, i - 1]) / d


@jit(refcount=False)
def _leaf(prog_i: np.ndarray, prog_f: np.ndarray, tab: np.ndarray, k: int, t: float) -> float:
    """Value at ``t`` of the leaf op ``k`` (constant, table, ramp, sine, step, burst)."""
    op = prog_i[k, 0]
    if op == OP_CONST:
        return prog_f[k, 0]
    if op == OP_TABLE:
        return lookup(tab, prog_i[k, 1], int(prog_f[k, 0]), t)
    if op == OP_RAMP:  # t0, t1, v0, v1
        t0, t1, v0, v1 = prog_f[k, 0], prog_f[k, 1], prog_f[k, 2], prog_f[k, 3]
        if t <= t0:
            return v0
        if t >= t1:
            return v1
        return v0 + (v1 - v0) * (t - t0) / (t1 - t0)
    if op == OP_SINE:  # amplitude, frequency, phase, offset, t_start
        if t < prog_f[k, 4]:
            return prog_f[k, 3]
        return prog_f[k, 3] + prog_f[k, 0] * math.sin(TWO_PI * prog_f[k, 1] * (t - prog_f[k, 4])
                                                      + prog_f[k, 2])
    if op == OP_STEP:  # time, before, after: after from the step time on
        return prog_f[k, 2] if t >= prog_f[k, 0] else prog_f[k, 1]
    # OP_BURST: amplitude, frequency, t0, duration, phase
    s = t - prog_f[k, 2]
    dur = prog_f[k, 3]
    if s <= 0.0 or s >= dur:
        return 0.0
    env = math.sin(math.pi * s / dur) ** 2
    return prog_f[k, 0] * env * math.sin(TWO_PI * prog_f[k, 1] * s + prog_f[k, 4])


@jit(refcount=False)
def eval_program(prog_i: np.ndarray, prog_f: np.ndarray, tab: np.ndarray, start: int, ln: int,
                 t: float, stack: np.ndarray) -> float:
    """Value at ``t`` of a profile program (see :mod:`.input_plan`): post-order ops on a value
    stack; a one-op program (the common case: a table or a constant) is its leaf."""
    if ln == 1:
        return _leaf(prog_i, prog_f, tab, start, t)
    return _eval_stack(prog_i, prog_f, tab, start, ln, t, stack)


@jit(refcount=False)
def _eval_stack(prog_i: np.ndarray, prog_f: np.ndarray, tab: np.ndarray, start: int, ln: int,
                t: float, stack: np.ndarray) -> float:
    sp = 0
    for k in range(start, start + ln):
        op = prog_i[k, 0]
        if op == OP_FLUCT:  # amplitude_pct, frequency, phase, t_start; scales the top
            if t >= prog_f[k, 3]:
                b = stack[sp - 1]
                stack[sp - 1] = b * (1.0 + 0.01 * prog_f[k, 0] * math.sin(
                    TWO_PI * prog_f[k, 1] * (t - prog_f[k, 3]) + prog_f[k, 2]))
        elif op == OP_CLIP:  # lo, hi (+-inf: no bound); limits the top
            v = stack[sp - 1]
            if v < prog_f[k, 0]:
                v = prog_f[k, 0]
            if v > prog_f[k, 1]:
                v = prog_f[k, 1]
            stack[sp - 1] = v
        elif op == OP_SUM:  # of the top prog_i[k, 1] values, left to right
            nt = prog_i[k, 1]
            acc = 0.0
            for q in range(sp - nt, sp):
                acc += stack[q]
            sp -= nt
            stack[sp] = acc
            sp += 1
        else:
            stack[sp] = _leaf(prog_i, prog_f, tab, k, t)
            sp += 1
    return stack[0]


@jit(inline=True, refcount=False)
def friction_mu(el_i: np.ndarray, el_f: np.ndarray, tab: np.ndarray, j: int, s: float) -> float:
    kind = el_i[j, E_MU_KIND]
    if kind == MU_CONST:
        return el_f[j, EF_MU_A]
    if kind == MU_LINEAR:
        v = el_f[j, EF_MU_A] + el_f[j, EF_MU_B] * s
        return v if v > 0.0 else 0.0
    return lookup(tab, el_i[j, E_MU_TAB], el_i[j, E_MU_LEN], s)


@jit(refcount=False)
def friction_mu_many(el_i: np.ndarray, el_f: np.ndarray, tab: np.ndarray, j: int,
                     s: np.ndarray, out: np.ndarray) -> None:
    """mu(|s|) of element ``j`` for every slip in ``s`` (the recorded samples)."""
    for i in range(s.shape[0]):
        out[i] = friction_mu(el_i, el_f, tab, j, abs(s[i]))


@jit(inline=True, refcount=False)
def capacity(el_i: np.ndarray, el_f: np.ndarray, j: int, mu: float, F: float,
             d: float) -> float:
    """Torque magnitude at coefficient ``mu`` (clutch eqs 8/18, band eqs 28/29; 0 for F <= 0)."""
    if F <= 0.0:
        return 0.0
    if el_i[j, E_GEOM] == GEOM_CLUTCH:
        return el_f[j, EF_CF] * mu * F
    r = el_f[j, EF_BAND_R]
    beta = el_f[j, EF_BAND_BETA]
    if d * el_f[j, EF_BAND_E] > 0.0:
        return r * F * (math.exp(mu * beta) - 1.0)
    return r * F * (1.0 - math.exp(-mu * beta))


@jit(refcount=False)
def normal_force(el_i: np.ndarray, el_f: np.ndarray, prog_i: np.ndarray, prog_f: np.ndarray,
                 tab: np.ndarray, j: int, t: float, stack: np.ndarray) -> float:
    """Normal / apply force of element ``j`` at ``t`` (a constant or override is precomputed)."""
    ln = el_i[j, E_PROG_LEN]
    if ln == 0:
        return el_f[j, EF_F_CONST]
    return eval_program(prog_i, prog_f, tab, el_i[j, E_PROG], ln, t, stack) * el_f[j, EF_AREA]


@jit(inline=True, refcount=False)
def eval_inputs(t1: float, tm: float, wv: np.ndarray, has_w: bool, mid: bool,
                mode: np.ndarray, dirs: np.ndarray, ctl: np.ndarray, el_i: np.ndarray,
                el_f: np.ndarray, src_i: np.ndarray, src_f: np.ndarray, tab: np.ndarray,
                prog_i: np.ndarray, prog_f: np.ndarray, stack: np.ndarray, u1: np.ndarray,
                um: np.ndarray, Fs: np.ndarray, tst: np.ndarray) -> None:
    """Inputs u(t1) (and, with ``mid``, u(tm)), normal forces and holding torques for the
    current modes. ``wv`` holds the input-relevant speeds at t1 (rows ``E_PA``/``S_POS``) and at
    tm (``E_QA``/``S_POSM``); ``has_w`` False: the inputs do not depend on the state (slip 0).
    Stuck elements get tst = -1 (filled by :func:`holding` once Tint is known)."""
    slip_c = ctl[C_SLIP]
    stuck_c = ctl[C_STUCK]
    for j in range(ctl[C_NS]):
        kind = src_i[j, S_KIND]
        g = src_f[j, SF_GAIN]
        if kind == SRC_FIXED:
            u1[j] = src_f[j, SF_BASE]
            um[j] = src_f[j, SF_BASE]
        elif kind == SRC_SPEED:
            off, ln = src_i[j, S_TAB], src_i[j, S_TAB_LEN]
            u1[j] = g * lookup(tab, off, ln, wv[src_i[j, S_POS]])
            if mid:
                um[j] = g * lookup(tab, off, ln, wv[src_i[j, S_POSM]])
        else:
            st, ln = src_i[j, S_PROG], src_i[j, S_PROG_LEN]
            u1[j] = g * eval_program(prog_i, prog_f, tab, st, ln, t1, stack)
            if mid:
                um[j] = g * eval_program(prog_i, prog_f, tab, st, ln, tm, stack)
    ns = ctl[C_NS]
    for j in range(ctl[C_NE]):
        col = ns + j
        # normal_force() written out for the common one-op programs, here and at the midpoint
        # (a call chain costs more than the lookup it ends in); lookup, friction_mu, capacity
        # and holding are inlined for the same reason (each compiled call passes its arrays as
        # unpacked structs: ~15 % of a 13-DOF step, measured)
        pl = el_i[j, E_PROG_LEN]
        if pl == 0:
            F = el_f[j, EF_F_CONST]
        elif pl == 1 and prog_i[el_i[j, E_PROG], 0] == OP_TABLE:
            k = el_i[j, E_PROG]
            F = lookup(tab, prog_i[k, 1], int(prog_f[k, 0]), t1) * el_f[j, EF_AREA]
        else:
            F = normal_force(el_i, el_f, prog_i, prog_f, tab, j, t1, stack)
        Fs[j] = F
        md = mode[j]
        if md == slip_c:
            d = dirs[j]
            s1 = 0.0
            sm = 0.0
            if has_w:
                pb = el_i[j, E_PB]
                s1 = d * (wv[el_i[j, E_PA]] - (wv[pb] if pb >= 0 else 0.0))
                if mid:
                    qb = el_i[j, E_QB]
                    sm = d * (wv[el_i[j, E_QA]] - (wv[qb] if qb >= 0 else 0.0))
            s1 = s1 if s1 > 0.0 else 0.0
            u1[col] = d * capacity(el_i, el_f, j, friction_mu(el_i, el_f, tab, j, s1), F, d)
            tst[j] = capacity(el_i, el_f, j, el_f[j, EF_MU_S], F, d)
            if mid:
                if pl == 0:
                    Fm = F
                elif pl == 1 and prog_i[el_i[j, E_PROG], 0] == OP_TABLE:
                    k = el_i[j, E_PROG]
                    Fm = lookup(tab, prog_i[k, 1], int(prog_f[k, 0]), tm) * el_f[j, EF_AREA]
                else:
                    Fm = normal_force(el_i, el_f, prog_i, prog_f, tab, j, tm, stack)
                sm = sm if sm > 0.0 else 0.0
                um[col] = d * capacity(el_i, el_f, j, friction_mu(el_i, el_f, tab, j, sm), Fm,
                                       d)
        else:
            u1[col] = 0.0
            um[col] = 0.0
            tst[j] = -1.0 if md == stuck_c else 0.0


@jit(inline=True, refcount=False)
def holding(tint: np.ndarray, k: int, Fs: np.ndarray, tst: np.ndarray, so: np.ndarray,
            el_i: np.ndarray, el_f: np.ndarray) -> None:
    """Holding torques capacity(mu_s, F, sgn Tint) of the stuck elements ``so[:k]``."""
    for q in range(k):
        j = so[q]
        F = Fs[j]
        if F <= 0.0:
            tst[j] = 0.0
            continue
        e = el_f[j, EF_HOLD_E]
        a = el_f[j, EF_HOLD_A]
        if e == 0.0:
            tst[j] = a * F
        else:
            sg = 1.0 if tint[q] >= 0 else -1.0
            tst[j] = a * F * (el_f[j, EF_HOLD_EP] if sg * e > 0.0 else el_f[j, EF_HOLD_EM])


@jit(refcount=False)
def paper_tint(X: np.ndarray, u: np.ndarray, ap: np.ndarray, k: int, so: np.ndarray,
               pk: np.ndarray, S: np.ndarray, J: np.ndarray, el_i: np.ndarray,
               out: np.ndarray) -> None:
    """The paper's Tint estimate (eqs 19-20): mean of the left and right balances with the
    previous step's accelerations ``ap``."""
    for q in range(k):
        j = so[q]
        ia = el_i[j, E_IA]
        ib = el_i[j, E_IB]
        pa = 0.0
        for c in range(X.shape[0]):
            pa += pk[ia, c] * X[c]
        for c in range(u.shape[0]):
            pa += S[ia, c] * u[c]
        left = pa - J[ia] * ap[ia]
        if ib >= 0:
            pb = 0.0
            for c in range(X.shape[0]):
                pb += pk[ib, c] * X[c]
            for c in range(u.shape[0]):
                pb += S[ib, c] * u[c]
            out[q] = 0.5 * (left + (J[ib] * ap[ib] - pb))
        else:
            out[q] = left


@jit(inline=True, refcount=False)
def _dot_row(A: np.ndarray, i: int, ac: int, x: np.ndarray, xo: int, nc: int) -> float:
    """sum over c < nc of A[i, ac + c] x[xo + c], in column order from 0.0."""
    acc = 0.0
    for c in range(nc):
        acc += A[i, ac + c] * x[xo + c]
    return acc


@jit(inline=True, refcount=False)
def _end_speeds(wv: np.ndarray, X: np.ndarray, rows_x: np.ndarray, has_w: bool) -> None:
    """The input-relevant speeds of X into ``wv`` as :func:`eval_inputs` reads them: the
    end-of-step entries (even places, see InputPlan.rows), the mid-step ones 0; all 0 without
    ``has_w`` (inputs that do not depend on the state)."""
    for i in range(wv.shape[0]):
        wv[i] = 0.0
    if has_w:
        for i in range(rows_x.shape[0]):
            wv[2 * i] = X[rows_x[i]]


@jit(refcount=False)
def refresh(t: float, has_w: bool, paper: bool, ap_valid: bool, rows_x: np.ndarray,
            wv: np.ndarray, um: np.ndarray, stack: np.ndarray, fst: np.ndarray,
            ist: np.ndarray, ctl: np.ndarray, el_i: np.ndarray, el_f: np.ndarray,
            src_i: np.ndarray, src_f: np.ndarray, tab: np.ndarray, prog_i: np.ndarray,
            prog_f: np.ndarray, acc_x: np.ndarray, acc_u: np.ndarray, tint_x: np.ndarray,
            tint_u: np.ndarray, so: np.ndarray, pk: np.ndarray, S: np.ndarray,
            J: np.ndarray) -> None:
    """The state's inputs u(t, X), normal forces, accelerations alpha = acc_x X + acc_u u,
    constraint torques (exact: tint_x X + tint_u u; ``paper``: the estimate from the previous
    step's accelerations, or this state's without ``ap_valid``) and holding torques, written
    into ``fst`` for the current modes: after an override (the real-time node's commands of a
    period) and after a transition.

    One compiled call because the node pays it every period that brings a command: the same
    work as a dozen numpy calls and three compiled ones, whose dispatch on cold caches after the
    period's sleep cost ~60 us (docs/realtime.md, Fifteenth pass). ``wv`` (2 x rows_x), ``um``
    and ``stack`` are scratch. Each product is summed in column order from 0.0, X's part and
    u's part separately, then added."""
    n = ctl[C_N]
    m = ctl[C_M]
    ne = ctl[C_NE]
    ox = ctl[O_X]
    X = fst[ox:ox + 2 * n]
    _end_speeds(wv, X, rows_x, has_w)
    u = fst[ctl[O_U]:ctl[O_U] + m]
    Fs = fst[ctl[O_F]:ctl[O_F] + ne]
    tst = fst[ctl[O_TST]:ctl[O_TST] + ne]
    mode = ist[ctl[O_MODE]:ctl[O_MODE] + ne]
    dirs = fst[ctl[O_DIR]:ctl[O_DIR] + ne]
    eval_inputs(t, t, wv, has_w, False, mode, dirs, ctl, el_i, el_f, src_i, src_f, tab, prog_i,
                prog_f, stack, u, um, Fs, tst)
    alpha = fst[ctl[O_A]:ctl[O_A] + n]
    for i in range(n):
        alpha[i] = _dot_row(acc_x, i, 0, X, 0, 2 * n) + _dot_row(acc_u, i, 0, u, 0, m)
    k = so.shape[0]
    tint = fst[ctl[O_TV]:ctl[O_TV] + k]
    if k:
        ap = fst[ctl[O_AP]:ctl[O_AP] + n] if ap_valid else alpha
        _tint_into(X, u, ap, paper, tint_x, tint_u, so, pk, S, J, el_i, tint)
        holding(tint, k, Fs, tst, so, el_i, el_f)
    ote = ctl[O_TE]
    for j in range(ne):
        fst[ote + j] = np.nan
    for q in range(k):
        fst[ote + so[q]] = tint[q]


@jit(inline=True, refcount=False)
def _tint_into(X: np.ndarray, u: np.ndarray, ap: np.ndarray, paper: bool, tint_x: np.ndarray,
               tint_u: np.ndarray, so: np.ndarray, pk: np.ndarray, S: np.ndarray, J: np.ndarray,
               el_i: np.ndarray, tint: np.ndarray) -> None:
    """Constraint torques of the stuck elements ``so``: exact (tint_x X + tint_u u) or the
    paper's estimate from the accelerations ``ap``."""
    k = so.shape[0]
    if paper:
        paper_tint(X, u, ap, k, so, pk, S, J, el_i, tint)
        return
    n2 = X.shape[0]
    m = u.shape[0]
    for q in range(k):
        tint[q] = _dot_row(tint_x, q, 0, X, 0, n2) + _dot_row(tint_u, q, 0, u, 0, m)


@jit(refcount=False)
def joint(t: float, X: np.ndarray, proj: np.ndarray, project: bool, rows_x: np.ndarray,
          mode: np.ndarray, dirs: np.ndarray, ctl: np.ndarray, el_i: np.ndarray,
          el_f: np.ndarray, src_i: np.ndarray, src_f: np.ndarray, tab: np.ndarray,
          prog_i: np.ndarray, prog_f: np.ndarray, paper: bool, tint_x: np.ndarray,
          tint_u: np.ndarray, so: np.ndarray, pk: np.ndarray, S: np.ndarray, J: np.ndarray,
          ap: np.ndarray, Xp: np.ndarray, wv: np.ndarray, u: np.ndarray, um: np.ndarray,
          stack: np.ndarray, tint: np.ndarray, Fs: np.ndarray, tst: np.ndarray) -> None:
    """A trial lock configuration's physics at (t, X), for the transitions' resolution: the
    speeds projected onto it (``proj``, momentum-conserving; ``project`` False: every speed
    0) into ``Xp``, the inputs and normal forces there for ``mode``/``dirs``, the constraint
    torques ``tint`` of its stuck elements ``so`` (exact, or the paper's estimate from the
    accelerations ``ap``) and every element's holding torque ``tst``. ``wv``, ``u``, ``um`` and
    ``stack`` are scratch; the caller gives new ``tint``, ``Fs``, ``tst`` (a resolution keeps
    several trials' results).

    One compiled call because every transition evaluates one or more trial configurations, and
    the same work as numpy calls and three compiled ones cost ~22 us a call (a Fig 4 run makes
    11). The projection is summed in column order from 0.0, as the kernel's other products."""
    n = X.shape[0] // 2
    for i in range(n):
        Xp[i] = X[i]
        Xp[n + i] = _dot_row(proj, i, 0, X, n, n) if project else 0.0
    _end_speeds(wv, Xp, rows_x, True)
    for i in range(u.shape[0]):
        u[i] = 0.0
        um[i] = 0.0
    eval_inputs(t, t, wv, True, False, mode, dirs, ctl, el_i, el_f, src_i, src_f, tab, prog_i,
                prog_f, stack, u, um, Fs, tst)
    k = so.shape[0]
    if k:
        _tint_into(Xp, u, ap, paper, tint_x, tint_u, so, pk, S, J, el_i, tint)
        holding(tint, k, Fs, tst, so, el_i, el_f)


@jit(refcount=False)
def event_gd(lock: bool, j: int, d: float, ia: int, ib: int, kq: int, X: np.ndarray,
             u: np.ndarray, Fs: np.ndarray, tst: np.ndarray, a_prev: np.ndarray,
             du: np.ndarray, dtst: float, paper: bool, acc_x: np.ndarray, acc_u: np.ndarray,
             tint_x: np.ndarray, tint_u: np.ndarray, so: np.ndarray, pk: np.ndarray,
             S: np.ndarray, J: np.ndarray, el_i: np.ndarray, el_f: np.ndarray,
             alpha: np.ndarray, tint: np.ndarray, out: np.ndarray) -> None:
    """The event function of element ``j`` at a state of a configuration and its time
    derivative, into ``out``: a lock (``lock``) of an element sliding in direction ``d``
    between nodes ``ia`` / ``ib`` (-1: ground): -(d slip), -(d dslip/dt), exact; a break-away
    of the stuck element ``j`` (``kq``: its place in ``so``): |Tint| - Tst and
    sgn(Tint) dTint/dt - dTst/dt with the inputs taken linear over the step (``du``, ``dtst``),
    as the integrator does. ``tst`` gets the holding torques (the caller's copy); ``alpha``
    and ``tint`` are scratch. Called several times per located event by the Newton iteration,
    so compiled: the same work in numpy was ~17 us a call, most of the Fig 4 run's event
    location (docs/physics.md)."""
    n = J.shape[0]
    m = u.shape[0]
    if lock:
        aa = _dot_row(acc_x, ia, 0, X, 0, 2 * n) + _dot_row(acc_u, ia, 0, u, 0, m)
        ab = 0.0
        sb = 0.0
        if ib >= 0:
            ab = _dot_row(acc_x, ib, 0, X, 0, 2 * n) + _dot_row(acc_u, ib, 0, u, 0, m)
            sb = X[n + ib]
        out[0] = -(d * (X[n + ia] - sb))
        out[1] = -(d * (aa - ab))
        return
    for i in range(n):
        alpha[i] = _dot_row(acc_x, i, 0, X, 0, 2 * n) + _dot_row(acc_u, i, 0, u, 0, m)
    _tint_into(X, u, a_prev, paper, tint_x, tint_u, so, pk, S, J, el_i, tint)
    holding(tint, so.shape[0], Fs, tst, so, el_i, el_f)
    tk = tint[kq]
    dT = (_dot_row(tint_x, kq, 0, X, n, n) + _dot_row(tint_x, kq, n, alpha, 0, n)) \
        + _dot_row(tint_u, kq, 0, du, 0, m)
    sg = 1.0 if tk >= 0 else -1.0
    out[0] = abs(tk) - tst[j]
    out[1] = sg * dT - dtst


# ------------------------------------------------------------------------ the step -------------

@jit(inline=True, refcount=False)
def _copy(src: np.ndarray, so: int, dst: np.ndarray, do: int, n: int) -> None:
    """dst[do:do + n] = src[so:so + n] as a plain loop over views (no overlap check). Over
    views, so that the loop's index starts at 0: an index such as ``do + i`` may be negative as
    far as the compiler knows, and each access then carried numba's wrap-around of negative
    indices, which kept these short loops scalar."""
    s = src[so:so + n]
    d = dst[do:do + n]
    for i in range(n):
        d[i] = s[i]


@jit(refcount=False)
def _mv(AT: np.ndarray, c0: int, c1: int, x: np.ndarray, y: np.ndarray, y0: np.ndarray,
        init: bool, r0: int, r1: int, r2: int, r3: int) -> None:
    """y[i] = y0[i] (``init``, else 0) + sum over the columns c in [c0, c1) of A[i, c] x[c - c0],
    for the rows i in [r0, r1) and [r2, r3), with A given transposed (``AT`` = A.T,
    C-contiguous).

    Column by column, four columns per pass over y, so the inner loops run over independent
    outputs (vectorised) while every y[i] is still summed over the columns strictly in order,
    ``(((y0 + a_c x_c) + a_c+1 x_c+1) + ...)`` -- the same rounding whatever the vector width.
    Four columns a pass: a pass has a fixed cost (loop set-up, alias checks, y loaded and
    stored) that dominated these short loops (12 rows of the predictor: ~3 ns per pass). Out
    of line: inlined into the step, the loops over a slice of the work array were no longer
    vectorised (the step's product ~2x slower)."""
    if init:
        for i in range(r0, r1):
            y[i] = y0[i]
        for i in range(r2, r3):
            y[i] = y0[i]
    else:
        for i in range(r0, r1):
            y[i] = 0.0
        for i in range(r2, r3):
            y[i] = 0.0
    c = c0
    while c + 4 <= c1:
        xa = x[c - c0]
        xb = x[c + 1 - c0]
        xc = x[c + 2 - c0]
        xd = x[c + 3 - c0]
        for i in range(r0, r1):
            y[i] = (((y[i] + AT[c, i] * xa) + AT[c + 1, i] * xb) + AT[c + 2, i] * xc) \
                + AT[c + 3, i] * xd
        for i in range(r2, r3):
            y[i] = (((y[i] + AT[c, i] * xa) + AT[c + 1, i] * xb) + AT[c + 2, i] * xc) \
                + AT[c + 3, i] * xd
        c += 4
    while c < c1:
        xa = x[c - c0]
        for i in range(r0, r1):
            y[i] += AT[c, i] * xa
        for i in range(r2, r3):
            y[i] += AT[c, i] * xa
        c += 1


@jit(refcount=False)
def matvec_t(AT: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """y = A @ x with A given transposed (``AT`` = A.T, C-contiguous): the kernel's mat-vec
    (:func:`_mv`) over all rows and columns."""
    _mv(AT, 0, AT.shape[0], x, y, y, False, 0, AT.shape[1], 0, 0)


# ------------------------------------------------------------- reduced coordinates -------------
# Inside a kernel call the state is [qr; v] (wk O_XR, 2r numbers of the configuration's r = ctl
# C_R admissible motions): q = qb + T qr, omega = T v, qb (wk O_QB) the angles at the call's
# start. ``TT`` = T.T (r, n) with zero columns to a multiple of 8. The step matrices
# (physics.stepmats) act on z = [qr; v; u0; um; u1]; their last n columns map qb to a constant
# of the call (wk O_C for Fz, O_CP for Fp). The full state in fst O_X is written when something
# reads it: a recorded sample, the divergence guard, a trial Python reads, and the end of a call
# that accepted a step. The reduced state is kept between calls (ist O_RV, see _begin).

@jit(inline=True, refcount=False)
def _to_full(src: np.ndarray, so: int, ctl: np.ndarray, TT: np.ndarray, wk: np.ndarray,
             dst: np.ndarray, do: int) -> None:
    """dst[do:do + 2n] = [qb + T qr; T v] of the reduced state [qr; v] at src[so:so + 2r]: two
    products of n rows padded to a multiple of 8 (``TT`` has zero columns to that width, qb zero
    entries), into the scratch rows wk O_XP, then copied (a 14-row product ran 6 rows scalar)."""
    n = ctl[C_N]
    r = ctl[C_R]
    n8 = TT.shape[1]
    oq = ctl[O_QB]
    ox = ctl[O_XP]
    _mv(TT, 0, r, src[so:so + r], wk[ox:ox + n8], wk[oq:oq + n8], True, 0, n8, 0, 0)
    _mv(TT, 0, r, src[so + r:so + 2 * r], wk[ox + n8:ox + 2 * n8], wk, False, 0, n8, 0, 0)
    _copy(wk, ox, dst, do, n)
    _copy(wk, ox + n8, dst, do + n, n)


@jit(inline=True, refcount=False)
def _to_reduced(X: np.ndarray, Fz: np.ndarray, Fp: np.ndarray, TT: np.ndarray, ctl: np.ndarray,
                el_i: np.ndarray, wk: np.ndarray) -> None:
    """The reduced state of the full state ``X`` (qb = its angles, qr = 0, v = T.T omega), the
    elements' slip speeds (wk O_SL) and the constants of ``Fz`` / ``Fp``."""
    n = ctl[C_N]
    r = ctl[C_R]
    oq = ctl[O_QB]
    _copy(X, 0, wk, oq, n)
    ox = ctl[O_XR]
    for c in range(r):
        wk[ox + c] = 0.0
        acc = 0.0
        for i in range(n):
            acc += TT[c, i] * X[n + i]
        wk[ox + r + c] = acc
    osl = ctl[O_SL]
    for j in range(ctl[C_NE]):
        xb = el_i[j, E_XB]
        wk[osl + j] = X[el_i[j, E_XA]] - (X[xb] if xb >= 0 else 0.0)
    _constants(Fz, Fp, ctl, wk)


@jit(inline=True, refcount=False)
def _constants(Fz: np.ndarray, Fp: np.ndarray, ctl: np.ndarray, wk: np.ndarray) -> None:
    """The constants of ``Fz`` / ``Fp`` for the angles qb (wk O_C, O_CP)."""
    n = ctl[C_N]
    r = ctl[C_R]
    ma = ctl[C_MA]
    oq = ctl[O_QB]
    qb = wk[oq:oq + n]
    cz = 2 * r + 3 * ma
    oc = ctl[O_C]
    _mv(Fz, cz, cz + n, qb, wk[oc:oc + Fz.shape[1]], qb, False, 0, Fz.shape[1], 0, 0)
    cp = 2 * r + ma
    op = ctl[O_CP]
    _mv(Fp, cp, cp + n, qb, wk[op:op + Fp.shape[1]], qb, False, 0, Fp.shape[1], 0, 0)


@jit(inline=True, refcount=False)
def _gather(u: np.ndarray, ctl: np.ndarray, dst: np.ndarray, do: int) -> None:
    """dst[do + c] = u[a_c] over the active inputs a_0 < a_1 < ... (ctl[C_SIZE:], C_MA of
    them): the inputs of z (see :func:`active_inputs`)."""
    ma = ctl[C_MA]
    d = dst[do:do + ma]
    a = ctl[C_SIZE:C_SIZE + ma]
    for c in range(ma):
        d[c] = u[a[c]]


@jit(inline=True, refcount=False)
def _trial_z(t0: float, h: float, X0: np.ndarray, u0: np.ndarray, Fz: np.ndarray,
             Fp: np.ndarray, mode: np.ndarray, dirs: np.ndarray, ctl: np.ndarray,
             el_i: np.ndarray, el_f: np.ndarray, src_i: np.ndarray, src_f: np.ndarray,
             tab: np.ndarray, prog_i: np.ndarray, prog_f: np.ndarray, wk: np.ndarray, zo: int,
             full: bool) -> None:
    """:func:`trial` from the reduced state ``X0`` (2r) with z = [X0; u0; u_mid; u1] at
    ``wk[zo:]``; ``full`` False: the rows of alpha1 in y (the last ones, see :func:`y_layout`)
    are left out (see :func:`_need_a1`)."""
    r2 = 2 * ctl[C_R]
    m = ctl[C_M]
    ma = ctl[C_MA]
    _copy(X0, 0, wk, zo, r2)
    _gather(u0, ctl, wk, zo + r2)
    ow = ctl[O_WV]
    wv = wk[ow:ow + Fp.shape[1]]  # predicted and mid-step speeds (and Fp's zero rows)
    dep = ctl[C_DEP] != 0
    if dep:
        # only the first C_NP rows: the speeds the current modes' inputs read (the plan orders
        # its rows so that these come first, see input_plan; the rest are left as they were)
        op = ctl[O_CP]
        _mv(Fp, 0, r2 + ma, wk[zo:zo + r2 + ma], wv, wk[op:op + Fp.shape[1]], True, 0,
            ctl[C_NP], 0, 0)
    u1 = wk[ctl[O_U1]:ctl[O_U1] + m]
    um = wk[ctl[O_UM]:ctl[O_UM] + m]
    Fs = wk[ctl[O_F1]:ctl[O_F1] + ctl[C_NE]]
    tst = wk[ctl[O_TST1]:ctl[O_TST1] + ctl[C_NE]]
    stack = wk[ctl[O_STK]:ctl[O_STK] + ctl[C_STACK]]
    quad = ctl[C_QUAD] != 0
    eval_inputs(t0 + h, t0 + 0.5 * h, wv, dep, quad, mode, dirs, ctl, el_i, el_f, src_i, src_f,
                tab, prog_i, prog_f, stack, u1, um, Fs, tst)
    if quad:
        _gather(um, ctl, wk, zo + r2 + ma)
    else:
        for c in range(ma):
            wk[zo + r2 + ma + c] = 0.0
        for c in range(m):
            um[c] = 0.5 * (u0[c] + u1[c])
    _gather(u1, ctl, wk, zo + r2 + 2 * ma)
    ny = Fz.shape[1]
    nz = r2 + 3 * ma
    z = wk[zo:zo + nz]
    y = wk[ctl[O_Y]:ctl[O_Y] + ny]
    cz = wk[ctl[O_C]:ctl[O_C] + ny]
    _mv(Fz, 0, nz, z, y, cz, True, 0, ny if full else ctl[C_YA], 0, 0)


@jit(inline=True, refcount=False)
def trial(t0: float, h: float, X0: np.ndarray, u0: np.ndarray, Fz: np.ndarray, Fp: np.ndarray,
          TT: np.ndarray, mode: np.ndarray, dirs: np.ndarray, ctl: np.ndarray, el_i: np.ndarray,
          el_f: np.ndarray, src_i: np.ndarray, src_f: np.ndarray, tab: np.ndarray,
          prog_i: np.ndarray, prog_f: np.ndarray, wk: np.ndarray) -> None:
    """One step from the full state ``X0`` without acceptance: predictor with u frozen, inputs
    at the end (and midpoint), corrector with the quadratic (or linear) hold, fused with the
    step-end accelerations and exact constraint torques. Results in ``wk``: the full X1 at
    O_XF, y = [Xr1; alpha1; Tint1; slip1] at O_Y, u1, u_mid, F, tst (stuck: -1). It overwrites
    the kept reduced state: the caller marks it stale (ist O_RV = 0)."""
    _to_reduced(X0, Fz, Fp, TT, ctl, el_i, wk)
    ox = ctl[O_XR]
    _trial_z(t0, h, wk[ox:ox + 2 * ctl[C_R]], u0, Fz, Fp, mode, dirs, ctl, el_i, el_f, src_i,
             src_f, tab, prog_i, prog_f, wk, ctl[O_Z], True)
    _to_full(wk, ctl[O_Y], ctl, TT, wk, wk, ctl[O_XF])


# The accelerations inside one kernel call (run / step_once) are lazy: a step computes the rows
# X1 and Tint1 of y = Fz @ z only; alpha1 (14 of the 13-DOF shift's 43 rows) is needed by a
# step's guards only near a lock (the Hermite dip of a falling slip) or a break-away, by the
# paper's Tint estimate, and by Python after the call. An accepted step without it keeps its z
# (one of NZBUF buffers at O_Z), and the state's alpha (fst O_A; O_AP the previous state's) is
# the rows [2n, 3n) of Fz @ that z, computed when needed and before the call returns
# (_settle): the same sums in the same order as the full product, so the same numbers.

@jit(inline=True, refcount=False)
def _zbuf(ctl: np.ndarray, b: int) -> int:
    """Offset of z buffer ``b`` (each 2n + 3m long: the most a configuration's z needs)."""
    return ctl[O_Z] + b * (2 * ctl[C_N] + 3 * ctl[C_M])


@jit(inline=True, refcount=False)
def _alpha_of(Fz: np.ndarray, ctl: np.ndarray, wk: np.ndarray, zo: int, y: np.ndarray,
              r1: int) -> None:
    """y[ya:r1] = the alpha rows of Fz @ [z; qb] (z at ``wk[zo:]``; ya = ctl C_YA)."""
    nz = 2 * ctl[C_R] + 3 * ctl[C_MA]
    oc = ctl[O_C]
    _mv(Fz, 0, nz, wk[zo:zo + nz], y, wk[oc:oc + Fz.shape[1]], True, ctl[C_YA], r1, 0, 0)


@jit(inline=True, refcount=False)
def _alpha_into(Fz: np.ndarray, ctl: np.ndarray, wk: np.ndarray, zo: int, dst: np.ndarray,
                do: int) -> None:
    """dst[do:do + n] = the alpha rows of Fz @ [z; qb] (through the scratch rows wk O_AS)."""
    oa = ctl[O_AS]
    _alpha_of(Fz, ctl, wk, zo, wk[oa:oa + Fz.shape[1]], Fz.shape[1])
    _copy(wk, oa + ctl[C_YA], dst, do, ctl[C_N])


@jit(inline=True, refcount=False)
def _need_a0(Fz: np.ndarray, fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray,
             wk: np.ndarray) -> None:
    """fst O_A = the current state's alpha."""
    lz = ctl[O_LAZY]
    ist[lz + L_USE] = 1
    if ist[lz + L_AOK] == 0:
        _alpha_into(Fz, ctl, wk, _zbuf(ctl, ist[lz + L_ZC]), fst, ctl[O_A])
        ist[lz + L_AOK] = 1


@jit(inline=True, refcount=False)
def _need_a1(Fz: np.ndarray, ist: np.ndarray, ctl: np.ndarray, wk: np.ndarray,
             zo: int) -> None:
    """The trial's alpha1 rows of y (z at ``wk[zo:]``)."""
    lz = ctl[O_LAZY]
    ist[lz + L_USE] = 1
    if ist[lz + L_YA] == 0:
        _alpha_of(Fz, ctl, wk, zo, wk[ctl[O_Y]:], Fz.shape[1])
        ist[lz + L_YA] = 1


@jit(inline=True, refcount=False)
def _settle(Fz: np.ndarray, fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray,
            wk: np.ndarray, TT: np.ndarray, moved: bool) -> None:
    """Before a kernel call returns: fst O_AP and O_A hold the accelerations (the engine's
    state is never lazy between calls), and fst O_X the full state if a step was accepted."""
    lz = ctl[O_LAZY]
    if ist[lz + L_APOK] == 0:
        _alpha_into(Fz, ctl, wk, _zbuf(ctl, ist[lz + L_ZP]), fst, ctl[O_AP])
        ist[lz + L_APOK] = 1
    _need_a0(Fz, fst, ist, ctl, wk)
    if moved:
        _to_full(wk, ctl[O_XR], ctl, TT, wk, fst, ctl[O_X])


@jit(inline=True, refcount=False)
def _zfree(ist: np.ndarray, ctl: np.ndarray) -> int:
    """A z buffer that holds neither the current nor the previous state's pending alpha."""
    lz = ctl[O_LAZY]
    for b in range(NZBUF):
        if ist[lz + L_AOK] == 0 and ist[lz + L_ZC] == b:
            continue
        if ist[lz + L_APOK] == 0 and ist[lz + L_ZP] == b:
            continue
        return b
    return 0


@jit(refcount=False)
def _hermite_min(y0: float, m0: float, y1: float, m1: float) -> float:
    """Minimum over [0, 1] of the cubic Hermite interpolant (values y, scaled slopes m)."""
    a = 2 * y0 + m0 - 2 * y1 + m1
    b = -3 * y0 - 2 * m0 + 3 * y1 - m1
    best = min(y0, y1)
    if abs(a) < 1e-300:
        if abs(b) > 1e-300:
            s = -m0 / (2 * b)
            if 0 < s < 1:
                best = min(best, b * s * s + m0 * s + y0)
        return best
    disc = 4 * b * b - 12 * a * m0
    if disc < 0:
        return best
    r = math.sqrt(disc)
    for s in ((-2 * b + r) / (6 * a), (-2 * b - r) / (6 * a)):
        if 0 < s < 1:
            best = min(best, ((a * s + b) * s + m0) * s + y0)
    return best


@jit(inline=True, refcount=False)
def _guards(h: float, X0: np.ndarray, a0: np.ndarray, u0: np.ndarray, X1: np.ndarray,
            a1: np.ndarray, u1: np.ndarray, Fs1: np.ndarray, tst1: np.ndarray,
            tint1: np.ndarray, fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray,
            fpar: np.ndarray, el_i: np.ndarray, so: np.ndarray, tx: np.ndarray,
            tu: np.ndarray, cand: np.ndarray, Fz: np.ndarray, wk: np.ndarray, zo: int,
            sl0: np.ndarray, sl1: np.ndarray) -> int:
    """Event candidates of a trial step (kind, element pairs in ``cand``, as floats); their
    number. ``X0`` / ``X1`` are reduced states, ``sl0`` / ``sl1`` the raw slips at the step's
    start and end; ``a0`` / ``a1`` are read only after :func:`_need_a0` / :func:`_need_a1` (the
    trial's z at ``wk[zo:]``)."""
    n = ctl[C_N]
    r = ctl[C_R]
    ne = ctl[C_NE]
    open_c, slip_c, stuck_c = ctl[C_OPEN], ctl[C_SLIP], ctl[C_STUCK]
    mode = ist[ctl[O_MODE]:ctl[O_MODE] + ne]
    armed = ist[ctl[O_ARM]:ctl[O_ARM] + ne]
    dirs = fst[ctl[O_DIR]:ctl[O_DIR] + ne]
    arm_slip = fpar[P_ARM]
    nc = 0
    for j in range(ne):
        md = mode[j]
        if md == open_c:
            if Fs1[j] > 0.0:
                cand[2 * nc], cand[2 * nc + 1] = CAND_CLOSE, j
                nc += 1
            continue
        if Fs1[j] <= 0.0:
            cand[2 * nc], cand[2 * nc + 1] = CAND_OPEN, j
            nc += 1
            continue
        if md != slip_c:
            continue
        ia, ib = el_i[j, E_IA], el_i[j, E_IB]
        d = dirs[j]
        s1 = d * sl1[j]
        if armed[j] == 0:
            # just broken away / reversed: the slip starts at ~0 (within the event tolerance,
            # possibly a hair on the old side); re-lock only if it moves the wrong way beyond
            # arm_slip
            if s1 > arm_slip:
                armed[j] = 1
            elif s1 < -arm_slip:
                s0 = d * sl0[j]
                if s1 < s0:
                    cand[2 * nc], cand[2 * nc + 1] = CAND_LOCK, j
                    nc += 1
            continue
        if s1 <= 0.0:
            cand[2 * nc], cand[2 * nc + 1] = CAND_LOCK, j
            nc += 1
            continue
        s0 = d * sl0[j]
        if s1 >= s0 and s0 > 4.0 * abs(s1 - s0):
            continue  # rising slip far from zero: no dip possible within the step
        _need_a0(Fz, fst, ist, ctl, wk)
        ds0 = d * (a0[ia] - (a0[ib] if ib >= 0 else 0.0))
        if ds0 >= 0.0 or s1 > s0 - ds0 * h:
            continue  # no dip possible: slip rising at start, or end above the tangent
        _need_a1(Fz, ist, ctl, wk, zo)
        ds1 = d * (a1[ia] - (a1[ib] if ib >= 0 else 0.0))
        if ds1 > 0.0 and _hermite_min(s0, ds0 * h, s1, ds1 * h) < 0.0:
            cand[2 * nc], cand[2 * nc + 1] = CAND_LOCK, j
            nc += 1
    k = ctl[C_K]
    if k:
        paper = ctl[C_PAPER] != 0
        tint0 = fst[ctl[O_TV]:ctl[O_TV] + ne]
        tst0 = fst[ctl[O_TST]:ctl[O_TST] + ne]
        gm = fst[ctl[O_GM]:ctl[O_GM] + ne]
        gmh = ist[ctl[O_GMH]:ctl[O_GMH] + ne]
        m = ctl[C_M]
        for q in range(k):
            j = so[q]
            if mode[j] != stuck_c or Fs1[j] <= 0.0:
                continue
            g1 = abs(tint1[q]) - tst1[j]
            g0 = abs(tint0[q]) - tst0[j]
            gm1 = gm[j] if gmh[j] else g0
            gm[j] = g0
            gmh[j] = 1
            if g1 > 0.0:
                cand[2 * nc], cand[2 * nc + 1] = CAND_BREAK, j
                nc += 1
                continue
            if paper or max(g0, g1) + abs(g1 - g0) + abs(g1 - 2.0 * g0 + gm1) < 0.0:
                continue
            # derivative estimates for the Hermite interior check
            _need_a0(Fz, fst, ist, ctl, wk)
            _need_a1(Fz, ist, ctl, wk, zo)
            sg = 1.0 if tint1[q] >= 0 else -1.0
            dT1 = 0.0
            dT0 = 0.0
            # tx: [tint_x's speed part @ T, its acceleration part] (the reduced speeds v)
            for c in range(r):
                dT1 += tx[q, c] * X1[r + c]
                dT0 += tx[q, c] * X0[r + c]
            for c in range(n):
                dT1 += tx[q, r + c] * a1[c]
                dT0 += tx[q, r + c] * a0[c]
            for c in range(m):
                du = (u1[c] - u0[c]) / h
                dT1 += tu[q, c] * du
                dT0 += tu[q, c] * du
            dst = (tst1[j] - tst0[j]) / h
            dg0 = sg * dT0 - dst
            dg1 = sg * dT1 - dst
            if dg0 > 0.0 and dg1 < 0.0 and -_hermite_min(-g0, -dg0 * h, -g1, -dg1 * h) > 0:
                cand[2 * nc], cand[2 * nc + 1] = CAND_BREAK, j
                nc += 1
    return nc


@jit(refcount=False)
def energy(X: np.ndarray, J: np.ndarray, K: np.ndarray) -> float:
    """Stored energy 0.5 w J w + 0.5 q K q."""
    n = J.shape[0]
    ke = 0.0
    for i in range(n):
        ke += X[n + i] * (J[i] * X[n + i])
    pe = 0.0
    for i in range(n):
        acc = 0.0
        for c in range(n):
            acc += K[i, c] * X[c]
        pe += X[i] * acc
    return 0.5 * ke + 0.5 * pe


@jit(refcount=False)
def diverged(X: np.ndarray, J: np.ndarray, K: np.ndarray, fpar: np.ndarray) -> bool:
    """The divergence guard's test (clutch_rig.divergence): not (energy <= limit) or a speed
    beyond the bound (both written so that NaN trips them)."""
    if not (energy(X, J, K) <= fpar[P_ELIMIT]):
        return True
    n = J.shape[0]
    lim = fpar[P_SLIMIT]
    for i in range(n):
        if not (abs(X[n + i]) <= lim):
            return True
    return False


@jit(inline=True, refcount=False)
def _fill_row(fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray, um: np.ndarray, uo: int,
              row: np.ndarray) -> None:
    """A sample row but its state X (columns 1 to 2n): t, u, u_mid (``um[uo:uo + m]``), the
    modes, F, tst and tint."""
    n2 = 2 * ctl[C_N]
    m = ctl[C_M]
    ne = ctl[C_NE]
    row[0] = fst[ctl[O_T]]
    o = 1 + n2
    _copy(fst, ctl[O_U], row, o, m)
    _copy(um, uo, row, o + m, m)
    o += 2 * m
    om = ctl[O_MODE]
    for j in range(ne):
        row[o + j] = ist[om + j]
    o += ne
    _copy(fst, ctl[O_F], row, o, ne)
    _copy(fst, ctl[O_TST], row, o + ne, ne)
    _copy(fst, ctl[O_TE], row, o + 2 * ne, ne)


@jit(refcount=False)
def record(fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray, um: np.ndarray,
           rec: np.ndarray) -> bool:
    """Append the current state as a sample row (u_mid of the step that led to it); False when
    the buffer is full."""
    r = ist[ctl[O_NREC]]
    if r >= rec.shape[0]:
        return False
    row = rec[r]
    _copy(fst, ctl[O_X], row, 1, 2 * ctl[C_N])
    _fill_row(fst, ist, ctl, um, 0, row)
    ist[ctl[O_NREC]] = r + 1
    return True


@jit(inline=True, refcount=False)
def accept(t1: float, fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray, wk: np.ndarray,
           tint1: np.ndarray, so: np.ndarray, J: np.ndarray, K: np.ndarray, fpar: np.ndarray,
           rec: np.ndarray, zt: int, TT: np.ndarray) -> int:
    """Accept the trial in ``wk`` (Xr1, slips, u1, u_mid, F, tst, alpha1 if computed, else its
    z in buffer ``zt``; Tint ``tint1``) at ``t1``: ACCEPTED, or NONFINITE
    (nothing changed), or DIVERGED (accepted; the 128-step guard tripped)."""
    n = ctl[C_N]
    r2 = 2 * ctl[C_R]
    m = ctl[C_M]
    ne = ctl[C_NE]
    oy = ctl[O_Y]
    # x - x is 0 for a finite x and NaN for inf / NaN: one comparison per entry, or-ed without
    # a branch (a loop the compiler vectorises, reading y as the mat-vec stored it)
    y1 = wk[oy:oy + r2]
    bad = False
    for c in range(r2):
        bad |= (y1[c] - y1[c]) != 0.0
    if bad:
        return NONFINITE
    fst[ctl[O_T]] = t1
    _copy(wk, oy, wk, ctl[O_XR], r2)
    _copy(wk, oy + ctl[C_YS], wk, ctl[O_SL], ne)
    _copy(wk, ctl[O_U1], fst, ctl[O_U], m)
    _copy(wk, ctl[O_F1], fst, ctl[O_F], ne)
    _copy(wk, ctl[O_TST1], fst, ctl[O_TST], ne)
    lz = ctl[O_LAZY]
    # alpha_prev := the old state's alpha (or its pending z); alpha := alpha1 (or its z)
    if ist[lz + L_AOK]:
        _copy(fst, ctl[O_A], fst, ctl[O_AP], n)
        ist[lz + L_APOK] = 1
    else:
        ist[lz + L_APOK] = 0
        ist[lz + L_ZP] = ist[lz + L_ZC]
    if ist[lz + L_YA]:
        _copy(wk, oy + ctl[C_YA], fst, ctl[O_A], n)
        ist[lz + L_AOK] = 1
    else:
        ist[lz + L_AOK] = 0
        ist[lz + L_ZC] = zt
    k = ctl[C_K]
    ote = ctl[O_TE]
    for j in range(ne):
        fst[ote + j] = np.nan
    otv = ctl[O_TV]
    for q in range(k):
        fst[otv + q] = tint1[q]
        fst[ote + so[q]] = tint1[q]
    nstep = ist[ctl[O_NSTEP]] + 1
    ist[ctl[O_NSTEP]] = nstep
    check = nstep & 127 == 0
    if ctl[C_RECORD]:
        _record_step(fst, ist, ctl, wk, TT, rec, check)
    elif check:
        _to_full(wk, ctl[O_XR], ctl, TT, wk, fst, ctl[O_X])
    if check and diverged(fst[ctl[O_X]:ctl[O_X] + 2 * n], J, K, fpar):
        return DIVERGED
    return ACCEPTED


@jit(inline=True, refcount=False)
def _record_step(fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray, wk: np.ndarray,
                 TT: np.ndarray, rec: np.ndarray, check: bool) -> None:
    """The accepted step as a sample row (:func:`record`'s layout): the full state written
    from the reduced one straight into the row, and into fst O_X only on a divergence-check
    step (``check``; the call's end writes it too, :func:`_settle`), not copied there and back
    every step (measured: a recorded 2.5 s shift 0.6-1.6 ms faster, the rows the same bit for
    bit). A full buffer records nothing, as :func:`record` (the loop returns FULL first)."""
    r = ist[ctl[O_NREC]]
    if r >= rec.shape[0]:
        if check:
            _to_full(wk, ctl[O_XR], ctl, TT, wk, fst, ctl[O_X])
        return
    row = rec[r]
    _to_full(wk, ctl[O_XR], ctl, TT, wk, row, 1)
    if check:
        _copy(row, 1, fst, ctl[O_X], 2 * ctl[C_N])
    _fill_row(fst, ist, ctl, wk, ctl[O_UM], row)
    ist[ctl[O_NREC]] = r + 1


@jit(inline=True, refcount=False)
def _begin(fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray, Fz: np.ndarray, Fp: np.ndarray,
           TT: np.ndarray, el_i: np.ndarray, wk: np.ndarray, grid: bool) -> None:
    """At a kernel call's start: the engine's accelerations are current (nothing lazy); the
    reduced state kept from the last call, or (after Python wrote the state: ist O_RV 0) taken
    from the full state; the constants of the call's step matrices, kept too while they are
    the configuration's grid-step ones (``grid``: a call of :func:`run`; ist O_CK), so that the
    real-time node's one-step calls do not form them again. Keeping the state makes a run the
    same bit for bit however it is cut into calls."""
    lz = ctl[O_LAZY]
    ist[lz + L_AOK] = 1
    ist[lz + L_APOK] = 1
    ist[lz + L_YA] = 0
    if ist[ctl[O_RV]] == 0:
        ox = ctl[O_X]
        _to_reduced(fst[ox:ox + 2 * ctl[C_N]], Fz, Fp, TT, ctl, el_i, wk)
        ist[ctl[O_RV]] = 1
    elif not (grid and ist[ctl[O_CK]]):
        _constants(Fz, Fp, ctl, wk)
    ist[ctl[O_CK]] = 1 if grid else 0


@jit(inline=True, refcount=False)
def _step(h: float, t1: float, Fz: np.ndarray, Fp: np.ndarray, so: np.ndarray,
          tx: np.ndarray, tu: np.ndarray, TT: np.ndarray, fst: np.ndarray, ist: np.ndarray,
          ctl: np.ndarray, fpar: np.ndarray, el_i: np.ndarray, el_f: np.ndarray,
          src_i: np.ndarray, src_f: np.ndarray, tab: np.ndarray, prog_i: np.ndarray,
          prog_f: np.ndarray, pk: np.ndarray, S: np.ndarray, J: np.ndarray,
          K: np.ndarray, wk: np.ndarray, rec: np.ndarray) -> int:
    """:func:`step_once` inside a kernel call (the accelerations lazy, see :func:`_settle`)."""
    n = ctl[C_N]
    r = ctl[C_R]
    r2 = 2 * r
    m = ctl[C_M]
    ne = ctl[C_NE]
    t0 = fst[ctl[O_T]]
    X0 = wk[ctl[O_XR]:ctl[O_XR] + r2]
    u0 = fst[ctl[O_U]:ctl[O_U] + m]
    a0 = fst[ctl[O_A]:ctl[O_A] + n]
    mode = ist[ctl[O_MODE]:ctl[O_MODE] + ne]
    dirs = fst[ctl[O_DIR]:ctl[O_DIR] + ne]
    zt = _zfree(ist, ctl)
    zo = _zbuf(ctl, zt)
    # the whole product when the last step used the accelerations (a falling slip near a lock,
    # a stuck element near a break-away: the next one will too), else without alpha1's rows
    lz = ctl[O_LAZY]
    full = ist[lz + L_USE] != 0
    ist[lz + L_USE] = 0
    _trial_z(t0, h, X0, u0, Fz, Fp, mode, dirs, ctl, el_i, el_f, src_i, src_f, tab, prog_i,
             prog_f, wk, zo, full)
    ist[lz + L_YA] = 1 if full else 0
    ny = Fz.shape[1]
    y = wk[ctl[O_Y]:ctl[O_Y] + ny]
    X1 = y[:r2]
    a1 = y[ctl[C_YA]:ctl[C_YA] + n]
    sl1 = y[ctl[C_YS]:ctl[C_YS] + ne]
    sl0 = wk[ctl[O_SL]:ctl[O_SL] + ne]
    u1 = wk[ctl[O_U1]:ctl[O_U1] + m]
    Fs1 = wk[ctl[O_F1]:ctl[O_F1] + ne]
    tst1 = wk[ctl[O_TST1]:ctl[O_TST1] + ne]
    tint1 = wk[ctl[O_TI1]:ctl[O_TI1] + ne]
    k = ctl[C_K]
    if k:
        if ctl[C_PAPER]:
            _need_a0(Fz, fst, ist, ctl, wk)
            ox = ctl[O_XF]
            _to_full(y, 0, ctl, TT, wk, wk, ox)
            paper_tint(wk[ox:ox + 2 * n], u1, a0, k, so, pk, S, J, el_i, tint1)
        else:
            _copy(y, r2, tint1, 0, k)
        holding(tint1, k, Fs1, tst1, so, el_i, el_f)
    cand = wk[ctl[O_CAND]:ctl[O_CAND] + 2 * ne + 2]
    nc = _guards(h, X0, a0, u0, X1, a1, u1, Fs1, tst1, tint1, fst, ist, ctl, fpar, el_i, so, tx,
                 tu, cand[1:], Fz, wk, zo, sl0, sl1)
    if nc:
        cand[0] = nc
        _need_a1(Fz, ist, ctl, wk, zo)  # the engine reads the whole trial (X1 in full at O_XF)
        _to_full(y, 0, ctl, TT, wk, wk, ctl[O_XF])
        return EVENT
    return accept(t1, fst, ist, ctl, wk, tint1, so, J, K, fpar, rec, zt, TT)


@jit(inline=True, refcount=False)
def step_once(h: float, t1: float, Fz: np.ndarray, Fp: np.ndarray, so: np.ndarray,
              tx: np.ndarray, tu: np.ndarray, TT: np.ndarray, fst: np.ndarray, ist: np.ndarray,
              ctl: np.ndarray, fpar: np.ndarray, el_i: np.ndarray, el_f: np.ndarray,
              src_i: np.ndarray, src_f: np.ndarray, tab: np.ndarray, prog_i: np.ndarray,
              prog_f: np.ndarray, pk: np.ndarray, S: np.ndarray, J: np.ndarray,
              K: np.ndarray, wk: np.ndarray, rec: np.ndarray) -> int:
    """One step of size ``h`` ending at ``t1`` from the current state: ACCEPTED (or DIVERGED /
    NONFINITE), or EVENT with the candidates at ``wk[O_CAND:]`` (count first) and the trial
    left in ``wk`` (nothing accepted; its full X1 at O_XF)."""
    _begin(fst, ist, ctl, Fz, Fp, TT, el_i, wk, False)
    s = _step(h, t1, Fz, Fp, so, tx, tu, TT, fst, ist, ctl, fpar, el_i, el_f, src_i, src_f, tab,
              prog_i, prog_f, pk, S, J, K, wk, rec)
    _settle(Fz, fst, ist, ctl, wk, TT, s == ACCEPTED or s == DIVERGED)
    return s


@jit(nogil=True, refcount=False)
def run(t_stop: float, t_target: float, dt: float, eps: float, max_steps: int,
        Fz: np.ndarray, Fp: np.ndarray, so: np.ndarray, tx: np.ndarray, tu: np.ndarray,
        TT: np.ndarray, fst: np.ndarray, ist: np.ndarray, ctl: np.ndarray, fpar: np.ndarray,
        el_i: np.ndarray, el_f: np.ndarray, src_i: np.ndarray, src_f: np.ndarray,
        tab: np.ndarray, prog_i: np.ndarray, prog_f: np.ndarray, pk: np.ndarray, S: np.ndarray,
        J: np.ndarray, K: np.ndarray, wk: np.ndarray, rec: np.ndarray, out: np.ndarray) -> int:
    """Full grid steps (t = i dt, anchored at 0) of the matrices ``Fz``/``Fp`` (step dt) until
    ``t_stop``; returns the status, with ``out`` = [steps taken, h, t_next] (h, t_next of the
    step that is not a full one for PARTIAL). The GIL is released."""
    _begin(fst, ist, ctl, Fz, Fp, TT, el_i, wk, True)
    k = 0
    moved = False
    status = DONE
    # the grid index of t, found once: an accepted step ends at t_next = (g + 1) dt, whose
    # index floor((t_next + eps) / dt) is g + 1 (eps / dt >= 1e-12 t / dt is far above the
    # rounding of (g + 1) dt / dt, grid_target), so counting gives the same t_next as the
    # division did every step, without a division on the step's path
    g = math.floor((fst[ctl[O_T]] + eps) / dt)
    while True:
        t = fst[ctl[O_T]]
        if not (t < t_stop):
            status = DONE
            break
        if k >= max_steps:
            status = MAXSTEPS
            break
        t_next = (g + 1) * dt
        if t_next > t_stop:
            t_next = t_target
        h = t_next - t
        if abs(h - dt) <= eps:
            h = dt
        if h != dt:
            out[1], out[2] = h, t_next
            status = PARTIAL
            break
        if ctl[C_RECORD] and ist[ctl[O_NREC]] >= rec.shape[0]:
            status = FULL
            break
        s = _step(h, t_next, Fz, Fp, so, tx, tu, TT, fst, ist, ctl, fpar, el_i, el_f, src_i,
                  src_f, tab, prog_i, prog_f, pk, S, J, K, wk, rec)
        k += 1
        g += 1
        if s == ACCEPTED or s == DIVERGED:
            moved = True
        if s != ACCEPTED:
            out[1], out[2] = h, t_next
            status = s
            break
    out[0] = k
    _settle(Fz, fst, ist, ctl, wk, TT, moved)
    return status
