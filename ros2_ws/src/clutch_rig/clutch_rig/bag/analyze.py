"""``clutch-rig analyze PATH.mcap --out DIR``: plots and tables of a recorded rig run.

Reads the bag with the independent decoder (mcap + mcap-ros2-support) record by record, so a
bag cut short by a crash is analysed up to its last complete chunk.  Messages are selected by
type, not topic name: ``clutch_msgs/msg/PowertrainState`` (shaft velocities, accelerations,
torques, gear phase), ``FrictionElementStates`` (Tst, Tint, sliding torque, slip speed) and
``StickSlipEvent`` (lock / break-away).

Outputs in DIR:

* ``shaft_velocities.png``, ``shaft_torques.png``;
* ``engagement_<element>.png``: the layout of Crowther et al.'s Figs 18-20 -- sliding, holding
  (Tst) and shearing (Tint) torque with slip speed on a twin axis around the engagement, and a
  zoom around the first lock;
* ``accel_spectra.png``: acceleration spectra of the drum / hub coordinates;
* ``analysis.json`` (gear phases, events, judder metrics, spectra peaks, what was read) and the
  same tables printed.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..jsonio import to_jsonable, write_json
from ..state import ElementStateCode, EventKind
from .reader import BagReadResult, NotAnMcapFileError, iter_decoded

T_STATE = "clutch_msgs/msg/PowertrainState"
T_FRICTION = "clutch_msgs/msg/FrictionElementStates"
T_EVENT = "clutch_msgs/msg/StickSlipEvent"

# clutch_msgs/PowertrainState PHASE_* constants (= clutch_rig.powertrain.shift.Phase)
PHASE_NAMES = {0: "2nd gear", 1: "torque phase", 2: "inertia phase", 3: "3rd gear", 4: "neutral",
               5: "tie-up", 255: "unknown"}
# clutch_msgs StickSlipEvent / FrictionElementState codes, named once in clutch_rig.state
EVENT_NAMES = {k.msg_code: k.value for k in EventKind}
ELEMENT_STATES = {int(c): c.name for c in ElementStateCode}
STUCK, SLIPPING, OPEN = ElementStateCode.STUCK, ElementStateCode.SLIPPING, ElementStateCode.OPEN

DEFAULT_SPECTRUM_COORDINATES = ("clutch_drum", "drum", "c1_hub")
DEFAULT_DRIVELINE_SHAFTS = ("driveline", "output_shaft", "k5")
DEFAULT_ELEMENT = "C1"
FE_FIELDS = (
    "state", "slip_speed", "transmitted_torque", "holding_torque", "shearing_torque",
    "normal_force", "apply_pressure", "friction_coefficient",
)


@dataclass
class RigData:
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    phase: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    coordinates: list[str] = field(default_factory=list)
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    shafts: list[str] = field(default_factory=list)
    torque: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    fe_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    elements: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    read: BagReadResult = field(default_factory=BagReadResult)


def _reorder(values: Any, names: list[str], ref: list[str]) -> list[float]:
    vals = list(values)
    if names == ref:
        return [float(v) for v in vals]
    idx = {n: i for i, n in enumerate(names)}
    return [float(vals[idx[n]]) if n in idx and idx[n] < len(vals) else math.nan for n in ref]


def load(path: str | os.PathLike[str]) -> RigData:
    """Decode the rig messages of a bag (complete or truncated) into arrays."""
    data = RigData()
    st_t: list[float] = []
    st_phase: list[int] = []
    vel: list[list[float]] = []
    acc: list[list[float]] = []
    tor: list[list[float]] = []
    fe_t: list[float] = []
    fe_rows: dict[str, dict[str, list[float]]] = {}
    n_fe = 0
    for _ch, _msg, m in iter_decoded(
        path, result=data.read, schema_names=(T_STATE, T_FRICTION, T_EVENT)
    ):
        kind = type(m).__name__
        if kind == "PowertrainState":
            names = list(m.coordinate_names)
            shafts = list(m.shaft_names)
            if not data.coordinates and names:
                data.coordinates = names
            if not data.shafts and shafts:
                data.shafts = shafts
            st_t.append(float(m.sim_time))
            st_phase.append(int(m.phase))
            vel.append(_reorder(m.angular_velocity, names, data.coordinates))
            acc.append(_reorder(m.angular_acceleration, names, data.coordinates))
            tor.append(_reorder(m.shaft_torque, shafts, data.shafts))
        elif kind == "FrictionElementStates":
            fe_t.append(float(m.sim_time))
            present = set()
            for e in m.elements:
                rows = fe_rows.setdefault(
                    str(e.name), {f: [math.nan] * n_fe for f in FE_FIELDS}
                )
                for f in FE_FIELDS:
                    rows[f].append(float(getattr(e, f)))
                present.add(str(e.name))
            for name, rows in fe_rows.items():
                if name not in present:
                    for f in FE_FIELDS:
                        rows[f].append(math.nan)
            n_fe += 1
        elif kind == "StickSlipEvent":
            data.events.append(
                {
                    "element": str(m.element),
                    "kind": EVENT_NAMES.get(int(m.kind), str(int(m.kind))),
                    "sim_time": float(m.sim_time),
                    "shearing_torque": float(m.shearing_torque),
                    "holding_torque": float(m.holding_torque),
                }
            )
    if st_t:
        order = np.argsort(np.asarray(st_t), kind="stable")
        data.t = np.asarray(st_t)[order]
        data.phase = np.asarray(st_phase, dtype=int)[order]
        data.velocity = np.asarray(vel, dtype=float).reshape(len(st_t), -1)[order]
        data.acceleration = np.asarray(acc, dtype=float).reshape(len(st_t), -1)[order]
        data.torque = np.asarray(tor, dtype=float).reshape(len(st_t), -1)[order]
    if fe_t:
        order = np.argsort(np.asarray(fe_t), kind="stable")
        data.fe_t = np.asarray(fe_t)[order]
        data.elements = {
            name: {f: np.asarray(v, dtype=float)[order] for f, v in rows.items()}
            for name, rows in fe_rows.items()
        }
    data.events.sort(key=lambda e: e["sim_time"])
    return data


# -- tables ------------------------------------------------------------------------------------
def gear_phases(d: RigData) -> list[dict[str, Any]]:
    if d.t.size == 0:
        return []
    out = []
    start = 0
    for i in range(1, d.t.size + 1):
        if i == d.t.size or d.phase[i] != d.phase[start]:
            p = int(d.phase[start])
            end = float(d.t[i]) if i < d.t.size else float(d.t[-1])
            out.append({"phase": p, "name": PHASE_NAMES.get(p, str(p)),
                        "start": float(d.t[start]), "end": end,
                        "duration": end - float(d.t[start])})
            start = i
    return out


def events_or_derived(d: RigData) -> tuple[list[dict[str, Any]], str]:
    """StickSlipEvent messages; without any, lock / break-away from element state changes."""
    if d.events:
        return d.events, "StickSlipEvent"
    out: list[dict[str, Any]] = []
    for name, rows in d.elements.items():
        s = rows["state"]
        for i in range(1, s.size):
            if s[i - 1] != STUCK and s[i] == STUCK:
                kind = EventKind.LOCK.value
            elif s[i - 1] == STUCK and s[i] == SLIPPING:
                kind = EventKind.BREAK_AWAY.value
            else:
                continue
            out.append({"element": name, "kind": kind, "sim_time": float(d.fe_t[i]),
                        "shearing_torque": float(rows["shearing_torque"][i]),
                        "holding_torque": float(rows["holding_torque"][i])})
    out.sort(key=lambda e: e["sim_time"])
    return out, "FrictionElementStates (derived: no StickSlipEvent in the bag)"


def _uniform(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    ok = np.isfinite(y) & np.isfinite(t)
    t, y = t[ok], y[ok]
    if t.size < 4:
        return t, y, math.nan
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return t, y, math.nan
    tu = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return tu, np.interp(tu, t, y), dt


def dominant_frequencies(
    y: np.ndarray, dt: float, n: int = 3, fmin: float = 1.0
) -> list[dict[str, float]]:
    """The ``n`` largest spectral peaks above ``fmin`` (Hann window, zero-padded FFT)."""
    if y.size < 8 or not dt > 0:
        return []
    y = y - np.polyval(np.polyfit(np.arange(y.size), y, 1), np.arange(y.size))
    w = np.hanning(y.size)
    nfft = int(2 ** math.ceil(math.log2(max(8 * y.size, 1024))))
    spec = np.abs(np.fft.rfft(y * w, nfft)) * 2.0 / w.sum()
    f = np.fft.rfftfreq(nfft, dt)
    peaks = [i for i in range(1, spec.size - 1)
             if spec[i] >= spec[i - 1] and spec[i] > spec[i + 1] and f[i] >= fmin]
    peaks.sort(key=lambda i: spec[i], reverse=True)
    chosen: list[int] = []
    for i in peaks:  # distinct peaks (not the same lobe twice)
        if all(abs(f[i] - f[j]) > 2.0 / (y.size * dt) for j in chosen):
            chosen.append(i)
        if len(chosen) == n:
            break
    return [{"hz": float(f[i]), "amplitude": float(spec[i])} for i in chosen]


def pick_names(available: list[str], wanted: tuple[str, ...] | list[str]) -> list[str]:
    return [w for w in wanted if w in available]


def driveline_shaft(d: RigData, wanted: tuple[str, ...] | list[str]) -> tuple[str | None, str]:
    for w in wanted:
        if w in d.shafts:
            return w, "requested"
    if not d.shafts:
        return None, "no shaft torques in the bag"
    mean = np.nanmean(np.abs(d.torque), axis=0)
    i = int(np.nanargmax(mean))
    return d.shafts[i], f"fallback: none of {list(wanted)} present; largest mean |torque|"


MIN_LOCKUP_S = 0.05  # a lock that lasts less than this is a transient stick, not a lock-up


def judder_metrics(
    d: RigData, events: list[dict[str, Any]], shaft: str | None, window: float
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Per lock-up (an element staying locked >= MIN_LOCKUP_S): peak-to-peak driveline torque
    oscillation and dominant frequencies.  Returns ``(lock_ups, transient_locks)``."""
    if shaft is None or d.t.size == 0:
        return [], []
    y_all = d.torque[:, d.shafts.index(shaft)]
    out: list[dict[str, Any]] = []
    transient: list[dict[str, Any]] = []
    for ev in (e for e in events if e["kind"] == EventKind.LOCK):
        t0 = ev["sim_time"]
        later = [e["sim_time"] for e in events
                 if e["sim_time"] > t0 + 1e-9 and e["element"] == ev["element"]]
        held = (min(later) - t0) if later else math.inf
        if held < MIN_LOCKUP_S:
            transient.append({"element": ev["element"], "lock_time": t0, "held": held})
            continue
        t1 = min([t0 + window, *later])
        sel = (d.t >= t0) & (d.t <= t1)
        if sel.sum() < 8:
            out.append({"element": ev["element"], "lock_time": t0, "shaft": shaft,
                        "window": [t0, t1], "samples": int(sel.sum()),
                        "note": "too few samples after lock-up"})
            continue
        tu, yu, dt = _uniform(d.t[sel], y_all[sel])
        trend = np.polyval(np.polyfit(tu - t0, yu, 1), tu - t0)
        osc = yu - trend
        out.append({
            "element": ev["element"], "lock_time": t0, "shaft": shaft,
            "window": [float(t0), float(t1)], "samples": int(sel.sum()),
            "peak_to_peak": float(np.max(yu) - np.min(yu)),
            "peak_to_peak_oscillation": float(np.max(osc) - np.min(osc)),
            "mean_torque": float(np.mean(yu)),
            "dominant_frequencies": dominant_frequencies(osc, dt),
        })
    return out, transient


