"""The atlas worker's metric trace straight from the simulator's recorded rows.

``trace_from_result(sim.result(energy=False), roles, area, only_roles=True)`` builds the whole
:class:`~clutch_rig.result.SimulationResult` (every shaft torque, the normal forces, the
deferred mu's copies) and then takes the few columns the metrics read.  :func:`recorded_trace`
builds only those, in one compiled pass over the rows: the times, every element's mode (all of
them: the lock configuration of a sample is coded from every element), the oncoming element's
slip, torque, holding torque and Tint (the off-going element's samples are not read by any
metric: its events are, and the trace names it), the output shaft's torque, and the state and
inputs the accelerations are computed from.  The accelerations are
:func:`clutch_rig.physics.recording.accelerations` itself on the same contiguous copies of the
state and inputs, asked for the hub's and the wheels' columns only (its sums have a fixed
order, so a column has the result's values whichever others are computed), so every array of
the trace has the values of the result's bit for bit by construction, not by a property of
the BLAS; each formula of the pass is the result assembly's (``_fill``) with the same operands
in the same order.  Measured, 17 Dec 2026 (a 2.5 s 13-DOF shift, medians of 200):
~0.5 ms less CPU than the result and its trace, and ~2.5 MB less written per point; without
the off-going element's samples (17 Dec, the pass alone, caches flushed, medians of 40)
1.81-1.87 -> 1.56-1.60 ms.

It reads the recording's row layout ``[t, X (2n), u (m), u_mid (m), modes (ne), F (ne), tst
(ne), tint (ne)]`` (``physics/recording.py``) through ``Simulator.recorded_rows()``; when
the rows do not have that width, or the engine or the recording module no longer have what it
reads, it returns None and the worker takes the result's trace instead (the same values,
slower).  ``tests/atlas/test_point_parts.py`` checks
that it is taken and equal for shifts and 4-DOF runs, so a layout change cannot pass unseen.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..metrics import ElementTrace, Roles, Trace, TraceEvent, _mean_columns
from ..physics.jit import jit
from ..physics.recording import accelerations, element_slip, element_torque, row_state

__all__ = ["recorded_trace"]


@jit(refcount=False)
def _pass(rows: np.ndarray, n: int, m: int, ne: int, ns: int, keep: np.ndarray,
          el_a: np.ndarray, el_b: np.ndarray, sh_a: int, sh_b: int, sh_k: float, sh_c: float,
          t: np.ndarray, X: np.ndarray, U: np.ndarray, code: np.ndarray, state: np.ndarray,
          slip: np.ndarray, torque: np.ndarray, tst: np.ndarray, tint: np.ndarray,
          shaft: np.ndarray) -> None:
    """One pass over the rows: ``t``, ``X`` = [q, omega], ``U``, the configuration code
    sum_j mode_j 4^j over every element; for the elements ``keep`` (row k of the per-element
    outputs: element keep[k], with its a / b coordinates ``el_a`` / ``el_b``, -1: no b side) the
    mode, slip wa - wb, torque (Tint stuck, u slipping, 0 open), Tst and Tint; the shaft torque
    k (qa - qb) + c (wa - wb) when ``shaft`` has rows (``sh_b`` -1: no b side).  The result
    assembly's own row and element formulas (``physics.recording``: ``row_state``,
    ``element_slip``, ``element_torque``), so the same values."""
    n2 = 2 * n
    o = 1 + n2 + 2 * m
    with_shaft = shaft.shape[0] > 0
    for i in range(rows.shape[0]):
        r = rows[i]
        t[i] = r[0]
        row_state(r, n2, m, X, U, i)
        if with_shaft:
            dq = X[i, sh_a] - X[i, sh_b] if sh_b >= 0 else X[i, sh_a]
            dw = X[i, n + sh_a] - X[i, n + sh_b] if sh_b >= 0 else X[i, n + sh_a]
            shaft[i] = sh_k * dq + sh_c * dw
        c = 0
        p = 1
        for j in range(ne):
            c += int(np.int8(round(r[o + j]))) * p
            p *= 4
        code[i] = c
        for kk in range(keep.shape[0]):
            j = keep[kk]
            md = np.int8(round(r[o + j]))
            state[kk, i] = md
            tst[kk, i] = r[o + 2 * ne + j]
            ti = r[o + 3 * ne + j]
            tint[kk, i] = ti
            slip[kk, i] = element_slip(X, i, n, el_a[kk], el_b[kk])
            torque[kk, i] = element_torque(md, ti, U[i, ns + j])


def _rows_of(sim: Any) -> np.ndarray | None:
    """The simulator's recorded rows (``Simulator.recorded_rows``), None when it has none."""
    rows = getattr(sim, "recorded_rows", None)
    if rows is None:
        return None
    out = rows()
    return out if isinstance(out, np.ndarray) and out.ndim == 2 else None


