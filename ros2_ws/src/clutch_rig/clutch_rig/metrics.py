"""Shift-quality metrics from a simulation result or a recorded bag (no plotting).

Every metric is a pure function of a neutral :class:`Trace` (time arrays of the signals it needs);
:func:`trace_from_result` and :func:`trace_from_bag` build that record from a
:class:`~clutch_rig.result.SimulationResult` and from an MCAP bag of the rig, so both sources go
through the same functions.  :func:`shift_metrics` evaluates all of them into one flat mapping of
floats (NaN when a metric is undefined, e.g. no lock-up).  The formulas are in ``docs/metrics.md``.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ConfigError
from .result import SimulationResult
from .state import ClutchState, EventKind, states_from_msg_codes

__all__ = [
    "AT13_ROLES",
    "FOURDOF_ROLES",
    "METRIC_NAMES",
    "ElementTrace",
    "MetricOptions",
    "Roles",
    "Trace",
    "TraceEvent",
    "dominant_frequency",
    "energy_metrics",
    "forced_amplitude",
    "friction_area",
    "jerk_metrics",
    "judder_metrics",
    "roles_for",
    "shift_metrics",
    "shift_timing",
    "stick_slip_metrics",
    "torque_dip_metrics",
    "trace_from_bag",
    "trace_from_bag_data",
    "trace_from_result",
]

OPEN, SLIPPING, STUCK = ClutchState.OPEN, ClutchState.SLIPPING, ClutchState.STUCK
NAN = math.nan


# ------------------------------------------------------------------------ records ------------

@dataclass(frozen=True)
class ElementTrace:
    """One friction element's samples (``state``: :class:`~clutch_rig.state.ClutchState` codes)."""

    t: np.ndarray       # s
    state: np.ndarray   # ClutchState codes
    slip: np.ndarray    # rad/s, w_a - w_b
    torque: np.ndarray  # Nm, transmitted a -> b
    tst: np.ndarray     # Nm, holding torque
    tint: np.ndarray    # Nm, shearing / constraint torque while stuck (NaN otherwise)


@dataclass(frozen=True)
class TraceEvent:
    time: float
    element: str
    kind: EventKind
    tint: float
    tst: float


@dataclass(frozen=True)
class Trace:
    """The signals the metrics read; any driveline signal may be None (its metrics are NaN)."""

    t: np.ndarray                        # s, time of the driveline samples below
    output_torque: np.ndarray | None     # Nm, output-shaft torque
    vehicle_accel: np.ndarray | None     # m/s^2, tyre radius x mean wheel angular acceleration
    hub_accel: np.ndarray | None         # rad/s^2, the oncoming clutch's hub
    elements: Mapping[str, ElementTrace]
    events: tuple[TraceEvent, ...]
    oncoming: str                        # the element that engages (C1; the 4-DOF clutch)
    offgoing: str | None = None          # the element that releases (B1), if any
    friction_area: float | None = None   # m^2, total friction area of the oncoming element


@dataclass(frozen=True)
class Roles:
    """Which names of a network play which part in the metrics."""

    oncoming: str = "C1"
    offgoing: str | None = "B1"
    output_shaft: str | None = "k5"
    hub: str | None = "c1_hub"
    wheels: tuple[str, ...] = ("right_wheel", "left_wheel")
    wheel_radius: float | None = 0.31   # m (at13.yaml r_w)
    friction_area: float | None = None  # m^2 (None: from the network where it gives one)


#: the 13-DOF powertrain (configs/at13.yaml names); friction area from the C1 geometry
AT13_ROLES = Roles()
#: the 4-DOF rig: no off-going element, k2 carries the driveline torque, no tyre radius
FOURDOF_ROLES = Roles(oncoming="clutch", offgoing=None, output_shaft="k2", hub="hub",
                      wheels=("driveline",), wheel_radius=None)


def roles_for(network_name: str) -> Roles:
    if network_name == "at13":
        return AT13_ROLES
    if network_name == "fourdof":
        return FOURDOF_ROLES
    raise ConfigError(f"no metric roles for network {network_name!r} (known: at13, fourdof)")