def spectra(d: RigData, coords: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for c in coords:
        _tu, yu, dt = _uniform(d.t, d.acceleration[:, d.coordinates.index(c)])
        if not dt > 0 or yu.size < 16:
            continue
        from scipy.signal import welch

        f, p = welch(yu - yu.mean(), fs=1.0 / dt, nperseg=min(1024, yu.size))
        out[c] = {"f": f, "psd": p, "dt": dt,
                  "dominant_frequencies": dominant_frequencies(yu, dt)}
    return out


# -- plots -------------------------------------------------------------------------------------
def _mark(ax: Any, phases: list[dict[str, Any]], events: list[dict[str, Any]]) -> None:
    colors = {1: "#f2f2f2", 2: "#fde9d9", 3: "#e4f1e1", 4: "#e1e9f5"}
    for p in phases:
        ax.axvspan(p["start"], p["end"], color=colors.get(p["phase"], "#ffffff"), zorder=0)
        ax.text(0.5 * (p["start"] + p["end"]), 1.0, p["name"], transform=ax.get_xaxis_transform(),
                ha="center", va="bottom", fontsize=7, color="0.35")
    for e in events:
        ls = "-" if e["kind"] == EventKind.LOCK else ":"
        ax.axvline(e["sim_time"], color="k", lw=0.7, ls=ls, zorder=1)


def plot_lines(path: Path, t: np.ndarray, y: np.ndarray, names: list[str], ylabel: str,
               title: str, phases: list[dict[str, Any]], events: list[dict[str, Any]]) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 5.5))
    _mark(ax, phases, events)
    cmap = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")
    for i, n in enumerate(names):
        ax.plot(t, y[:, i], lw=1.0, label=n, color=cmap(i % cmap.N))
    ax.set_xlabel("simulation time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, pad=14)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_engagement(path: Path, d: RigData, element: str, events: list[dict[str, Any]]) -> dict:
    """Figs 18-20 layout: sliding / holding / shearing torque + slip speed (twin axis)."""
    import matplotlib.pyplot as plt

    rows = d.elements[element]
    t = d.fe_t
    state = rows["state"]
    sliding = np.where(state == SLIPPING, rows["transmitted_torque"], np.nan)
    shearing = np.where(state == STUCK, rows["shearing_torque"], np.nan)
    holding = rows["holding_torque"]
    slip = rows["slip_speed"]
    locks = [e["sim_time"] for e in events
             if e["element"] == element and e["kind"] == EventKind.LOCK]
    active = np.nonzero(state != OPEN)[0]
    t_start = float(t[active[0]]) if active.size else float(t[0])
    t_lock = locks[0] if locks else None
    lo = max(float(t[0]), t_start - 0.1)
    hi = min(float(t[-1]), (t_lock + 0.4) if t_lock is not None else float(t[-1]))
    windows = [(lo, hi, f"{element} engagement")]
    if t_lock is not None:
        windows.append((max(float(t[0]), t_lock - 0.05), min(float(t[-1]), t_lock + 0.1),
                        f"zoom around first lock at {t_lock:.4f} s"))
    fig, axes = plt.subplots(len(windows), 1, figsize=(10, 4.2 * len(windows)), squeeze=False)
    for ax, (a, b, title) in zip(axes[:, 0], windows, strict=True):
        sel = (t >= a) & (t <= b)
        ax.plot(t[sel], sliding[sel], color="tab:red", lw=1.2, label="sliding torque")
        ax.plot(t[sel], holding[sel], color="tab:blue", lw=1.2, ls="--",
                label="holding torque Tst")
        ax.plot(t[sel], shearing[sel], color="tab:green", lw=1.2, label="shearing torque Tint")
        ax.set_xlabel("simulation time [s]")
        ax.set_ylabel("torque [N m]")
        ax.set_xlim(a, b)
        ax.grid(True, alpha=0.3)
        tw = ax.twinx()
        tw.plot(t[sel], slip[sel], color="k", lw=1.0, label="slip speed")
        tw.set_ylabel("slip speed [rad/s]")
        for tl in locks:
            if a <= tl <= b:
                ax.axvline(tl, color="k", lw=0.7)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = tw.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper right")
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"window": [lo, hi], "first_lock": t_lock}


