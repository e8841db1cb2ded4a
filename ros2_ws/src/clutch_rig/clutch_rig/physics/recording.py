"""The recorded samples of a run and their assembly into a :class:`SimulationResult`.

The kernel appends one row per sample to a float buffer (:func:`clutch_rig.physics.kernel.record`):
``[t, X (2n), u (m), u_mid (m), modes (ne), F (ne), tst (ne), tint (ne)]``. :func:`build_result`
turns them into the result's arrays: one compiled pass over the rows (:func:`_fill`) copies the
columns (the state X = [q, omega] as one contiguous array, ``q`` and ``omega`` its halves), codes
each sample's lock configuration, and computes shaft torques, slips and element torques (the
element-wise formulas' values, bit for bit); then the exact accelerations, one compiled pass per
run of equal lock configurations with a fixed order of summation (:func:`accelerations`: a
column's values do not depend on which other columns are asked for); and one compiled pass
over the steps for the energy bookkeeping (:func:`energy_terms`).  The rows (~9 MB for a 2.5 s
shift) are read once: the accelerations read the contiguous copy, not the strided columns of
the rows.  mu is built
when first read (:class:`FrictionMu`, from the result's own slips and a copy of the friction
tables: the same values bit for bit): no metric reads it, and its table look-ups were ~0.25 ms
of the ~1.2 ms pass for a 2.5 s shift.  (The shaft torques stay in the pass: computed later,
one column alone costs more than all nine while the state row is in cache.)
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..assembly import Assembly
from ..result import Deferred, EnergyTerms, SimulationResult, TransitionEvent
from ..state import ClutchState
from . import kernel as kn
from .input_plan import InputPlan
from .jit import jit

__all__ = ["FrictionMu", "Recording", "accelerations", "build_result", "energy_terms",
           "mode_runs"]

_SLIPPING, _STUCK = int(ClutchState.SLIPPING), int(ClutchState.STUCK)


@dataclass(frozen=True)
class Recording:
    """The recorded samples as named arrays (N samples)."""

    t: np.ndarray  # (N,)
    q: np.ndarray  # (N, n)
    omega: np.ndarray  # (N, n)
    U: np.ndarray  # (N, m) inputs at the sample
    UM: np.ndarray  # (N, m) mid-step inputs of the step that ended at the sample
    modes: np.ndarray  # (N, ne) int8 ClutchState codes
    F: np.ndarray  # (N, ne)
    tst: np.ndarray  # (N, ne)
    tint: np.ndarray  # (N, ne) NaN where not stuck


def mode_runs(modes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices of the runs of equal mode rows (the samples between transitions) and the
    code of each run's row (one integer per lock configuration)."""
    if len(modes) == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.int64)
    return _runs(np.rint(modes).astype(np.int64) @ (4 ** np.arange(modes.shape[1],
                                                                    dtype=np.int64)))


