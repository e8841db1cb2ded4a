"""Studies of the 13-DOF powertrain: the paper's Figs 10-20 (section 3.3) as PNG + JSON.

Each ``figNN(out_dir)`` runs the shifts it needs, writes ``at13_figNN.png`` and returns a JSON-able
summary with the measured numbers beside the paper's.  Measurement helpers (shuffle frequency,
spectra, response amplitudes) are pure functions on a :class:`~clutch_rig.result.SimulationResult`
and are reused by the tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..powertrain.modes import gear_modes
from ..powertrain.shift import ShiftOptions, ShiftReport, run_shift
from ..result import SimulationResult
from ..state import ClutchState, EventKind

__all__ = [
    "BURST",
    "FIGURES",
    "PAPER",
    "amplitude_at",
    "growth_ratio",
    "highpass",
    "measure_frequency",
    "pressure_sweep",
    "relative_displacements",
    "run",
    "spectrum_peaks",
    "uniform",
]

#: the transient pressure oscillation of Fig 15 (kPa, Hz, t0, duration): 200 kPa, 80 Hz, 0.25 s;
#: ASSUMED start 0.95 s: it has died out just before the nominal 1.22 s engagement, as the paper
#: implies ("the response ... is not large by the time the engagement point is reached", 3.3.2)
BURST: tuple[float, float, float, float] = (200.0, 80.0, 0.95, 0.25)

PAPER: dict[str, Any] = {
    "torque_phase_start": 0.45, "inertia_phase_start": 0.69, "lockup": 1.22, "ramp": 1.28,
    "shuffle_3rd_hz": 10.3, "drum_peak_hz": [195.0], "hub_peaks_hz": [117.0, 195.0],
    "band_slip_response_hz": 14.0, "pressure_sweep_hz": [20, 40, 60, 80, 200],
    "pressure_sweep_largest_hz": 80, "fig19": {"lock": 1.291, "break_away": 1.294,
                                               "relock": 1.297},
    "fig20_closest_approach_s": 1.32,
}

Progress = Callable[[float], None] | None


# ------------------------------------------------------------------ measurement helpers -------

def uniform(result: SimulationResult, t0: float, t1: float, dt: float
            ) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]]:
    """A uniform time grid on [t0, t1] and an interpolator of result columns onto it (event
    samples, which repeat a time, are dropped)."""
    t = result.t
    keep = np.concatenate([[True], np.diff(t) > 0])
    tk = t[keep]
    grid = np.arange(t0, t1, dt)

    def interp(col: np.ndarray) -> np.ndarray:
        return np.interp(grid, tk, col[keep])

    return grid, interp


def spectrum_peaks(x: np.ndarray, dt: float, n_peaks: int = 3, fmin: float = 5.0,
                   fmax: float = 1000.0) -> list[dict[str, float]]:
    """Largest local maxima of the Hann-windowed amplitude spectrum (frequency, amplitude)."""
    x = np.asarray(x, float) - np.mean(x)
    n = x.size
    nfft = 1 << max(12, math.ceil(math.log2(n)) + 2)
    X = np.abs(np.fft.rfft(x * np.hanning(n), nfft)) * 2.0 / (0.5 * n)
    f = np.fft.rfftfreq(nfft, dt)
    sel = (f >= fmin) & (f <= fmax)
    idx = np.where(sel)[0]
    peaks = [i for i in idx[1:-1] if X[i] >= X[i - 1] and X[i] >= X[i + 1]]
    peaks.sort(key=lambda i: -X[i])
    out: list[dict[str, float]] = []
    for i in peaks:
        if all(abs(f[i] - p["frequency_hz"]) > 0.1 * max(f[i], 10.0) for p in out):
            out.append({"frequency_hz": float(f[i]), "amplitude": float(X[i])})
        if len(out) >= n_peaks:
            break
    return out


def highpass(x: np.ndarray, dt: float, f_cut: float = 50.0) -> np.ndarray:
    """x with its content below f_cut removed (FFT, after a linear detrend)."""
    x = np.asarray(x, float)
    k = np.arange(x.size)
    x = x - np.polyval(np.polyfit(k, x, 1), k)
    X = np.fft.rfft(x)
    X[np.fft.rfftfreq(x.size, dt) < f_cut] = 0.0
    return np.fft.irfft(X, x.size)


def growth_ratio(x: np.ndarray, dt: float, f_cut: float = 50.0) -> float:
    """RMS of the last fifth over the first fifth of the high-passed signal (judder growth)."""
    y = highpass(x, dt, f_cut)
    n = max(y.size // 5, 10)
    return float(np.sqrt(np.mean(y[-n:] ** 2)) / max(np.sqrt(np.mean(y[:n] ** 2)), 1e-300))


def spectrum(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, float) - np.mean(x)
    n = x.size
    nfft = 1 << max(12, math.ceil(math.log2(n)) + 1)
    X = np.abs(np.fft.rfft(x * np.hanning(n), nfft)) * 2.0 / (0.5 * n)
    return np.fft.rfftfreq(nfft, dt), X


def amplitude_at(x: np.ndarray, t: np.ndarray, f: float) -> float:
    """Amplitude of the component at frequency f (least-squares sine/cosine fit)."""
    w = 2 * math.pi * f
    A = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t), t - t.mean()])
    c = np.linalg.lstsq(A, x, rcond=None)[0]
    return float(math.hypot(c[0], c[1]))


def measure_frequency(x: np.ndarray, t: np.ndarray) -> float:
    """Oscillation frequency from the zero crossings of x minus its quadratic trend."""
    p = np.polyfit(t - t[0], x, 2)
    y = x - np.polyval(p, t - t[0])
    s = np.signbit(y)
    idx = np.where(s[1:] != s[:-1])[0]
    if idx.size < 3:
        return float("nan")
    tc = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    # least-squares slope of crossing time vs half-period index
    k = np.arange(tc.size)
    slope = np.polyfit(k, tc, 1)[0]
    return float(1.0 / (2.0 * slope))


def shuffle_after_lock(result: SimulationResult, lock: float, window: float = 0.6
                       ) -> float:
    """3rd-gear shuffle frequency measured on the output-shaft (k5) torque after lock-up."""
    t0 = lock + 0.02
    t1 = min(lock + window, float(result.t[-1]))
    grid, ip = uniform(result, t0, t1, 1e-4)
    return measure_frequency(ip(result.shaft_torque[:, result.shaft("k5")]), grid)


# ------------------------------------------------------------------ runs ----------------------

def _run(opts: ShiftOptions, progress: Progress = None
         ) -> tuple[ShiftReport, SimulationResult]:
    rep, res, _ = run_shift(opts, progress)
    assert res is not None
    return rep, res


def pressure_sweep(freqs: Sequence[float] = (20, 40, 60, 80, 117, 200), amp_pct: float = 2.5,
                   friction: str = "positive", dt: float = 1e-4, progress: Progress = None
                   ) -> dict[str, Any]:
    """Hub response to a constant C1-pressure oscillation, per frequency (paper section 3.3.1).

    Response = the run minus the run without oscillation (same inputs otherwise), over the
    torque and inertia phases (0.45 s to the nominal lock-up); amplitudes of the C1-hub
    acceleration and of the output-shaft (k5) torque at the forcing frequency.
    """
    base_rep, base = _run(ShiftOptions(friction=friction, dt=dt), progress)  # type: ignore[arg-type]
    t1 = float(base_rep.first_lock or 1.2) - 0.01
    grid, ipb = uniform(base, 0.46, t1, dt)
    hub = base.coord("c1_hub")
    kb = base.shaft("k5")
    rows: list[dict[str, Any]] = []
    for f in freqs:
        opts = ShiftOptions(friction=friction, dt=dt,  # type: ignore[arg-type]
                            pressure_oscillation=(amp_pct, float(f)))
        try:
            rep, res = _run(opts, progress)
        except Exception as exc:
            rows.append({"frequency_hz": f, "finished": False, "error": str(exc)})
            continue
        g2, ip = uniform(res, 0.46, t1, dt)
        d_hub = ip(res.alpha[:, hub]) - ipb(base.alpha[:, hub])
        d_k5 = ip(res.shaft_torque[:, kb]) - ipb(base.shaft_torque[:, kb])
        rows.append({
            "frequency_hz": float(f), "finished": True,
            "hub_accel_amplitude": amplitude_at(d_hub, g2, float(f)),
            "hub_accel_rms": float(np.sqrt(np.mean(d_hub**2))),
            "output_torque_amplitude": amplitude_at(d_k5, g2, float(f)),
            "output_torque_rms": float(np.sqrt(np.mean(d_k5**2))),
            "lockup": rep.lockup, "c1_break_aways": rep.c1_break_aways,
        })
    done = [r for r in rows if r.get("finished") and r["frequency_hz"] in PAPER[
        "pressure_sweep_hz"]]
    largest = max(done, key=lambda r: r["hub_accel_amplitude"])["frequency_hz"] if done else None
    return {"amp_pct": amp_pct, "friction": friction, "window": [0.46, t1], "rows": rows,
            "largest_hub_response_hz_of_paper_set": largest,
            "paper_largest_hz": PAPER["pressure_sweep_largest_hz"], "_t": grid}


def judder_run(dt: float = 5e-5, progress: Progress = None) -> dict[str, Any]:
    """Negative curve, damping removed (Fig 13): growth and drum / hub spectra in the torque
    phase, plus the positive curve without damping for comparison."""
    out: dict[str, Any] = {}
    for curve in ("negative", "positive"):
        rep, res = _run(ShiftOptions(friction=curve, damping=False, dt=dt),
                        progress)
        # the torque phase proper: B1 held (it ends at the band's first slip, either way)
        t_ip = float(rep.band_first_slip or rep.inertia_phase_start or 0.69)
        t_tp = float(rep.torque_phase_start or 0.45)
        _grid, ip = uniform(res, t_tp + 0.005, t_ip, dt)
        drum = ip(res.alpha[:, res.coord("drum")])
        hub = ip(res.alpha[:, res.coord("c1_hub")])
        growth = {name: growth_ratio(x, dt) for name, x in (("drum", drum), ("hub", hub))}
        out[curve] = {"report": rep.to_dict(), "torque_phase_window": [t_tp, t_ip],
                      "drum_peaks": spectrum_peaks(drum, dt, 4, fmin=50.0),
                      "hub_peaks": spectrum_peaks(hub, dt, 4, fmin=50.0),
                      "rms_growth_last_over_first_fifth": growth, "_res": res, "_rep": rep}
        # inertia-phase peaks (frequencies move) and the low-frequency band-slip response
        t_lock = float(rep.first_lock or (t_ip + 0.4))
        _g2, ip2 = uniform(res, t_ip + 0.005, t_lock - 0.005, dt)
        out[curve]["inertia_hub_peaks"] = spectrum_peaks(ip2(res.alpha[:, res.coord("c1_hub")]),
                                                         dt, 4, fmin=50.0)
        out[curve]["inertia_low_peaks"] = spectrum_peaks(
            ip2(res.shaft_torque[:, res.shaft("k3")]), dt, 2, fmin=5.0, fmax=40.0)
    return out


# ------------------------------------------------------------------ figures -------------------

def _phase_lines(ax: Any, rep: ShiftReport) -> None:
    for t, lab in ((rep.torque_phase_start, "torque"), (rep.inertia_phase_start, "inertia"),
                   (rep.lockup, "lock")):
        if t is not None:
            ax.axvline(t, color="0.6", lw=0.8, ls="--")
            ax.text(t, ax.get_ylim()[1], f" {lab}", fontsize=7, va="top", color="0.4")


def _fig(rows: int = 1, cols: int = 1, size: tuple[float, float] = (9, 5)) -> tuple[Any, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(rows, cols, figsize=size, squeeze=False)
    return fig, ax


def _save(fig: Any, out: Path, name: str) -> str:
    import matplotlib.pyplot as plt

    p = out / f"at13_{name}.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return str(p)


def _nominal(progress: Progress, **kw: Any) -> tuple[ShiftReport, SimulationResult]:
    return _run(ShiftOptions(**kw), progress)


def fig10(out: Path, progress: Progress = None) -> dict[str, Any]:
    rep, res = _nominal(progress)
    fig, ax = _fig()
    a = ax[0, 0]
    for name in ("turbine", "drum", "forward_sun", "reverse_sun", "carrier", "c1_hub", "ring",
                 "right_wheel"):
        a.plot(res.t, res.omega[:, res.coord(name)], lw=1, label=name)
    a.set_xlabel("time (s)")
    a.set_ylabel("angular velocity (rad/s)")
    a.set_title("Fig 10: gearset velocities over the 2-3 upshift (positive curve, damping on)")
    a.legend(fontsize=7, ncol=4)
    _phase_lines(a, rep)
    d = rep.to_dict()
    lock = float(rep.lockup or 1.22)
    d["shuffle_3rd_measured_hz"] = shuffle_after_lock(res, lock)
    d["shuffle_3rd_modal_damped_hz"] = gear_modes("3", damping=True).analysis.nearest(10.0) \
        .frequency_hz
    d["paper"] = {k: PAPER[k] for k in ("torque_phase_start", "inertia_phase_start", "lockup",
                                        "shuffle_3rd_hz")}
    d["figure"] = _save(fig, out, "fig10")
    return d


def fig11(out: Path, progress: Progress = None) -> dict[str, Any]:
    rep, res = _nominal(progress)
    fig, ax = _fig()
    a = ax[0, 0]
    c1, b1 = res.element("C1"), res.element("B1")
    a.plot(res.t, res.source_torque[:, 0], label="turbine torque")
    a.plot(res.t, np.abs(res.element_torque[:, c1]), label="|C1 torque|")
    a.plot(res.t, np.abs(res.shaft_torque[:, res.shaft("k4")]), label="|reverse-sun shaft|")
    b1cap = np.where(res.element_state[:, b1] == ClutchState.STUCK, res.tst[:, b1],
                     np.abs(res.element_torque[:, b1]))
    a.plot(res.t, b1cap, label="B1 band torque (capacity while held)", ls="--")
    a.plot(res.t, -res.source_torque[:, 1] - res.source_torque[:, 2], label="vehicle resistance")
    a.set_xlabel("time (s)")
    a.set_ylabel("torque (Nm)")
    a.set_title("Fig 11: torque profiles during the 2-3 upshift")
    a.legend(fontsize=7)
    _phase_lines(a, rep)
    return {**rep.to_dict(), "figure": _save(fig, out, "fig11")}


def relative_displacements(res: SimulationResult, n_fd: float = 0.3226
                           ) -> dict[str, np.ndarray]:
    """Angles relative to the gearset member each part is directly coupled to (paper Fig 12:
    gearset coordinates are the zero references; parts behind the final drive are referred to
    the ring through n_FD)."""
    q = res.q
    c = res.coord
    ring = q[:, c("ring")]
    out = {
        "turbine - forward sun": q[:, c("turbine")] - q[:, c("forward_sun")],
        "drum - forward sun": q[:, c("drum")] - q[:, c("forward_sun")],
        "C1 hub - carrier": q[:, c("c1_hub")] - q[:, c("carrier")],
        "C3 drum - reverse sun": q[:, c("c3_drum")] - q[:, c("reverse_sun")],
        "differential - ring": q[:, c("differential")] - ring,
    }
    for side in ("right", "left"):
        out[f"{side} hub - nFD ring"] = q[:, c(f"{side}_hub")] - n_fd * ring
        out[f"{side} wheel - nFD ring"] = q[:, c(f"{side}_wheel")] - n_fd * ring
    return out


def _twists(ax: Any, res: SimulationResult, title: str) -> None:
    for name, x in relative_displacements(res).items():
        if name.startswith("left"):
            continue  # symmetric with the right side
        ax.plot(res.t, x, lw=0.8, label=name)
    ax.set_ylabel("relative angular displacement (rad)")
    ax.set_xlabel("time (s)")
    ax.set_title(title)
    ax.legend(fontsize=6, ncol=4)


def fig12(out: Path, progress: Progress = None) -> dict[str, Any]:
    rep, res = _nominal(progress)
    fig, ax = _fig()
    _twists(ax[0, 0], res, "Fig 12: relative angular displacements, nominal shift")
    _phase_lines(ax[0, 0], rep)
    return {**rep.to_dict(), "figure": _save(fig, out, "fig12")}


def fig13(out: Path, progress: Progress = None) -> dict[str, Any]:
    data = judder_run(progress=progress)
    fig, ax = _fig(2, 2, (11, 7))
    for col, curve in enumerate(("negative", "positive")):
        res = data[curve]["_res"]
        rep = data[curve]["_rep"]
        for row, name in enumerate(("drum", "c1_hub")):
            a = ax[row, col]
            a.plot(res.t, res.alpha[:, res.coord(name)], lw=0.5)
            a.set_title(f"{name} acceleration, {curve} curve, no damping", fontsize=9)
            a.set_xlabel("time (s)")
            a.set_ylabel("rad/s^2")
            _phase_lines(a, rep)
    summary: dict[str, Any] = {c: {k: v for k, v in data[c].items() if not k.startswith("_")}
                               for c in data}
    mg = gear_modes("2")
    summary["modal_2nd_hz"] = [m.frequency_hz for m in mg.modes]
    summary["paper"] = {"drum_hz": PAPER["drum_peak_hz"], "hub_hz": PAPER["hub_peaks_hz"],
                        "band_slip_hz": PAPER["band_slip_response_hz"]}
    summary["figure"] = _save(fig, out, "fig13")
    return summary


def fig14(out: Path, progress: Progress = None) -> dict[str, Any]:
    sweeps = {c: pressure_sweep(friction=c, progress=progress) for c in ("positive", "negative")}
    fig, ax = _fig(1, 2, (11, 4.5))
    for c, sw in sweeps.items():
        rows = [r for r in sw["rows"] if r.get("finished")]
        ax[0, 0].plot([r["frequency_hz"] for r in rows],
                      [r["hub_accel_amplitude"] for r in rows], "o-", label=c)
        ax[0, 1].plot([r["frequency_hz"] for r in rows],
                      [r["output_torque_amplitude"] for r in rows], "o-", label=c)
    ax[0, 0].set_title("Fig 14: C1-hub acceleration response to 2.5 % pressure oscillation")
    ax[0, 0].set_ylabel("amplitude (rad/s^2)")
    ax[0, 1].set_title("output-shaft torque response")
    ax[0, 1].set_ylabel("amplitude (Nm)")
    for a in ax[0]:
        a.set_xlabel("forcing frequency (Hz)")
        a.legend()
    summary: dict[str, Any] = {c: {k: v for k, v in sw.items() if not k.startswith("_")}
               for c, sw in sweeps.items()}
    summary["figure"] = _save(fig, out, "fig14")
    return summary


def fig15(out: Path, progress: Progress = None) -> dict[str, Any]:
    from ..powertrain.shift import build_shift

    setup = build_shift(ShiftOptions(pressure_burst=BURST))
    base = build_shift(ShiftOptions())
    t = np.linspace(0.0, 2.5, 5001)
    fig, ax = _fig()
    ax[0, 0].plot(t, [1e-3 * setup.inputs["C1"](x) for x in t], lw=0.8, label="with burst")
    ax[0, 0].plot(t, [1e-3 * base.inputs["C1"](x) for x in t], lw=1.2, label="nominal")
    ax[0, 0].plot(t, [1e-3 * base.inputs["B1"](x) for x in t], lw=1.0, label="B1 servo (nominal)")
    ax[0, 0].set_xlabel("time (s)")
    ax[0, 0].set_ylabel("apply pressure (kPa)")
    ax[0, 0].set_title("Fig 15: C1 apply pressure with the transient oscillation "
                       f"({BURST[0]:.0f} kPa, {BURST[1]:.0f} Hz, from {BURST[2]} s over "
                       f"{BURST[3]} s)")
    ax[0, 0].legend()
    return {"burst": BURST, "figure": _save(fig, out, "fig15")}


def fig16(out: Path, progress: Progress = None) -> dict[str, Any]:
    fig, ax = _fig(2, 1, (10, 8))
    summary: dict[str, Any] = {}
    for row, curve in enumerate(("positive", "negative")):
        rep, res = _run(ShiftOptions(friction=curve, pressure_burst=BURST),  # type: ignore[arg-type]
                        progress)
        _twists(ax[row, 0], res, f"Fig 16: relative displacements, burst added, {curve} curve")
        _phase_lines(ax[row, 0], rep)
        summary[curve] = rep.to_dict()
    summary["figure"] = _save(fig, out, "fig16")
    return summary


def fig17(out: Path, progress: Progress = None) -> dict[str, Any]:
    rep, res = _run(ShiftOptions(friction="negative"), progress)
    fig, ax = _fig()
    _twists(ax[0, 0], res, "Fig 17: relative displacements, negative curve, no oscillation")
    _phase_lines(ax[0, 0], rep)
    return {**rep.to_dict(), "figure": _save(fig, out, "fig17")}


def _stick_plot(res: SimulationResult, rep: ShiftReport, title: str, out: Path, name: str,
                zoom: tuple[float, float] | None) -> str:
    fig, ax = _fig(2 if zoom else 1, 1, (10, 7 if zoom else 4.5))
    c1 = res.element("C1")
    spans = [(ax[0, 0], None)] + ([(ax[1, 0], zoom)] if zoom else [])
    for a, win in spans:
        sel = slice(None) if win is None else (res.t >= win[0]) & (res.t <= win[1])
        t = res.t[sel]
        a.plot(t, res.tst[sel, c1], label="Tst (holding)")
        sliding = np.where(res.element_state[sel, c1] == ClutchState.SLIPPING,
                           np.abs(res.element_torque[sel, c1]), np.nan)
        a.plot(t, sliding, label="Ts (sliding)")
        a.plot(t, np.abs(res.tint[sel, c1]), label="|Tint| (stuck)")
        a.set_ylabel("torque (Nm)")
        a2 = a.twinx()
        a2.plot(t, res.slip[sel, c1], color="k", lw=0.6, label="slip")
        a2.set_ylabel("slip drum - hub (rad/s)")
        a.set_xlabel("time (s)")
        a.legend(fontsize=7, loc="upper left")
        for e in rep.stick_slip_events:
            if e.element == "C1" and (win is None or win[0] <= e.time <= win[1]):
                a.axvline(e.time, color="r" if e.kind is EventKind.BREAK_AWAY else "g", lw=0.5)
    ax[0, 0].set_title(title)
    return _save(fig, out, name)


def fig18(out: Path, progress: Progress = None) -> dict[str, Any]:
    rep, res = _nominal(progress)
    d = rep.to_dict()
    d["figure"] = _stick_plot(res, rep, "Fig 18: positive curve, nominal shift", out, "fig18",
                              None)
    return d


def fig19(out: Path, progress: Progress = None) -> dict[str, Any]:
    rep, res = _run(ShiftOptions(friction="negative", ramp_at=1.58, pressure_burst=BURST),
                    progress)
    lock = float(rep.first_lock or 1.25)
    d = rep.to_dict()
    d["paper"] = PAPER["fig19"]
    d["figure"] = _stick_plot(res, rep, "Fig 19: negative curve, burst, ramp at 1.58 s", out,
                              "fig19", (lock - 0.01, lock + 0.06))
    return d


def fig20(out: Path, progress: Progress = None) -> dict[str, Any]:
    rep, res = _run(ShiftOptions(friction="positive", ramp_at=1.58, pressure_burst=BURST,
                                 turbine_oscillation=10.0), progress)
    d = rep.to_dict()
    d["paper_closest_approach_s"] = PAPER["fig20_closest_approach_s"]
    d["figure"] = _stick_plot(res, rep, "Fig 20: positive curve, burst, ramp 1.58 s, 10 % "
                              "turbine-torque oscillation", out, "fig20", None)
    return d


FIGURES: dict[str, Callable[[Path, Progress], dict[str, Any]]] = {
    "fig10": fig10, "fig11": fig11, "fig12": fig12, "fig13": fig13, "fig14": fig14,
    "fig15": fig15, "fig16": fig16, "fig17": fig17, "fig18": fig18, "fig19": fig19,
    "fig20": fig20,
}


def run(figure: str, out: str | Path, progress: Progress = None) -> dict[str, Any]:
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    if figure not in FIGURES:
        raise ValueError(f"unknown figure {figure!r} (choose from {sorted(FIGURES)})")
    return FIGURES[figure](d, progress)