def plot_spectra(path: Path, spec: dict[str, Any], note: str) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 5))
    for c, s in spec.items():
        ax.semilogy(s["f"][1:], s["psd"][1:], lw=1.0, label=c)
        for pk in s["dominant_frequencies"][:1]:
            ax.axvline(pk["hz"], lw=0.6, ls=":", color="k")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("PSD of angular acceleration [(rad/s²)²/Hz]")
    ax.set_title("drum / hub acceleration spectra" + (f" ({note})" if note else ""))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- shift-quality metrics (clutch_rig.metrics, the same functions as for a simulation result) ---
def shift_quality(d: RigData, bag: str, element: str, notes: list[str]) -> dict[str, float] | None:
    """The shift-quality metrics of a 13-DOF rig bag (None, with a note, for another driveline:
    the metrics need to know which shafts and coordinates play which part)."""
    from ..metrics import AT13_ROLES, MetricOptions, shift_metrics, trace_from_bag_data

    roles = AT13_ROLES
    if element != roles.oncoming or roles.hub not in d.coordinates or not d.t.size:
        notes.append("shift-quality metrics: computed for 13-DOF rig bags (element C1) only")
        return None
    if roles.oncoming not in d.elements or d.fe_t.size < 2:
        notes.append(f"shift-quality metrics: no FrictionElementStates of {roles.oncoming} in "
                     "the bag")
        return None
    trace = trace_from_bag_data(d, roles, _at13_c1_area(), where=bag)
    return shift_metrics(trace, MetricOptions())