@dataclass(frozen=True)
class MetricOptions:
    """pre_window: s before the engagement start averaged for the pre-shift output torque;
    settle: s after lock-up that still belong to the shift window (lock-up transient);
    judder_window: s after lock-up analysed for post-lock judder;
    forcing_hz: frequency of a pressure oscillation, for the forced hub-acceleration amplitude;
    burst_gap: s without a transition after a lock that ends the main stick-slip burst."""

    pre_window: float = 0.05
    settle: float = 0.1
    judder_window: float = 0.3
    forcing_hz: float | None = None
    burst_gap: float = 0.03

    def __post_init__(self) -> None:
        for name in ("pre_window", "settle", "judder_window", "burst_gap"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"metric option {name} must be > 0 (got {v})")
        if self.forcing_hz is not None and not (self.forcing_hz > 0):
            raise ConfigError(f"metric option forcing_hz must be > 0 (got {self.forcing_hz})")


# ------------------------------------------------------------------------ adapters -----------

def friction_area(geometry: object) -> float | None:
    """Total friction area Ns pi (ro^2 - ri^2) of a multiplate clutch; None for a band (its
    width is not part of the model)."""
    ro, ri, ns = (getattr(geometry, k, None) for k in ("ro", "ri", "surfaces"))
    if ro is None or ri is None or ns is None:
        return None
    return float(ns) * math.pi * (float(ro) ** 2 - float(ri) ** 2)


def _events_from_result(result: SimulationResult) -> tuple[TraceEvent, ...]:
    return tuple(TraceEvent(float(e.time), e.element, e.kind, float(e.tint), float(e.tst))
                 for e in result.events)


def trace_from_result(result: SimulationResult, roles: Roles | None = None,
                      area: float | None = None, only_roles: bool = False) -> Trace:
    """The metric record of a recorded run (``area``: friction area of the oncoming element,
    else ``roles.friction_area``).  ``only_roles``: only the oncoming and off-going elements'
    traces (all :func:`shift_metrics` reads), not every element's."""
    r = roles or roles_for(result.network_name)
    keep = {r.oncoming, r.offgoing} if only_roles else None
    els = {name: ElementTrace(result.t, result.element_state[:, j].astype(int),
                              result.slip[:, j], result.element_torque[:, j], result.tst[:, j],
                              result.tint[:, j])
           for j, name in enumerate(result.element_names) if keep is None or name in keep}
    if r.oncoming not in els:
        raise ConfigError(f"oncoming element {r.oncoming!r} not in the result "
                          f"(elements: {list(result.element_names)})")
    out = (result.shaft_torque[:, result.shaft(r.output_shaft)]
           if r.output_shaft in result.shaft_names else None)
    hub = result.alpha[:, result.coord(r.hub)] if r.hub in result.coordinate_names else None
    veh = None
    wheels = [w for w in r.wheels if w in result.coordinate_names]
    if r.wheel_radius is not None and wheels:
        veh = r.wheel_radius * _mean_columns(result.alpha, [result.coord(w) for w in wheels])
    return Trace(result.t, out, veh, hub, els, _events_from_result(result), r.oncoming,
                 r.offgoing if r.offgoing in els else None,
                 area if area is not None else r.friction_area)


def _mean_columns(a: np.ndarray, cols: Sequence[int]) -> np.ndarray:
    """``np.mean([a[:, c] for c in cols], axis=0)`` without stacking the columns first: for
    one or two columns the same operations numpy's mean does over the stack (the row sum
    a + b, then the division by the count), so the same values bit for bit."""
    if len(cols) == 1:
        return a[:, cols[0]] / 1
    if len(cols) == 2:
        return (a[:, cols[0]] + a[:, cols[1]]) / 2
    return np.mean([a[:, c] for c in cols], axis=0)


def trace_from_bag(path: str | os.PathLike[str], roles: Roles = AT13_ROLES,
                   area: float | None = None) -> Trace:
    """The metric record of a rig bag: PowertrainState (shaft torques, accelerations),
    FrictionElementStates and StickSlipEvent messages (events derived from the element states
    when the bag has none), read by :mod:`clutch_rig.bag.analyze` with the independent decoder."""
    from .bag import analyze

    return trace_from_bag_data(analyze.load(path), roles, area, where=str(path))