def _runs(code: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mode_runs` of the per-sample configuration codes ``code``."""
    if len(code) == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.int64)
    change = np.empty(len(code), dtype=bool)
    change[0] = True
    np.not_equal(code[1:], code[:-1], out=change[1:])
    starts = np.flatnonzero(change)
    return starts, code[starts]


@jit(inline=True, refcount=False)
def row_state(r: np.ndarray, n2: int, m: int, X: np.ndarray, U: np.ndarray, i: int) -> None:
    """Sample ``i``'s state X = [q, omega] and inputs u from its row ``r`` (the kernel's
    layout, see the module docstring)."""
    for k in range(n2):
        X[i, k] = r[1 + k]
    for k in range(m):
        U[i, k] = r[1 + n2 + k]


@jit(inline=True, refcount=False)
def element_slip(X: np.ndarray, i: int, n: int, a: int, b: int) -> float:
    """Slip wa - wb of sample ``i`` (``b`` -1: no b side)."""
    return X[i, n + a] - X[i, n + b] if b >= 0 else X[i, n + a]


@jit(inline=True, refcount=False)
def element_torque(md: int, tint: float, u: float) -> float:
    """Torque an element transmits: Tint while stuck, its input u while slipping, 0 open."""
    if md == _STUCK:
        return tint
    if md == _SLIPPING:
        return u
    return 0.0


@jit(refcount=False)
def _fill(rows: np.ndarray, n: int, m: int, ne: int, sh_a: np.ndarray, sh_b: np.ndarray,
          sh_k: np.ndarray, sh_c: np.ndarray, el_a: np.ndarray, el_b: np.ndarray, ns: int,
          t: np.ndarray, X: np.ndarray, U: np.ndarray, UM: np.ndarray, modes: np.ndarray,
          code: np.ndarray, F: np.ndarray, tst: np.ndarray, tint: np.ndarray, shaft: np.ndarray,
          slip: np.ndarray, torque: np.ndarray) -> None:
    """The per-sample arrays of the result but the accelerations and mu (:class:`FrictionMu`:
    built when read), in one pass over the rows: the state X = [q, omega], the inputs, the
    modes and their configuration code sum_j mode_j 4^j (the mid-step inputs ``UM`` only where
    ``UM`` has rows: the energy terms alone read them); shaft torque ``k (qa - qb) + c (wa -
    wb)``, slip ``wa - wb`` (no b side where its index is -1), element torque Tint while stuck,
    u while slipping, 0 open."""
    n2 = 2 * n
    o = 1 + n2 + 2 * m
    um = UM.shape[0] > 0
    for i in range(rows.shape[0]):
        r = rows[i]
        t[i] = r[0]
        row_state(r, n2, m, X, U, i)
        if um:
            for k in range(m):
                UM[i, k] = r[1 + n2 + m + k]
        for s in range(sh_a.shape[0]):
            a = sh_a[s]
            b = sh_b[s]
            dq = X[i, a] - X[i, b] if b >= 0 else X[i, a]
            dw = X[i, n + a] - X[i, n + b] if b >= 0 else X[i, n + a]
            shaft[i, s] = sh_k[s] * dq + sh_c[s] * dw
        c = 0
        p = 1
        for j in range(ne):
            md = np.int8(round(r[o + j]))
            modes[i, j] = md
            c += int(md) * p
            p *= 4
            F[i, j] = r[o + ne + j]
            tst[i, j] = r[o + 2 * ne + j]
            ti = r[o + 3 * ne + j]
            tint[i, j] = ti
            slip[i, j] = element_slip(X, i, n, el_a[j], el_b[j])
            torque[i, j] = element_torque(md, ti, U[i, ns + j])
        code[i] = c


@jit(refcount=False)
def _mu(slip: np.ndarray, el_i: np.ndarray, el_f: np.ndarray, tab: np.ndarray,
        out: np.ndarray) -> None:
    """mu at |slip| per sample and element (the kernel's :func:`~.kernel.friction_mu`)."""
    for i in range(slip.shape[0]):
        for j in range(slip.shape[1]):
            out[i, j] = kn.friction_mu(el_i, el_f, tab, j, abs(slip[i, j]))


class FrictionMu(Deferred):
    """The result's sliding coefficients mu(|slip|), from copies of its slips and of the input
    plan's friction tables (nothing changed later reaches them)."""

    def __init__(self, slip: np.ndarray, plan: InputPlan) -> None:
        self._args = (slip.copy(), plan.el_i.copy(), plan.el_f.copy(), plan.tab.copy())

    def full(self) -> np.ndarray:
        out = np.empty(self._args[0].shape)
        _mu(*self._args, out)
        return out

    def __eq__(self, other: object) -> bool:
        """Equal inputs (so equal values): what comparing two results compares."""
        if not isinstance(other, FrictionMu):
            return NotImplemented
        return all(np.array_equal(a, b, equal_nan=True)
                   for a, b in zip(self._args, other._args, strict=True))

    __hash__ = None  # type: ignore[assignment]


@jit(inline=True, refcount=False)
def _sums4(a: np.ndarray, k: int, M: np.ndarray, i: int) -> tuple[float, float, float, float]:
    """sum_c a[k, c] M[i + s, c] for the samples s = 0..3, each from 0.0 in column order."""
    s0 = s1 = s2 = s3 = 0.0
    for c in range(M.shape[1]):
        w = a[k, c]
        s0 += w * M[i, c]
        s1 += w * M[i + 1, c]
        s2 += w * M[i + 2, c]
        s3 += w * M[i + 3, c]
    return s0, s1, s2, s3


@jit(inline=True, refcount=False)
def _sum1(a: np.ndarray, k: int, M: np.ndarray, i: int) -> float:
    """sum_c a[k, c] M[i, c] from 0.0 in column order (:func:`_sums4` for one sample)."""
    s0 = 0.0
    for c in range(M.shape[1]):
        s0 += a[k, c] * M[i, c]
    return s0


@jit(refcount=False)
def _acc_run(X: np.ndarray, U: np.ndarray, s: int, e: int, ax: np.ndarray, au: np.ndarray,
             cols: np.ndarray, out: np.ndarray) -> None:
    """out[i, j] = (sum_c ax[k, c] X[i, c]) + (sum_c au[k, c] U[i, c]), k = cols[j], for the
    samples i in [s, e): each sum from 0.0 over c in order, so every element has the same value
    whichever columns are asked for and however the samples are grouped. Four samples at a time
    (four independent sums in flight: one alone waits on each addition's latency); the rest
    one by one with the same sums."""
    i = s
    while i + 4 <= e:
        for j in range(cols.shape[0]):
            k = cols[j]
            x0, x1, x2, x3 = _sums4(ax, k, X, i)
            u0, u1, u2, u3 = _sums4(au, k, U, i)
            out[i, j] = x0 + u0
            out[i + 1, j] = x1 + u1
            out[i + 2, j] = x2 + u2
            out[i + 3, j] = x3 + u3
        i += 4
    while i < e:
        for j in range(cols.shape[0]):
            k = cols[j]
            out[i, j] = _sum1(ax, k, X, i) + _sum1(au, k, U, i)
        i += 1


def accelerations(asm: Assembly, names: Sequence[str], X: np.ndarray, U: np.ndarray,
                  code: np.ndarray, cols: Sequence[int] | None = None) -> np.ndarray:
    """Exact accelerations ``acc_x X + acc_u u`` per sample in the sample's lock configuration
    (``code``: :func:`_fill`'s), of the coordinates ``cols`` (None: all, in order): column j of
    the answer is coordinate cols[j].

    One compiled pass per run of equal configurations (:func:`_acc_run`) with a fixed order of
    summation, not BLAS: a column has the same values bit for bit whether it is computed alone
    or with the others, so the atlas's trace asks for the three columns its metrics read and
    still has the result's values (a BLAS product's rounding may depend on the shapes it is
    given). Measured on the nominal 2.5 s shift's 25 000 samples: all 14 columns 3.3 ms (BLAS:
    1.9-2.4 ms), the three the metrics read 0.9 ms."""
    N = len(X)
    ks = np.arange(asm.n, dtype=np.int64) if cols is None else np.asarray(cols, dtype=np.int64)
    if ks.ndim != 1 or (ks.size and not (0 <= ks.min() and ks.max() < asm.n)):
        raise ValueError(f"acceleration columns must be coordinate indices in [0, {asm.n}): "
                         f"{ks.tolist()}")
    A = np.empty((N, len(ks)))
    starts, codes = _runs(code)
    ends = np.append(starts[1:], N)
    X = np.ascontiguousarray(X)
    U = np.ascontiguousarray(U)
    configs: dict[int, Any] = {}
    for r, key in enumerate(codes.tolist()):
        cfg = configs.get(key)
        if cfg is None:
            row = [(key >> (2 * j)) & 3 for j in range(len(names))]
            cfg = asm.configuration(frozenset(nm for nm, md in zip(names, row, strict=True)
                                              if md == _STUCK))
            configs[key] = cfg
        _acc_run(X, U, int(starts[r]), int(ends[r]), cfg.acc_x, cfg.acc_u, ks, A)
    return A


def _pairs(index: Any, pairs: Sequence[tuple[str, str | None]]) -> tuple[np.ndarray, np.ndarray]:
    """Coordinate indices (a, b) of two-ended parts (b = -1: no b side)."""
    return (np.array([index(a) for a, _ in pairs], dtype=np.int64),
            np.array([-1 if b is None else index(b) for _, b in pairs], dtype=np.int64))


def build_result(asm: Assembly, plan: InputPlan, rows: np.ndarray,
                 events: Sequence[TransitionEvent], meta: dict[str, Any],
                 with_energy: bool = True) -> SimulationResult:
    """The result of the recorded ``rows`` (the kernel's layout, see the module docstring).
    ``q`` and ``omega`` are the two halves of one (N, 2n) state array, ``source_torque`` the
    source columns of the inputs (views: the values copied once, from the rows)."""
    net = asm.network
    n, m, ns = asm.n, asm.m, asm.n_sources
    names = tuple(e.name for e in net.frictions)
    ne, N = len(names), len(rows)
    sh_a, sh_b = _pairs(net.index, [(s.a, s.b) for s in net.shafts])
    el_a, el_b = _pairs(net.index, [(e.a, e.b) for e in net.frictions])
    t, X = np.empty(N), np.empty((N, 2 * n))
    U, UM = np.empty((N, m)), np.empty((N if with_energy else 0, m))
    modes = np.empty((N, ne), dtype=np.int8)
    code = np.empty(N, dtype=np.int64)
    F, tst, tint, slip, torque = (np.empty((N, ne)) for _ in range(5))
    shaft = np.empty((N, len(net.shafts)))
    _fill(np.ascontiguousarray(rows), n, m, ne, sh_a, sh_b,
          np.array([s.k for s in net.shafts], dtype=float),
          np.array([s.c for s in net.shafts], dtype=float), el_a, el_b, ns, t, X, U, UM, modes,
          code, F, tst, tint, shaft, slip, torque)
    A = accelerations(asm, names, X, U, code)
    q, w = X[:, :n], X[:, n:]
    if with_energy:
        energy = energy_terms(asm, Recording(t, q, w, U, UM, modes, F, tst, tint), A)
    else:  # not computed: NaN, one read-only array for the six terms
        nan = np.full(N, np.nan)
        nan.flags.writeable = False
        energy = EnergyTerms(nan, nan, nan, nan, nan, nan)
    return SimulationResult(
        network_name=net.name, coordinate_names=asm.names,
        shaft_names=tuple(s.name for s in net.shafts), element_names=names,
        source_names=tuple(s.name for s in net.sources), t=t, q=q, omega=w, alpha=A,
        shaft_torque=shaft, source_torque=U[:, :ns], element_state=modes,
        slip=slip, element_torque=torque, tst=tst, tint=tint, normal_force=F,
        mu_data=FrictionMu(slip, plan),
        energy=energy, events=tuple(events), meta=meta)


@functools.cache
def _gauss4() -> tuple[np.ndarray, np.ndarray]:
    """The 4-point Gauss-Legendre nodes and weights on [0, 1] (computed once: ``leggauss``
    solves an eigenproblem: ~0.1 ms, measured, a sixth of the Fig 4 run's result)."""
    x, wts = np.polynomial.legendre.leggauss(4)
    return 0.5 * (x + 1.0), 0.5 * wts


def energy_terms(asm: Assembly, rec: Recording, A: np.ndarray) -> EnergyTerms:
    """Exact-in-time bookkeeping of the inputs as held (the quadratic hold through each step's
    u0, u_mid, u1), with Hermite speeds, by 4-point Gauss quadrature per step: one compiled pass
    over the steps (:func:`_energy_pass`)."""
    net = asm.network
    gx, gw = _gauss4()
    src = np.array([net.index(s.node) for s in net.sources], dtype=np.int64)
    side_a, side_b = _pairs(net.index, [(e.a, e.b) for e in net.frictions])
    # the cubic Hermite basis at the nodes (h00, h10, h01, h11 per row)
    hb = np.array([(2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x, -2 * x**3 + 3 * x**2,
                    x**3 - x**2) for x in gx])
    N = len(rec.t)
    out = np.empty((6, N))
    _energy_pass(np.ascontiguousarray(rec.t), np.ascontiguousarray(rec.q),
                 np.ascontiguousarray(rec.omega), np.ascontiguousarray(rec.U),
                 np.ascontiguousarray(rec.UM), np.ascontiguousarray(rec.modes),
                 np.ascontiguousarray(A), asm.J, asm.K, asm.C, src, side_a, side_b, gx, gw, hb, out)
    ke, pe, input_work, visc, fric, lock = out
    return EnergyTerms(ke, pe, input_work, visc, fric, lock)


@jit()
def _stored_energy(q: np.ndarray, w: np.ndarray, J: np.ndarray, K: np.ndarray,
                   out: np.ndarray) -> None:
    """Rows 0 and 1 of ``out``: kinetic 0.5 w J w and potential 0.5 q K q energy per sample."""
    N, n = w.shape
    for i in range(N):
        ke = 0.0
        pe = 0.0
        for a in range(n):
            ke += (w[i, a] * J[a]) * w[i, a]
            kq = 0.0
            for b in range(n):
                kq += q[i, b] * K[b, a]
            pe += kq * q[i, a]
        out[0, i] = 0.5 * ke
        out[1, i] = 0.5 * pe


@jit()
def _energy_pass(t: np.ndarray, q: np.ndarray, w: np.ndarray, U: np.ndarray, UM: np.ndarray,
                 modes: np.ndarray, A: np.ndarray, J: np.ndarray, K: np.ndarray, C: np.ndarray,
                 src: np.ndarray, side_a: np.ndarray, side_b: np.ndarray, gx: np.ndarray,
                 gw: np.ndarray, hb: np.ndarray, out: np.ndarray) -> None:
    """Rows of ``out``: kinetic and potential energy per sample, and the cumulative input work,
    viscous and friction dissipation and lock losses (kinetic-energy jumps at the zero-length
    sample pairs of a transition).

    A step is a pair of consecutive samples with dt > 0; the input over it follows the hold
    through the start sample's u, the end sample's u_mid and u, u(s) = u0 + ub s + uc s^2 with
    ub = 4 um - 3 u0 - u1, uc = 2 (u0 + u1) - 4 um; the speeds are the cubic Hermite
    interpolant of the samples' speeds and accelerations (``hb``: the basis at the nodes ``gx``,
    weights ``gw``). Event samples (dt == 0) carry the
    post-transition inputs. Sums run in a fixed order (not BLAS): the same numbers on every
    machine. Compiled, not whole-array numpy: ~100 array operations over the steps were most of
    the Fig 4 run's result (~0.5 of ~0.8 ms for 500 steps)."""
    N, n = w.shape
    ns = src.shape[0]
    ne = side_a.shape[0]
    m = U.shape[1]
    _stored_energy(q, w, J, K, out)
    ws = np.empty(n)
    us = np.empty(m)
    ub = np.empty(m)
    uc = np.empty(m)
    acc_in = 0.0
    acc_fr = 0.0
    acc_visc = 0.0
    acc_lock = 0.0
    if N:
        out[2, 0] = out[3, 0] = out[4, 0] = out[5, 0] = 0.0
    for s in range(N - 1):
        h = t[s + 1] - t[s]
        p_in = 0.0
        p_fr = 0.0
        p_visc = 0.0
        for c in range(m):  # the step's hold, once (not per node)
            u0 = U[s, c]
            u1 = U[s + 1, c]
            um = UM[s + 1, c]
            ub[c] = 4.0 * um - 3.0 * u0 - u1
            uc[c] = 2.0 * (u0 + u1) - 4.0 * um
        for g in range(gx.shape[0]):
            x = gx[g]
            h00, h10, h01, h11 = hb[g, 0], hb[g, 1], hb[g, 2], hb[g, 3]
            for a in range(n):
                ws[a] = h00 * w[s, a] + h10 * h * A[s, a] + h01 * w[s + 1, a] \
                    + h11 * h * A[s + 1, a]
            for c in range(m):
                us[c] = U[s, c] + ub[c] * x + uc[c] * x * x
            pin = 0.0
            for jj in range(ns):
                pin += us[jj] * ws[src[jj]]
            pfr = 0.0
            for j in range(ne):
                if modes[s, j] == _SLIPPING:
                    ib = side_b[j]
                    rel = ws[side_a[j]] - (ws[ib] if ib >= 0 else 0.0)
                    pfr += us[ns + j] * rel
            pv = 0.0
            for a in range(n):
                cw = 0.0
                for b in range(n):
                    cw += ws[b] * C[b, a]
                pv += cw * ws[a]
            p_in += gw[g] * pin
            p_fr += gw[g] * pfr
            p_visc += gw[g] * pv
        acc_in += p_in * h
        acc_fr += p_fr * h
        acc_visc += p_visc * h
        if h == 0.0:
            acc_lock += out[0, s] - out[0, s + 1] + out[1, s] - out[1, s + 1]
        out[2, s + 1] = acc_in
        out[3, s + 1] = acc_visc
        out[4, s + 1] = acc_fr
        out[5, s + 1] = acc_lock