def _at13_c1_area() -> float | None:
    """Friction area of C1 in configs/at13.yaml (a bag carries no geometry)."""
    from ..metrics import friction_area
    from ..powertrain.config import load_at13

    return friction_area(load_at13().network.friction("C1").geometry)


# -- driver ------------------------------------------------------------------------------------
def analyze(
    bag: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    element: str = DEFAULT_ELEMENT,
    spectrum_coordinates: tuple[str, ...] | list[str] = DEFAULT_SPECTRUM_COORDINATES,
    driveline_shafts: tuple[str, ...] | list[str] = DEFAULT_DRIVELINE_SHAFTS,
    judder_window: float = 0.5,
) -> dict[str, Any]:
    """Run the analysis; writes the PNGs and ``analysis.json`` into ``out_dir``; returns the
    JSON document (with ``plots`` naming the files written)."""
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    d = load(bag)
    notes: list[str] = []
    if d.read.truncated:
        notes.append("bag is truncated (no footer; recorder killed?): analysed up to the last "
                     f"complete chunk ({d.read.error or 'end of file'})")
    phases = gear_phases(d)
    events, ev_source = events_or_derived(d)
    plots: dict[str, str] = {}
    if d.t.size:
        p = out / "shaft_velocities.png"
        plot_lines(p, d.t, d.velocity, d.coordinates, "angular velocity [rad/s]",
                   "coordinate angular velocities", phases, events)
        plots["shaft_velocities"] = str(p)
        if d.shafts:
            p = out / "shaft_torques.png"
            plot_lines(p, d.t, d.torque, d.shafts, "torque [N m]", "shaft torques",
                       phases, events)
            plots["shaft_torques"] = str(p)
    else:
        notes.append("no PowertrainState messages: no velocity / torque / spectrum plots")
    engagement = None
    if element in d.elements and d.fe_t.size > 1:
        p = out / f"engagement_{element}.png"
        engagement = plot_engagement(p, d, element, events)
        plots["engagement"] = str(p)
    else:
        notes.append(f"no FrictionElementStates for element {element!r}: no engagement plot "
                     f"(elements in bag: {sorted(d.elements)})")
    coords = pick_names(d.coordinates, spectrum_coordinates)
    spec_note = ""
    if not coords:
        coords = [c for c in d.coordinates if "drum" in c or "hub" in c][:3]
        spec_note = "fallback: matched *drum*/*hub*"
        if not coords:
            coords = d.coordinates[:2]
            spec_note = "fallback: first coordinates"
        if d.coordinates:
            notes.append(f"spectrum coordinates {list(spectrum_coordinates)} not in bag; "
                         f"{spec_note}: {coords}")
    spec = spectra(d, coords) if d.t.size else {}
    if spec:
        p = out / "accel_spectra.png"
        plot_spectra(p, spec, spec_note)
        plots["accel_spectra"] = str(p)
    shaft, shaft_note = driveline_shaft(d, driveline_shafts)
    if shaft_note != "requested":
        notes.append(f"driveline shaft: {shaft} ({shaft_note})")
    judder, transient = judder_metrics(d, events, shaft, judder_window)
    quality = shift_quality(d, str(bag), element, notes)
    doc = {
        "bag": {
            "path": str(Path(bag).absolute()),
            "complete": d.read.complete,
            "truncated": d.read.truncated,
            "read_error": d.read.error,
            "message_counts": dict(d.read.counts),
            "sim_time_range": [float(d.t[0]), float(d.t[-1])] if d.t.size else None,
        },
        "coordinates": d.coordinates,
        "shafts": d.shafts,
        "phases": phases,
        "events": events,
        "events_source": ev_source,
        "engagement": engagement,
        "judder": judder,
        "transient_locks": transient,
        "metrics": quality,
        "spectra": {c: {"coordinate": c, "dominant_frequencies": s["dominant_frequencies"]}
                    for c, s in spec.items()},
        "plots": plots,
        "notes": notes,
    }
    doc = to_jsonable(doc)
    write_json(out / "analysis.json", doc, indent=2)
    doc["plots"]["json"] = str(out / "analysis.json")
    return doc