def trace_from_bag_data(d: Any, roles: Roles = AT13_ROLES, area: float | None = None,
                        where: str = "bag") -> Trace:
    """:func:`trace_from_bag` of a bag already read by :func:`clutch_rig.bag.analyze.load`."""
    from .bag import analyze

    path = where
    if roles.oncoming not in d.elements:
        raise ConfigError(f"{path}: no FrictionElementStates for {roles.oncoming!r} "
                          f"(elements in bag: {sorted(d.elements)})")
    els = {}
    for name, rows in d.elements.items():
        st = states_from_msg_codes(rows["state"])
        tint = np.where(st == STUCK, rows["shearing_torque"], np.nan)
        els[name] = ElementTrace(d.fe_t, st, rows["slip_speed"], rows["transmitted_torque"],
                                 rows["holding_torque"], tint)
    evs, _source = analyze.events_or_derived(d)
    events = tuple(TraceEvent(float(e["sim_time"]), str(e["element"]), EventKind(e["kind"]),
                              float(e["shearing_torque"]), float(e["holding_torque"]))
                   for e in evs)
    out = (d.torque[:, d.shafts.index(roles.output_shaft)]
           if roles.output_shaft in d.shafts and d.t.size else None)
    hub = (d.acceleration[:, d.coordinates.index(roles.hub)]
           if roles.hub in d.coordinates and d.t.size else None)
    veh = None
    wheels = [w for w in roles.wheels if w in d.coordinates]
    if roles.wheel_radius is not None and wheels and d.t.size:
        veh = roles.wheel_radius * np.mean(
            [d.acceleration[:, d.coordinates.index(w)] for w in wheels], axis=0)
    return Trace(d.t, out, veh, hub, els, events, roles.oncoming,
                 roles.offgoing if roles.offgoing in els else None,
                 area if area is not None else roles.friction_area)


# ------------------------------------------------------------------------ helpers ------------

