"""The 4-DOF studies of Crowther et al. 2004, section 2 (Table 2, Figs 3-6).

Settings (paper section 2.3): coordinates 1-2 at 630 rad/s, 3-4 at 210 rad/s, T1 = 200 Nm,
T4 = 180 Nm, mu0 = 0.13, the same initial twist in every run (quasi-static equilibrium with the
sliding torque at mu = 0.0881), all in ``configs/fourdof.yaml``.

Assumptions where the paper is silent (stated in docs/physics.md):

* Figs 3-4: mu_static = mu0 = 0.13 ("the same static value for the coefficient of friction");
* Fig 4: F(t) = 6000 (1 + 0.10 sin(2 pi f t)) from t = 0, f = 35.6 / 88.5 Hz, mu' = 0;
* Fig 5: mu(s) = 0.13 for s >= 200 rad/s rising linearly to 0.15 at s = 0 (slope -1e-4 s/rad,
  the magnitude used in Fig 3), mu_static = 0.16 (paper);
* Fig 6: T1(t) = 200 (1 + a sin(2 pi 35.6 t)); the paper gives no amplitude, so the smallest
  ``a`` that produces stick-slip is searched.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..engine import SolverOptions, simulate
from ..friction import TabulatedMu
from ..network import Network, load_network, packaged_config, replace_friction, replace_source
from ..profiles import Constant, Fluctuation
from ..result import SimulationResult
from ..stability import modal_analysis
from ..state import EventKind

__all__ = [
    "PAPER",
    "GrowthFit",
    "fig3",
    "fig4",
    "fig4_network",
    "fig5",
    "fig5_network",
    "fig6",
    "fig6_network",
    "fig6_threshold",
    "fourdof_network",
    "measure_growth",
    "plot_runs",
    "stability_table",
    "strip_private",
]

# Values printed in the paper, for reporting beside ours.
PAPER: dict[str, Any] = {
    "table2": {  # mu' -> [(real, imag as printed, Hz)]
        0.0: [(0.0, 5.559, 88.5), (0.0, 2.236, 35.6)],
        1e-4: [(-0.192, 5.559, 88.5), (-0.278, 2.236, 35.6)],
        -1e-4: [(0.192, 5.559, 88.5), (0.278, 2.236, 35.6)],
    },
    "fig4_span": {35.6: 0.15, 88.5: 0.12},  # s, "stick-slip occurs for around ..."
    "f_lower": 35.6,
    "f_upper": 88.5,
}


def fourdof_network(overrides: Mapping[str, float] | None = None) -> Network:
    """The Table 1 network (``configs/fourdof.yaml``) with optional parameter overrides."""
    return load_network(packaged_config("fourdof"), overrides)


def stability_table(slope: float, overrides: Mapping[str, float] | None = None,
                    slip: float = 420.0) -> list[dict[str, Any]]:
    """All eigenvalues of the sliding 4-DOF system at friction slope ``slope`` (eq 16)."""
    ov = dict(overrides or {})
    ov["mu_slope"] = slope
    ma = modal_analysis(fourdof_network(ov), slip={"clutch": slip})
    return [{"real": m.real, "imag": m.imag, "frequency_hz": m.frequency_hz,
             "damping_ratio": m.damping_ratio, "shares": dict(m.shares)} for m in ma.modes]


# ------------------------------------------------------------------ growth rates ---------------

@dataclass(frozen=True)
class GrowthFit:
    rate: float  # 1/s, fitted slope of ln(envelope)
    frequency_hz: float  # from the peak spacing
    cycles: int
    t0: float
    t1: float


def _moving_average(y: np.ndarray, n: int) -> np.ndarray:
    if n < 2:
        return y.copy()
    k = np.ones(n) / n
    pad = n // 2
    yp = np.concatenate([np.full(pad, y[0]), y, np.full(n - 1 - pad, y[-1])])
    return np.convolve(yp, k, mode="valid")


def measure_growth(t: np.ndarray, y: np.ndarray, period: float) -> GrowthFit:
    """Envelope growth rate of the oscillation in ``y`` (uniformly sampled) with nominal period.

    The slow trend is removed by a twice-applied centred moving average over one period; the
    envelope is the extreme |y| of every half cycle between zero crossings; ln(envelope) is
    fitted by least squares.  Edge cycles (one period at each end) are dropped."""
    dt = float(np.median(np.diff(t)))
    nwin = max(round(period / dt), 1)
    trend = _moving_average(_moving_average(y, nwin), nwin)
    z = y - trend
    keep = (t >= t[0] + 1.5 * period) & (t <= t[-1] - 1.5 * period)
    tz, zz = t[keep], z[keep]
    sgn = np.signbit(zz)
    cross = np.nonzero(sgn[1:] != sgn[:-1])[0]
    amps, times = [], []
    for i0, i1 in itertools.pairwise(cross):
        seg = np.abs(zz[i0 + 1:i1 + 1])
        if seg.size == 0:
            continue
        k = int(np.argmax(seg))
        # parabolic refinement of the peak
        kk = i0 + 1 + k
        if 0 < kk < zz.size - 1:
            y0, y1, y2 = abs(zz[kk - 1]), abs(zz[kk]), abs(zz[kk + 1])
            den = y0 - 2 * y1 + y2
            off = 0.5 * (y0 - y2) / den if den != 0 else 0.0
            amps.append(y1 - 0.25 * (y0 - y2) * off)
            times.append(tz[kk] + off * dt)
        else:
            amps.append(seg[k])
            times.append(tz[kk])
    if len(amps) < 4:
        raise ValueError("too few cycles to measure a growth rate")
    ta, la = np.array(times), np.log(np.array(amps))
    rate = float(np.polyfit(ta, la, 1)[0])
    freq = (len(times) - 1) / (2.0 * (times[-1] - times[0]))
    return GrowthFit(rate, freq, len(times) // 2, float(ta[0]), float(ta[-1]))


def fig3(slopes: Sequence[float] = (0.0, 1e-4, -1e-4), dt: float = 2e-4, t_end: float = 1.2,
         progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fig 3: flat / positive / negative friction slope; measured envelope growth rates of the
    upper (88.5 Hz, shaft k1 torque) and lower (35.6 Hz, shaft k2 torque) modes while sliding,
    next to the eigenvalue real parts."""
    out: dict[str, Any] = {"runs": []}
    results: dict[float, SimulationResult] = {}
    for slope in slopes:
        net = fourdof_network({"mu_slope": slope})
        res = simulate(net, t_end, SolverOptions(dt=dt), progress)
        results[slope] = res
        ma = modal_analysis(net, slip={"clutch": 420.0})
        locks = res.stick_slip("clutch")
        t_lock = locks["first_lock"] if locks["first_lock"] is not None else res.t[-1]
        sel = res.t < t_lock - 1e-3
        t = res.t[sel]
        # uniform samples only (drop event duplicates)
        t, iu = np.unique(t, return_index=True)
        run: dict[str, Any] = {"slope": slope, "first_lock": locks["first_lock"],
                               "events": [e.to_dict() for e in res.events], "modes": {}}
        for label, shaft, f_nom in (("upper", "k1", PAPER["f_upper"]),
                                    ("lower", "k2", PAPER["f_lower"])):
            mode = ma.nearest(f_nom)
            y = res.shaft_torque[sel][iu, res.shaft(shaft)]
            fit = measure_growth(t, y, 1.0 / mode.frequency_hz)
            err = (abs(fit.rate - mode.real) / abs(mode.real)) if mode.real != 0 else None
            run["modes"][label] = {
                "eigen_real": mode.real, "eigen_frequency_hz": mode.frequency_hz,
                "measured_rate": fit.rate, "measured_frequency_hz": fit.frequency_hz,
                "relative_error": err, "cycles": fit.cycles, "window": [fit.t0, fit.t1],
                "signal": f"shaft {shaft} torque"}
        out["runs"].append(run)
    out["_results"] = results
    return out