def _f(x: Any, fmt: str = "{:.4f}") -> str:
    return "-" if x is None else fmt.format(x)


def format_tables(doc: dict[str, Any]) -> str:
    lines = []
    b = doc["bag"]
    state = "complete" if b["complete"] else "TRUNCATED"
    lines.append(f"bag {b['path']} ({state}); messages {b['message_counts']}")
    lines.append("")
    lines.append("gear phases")
    lines.append(f"  {'phase':<16}{'start [s]':>11}{'end [s]':>11}{'duration [s]':>14}")
    for p in doc["phases"]:
        lines.append(f"  {p['name']:<16}{_f(p['start']):>11}{_f(p['end']):>11}"
                     f"{_f(p['duration']):>14}")
    lines.append("")
    lines.append(f"events ({doc['events_source']})")
    lines.append(f"  {'element':<9}{'event':<12}{'time [s]':>10}{'Tint [N m]':>13}"
                 f"{'Tst [N m]':>12}")
    for e in doc["events"]:
        lines.append(f"  {e['element']:<9}{e['kind']:<12}{_f(e['sim_time']):>10}"
                     f"{_f(e['shearing_torque'], '{:.2f}'):>13}"
                     f"{_f(e['holding_torque'], '{:.2f}'):>12}")
    lines.append("")
    lines.append("judder after lock-up")
    for j in doc["judder"]:
        if "peak_to_peak_oscillation" not in j:
            lines.append(f"  {j['element']} lock {_f(j['lock_time'])} s: {j.get('note')}")
            continue
        freqs = ", ".join(f"{f['hz']:.1f} Hz" for f in j["dominant_frequencies"])
        lines.append(f"  {j['element']} lock at {_f(j['lock_time'])} s, shaft {j['shaft']}: "
                     f"p-p oscillation {j['peak_to_peak_oscillation']:.2f} N m "
                     f"(raw p-p {j['peak_to_peak']:.2f}), dominant {freqs or '-'}")
    if doc.get("transient_locks"):
        tl = doc["transient_locks"]
        lines.append(f"  ({len(tl)} transient lock(s) held < {MIN_LOCKUP_S * 1e3:.0f} ms not "
                     "counted as lock-ups: " + ", ".join(
                         f"{x['element']} {x['lock_time']:.4f} s" for x in tl) + ")")
    if doc.get("metrics"):
        lines.append("")
        lines.append("shift quality (docs/metrics.md)")
        for k, v in doc["metrics"].items():
            v = None if v is None or not math.isfinite(v) else v
            lines.append(f"  {k:<40}{_f(v, '{:.4g}'):>14}")
    if doc["spectra"]:
        lines.append("")
        lines.append("acceleration spectra peaks")
        for c, s in doc["spectra"].items():
            freqs = ", ".join(f"{f['hz']:.1f} Hz" for f in s["dominant_frequencies"])
            lines.append(f"  {c}: {freqs or '-'}")
    for n in doc["notes"]:
        lines.append(f"note: {n}")
    lines.append("")
    lines.append("outputs:")
    for k, v in doc["plots"].items():
        lines.append(f"  {k}: {v}")
    return "\n".join(lines)


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="MCAP file written by the recorder (complete or crash-cut)")
    p.add_argument("--out", default=None, help="output directory (default: <bag>_analysis)")
    p.add_argument("--element", default=DEFAULT_ELEMENT,
                   help="friction element of the engagement plot (default C1)")
    p.add_argument("--spectrum-coordinates", type=_csv,
                   default=list(DEFAULT_SPECTRUM_COORDINATES),
                   help="comma list of coordinates for the acceleration spectra "
                        "(default clutch_drum,drum,c1_hub; falls back to *drum*/*hub*)")
    p.add_argument("--driveline-shaft", type=_csv, default=list(DEFAULT_DRIVELINE_SHAFTS),
                   help="comma list of candidate driveline shafts for the judder metrics "
                        "(default driveline,output_shaft,k5; falls back to the most loaded)")
    p.add_argument("--judder-window", type=float, default=0.5,
                   help="seconds after lock-up analysed for judder (default 0.5)")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``analyze`` on an ``argparse`` subparsers object; dispatches to :func:`run`."""
    p = subparsers.add_parser("analyze", help="plots and tables of a recorded MCAP bag",
                              description=__doc__.splitlines()[0])
    add_arguments(p)
    p.set_defaults(func=run)
    return p


register = add_parser  # the clutch_rig.commands convention: ``register(subparsers)``


def run(args: argparse.Namespace) -> int:
    bag = Path(args.bag)
    if not bag.is_file():
        print(f"analyze: error: no such file {bag}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else bag.with_name(bag.stem + "_analysis")
    try:
        doc = analyze(bag, out, element=args.element,
                      spectrum_coordinates=args.spectrum_coordinates,
                      driveline_shafts=args.driveline_shaft, judder_window=args.judder_window)
    except NotAnMcapFileError as exc:
        print(f"analyze: error: {exc}", file=sys.stderr)
        return 2
    print(format_tables(doc))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="clutch-rig analyze", description=__doc__.splitlines()[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
