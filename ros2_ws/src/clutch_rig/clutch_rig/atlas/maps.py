"""Maps of an atlas table: heat maps over 2-D slices with the stick-slip boundary as a contour,
line plots over 1-D slices, and an index page (Markdown) of all of them.

A slice fixes every axis that is not drawn: one panel per combination of the other grid axes'
values.  Latin-hypercube parameters are drawn as scattered points (colour = metric) with the
boundary from a triangulation.  Failed points are blank cells (heat maps) or gaps (lines).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from .spec import AtlasSpec, Axis, MapSpec

__all__ = ["MAPS_DIR", "MapFile", "default_maps", "draw_maps"]

MAPS_DIR = "maps"
BOUNDARY = "m.stick_slip"   # 1 where the oncoming element broke away after its first lock

UNITS = {
    "shift_time": "s", "torque_phase_duration": "s", "inertia_phase_duration": "s",
    "engagement_start": "s", "inertia_phase_start": "s", "first_lock": "s", "lockup": "s",
    "dissipated_energy": "J", "peak_slip_power": "W", "dissipated_energy_per_area": "J/m²",
    "peak_slip_power_per_area": "W/m²", "locks": "", "break_aways": "", "stick_slip": "",
    "stick_slip_span": "s", "stick_slip_burst_span": "s", "min_holding_margin": "N m",
    "output_torque_pre": "N m", "output_torque_dip": "N m", "output_torque_dip_pct": "%",
    "output_torque_overshoot": "N m", "output_torque_overshoot_pct": "%", "jerk_peak": "m/s³",
    "jerk_rms": "m/s³", "judder_p2p": "N m", "judder_frequency": "Hz",
    "hub_accel_amplitude": "rad/s²",
}


@dataclass(frozen=True)
class MapFile:
    path: Path
    spec: MapSpec
    panels: int
    caption: str


def default_maps(spec: AtlasSpec) -> tuple[MapSpec, ...]:
    """Without ``maps`` in the spec: break-aways over the first two parameters (or one)."""
    ps = spec.params
    return (MapSpec("break_aways", ps[0], ps[1] if len(ps) > 1 else None),)


def _label(metric: str) -> str:
    u = UNITS.get(metric, "")
    return f"{metric} [{u}]" if u else metric


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _slug(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in s)


def _edges(vals: np.ndarray, log: bool) -> np.ndarray:
    v = np.log(vals) if log else vals.astype(float)
    if v.size == 1:
        e = np.array([v[0] - 0.5, v[0] + 0.5]) if not log else np.array([v[0] - 0.1, v[0] + 0.1])
    else:
        mid = 0.5 * (v[1:] + v[:-1])
        e = np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
    return np.exp(e) if log else e


def _numeric(axis: Axis, j: int) -> bool:
    return all(isinstance(v[j], (int, float)) and not isinstance(v[j], bool)
               for v in axis.values)


def draw_maps(spec: AtlasSpec, table: pa.Table, out: str | Path,
              maps: Sequence[MapSpec] | None = None) -> Path:
    """Draw every map into ``out/maps``; returns the index page."""
    import matplotlib

    matplotlib.use("Agg")
    d = Path(out) / MAPS_DIR
    d.mkdir(parents=True, exist_ok=True)
    cols = table.to_pydict()
    ok = np.array([s == "ok" for s in cols["status"]], dtype=bool)
    files = []
    for k, m in enumerate(maps if maps is not None else (spec.maps or default_maps(spec))):
        files.append(_draw(spec, cols, ok, m, d, k))
    return _index(spec, table, files, d)


def _draw(spec: AtlasSpec, cols: dict[str, list[Any]], ok: np.ndarray, m: MapSpec, d: Path,
          k: int) -> MapFile:
    import matplotlib.pyplot as plt

    drawn = [m.x] + ([m.y] if m.y else [])
    ax_x = spec.axis_of(m.x)
    ax_y = spec.axis_of(m.y) if m.y else None
    scattered = ax_x.kind == "lhs" or (ax_y is not None and ax_y.kind == "lhs")
    # facets: every other axis (a Latin hypercube axis not drawn is a facet of its samples)
    others = [a for a in spec.axes if not (set(a.params) & set(drawn))]
    combos = list(itertools.product(*(range(len(a.values)) for a in others))) or [()]
    vals = np.array([np.nan if v is None else v for v in cols[f"m.{m.metric}"]], dtype=float)
    vals[~ok] = np.nan
    bnd = np.array([np.nan if v is None else v for v in cols[BOUNDARY]], dtype=float)
    bnd[~ok] = np.nan
    n = len(combos)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 4.2 * nrow), squeeze=False,
                             layout="constrained")
    finite = vals[np.isfinite(vals)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmin == vmax:
        vmin, vmax = vmin - 0.5, vmax + 0.5
    mappable = None
    for i, combo in enumerate(combos):
        ax = axes[i // ncol, i % ncol]
        sel = np.ones(len(vals), dtype=bool)
        title = []
        for a, vi in zip(others, combo, strict=True):
            for j, p in enumerate(a.params):
                want = a.values[vi][j]
                sel &= np.array([c == want for c in cols[f"p.{p}"]], dtype=bool)
                title.append(f"{p} = {_fmt(want)}")
        xs = np.array(cols[f"p.{m.x}"], dtype=object)[sel]
        if m.y is None:
            _line(ax, spec, m, xs, vals[sel], bnd[sel], ax_x)
        elif scattered:
            ys = np.array(cols[f"p.{m.y}"], dtype=object)[sel]
            mappable = _scatter(ax, xs, ys, vals[sel], bnd[sel], vmin, vmax) or mappable
        else:
            assert ax_y is not None
            ys = np.array(cols[f"p.{m.y}"], dtype=object)[sel]
            mappable = _heat(ax, m, xs, ys, vals[sel], bnd[sel], ax_x, ax_y, vmin, vmax) \
                or mappable
        ax.set_xlabel(m.x)
        if i % ncol == 0:
            ax.set_ylabel(m.y if m.y else _label(m.metric))
        ax.set_title(", ".join(title) if title else (m.title or m.metric), fontsize=9)
        ax.grid(True, alpha=0.25)
        for axis_name, drawn_axis in (("x", ax_x), ("y", ax_y)):
            if drawn_axis is not None and not drawn_axis.log and _numeric(drawn_axis, 0):
                ax.ticklabel_format(axis=axis_name, style="sci", scilimits=(-2, 4))
    for i in range(n, nrow * ncol):
        axes[i // ncol, i % ncol].set_visible(False)
    if mappable is not None:
        fig.colorbar(mappable, ax=axes[:, :].ravel().tolist(), label=_label(m.metric))
    head = m.title or (f"{m.metric} over {m.x}" + (f" × {m.y}" if m.y else ""))
    fig.suptitle(head + ("  (white line: stick–slip boundary)" if m.y else ""), fontsize=11)
    name = f"{k:02d}_{_slug(m.metric)}__{_slug(m.x)}" + (f"__{_slug(m.y)}" if m.y else "")
    path = d / f"{name}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    caption = (f"{'heat map' if m.y else 'line plot'} of `{m.metric}` over `{m.x}`"
               + (f" × `{m.y}`" if m.y else "")
               + (f"; panels: {', '.join(p for a in others for p in a.params)}" if others
                  else ""))
    return MapFile(path, m, n, caption)


def _line(ax: Any, spec: AtlasSpec, m: MapSpec, xs: np.ndarray, v: np.ndarray, b: np.ndarray,
          ax_x: Axis) -> None:
    try:
        x = xs.astype(float)
        order = np.argsort(x, kind="stable")
        ax.plot(x[order], v[order], "o-", ms=3, lw=1.2, label=m.metric)
        slip = np.isfinite(b) & (b > 0.5)
        ax.plot(x[slip], v[slip], "rx", ms=6, label="stick–slip")
        if ax_x.log:
            ax.set_xscale("log")
    except (TypeError, ValueError):
        labels = [str(s) for s in xs]
        ax.bar(range(len(v)), np.nan_to_num(v), tick_label=labels)
    ax.legend(fontsize=7)


def _heat(ax: Any, m: MapSpec, xs: np.ndarray, ys: np.ndarray, v: np.ndarray, b: np.ndarray,
          ax_x: Axis, ax_y: Axis, vmin: float, vmax: float) -> Any:
    ux = [t[0] for t in ax_x.values]
    uy = [t[0] for t in ax_y.values]
    grid = np.full((len(uy), len(ux)), np.nan)
    gb = np.full((len(uy), len(ux)), np.nan)
    for x, y, val, bb in zip(xs, ys, v, b, strict=True):
        grid[uy.index(y), ux.index(x)] = val
        gb[uy.index(y), ux.index(x)] = bb
    num_x, num_y = _numeric(ax_x, 0), _numeric(ax_y, 0)
    if num_x and num_y:
        xv, yv = np.array(ux, float), np.array(uy, float)
        ox, oy = np.argsort(xv), np.argsort(yv)
        xv, yv, grid, gb = xv[ox], yv[oy], grid[np.ix_(oy, ox)], gb[np.ix_(oy, ox)]
        pc = ax.pcolormesh(_edges(xv, ax_x.log), _edges(yv, ax_y.log),
                           np.ma.masked_invalid(grid), vmin=vmin, vmax=vmax, cmap="viridis",
                           shading="flat")
        if ax_x.log:
            ax.set_xscale("log")
        if ax_y.log:
            ax.set_yscale("log")
        if gb.shape[0] > 1 and gb.shape[1] > 1 and np.nanmin(gb) < 0.5 < np.nanmax(gb):
            ax.contour(xv, yv, np.nan_to_num(gb, nan=0.0), levels=[0.5], colors="w",
                       linewidths=1.8)
        return pc
    pc = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", vmin=vmin,
                   vmax=vmax, cmap="viridis")
    ax.set_xticks(range(len(ux)), [_fmt(u) for u in ux])
    ax.set_yticks(range(len(uy)), [_fmt(u) for u in uy])
    if gb.shape[0] > 1 and gb.shape[1] > 1 and np.nanmin(gb) < 0.5 < np.nanmax(gb):
        ax.contour(np.nan_to_num(gb, nan=0.0), levels=[0.5], colors="w", linewidths=1.8)
    return pc


def _scatter(ax: Any, xs: np.ndarray, ys: np.ndarray, v: np.ndarray, b: np.ndarray,
             vmin: float, vmax: float) -> Any:
    x, y = xs.astype(float), ys.astype(float)
    sc = ax.scatter(x, y, c=v, vmin=vmin, vmax=vmax, cmap="viridis", s=28, edgecolors="k",
                    linewidths=0.3)
    ok = np.isfinite(b)
    if ok.sum() >= 3 and np.nanmin(b) < 0.5 < np.nanmax(b):
        try:
            ax.tricontour(x[ok], y[ok], b[ok], levels=[0.5], colors="r", linewidths=1.5)
        except (ValueError, RuntimeError):  # degenerate triangulation (collinear samples)
            pass
    return sc


def _index(spec: AtlasSpec, table: pa.Table, files: list[MapFile], d: Path) -> Path:
    status = table.column("status").to_pylist()
    counts = {s: status.count(s) for s in sorted(set(status))}
    lines = [f"# {spec.title or 'Atlas'}", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    lines += [f"Model `{spec.model}`, {table.num_rows} point(s); status: "
              + ", ".join(f"{k} {v}" for k, v in counts.items()) + ".", ""]
    lines += ["Axes: " + "; ".join(
        f"`{', '.join(a.params)}` ({a.kind}, {len(a.values)} value(s))" for a in spec.axes), ""]
    lines += ["The stick–slip boundary (white contour on heat maps, red on scattered samples) "
              "separates points whose oncoming element broke away after its first lock "
              "(`stick_slip` = 1) from the rest.", ""]
    for f in files:
        lines += [f"## {f.spec.title or f.spec.metric}", "", f.caption + ".", "",
                  f"![{f.spec.metric}]({f.path.name})", ""]
    idx = d / "index.md"
    idx.write_text("\n".join(lines))
    return idx