# ------------------------------------------------------------------ Fig 4 ---------------------

def fig4_network(frequency: float | None, amplitude_pct: float = 10.0,
                 mu_static: float | None = None,
                 overrides: Mapping[str, float] | None = None) -> Network:
    """Table 1 network with F(t) = F (1 + amplitude sin(2 pi f t)) (None: no fluctuation)."""
    net = fourdof_network(overrides)
    F = net.parameter("F")
    changes: dict[str, Any] = {}
    if frequency is not None:
        changes["normal_force"] = Fluctuation(Constant(F), amplitude_pct, frequency)
    if mu_static is not None:
        changes["mu_static"] = mu_static
    return replace_friction(net, "clutch", **changes) if changes else net


def fig4(frequencies: Iterable[float] = (35.6, 88.5), mu_statics: Iterable[float] = (0.13, 0.14,
         0.15), dt: float = 2e-4, t_end: float = 1.2,
         progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fig 4 runs: +-10 % pressure fluctuation at the two natural frequencies (mu' = 0), the
    unfluctuated reference, and the mu_static study."""
    opts = SolverOptions(dt=dt)
    out: dict[str, Any] = {"runs": [], "paper_span": PAPER["fig4_span"]}
    results: dict[str, SimulationResult] = {}
    ref = simulate(fig4_network(None), t_end, opts, progress)
    results["none"] = ref
    out["no_fluctuation"] = ref.stick_slip("clutch")
    for f in frequencies:
        for mus in mu_statics:
            res = simulate(fig4_network(f, mu_static=mus), t_end, opts, progress)
            results[f"{f}@{mus}"] = res
            ss = res.stick_slip("clutch")
            out["runs"].append({"frequency_hz": f, "mu_static": mus, **ss,
                                "paper_span": PAPER["fig4_span"].get(f),
                                "events": [e.to_dict() for e in res.events]})
    out["_results"] = results
    return out


# ------------------------------------------------------------------ Fig 5 ---------------------

FIG5_CURVE = TabulatedMu((0.0, 200.0), (0.15, 0.13))


def fig5_network() -> Network:
    return replace_friction(fourdof_network(), "clutch", friction=FIG5_CURVE, mu_static=0.16)


def fig5(dt: float = 2e-4, t_end: float = 1.2,
         progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fig 5: judder approaching engagement (friction curve rising as slip -> 0)."""
    net = fig5_network()
    res = simulate(net, t_end, SolverOptions(dt=dt), progress)
    ma = modal_analysis(net, slip={"clutch": 100.0})
    return {"curve": {"slip": list(FIG5_CURVE.slip), "mu": list(FIG5_CURVE.mu)},
            "mu_static": 0.16, "stick_slip": res.stick_slip("clutch"),
            "events": [e.to_dict() for e in res.events],
            "modes_at_100rad_s": [{"frequency_hz": m.frequency_hz, "real": m.real}
                                  for m in ma.oscillatory()],
            "_results": {"fig5": res}}


# ------------------------------------------------------------------ Fig 6 ---------------------

def fig6_network(amplitude_pct: float, frequency: float = 35.6) -> Network:
    net = fourdof_network()
    T1 = net.parameter("T1")
    return replace_source(net, "T1", model=Fluctuation(Constant(T1), amplitude_pct, frequency))


def _has_stick_slip(res: SimulationResult) -> bool:
    ss = res.stick_slip("clutch")
    return ss["first_lock"] is not None and ss["break_aways"] > 0


def fig6_threshold(frequency: float = 35.6, dt: float = 5e-4, t_end: float = 1.2,
                   lo: float = 0.0, hi: float = 100.0, tol: float = 0.05, scan: int = 21,
                   ) -> dict[str, Any]:
    """Smallest engine-torque fluctuation amplitude (% of T1) giving stick-slip: a coarse scan
    (stick-slip need not be monotonic in the amplitude) then bisection below the first hit."""
    opts = SolverOptions(dt=dt)
    amps = np.linspace(lo, hi, scan)
    hits = []
    first = None
    prev = lo
    for a in amps:
        r = simulate(fig6_network(float(a), frequency), t_end, opts)
        ok = _has_stick_slip(r)
        hits.append((float(a), ok))
        if ok:
            first = float(a)
            break
        prev = float(a)
    if first is None:
        return {"threshold_pct": None, "scan": hits}
    a_lo, a_hi = prev, first
    while a_hi - a_lo > tol:
        mid = 0.5 * (a_lo + a_hi)
        if _has_stick_slip(simulate(fig6_network(mid, frequency), t_end, opts)):
            a_hi = mid
        else:
            a_lo = mid
    return {"threshold_pct": a_hi, "below_pct": a_lo, "threshold_torque_nm": a_hi / 100 * 200.0,
            "scan": hits, "frequency_hz": frequency, "dt": dt, "t_end": t_end}


def fig6(amplitude_pct: float | None = None, dt: float = 2e-4, t_end: float = 1.2,
         progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fig 6: engine torque fluctuated at 35.6 Hz; threshold search, and a run just above it
    (or at ``amplitude_pct``)."""
    thr = fig6_threshold()
    amp = amplitude_pct if amplitude_pct is not None else (
        1.2 * thr["threshold_pct"] if thr["threshold_pct"] is not None else 10.0)
    res = simulate(fig6_network(amp), t_end, SolverOptions(dt=dt), progress)
    return {"threshold": thr, "amplitude_pct": amp, "stick_slip": res.stick_slip("clutch"),
            "events": [e.to_dict() for e in res.events], "_results": {"fig6": res}}


# ------------------------------------------------------------------ plots ---------------------

def plot_runs(results: Mapping[str, SimulationResult], title: str, path: str) -> None:
    """Velocities, shaft torques and Tst / Tint / slip per run (one column per run)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(results)
    fig, axes = plt.subplots(3, k, figsize=(4.2 * k, 8.5), squeeze=False, sharex="col")
    for c, (label, r) in enumerate(results.items()):
        ax = axes[0, c]
        for i, name in enumerate(r.coordinate_names):
            ax.plot(r.t, r.omega[:, i], lw=0.8, label=name)
        ax.set_title(label, fontsize=9)
        ax.set_ylabel("speed (rad/s)")
        ax.legend(fontsize=7)
        ax = axes[1, c]
        for name in ("k1", "k2"):
            ax.plot(r.t, r.shaft_torque[:, r.shaft(name)], lw=0.7, label=f"shaft {name}")
        ax.set_ylabel("shaft torque (Nm)")
        ax.legend(fontsize=7)
        ax = axes[2, c]
        j = r.element("clutch")
        ax.plot(r.t, r.element_torque[:, j], "k-", lw=0.7, label="Tc / Tint")
        ax.plot(r.t, r.tst[:, j], "k:", lw=0.8, label="Tst")
        ax2 = ax.twinx()
        ax2.plot(r.t, r.slip[:, j], "k--", lw=0.6)
        ax2.set_ylabel("slip (rad/s)", fontsize=8)
        for e in r.events:
            ax.axvline(e.time, color="r" if e.kind is EventKind.BREAK_AWAY else "g", lw=0.4,
                       alpha=0.5)
        ax.set_ylabel("clutch torque (Nm)")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def strip_private(d: Any) -> Any:
    """``d`` without its private (``_``-prefixed) keys, at any depth; write the rest with
    :func:`clutch_rig.jsonio.write_json` (which turns NaN / inf into null)."""
    if isinstance(d, dict):
        return {k: strip_private(v) for k, v in d.items() if not str(k).startswith("_")}
    if isinstance(d, list | tuple):
        return [strip_private(v) for v in d]
    return d