def _window(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return (t >= t0) & (t <= t1)


def _distinct(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The finite samples with event duplicates dropped (the first of equal times kept):
    ``np.unique(t, return_index=True)``'s samples, without its sort when ``t`` is already
    non-decreasing (a recorded result's always is)."""
    ok = np.isfinite(t) & np.isfinite(y)
    if not ok.all():
        t, y = t[ok], y[ok]
    if t.size > 1 and not (t[1:] < t[:-1]).any():
        keep = np.empty(t.size, dtype=bool)
        keep[0] = True
        np.not_equal(t[1:], t[:-1], out=keep[1:])
        return t[keep], y[keep]
    t, iu = np.unique(t, return_index=True)
    return t, y[iu]


def _grid(t: np.ndarray) -> tuple[np.ndarray, float]:
    """Uniform grid t[0] + h k over the distinct sorted times ``t``, h their median step."""
    h = float(np.median(np.diff(t)))
    n = math.floor((t[-1] - t[0]) / h + 1e-9) + 1
    return t[0] + h * np.arange(n), h


def _uniform(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Resample onto a uniform grid of the median sample step (event duplicates dropped)."""
    t, y = _distinct(t, y)
    if t.size < 3:
        return t, y, NAN
    tu, h = _grid(t)
    return tu, np.interp(tu, t, y), h


def _of(events: Sequence[TraceEvent], element: str, *kinds: EventKind) -> list[TraceEvent]:
    return [e for e in events if e.element == element and (not kinds or e.kind in kinds)]


# ------------------------------------------------------------------------ metrics ------------

def shift_timing(tr: Trace) -> dict[str, float]:
    """Engagement start (torque-phase start), inertia-phase start, first lock and lock-up of the
    oncoming element; shift time and the phase durations (docs/metrics.md §1)."""
    el = tr.elements[tr.oncoming]
    closes = _of(tr.events, tr.oncoming, EventKind.CLOSE)
    if closes:
        t_start = closes[0].time
    else:
        active = np.nonzero(el.state != OPEN)[0]
        t_start = float(el.t[active[0]]) if active.size else NAN
    t_inertia = NAN
    if tr.offgoing is not None:
        after = [e for e in _of(tr.events, tr.offgoing)
                 if not math.isfinite(t_start) or e.time >= t_start]
        t_inertia = next((e.time for e in after if (e.kind == EventKind.BREAK_AWAY
                                                    and e.tint > 0)
                          or e.kind == EventKind.OPEN), NAN)
    locks = _of(tr.events, tr.oncoming, EventKind.LOCK)
    first = locks[0].time if locks else NAN
    last = _of(tr.events, tr.oncoming, EventKind.LOCK, EventKind.BREAK_AWAY,
               EventKind.OPEN)
    lockup = last[-1].time if last and last[-1].kind == EventKind.LOCK else NAN
    return {"engagement_start": t_start, "inertia_phase_start": t_inertia, "first_lock": first,
            "lockup": lockup, "shift_time": lockup - t_start,
            "torque_phase_duration": t_inertia - t_start,
            "inertia_phase_duration": lockup - t_inertia}


def energy_metrics(el: ElementTrace, area: float | None = None) -> dict[str, float]:
    """Dissipated energy E = int T s dt over the slipping samples and the peak slip power
    max T s (docs/metrics.md §2); per unit friction area when ``area`` is given."""
    p = np.where(el.state == SLIPPING, el.torque * el.slip, 0.0)
    p = np.nan_to_num(p, nan=0.0, copy=False)
    e = float(np.trapezoid(p, el.t)) if el.t.size > 1 else 0.0
    pk = float(np.max(p)) if p.size else 0.0
    a = area if area is not None and area > 0 else NAN
    return {"dissipated_energy": e, "peak_slip_power": pk,
            "dissipated_energy_per_area": e / a, "peak_slip_power_per_area": pk / a}


def stick_slip_metrics(el: ElementTrace, events: Sequence[TraceEvent], element: str,
                       burst_gap: float = 0.03) -> dict[str, float]:
    """Locks, break-aways after the first lock, the stick-slip flag and span (final lock - first
    lock while stuck at the end), the main burst's span (first lock to the first lock followed by
    ``burst_gap`` s without a transition), minimum holding margin Tst - |Tint| after the first
    lock (docs/metrics.md §3)."""
    locks = _of(events, element, EventKind.LOCK)
    breaks = _of(events, element, EventKind.BREAK_AWAY)
    if not locks:
        return {"locks": 0.0, "break_aways": 0.0, "stick_slip": 0.0, "stick_slip_span": NAN,
                "stick_slip_burst_span": NAN, "min_holding_margin": NAN}
    first = locks[0].time
    nb = sum(1 for b in breaks if b.time >= first)
    stuck_at_end = el.state.size > 0 and int(el.state[-1]) == STUCK
    span = locks[-1].time - first if stuck_at_end else NAN
    t_last = float(el.t[-1]) if el.t.size else first
    later = [e for e in _of(events, element) if e.time >= first]
    burst = NAN
    for i, e in enumerate(later):
        nxt = later[i + 1].time if i + 1 < len(later) else t_last
        if e.kind == EventKind.LOCK and nxt - e.time >= burst_gap:
            burst = e.time - first
            break
    sel = (el.state == STUCK) & (el.t >= first)
    margin = el.tst[sel] - np.abs(el.tint[sel])
    margin = margin[np.isfinite(margin)]
    return {"locks": float(len(locks)), "break_aways": float(nb),
            "stick_slip": 1.0 if nb > 0 else 0.0, "stick_slip_span": span,
            "stick_slip_burst_span": burst,
            "min_holding_margin": float(np.min(margin)) if margin.size else NAN}


def torque_dip_metrics(t: np.ndarray, torque: np.ndarray, t_start: float, t_end: float,
                       pre_window: float) -> dict[str, float]:
    """Output-shaft torque dip and overshoot relative to the pre-shift level T_pre (mean over
    [t_start - pre_window, t_start); the first sample if there is none), over [t_start, t_end]
    (docs/metrics.md §4)."""
    nan = {"output_torque_pre": NAN, "output_torque_dip": NAN, "output_torque_dip_pct": NAN,
           "output_torque_overshoot": NAN, "output_torque_overshoot_pct": NAN}
    if not (math.isfinite(t_start) and t.size):
        return nan
    pre = (t >= t_start - pre_window) & (t < t_start)
    t_pre = float(np.mean(torque[pre])) if pre.any() else float(torque[0])
    w = _window(t, t_start, t_end)
    if not w.any():
        return nan
    lo, hi = float(np.min(torque[w])), float(np.max(torque[w]))
    dip, over = max(0.0, t_pre - lo), max(0.0, hi - t_pre)
    ref = abs(t_pre) if t_pre != 0 else NAN
    return {"output_torque_pre": t_pre, "output_torque_dip": dip,
            "output_torque_dip_pct": 100.0 * dip / ref, "output_torque_overshoot": over,
            "output_torque_overshoot_pct": 100.0 * over / ref}


def jerk_metrics(t: np.ndarray, accel: np.ndarray, t0: float, t1: float) -> dict[str, float]:
    """Vehicle jerk j = da/dt (central differences on a uniform resampling at the median sample
    step): peak |j| and RMS over [t0, t1] (docs/metrics.md §5)."""
    nan = {"jerk_peak": NAN, "jerk_rms": NAN}
    if not (math.isfinite(t0) and math.isfinite(t1)) or t.size < 3:
        return nan
    td, ad = _distinct(t, accel)
    if td.size < 3:
        return nan
    tu, h = _grid(td)
    if not h > 0:
        return nan
    # the grid points in [t0, t1] (a contiguous run: the grid increases) and one neighbour each
    # side: their central differences are those of the whole resampled signal, bit for bit
    i0, i1 = int(np.searchsorted(tu, t0, "left")), int(np.searchsorted(tu, t1, "right"))
    if i0 >= i1:
        return nan
    a, b = max(i0 - 1, 0), min(i1 + 1, tu.size)
    j = np.gradient(np.interp(tu[a:b], td, ad), h)[i0 - a:i1 - a]
    return {"jerk_peak": float(np.max(np.abs(j))), "jerk_rms": float(np.sqrt(np.mean(j**2)))}


@functools.lru_cache(maxsize=8)
def _hann(n: int) -> np.ndarray:
    """``np.hanning(n)``, kept per length (read-only: shared between calls)."""
    w = np.hanning(n)
    w.flags.writeable = False
    return w


def dominant_frequency(y: np.ndarray, h: float, fmin: float = 1.0) -> float:
    """Frequency of the largest peak above ``fmin`` of the Hann-windowed, zero-padded spectrum,
    refined by a parabola through the log magnitudes of the peak bin and its neighbours."""
    if y.size < 8 or not h > 0:
        return NAN
    w = _hann(y.size)
    nfft = int(2 ** math.ceil(math.log2(max(16 * y.size, 4096))))
    spec = np.abs(np.fft.rfft((y - np.mean(y)) * w, nfft))
    f = np.fft.rfftfreq(nfft, h)
    # f increases (k / (nfft h)): the bins >= fmin are the tail from k0, and the first largest
    # of that tail is the first largest of those bins
    k0 = int(np.searchsorted(f, fmin, "left"))
    if f.size - k0 < 3:
        return NAN
    k = k0 + int(np.argmax(spec[k0:]))
    if 0 < k < spec.size - 1 and spec[k] > 0:
        a, b, c = (math.log(max(spec[i], 1e-300)) for i in (k - 1, k, k + 1))
        den = a - 2 * b + c
        off = 0.5 * (a - c) / den if den != 0 else 0.0
        return float(f[k] + off * (f[1] - f[0]))
    return float(f[k])


def judder_metrics(t: np.ndarray, torque: np.ndarray, t_lock: float, window: float
                   ) -> dict[str, float]:
    """Post-lock judder: peak-to-peak of the linearly detrended output torque over
    [t_lock, t_lock + window] and its dominant frequency (docs/metrics.md §6)."""
    if not math.isfinite(t_lock):
        return {"judder_p2p": NAN, "judder_frequency": NAN}
    w = _window(t, t_lock, t_lock + window)
    tu, yu, h = _uniform(t[w], torque[w])
    if tu.size < 8:
        return {"judder_p2p": NAN, "judder_frequency": NAN}
    osc = yu - np.polyval(np.polyfit(tu - tu[0], yu, 1), tu - tu[0])
    return {"judder_p2p": float(np.max(osc) - np.min(osc)),
            "judder_frequency": dominant_frequency(osc, h)}


def forced_amplitude(t: np.ndarray, y: np.ndarray, f: float, t0: float, t1: float) -> float:
    """Amplitude at frequency ``f`` over [t0, t1]: least-squares fit of
    c0 + c1 t + c2 t^2 + a sin(2 pi f t) + b cos(2 pi f t), amplitude sqrt(a^2 + b^2)
    (docs/metrics.md §7)."""
    if not (math.isfinite(t0) and math.isfinite(t1) and f > 0):
        return NAN
    w = _window(t, t0, t1) & np.isfinite(y)
    tt, yy = np.unique(t[w], return_index=True)
    if tt.size < 8:
        return NAN
    yy = y[w][yy]
    s = tt - tt[0]
    wt = 2.0 * math.pi * f * tt
    basis = np.column_stack([np.ones_like(s), s, s * s, np.sin(wt), np.cos(wt)])
    coef, *_ = np.linalg.lstsq(basis, yy, rcond=None)
    return float(math.hypot(coef[3], coef[4]))


METRIC_NAMES: tuple[str, ...] = (
    "engagement_start", "inertia_phase_start", "first_lock", "lockup", "shift_time",
    "torque_phase_duration", "inertia_phase_duration",
    "dissipated_energy", "peak_slip_power", "dissipated_energy_per_area",
    "peak_slip_power_per_area",
    "locks", "break_aways", "stick_slip", "stick_slip_span", "stick_slip_burst_span",
    "min_holding_margin",
    "output_torque_pre", "output_torque_dip", "output_torque_dip_pct",
    "output_torque_overshoot", "output_torque_overshoot_pct",
    "jerk_peak", "jerk_rms", "judder_p2p", "judder_frequency", "hub_accel_amplitude",
)


def shift_metrics(tr: Trace, options: MetricOptions | None = None) -> dict[str, float]:
    """Every metric of :data:`METRIC_NAMES` (NaN where undefined) -- see docs/metrics.md.

    Shift window: [engagement start, lock-up + settle] (to the end of the trace without a
    lock-up); judder window: [lock-up, lock-up + judder_window]; forced hub-acceleration
    amplitude: [engagement start, first lock) at ``forcing_hz``."""
    o = options or MetricOptions()
    el = tr.elements[tr.oncoming]
    out: dict[str, float] = dict(shift_timing(tr))
    out.update(energy_metrics(el, tr.friction_area))
    out.update(stick_slip_metrics(el, tr.events, tr.oncoming, o.burst_gap))
    t0 = out["engagement_start"]
    t_end_trace = float(tr.t[-1]) if tr.t.size else NAN
    t1 = out["lockup"] + o.settle if math.isfinite(out["lockup"]) else t_end_trace
    if tr.output_torque is not None:
        out.update(torque_dip_metrics(tr.t, tr.output_torque, t0, t1, o.pre_window))
        out.update(judder_metrics(tr.t, tr.output_torque, out["lockup"], o.judder_window))
    else:
        out.update(torque_dip_metrics(np.zeros(0), np.zeros(0), NAN, NAN, o.pre_window))
        out.update(judder_metrics(np.zeros(0), np.zeros(0), NAN, o.judder_window))
    if tr.vehicle_accel is not None:
        out.update(jerk_metrics(tr.t, tr.vehicle_accel, t0, t1))
    else:
        out.update({"jerk_peak": NAN, "jerk_rms": NAN})
    hub = NAN
    if tr.hub_accel is not None and o.forcing_hz is not None:
        t_hub_end = out["first_lock"] if math.isfinite(out["first_lock"]) else t_end_trace
        hub = forced_amplitude(tr.t, tr.hub_accel, o.forcing_hz, t0, t_hub_end)
    out["hub_accel_amplitude"] = hub
    return {k: float(out[k]) for k in METRIC_NAMES}

