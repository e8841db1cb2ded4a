"""The inputs of a network encoded as plain arrays for the compiled kernel (:mod:`.kernel`).

What the kernel evaluates per step, read from the public fields of the model classes:

* time profiles (``clutch_rig.profiles``: Constant, PiecewiseLinear, Ramp, Sine, Burst, Step,
  Fluctuation, Sum, Clip, nested in any way) as post-order programs over a small value stack;
* clamped linear tables (PiecewiseLinear, ``TabulatedMu``, ``SpeedTable`` -- the tabulated torque
  converter) as the one table type :class:`~clutch_rig.model.table.Table`: its public rows xs,
  ys, dy, dx concatenated in ``tab``;
* friction laws (ConstantMu, LinearMu, TabulatedMu), capacities (ClutchGeometry factor
  Ns Rm, CoefficientGeometry cgeo; BandGeometry radius, wrap angle, energizing direction) and
  the holding-torque coefficients of mu_static = max(static mu, mu(0));
* torque sources: fixed (constant or overridden: gain x value), speed table, time program.

A model the encoding does not know is refused with a :class:`~clutch_rig.errors.ConfigError`
naming it; there is no slower evaluation path beside the kernel. Overrides change a row in place
(``override_source`` / ``override_element``), so a command per step costs O(1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..assembly import Assembly
from ..errors import ConfigError
from ..friction import (
    BandGeometry,
    ClutchGeometry,
    CoefficientGeometry,
    ConstantMu,
    LinearMu,
    TabulatedMu,
)
from ..model.table import Table
from ..network import SpeedTable
from ..profiles import Burst, Clip, Constant, Fluctuation, PiecewiseLinear, Ramp, Sine, Step, Sum
from . import kernel as kn

__all__ = ["InputPlan"]


class _Builder:
    def __init__(self) -> None:
        self.ops: list[tuple[int, int, tuple[float, ...]]] = []
        self.tab: list[list[float]] = [[], [], [], []]
        self.depth = 1

    def table(self, t: Table) -> tuple[int, int]:
        """Append a model object's :class:`~clutch_rig.model.table.Table` (validated, with its
        differences, when the object was made); its offset and length."""
        off = len(self.tab[0])
        for row, vals in zip(self.tab, (t.xs, t.ys, t.dy, t.dx), strict=True):
            row.extend(vals)
        # the first dy entry (no interval's: 0) holds the scale of kernel.lookup's uniform-grid
        # guess, (n - 1) / (x_last - x_first); 0 (a guess of the first interval) where there is
        # none or it would overflow
        span = t.xs[-1] - t.xs[0]
        scale = (len(t.xs) - 1) / span if span > 0.0 else 0.0
        self.tab[2][off] = scale if math.isfinite(scale) else 0.0
        return off, len(t.xs)

    def program(self, profile: Any, where: str) -> tuple[int, int]:
        start = len(self.ops)
        self._emit(profile, where, 0)
        return start, len(self.ops) - start

    def _emit(self, p: Any, where: str, sp: int) -> int:
        """Append the ops of ``p``; returns the stack height after it (sp + 1)."""
        t = type(p)
        if t is Constant:
            self.ops.append((kn.OP_CONST, 0, (float(p.value),)))
        elif t is PiecewiseLinear:
            off, ln = self.table(p.table)
            self.ops.append((kn.OP_TABLE, off, (float(ln),)))
        elif t is Ramp:
            self.ops.append((kn.OP_RAMP, 0, (p.t0, p.t1, p.v0, p.v1)))
        elif t is Sine:
            self.ops.append((kn.OP_SINE, 0, (p.amplitude, p.frequency, p.phase, p.offset,
                                            p.t_start)))
        elif t is Burst:
            self.ops.append((kn.OP_BURST, 0, (p.amplitude, p.frequency, p.t0, p.duration,
                                             p.phase)))
        elif t is Step:
            self.ops.append((kn.OP_STEP, 0, (p.time, p.before, p.after)))
        elif t is Clip:
            self._emit(p.of, where, sp)
            self.ops.append((kn.OP_CLIP, 0, (-math.inf if p.lo is None else p.lo,
                                             math.inf if p.hi is None else p.hi)))
        elif t is Fluctuation:
            self._emit(p.base, where, sp)
            self.ops.append((kn.OP_FLUCT, 0, (p.amplitude_pct, p.frequency, p.phase,
                                             p.t_start)))
        elif t is Sum:
            if not p.terms:
                raise ConfigError(f"{where}: a sum profile needs at least one term")
            for i, term in enumerate(p.terms):
                self._emit(term, where, sp + i)
            self.ops.append((kn.OP_SUM, len(p.terms), ()))
        else:
            raise ConfigError(f"{where}: profile type {t.__name__} is not supported by the "
                              "engine (known: Constant, PiecewiseLinear, Ramp, Sine, Burst, "
                              "Step, Fluctuation, Sum, Clip)")
        self.depth = max(self.depth, sp + 1)
        return sp + 1

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = max(len(self.ops), 1)
        prog_i = np.zeros((n, 2), dtype=np.int64)
        prog_f = np.zeros((n, kn.PROG_NF))
        for k, (op, arg, vals) in enumerate(self.ops):
            prog_i[k] = (op, arg)
            prog_f[k, :len(vals)] = vals
        tab = np.array(self.tab, dtype=float) if self.tab[0] else np.zeros((4, 1))
        return np.ascontiguousarray(tab), prog_i, prog_f


class InputPlan:
    """Encoded inputs of an assembled network (see the module docstring).

    ``rows``: the coordinates whose speeds the inputs can depend on, in the order of the
    kernel's predicted-speed vector: the speed-table sources' nodes first (every step reads
    them), then each friction element's sides (read only while it slides), so that the speeds
    one set of modes needs are a leading part of the vector and the kernel predicts only that
    part (:meth:`predicted_rows`). In the vector the speed of row i at the step end is entry
    2i and at the midpoint 2i + 1."""

    def __init__(self, asm: Assembly) -> None:
        net = asm.network
        ns, ne = len(net.sources), len(net.frictions)
        idx = net.index
        order: dict[int, int] = {}  # node -> row (first need first)
        for s in net.sources:
            if isinstance(s.model, SpeedTable):
                order.setdefault(idx(s.node), len(order))
        self._src_need = len(order)
        self._el_need: list[int] = []
        for e in net.frictions:
            order.setdefault(idx(e.a), len(order))
            if e.b is not None:
                order.setdefault(idx(e.b), len(order))
            self._el_need.append(1 + max(order[idx(e.a)],
                                         -1 if e.b is None else order[idx(e.b)]))
        self.rows: tuple[int, ...] = tuple(order)
        pos = order  # node -> its row in the predicted-speed vector
        self.speed_sources = self._src_need > 0
        b = _Builder()
        el_i = np.full((ne, kn.E_NI), -1, dtype=np.int64)
        el_f = np.zeros((ne, kn.EF_NF))
        self.areas: list[float] = []
        for j, e in enumerate(net.frictions):
            where = f"friction element {e.name!r}"
            ia = idx(e.a)
            ib = -1 if e.b is None else idx(e.b)
            el_i[j, kn.E_IA], el_i[j, kn.E_IB] = ia, ib
            el_i[j, kn.E_XA], el_i[j, kn.E_XB] = asm.n + ia, (asm.n + ib if ib >= 0 else -1)
            el_i[j, kn.E_COL] = ns + j
            el_i[j, kn.E_PA] = 2 * pos[ia]
            el_i[j, kn.E_PB] = 2 * pos[ib] if ib >= 0 else -1
            el_i[j, kn.E_QA] = 2 * pos[ia] + 1
            el_i[j, kn.E_QB] = 2 * pos[ib] + 1 if ib >= 0 else -1
            self._friction(b, el_i, el_f, j, e.friction, where)
            mu_s = max(e.static_mu, e.friction(0.0))
            el_f[j, kn.EF_MU_S] = mu_s
            self._geometry(el_i, el_f, j, e.geometry, mu_s, where)
            area = 1.0 if e.area is None else float(e.area)
            self.areas.append(area)
            el_f[j, kn.EF_AREA] = area
            if type(e.normal_force) is Constant:
                el_i[j, kn.E_PROG], el_i[j, kn.E_PROG_LEN] = 0, 0
                el_f[j, kn.EF_F_CONST] = e.normal_force.value * area
            else:
                el_i[j, kn.E_PROG], el_i[j, kn.E_PROG_LEN] = b.program(e.normal_force, where)
        src_i = np.full((ns, kn.S_NI), -1, dtype=np.int64)
        src_f = np.zeros((ns, kn.S_NF))
        for j, s in enumerate(net.sources):
            src_f[j, kn.SF_GAIN] = s.gain
            model = s.model
            if type(model) is SpeedTable:
                src_i[j, kn.S_KIND] = kn.SRC_SPEED
                src_i[j, kn.S_POS] = 2 * pos[idx(s.node)]
                src_i[j, kn.S_POSM] = 2 * pos[idx(s.node)] + 1
                src_i[j, kn.S_TAB], src_i[j, kn.S_TAB_LEN] = b.table(model.table)
            elif type(model) is Constant:
                src_i[j, kn.S_KIND] = kn.SRC_FIXED
                src_f[j, kn.SF_BASE] = s.gain * model.value
            else:
                src_i[j, kn.S_KIND] = kn.SRC_TIME
                src_i[j, kn.S_PROG], src_i[j, kn.S_PROG_LEN] = b.program(
                    model, f"torque source {s.name!r}")
        self.tab, self.prog_i, self.prog_f = b.arrays()
        self.stack = b.depth
        self.el_i, self.el_f, self.src_i, self.src_f = el_i, el_f, src_i, src_f
        # the rows as built (the overrides change copies of these in place)
        self._el_base = (el_i.copy(), el_f.copy())
        self._src_base = (src_i.copy(), src_f.copy())
        # which rows hold an override now: a new value for one of them is then one store (the
        # real-time node sets one or two every period)
        self._el_fixed = [False] * len(el_i)
        self._src_fixed = [False] * len(src_i)

    def predicted_rows(self, sliding: Sequence[bool]) -> int:
        """How many entries of the predicted-speed vector the kernel computes when the elements
        slide as in ``sliding`` (per element): the leading rows the speed-table sources and the
        sliding elements read, end and midpoint, padded to a multiple of 8 (the kernel's
        vector width, see :func:`~.kernel.y_layout`). Only those are read (``eval_inputs``
        reads an element's speeds only while it slides), so the others need not be formed:
        each predicted entry is its own sum, the same with or without the others."""
        need = self._src_need
        for j, s in enumerate(sliding):
            if s:
                need = max(need, self._el_need[j])
        return -(-2 * need // 8) * 8

    @staticmethod
    def _friction(b: _Builder, el_i: np.ndarray, el_f: np.ndarray, j: int, f: Any,
                  where: str) -> None:
        t = type(f)
        if t is ConstantMu:
            el_i[j, kn.E_MU_KIND] = kn.MU_CONST
            el_f[j, kn.EF_MU_A] = f.mu
        elif t is LinearMu:
            el_i[j, kn.E_MU_KIND] = kn.MU_LINEAR
            el_f[j, kn.EF_MU_A], el_f[j, kn.EF_MU_B] = f.mu0, f.slope
        elif t is TabulatedMu:
            el_i[j, kn.E_MU_KIND] = kn.MU_TABLE
            el_i[j, kn.E_MU_TAB], el_i[j, kn.E_MU_LEN] = b.table(f.table)
        else:
            raise ConfigError(f"{where}: friction model {t.__name__} is not supported by the "
                              "engine (known: ConstantMu, LinearMu, TabulatedMu)")

    @staticmethod
    def _geometry(el_i: np.ndarray, el_f: np.ndarray, j: int, g: Any, mu_s: float,
                  where: str) -> None:
        t = type(g)
        if t is ClutchGeometry or t is CoefficientGeometry:
            cf = g.surfaces * g.mean_radius if t is ClutchGeometry else g.cgeo
            el_i[j, kn.E_GEOM] = kn.GEOM_CLUTCH
            el_f[j, kn.EF_CF] = cf
            el_f[j, kn.EF_HOLD_E], el_f[j, kn.EF_HOLD_A] = 0.0, cf * mu_s
        elif t is BandGeometry:
            el_i[j, kn.E_GEOM] = kn.GEOM_BAND
            el_f[j, kn.EF_BAND_R], el_f[j, kn.EF_BAND_BETA] = g.radius, g.wrap_angle
            el_f[j, kn.EF_BAND_E] = g.energizing_direction
            el_f[j, kn.EF_HOLD_E], el_f[j, kn.EF_HOLD_A] = g.energizing_direction, g.radius
            el_f[j, kn.EF_HOLD_EP] = math.exp(mu_s * g.wrap_angle) - 1.0
            el_f[j, kn.EF_HOLD_EM] = 1.0 - math.exp(-mu_s * g.wrap_angle)
        else:
            raise ConfigError(f"{where}: geometry {t.__name__} is not supported by the engine "
                              "(known: ClutchGeometry, CoefficientGeometry, BandGeometry)")

    def override_source(self, j: int, value: float | None) -> None:
        """Source ``j`` fixed at gain x value from now on (None: its model again)."""
        if value is not None and self._src_fixed[j]:  # the row is already an override's
            self.src_f[j, kn.SF_BASE] = self.src_f[j, kn.SF_GAIN] * value
            return
        bi, bf = self._src_base
        self.src_i[j] = bi[j]
        self.src_f[j] = bf[j]
        self._src_fixed[j] = value is not None
        if value is not None:
            self.src_i[j, kn.S_KIND] = kn.SRC_FIXED
            self.src_f[j, kn.SF_BASE] = self.src_f[j, kn.SF_GAIN] * value

    def override_element(self, j: int, value: float | None) -> None:
        """Element ``j``'s normal force (or pressure, x area) fixed from now on (None: its
        profile again)."""
        if value is not None and self._el_fixed[j]:  # the row is already an override's
            self.el_f[j, kn.EF_F_CONST] = value * self.areas[j]
            return
        bi, bf = self._el_base
        self.el_i[j] = bi[j]
        self.el_f[j] = bf[j]
        self._el_fixed[j] = value is not None
        if value is not None:
            self.el_i[j, kn.E_PROG_LEN] = 0
            self.el_f[j, kn.EF_F_CONST] = value * self.areas[j]