def recorded_trace(sim: Any, roles: Roles, area: float | None) -> Trace | None:
    """``trace_from_result(sim.result(energy=False), roles, area, only_roles=True)`` of a
    recorded :class:`~clutch_rig.engine.Simulator` but the off-going element's samples, built
    from its rows (module docstring); None when the rows are not in the layout read here."""
    rows = _rows_of(sim)
    asm = getattr(sim, "asm", None)
    if rows is None or asm is None:
        return None
    net = asm.network
    n, m, ns = asm.n, asm.m, asm.n_sources
    names = tuple(e.name for e in net.frictions)
    ne, N = len(names), len(rows)
    if rows.shape[1] != 1 + 2 * n + 2 * m + 4 * ne:
        return None
    from ..errors import ConfigError

    # the oncoming element's samples only: the metrics read the off-going element's events
    # (by its name), never its samples
    keep = [j for j, nm in enumerate(names) if nm == roles.oncoming]
    if not keep:
        raise ConfigError(f"oncoming element {roles.oncoming!r} not in the result "
                          f"(elements: {list(names)})")
    idx = net.index
    el_a = np.array([idx(net.frictions[j].a) for j in keep], dtype=np.int64)
    el_b = np.array([-1 if net.frictions[j].b is None else idx(net.frictions[j].b)
                     for j in keep], dtype=np.int64)
    shafts = [s.name for s in net.shafts]
    sh = net.shafts[shafts.index(roles.output_shaft)] if roles.output_shaft in shafts else None
    t, X, U = np.empty(N), np.empty((N, 2 * n)), np.empty((N, m))
    code = np.empty(N, dtype=np.int64)
    state = np.empty((len(keep), N), dtype=np.int64)
    slip, torque, tst, tint = (np.empty((len(keep), N)) for _ in range(4))
    shaft = np.empty(N if sh is not None else 0)
    _pass(np.ascontiguousarray(rows), n, m, ne, ns, np.array(keep, dtype=np.int64), el_a, el_b,
          -1 if sh is None else idx(sh.a), -1 if sh is None or sh.b is None else idx(sh.b),
          0.0 if sh is None else float(sh.k), 0.0 if sh is None else float(sh.c),
          t, X, U, code, state, slip, torque, tst, tint, shaft)
    # the accelerations of the coordinates the metrics read only (the hub's, the wheels'):
    # the same values as the result's columns of them (:func:`accelerations`)
    coords = asm.names
    hub_cols = [coords.index(roles.hub)] if roles.hub in coords else []
    wheel_cols = ([coords.index(w) for w in roles.wheels if w in coords]
                  if roles.wheel_radius is not None else [])
    A = accelerations(asm, names, X, U, code, hub_cols + wheel_cols)
    hub = A[:, 0] if hub_cols else None
    veh = None
    if wheel_cols:
        veh = roles.wheel_radius * _mean_columns(A, list(range(len(hub_cols), A.shape[1])))
    els = {names[j]: ElementTrace(t, state[k], slip[k], torque[k], tst[k], tint[k])
           for k, j in enumerate(keep)}
    events = tuple(TraceEvent(float(e.time), e.element, e.kind, float(e.tint), float(e.tst))
                   for e in sim.events)
    return Trace(t, shaft if sh is not None else None, veh, hub, els, events, roles.oncoming,
                 roles.offgoing if roles.offgoing in names else None,
                 area if area is not None else roles.friction_area)
