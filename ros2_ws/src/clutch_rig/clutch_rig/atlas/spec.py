"""Atlas spec (YAML): a base case, axes over any option or network parameter, maps; expanded into
point configurations in a fixed order.

Document (every key strict: an unknown key is refused with its path and the nearest valid key)::

    model: shift | fourdof
    base:                       # options of one run (see OPTION_KEYS); set: the --set overrides
      friction: negative
      pressure_burst: {kpa: 200, frequency_hz: 80, t0: 0.95, duration: 0.25}
      set: {neg_slope: -1.0e-4}
    metrics: {judder_window: 0.3}            # clutch_rig.metrics.MetricOptions fields
    axes:
      - {param: set.neg_slope, linspace: [-1.0e-4, 5.0e-5, 7]}
      - {param: ramp_at, values: [1.28, 1.58]}
      - {param: pressure_oscillation.frequency_hz, logspace: [10, 250, 9]}
      - lhs: {samples: 20, seed: 1, params: {set.C1_slope: [2.0e5, 3.0e5]}}
    maps:
      - {metric: break_aways, x: set.neg_slope, y: ramp_at}
      - {metric: min_holding_margin, x: set.neg_slope}

Points are the Cartesian product of the axes in the order given (the last axis varies fastest);
a Latin-hypercube entry is one axis whose values are its joint samples.
"""

from __future__ import annotations

import decimal
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..config_keys import check_keys, child, item, nearest_hint, unknown_choice
from ..errors import ConfigError
from .point import PointConfig, point_config

__all__ = ["OPTION_KEYS", "AtlasSpec", "Axis", "MapSpec", "load_spec", "parse_spec"]

MODELS = ("shift", "fourdof")
TOP_KEYS = ("model", "base", "metrics", "axes", "maps", "title", "description")
#: scalar options of each model (set.<NAME> and the sub-keys of the blocks below come on top)
OPTION_KEYS: dict[str, dict[str, type | tuple[type, ...]]] = {
    "shift": {"friction": str, "damping": bool, "ramp_at": (int, float),
              "turbine_oscillation": (int, float), "t_end": (int, float), "dt": (int, float),
              "event_tol": (int, float), "tint": str},
    "fourdof": {"t_end": (int, float), "dt": (int, float), "event_tol": (int, float),
                "tint": str},
}
BLOCKS: dict[str, dict[str, tuple[str, ...]]] = {
    "shift": {"pressure_oscillation": ("amplitude_pct", "frequency_hz"),
              "pressure_burst": ("kpa", "frequency_hz", "t0", "duration")},
    "fourdof": {"pressure_oscillation": ("amplitude_pct", "frequency_hz")},
}
CHOICES = {"friction": ("positive", "negative"), "tint": ("exact", "paper")}
DEFAULTS: dict[str, dict[str, Any]] = {
    "shift": {"friction": "positive", "damping": True, "ramp_at": None,
              "turbine_oscillation": None, "t_end": 2.5, "dt": 1e-4, "event_tol": 1e-6,
              "tint": "exact", "pressure_oscillation": None, "pressure_burst": None},
    "fourdof": {"t_end": 1.2, "dt": 2e-4, "event_tol": 1e-9, "tint": "exact",
                "pressure_oscillation": None},
}
METRIC_KEYS = ("pre_window", "settle", "judder_window", "burst_gap")
AXIS_KINDS = ("values", "linspace", "logspace")


@dataclass(frozen=True)
class Axis:
    """One sweep dimension: ``params`` (one path, or several for a Latin hypercube) and its
    values (tuples, one entry per param)."""

    params: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    kind: str  # values | linspace | logspace | lhs

    @property
    def log(self) -> bool:
        return self.kind == "logspace"


@dataclass(frozen=True)
class MapSpec:
    metric: str
    x: str
    y: str | None = None
    title: str | None = None


@dataclass(frozen=True)
class AtlasSpec:
    model: str
    base: Mapping[str, Any]       # resolved options (defaults filled in), plus "set"
    metrics: Mapping[str, float]
    axes: tuple[Axis, ...]
    maps: tuple[MapSpec, ...]
    title: str = ""
    description: str = ""
    source: str = ""

    @property
    def params(self) -> tuple[str, ...]:
        return tuple(p for a in self.axes for p in a.params)

    def axis_of(self, param: str) -> Axis:
        for a in self.axes:
            if param in a.params:
                return a
        raise ConfigError(f"{param!r} is not an axis ({nearest_hint(param, self.params)})")

    def points(self) -> list[PointConfig]:
        """Every point, in spec order (index 0..n-1)."""
        out: list[PointConfig] = []
        for i, combo in enumerate(itertools.product(*(a.values for a in self.axes))):
            assign: dict[str, Any] = {}
            for axis, vals in zip(self.axes, combo, strict=True):
                assign.update(zip(axis.params, vals, strict=True))
            out.append(point_config(i, self.model, self.base, self.metrics, assign))
        return out


# ------------------------------------------------------------------------ parsing ------------

def load_spec(path: str | Path) -> AtlasSpec:
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read atlas spec {p}: {exc}") from exc
    try:
        return parse_spec(data, source=str(p))
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def _network_parameters(model: str) -> tuple[str, ...]:
    if model == "shift":
        from ..powertrain.config import load_at13_dict

        params = load_at13_dict().get("parameters", {})
    else:
        from ..network import packaged_config

        params = (yaml.safe_load(packaged_config("fourdof").read_text()) or {}).get(
            "parameters", {})
    return tuple(str(k) for k in params)


def _number(v: Any, path: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{path}: expected a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise ConfigError(f"{path}: expected a finite number, got {v!r}")
    return f


class _Paths:
    """The addressable option paths of one model and the check of a value at a path."""

    def __init__(self, model: str) -> None:
        self.model = model
        self.scalars = OPTION_KEYS[model]
        self.blocks = BLOCKS[model]
        self.network = _network_parameters(model)

    def all(self) -> list[str]:
        out = list(self.scalars)
        out += [f"{b}.{k}" for b, ks in self.blocks.items() for k in ks]
        out += [f"set.{n}" for n in self.network]
        return out

    def check_path(self, p: Any, where: str) -> str:
        if not isinstance(p, str) or p not in self.all():
            raise ConfigError(f"{where}: unknown parameter {p!r} for model {self.model!r} "
                              f"({nearest_hint(str(p), self.all())})")
        return p

    def value(self, p: str, v: Any, where: str) -> Any:
        """A checked value for path ``p`` (numbers as float)."""
        if p.startswith("set.") or "." in p:
            return _number(v, where)
        want = self.scalars[p]
        if v is None and p in ("ramp_at", "turbine_oscillation"):
            return None
        if want is bool:
            if not isinstance(v, bool):
                raise ConfigError(f"{where}: expected true/false, got {v!r}")
            return v
        if want is str:
            if p in CHOICES and v not in CHOICES[p]:
                raise unknown_choice(where, v, CHOICES[p], p)
            return v
        return _number(v, where)


def _parse_base(model: str, raw: Any, paths: _Paths) -> dict[str, Any]:
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise ConfigError("base: expected a mapping of options")
    check_keys(raw, [*paths.scalars, *paths.blocks, "set"], "base", f"model {model!r}")
    base = dict(DEFAULTS[model])
    for k, v in raw.items():
        where = child("base", k)
        if k == "set":
            if not isinstance(v, Mapping):
                raise ConfigError(f"{where}: expected NAME: VALUE pairs (the --set overrides)")
            check_keys(v, paths.network, where, f"the {model} network parameters")
            base["set"] = {str(n): _number(x, child(where, n)) for n, x in v.items()}
        elif k in paths.blocks:
            if v is None:
                base[k] = None
                continue
            if not isinstance(v, Mapping):
                raise ConfigError(f"{where}: expected a mapping with {', '.join(paths.blocks[k])}")
            check_keys(v, paths.blocks[k], where)
            missing = [s for s in paths.blocks[k] if s not in v]
            if missing:
                raise ConfigError(f"{where}: missing {', '.join(missing)}")
            base[k] = {s: _number(v[s], child(where, s)) for s in paths.blocks[k]}
        else:
            base[k] = paths.value(k, v, where)
    base.setdefault("set", {})
    return base


def _parse_axis(i: int, raw: Any, paths: _Paths, base: Mapping[str, Any]) -> Axis:
    where = item("axes", i)
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: expected a mapping (param + values/linspace/logspace, "
                          "or lhs)")
    if "lhs" in raw:
        check_keys(raw, ("lhs",), where)
        return _parse_lhs(child(where, "lhs"), raw["lhs"], paths, base)
    check_keys(raw, ("param", *AXIS_KINDS), where)
    if "param" not in raw:
        raise ConfigError(f"{where}: missing param")
    p = paths.check_path(raw["param"], child(where, "param"))
    _needs_block(p, base, child(where, "param"))
    kinds = [k for k in AXIS_KINDS if k in raw]
    if len(kinds) != 1:
        raise ConfigError(f"{where}: give exactly one of {', '.join(AXIS_KINDS)}")
    kind = kinds[0]
    w = child(where, kind)
    spec = raw[kind]
    if kind == "values":
        if not isinstance(spec, Sequence) or isinstance(spec, str) or not spec:
            raise ConfigError(f"{w}: expected a non-empty list")
        vals = tuple(paths.value(p, v, item(w, j)) for j, v in enumerate(spec))
    else:
        if not (isinstance(spec, Sequence) and len(spec) == 3):
            raise ConfigError(f"{w}: expected [start, stop, num]")
        a, b = _number(spec[0], item(w, 0)), _number(spec[1], item(w, 1))
        n = spec[2]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"{item(w, 2)}: num must be an integer >= 1, got {n!r}")
        if p in paths.scalars and paths.scalars[p] in (bool, str):
            raise ConfigError(f"{w}: {p} is not numeric (use values)")
        if kind == "linspace":
            vals = tuple(float(x) for x in np.linspace(a, b, n))
        else:
            if a <= 0 or b <= 0:
                raise ConfigError(f"{w}: logspace needs start, stop > 0 (values, not exponents)")
            inner = tuple(log_lerp(a, b, k, n - 1) for k in range(1, n - 1))
            vals = (float(a),) + inner + ((float(b),) if n > 1 else ())
    if len(set(vals)) != len(vals):
        raise ConfigError(f"{where}: repeated values {list(vals)}")
    return Axis((p,), tuple((v,) for v in vals), kind)


#: decimal digits of the log grids' arithmetic (a double has 17)
_LOG_DIGITS = 40


def log_lerp(lo: float, hi: float, num: float, den: int = 1) -> float:
    """exp(ln lo + t (ln hi - ln lo)), t = num / den, for lo, hi > 0: the nearest double of the
    result in 40-digit decimal arithmetic (t too is formed there, exactly for a double num).

    A logspace axis and a log-sampled Latin hypercube take their values from here, not from
    numpy's exp, log or power: those are vectorised per CPU (SVML kernels where the CPU has
    AVX-512), and a last-bit difference changes a point's configuration hash, so a table made
    on one machine did not resume on another (16 of the 100 points of a shipped spec). Python's
    decimal arithmetic is the same everywhere (its ln and exp are correctly rounded)."""
    with decimal.localcontext() as ctx:
        ctx.prec = _LOG_DIGITS
        t = decimal.Decimal(num) / den
        ln_lo = decimal.Decimal(lo).ln()
        return float((ln_lo + t * (decimal.Decimal(hi).ln() - ln_lo)).exp())


def _parse_lhs(where: str, raw: Any, paths: _Paths, base: Mapping[str, Any]) -> Axis:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{where}: expected samples, seed, params")
    check_keys(raw, ("samples", "seed", "params", "log"), where)
    for k in ("samples", "seed", "params"):
        if k not in raw:
            raise ConfigError(f"{where}: missing {k}")
    n, seed = raw["samples"], raw["seed"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"{child(where, 'samples')}: expected an integer >= 1, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{child(where, 'seed')}: expected an integer >= 0, got {seed!r}")
    params = raw["params"]
    if not isinstance(params, Mapping) or not params:
        raise ConfigError(f"{child(where, 'params')}: expected PARAM: [low, high] pairs")
    logs = raw.get("log", [])
    if not isinstance(logs, Sequence) or isinstance(logs, str):
        raise ConfigError(f"{child(where, 'log')}: expected a list of params")
    names = [str(p) for p in params]
    bounds = [_lhs_bounds(child(child(where, "params"), str(p)), p, lohi, p in logs, paths, base)
              for p, lohi in params.items()]
    for p in logs:
        if p not in params:
            raise ConfigError(f"{child(where, 'log')}: {p!r} is not one of the params")
    rng = np.random.default_rng(seed)
    cols = []
    for lo, hi, lg in bounds:
        u = (rng.permutation(n) + rng.random(n)) / n   # one sample in each of n strata
        if lg:
            cols.append(np.array([log_lerp(lo, hi, float(x)) for x in u]))
        else:
            cols.append(lo + u * (hi - lo))
    vals = tuple(tuple(float(c[k]) for c in cols) for k in range(n))
    return Axis(tuple(names), vals, "lhs")


def _lhs_bounds(w: str, p: str, lohi: Any, lg: bool, paths: _Paths, base: Mapping[str, Any]
                ) -> tuple[float, float, bool]:
    """(low, high, log) of one Latin-hypercube parameter, checked."""
    paths.check_path(p, w)
    if p in paths.scalars and paths.scalars[p] in (bool, str):
        raise ConfigError(f"{w}: {p} is not numeric")
    _needs_block(p, base, w)
    if not (isinstance(lohi, Sequence) and len(lohi) == 2):
        raise ConfigError(f"{w}: expected [low, high]")
    lo, hi = _number(lohi[0], item(w, 0)), _number(lohi[1], item(w, 1))
    if not lo < hi:
        raise ConfigError(f"{w}: need low < high")
    if lg and lo <= 0:
        raise ConfigError(f"{w}: log sampling needs low > 0")
    return lo, hi, lg


def _needs_block(p: str, base: Mapping[str, Any], where: str) -> None:
    if "." in p and not p.startswith("set."):
        block = p.split(".", 1)[0]
        if base.get(block) is None:
            raise ConfigError(f"{where}: {p} needs base.{block} (the other values of the block)")


def _parse_maps(raw: Any, params: Sequence[str], metrics: Sequence[str]) -> tuple[MapSpec, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, Sequence) or isinstance(raw, str):
        raise ConfigError("maps: expected a list of {metric, x[, y]}")
    out = []
    for i, m in enumerate(raw):
        where = item("maps", i)
        if not isinstance(m, Mapping):
            raise ConfigError(f"{where}: expected a mapping {{metric, x[, y]}}")
        check_keys(m, ("metric", "x", "y", "title"), where)
        out.append(map_spec(m.get("metric"), m.get("x"), m.get("y"), params, metrics, where,
                            m.get("title")))
    return tuple(out)


def map_spec(metric: Any, x: Any, y: Any, params: Sequence[str], metrics: Sequence[str],
             where: str, title: Any = None) -> MapSpec:
    if metric not in metrics:
        raise ConfigError(f"{child(where, 'metric')}: unknown metric {metric!r} "
                          f"({nearest_hint(str(metric), metrics)})")
    for k, v in (("x", x), ("y", y)):
        if v is None and k == "y":
            continue
        if v not in params:
            raise ConfigError(f"{child(where, k)}: {v!r} is not an axis "
                              f"({nearest_hint(str(v), params)})")
    if y is not None and y == x:
        raise ConfigError(f"{where}: x and y are the same axis")
    return MapSpec(str(metric), str(x), None if y is None else str(y),
                   None if title is None else str(title))


def parse_spec(data: Any, source: str = "") -> AtlasSpec:
    from ..metrics import METRIC_NAMES

    if not isinstance(data, Mapping):
        raise ConfigError("atlas spec: expected a mapping at the top level")
    check_keys(data, TOP_KEYS, "", "an atlas spec")
    model = data.get("model")
    if model not in MODELS:
        raise unknown_choice("model", model, MODELS, "model")
    paths = _Paths(str(model))
    base = _parse_base(str(model), data.get("base"), paths)
    mraw = data.get("metrics") or {}
    if not isinstance(mraw, Mapping):
        raise ConfigError("metrics: expected a mapping of metric options")
    check_keys(mraw, METRIC_KEYS, "metrics")
    metrics = {str(k): _number(v, child("metrics", k)) for k, v in mraw.items()}
    from ..metrics import MetricOptions

    MetricOptions(**metrics)  # validates the values
    axes_raw = data.get("axes")
    if not isinstance(axes_raw, Sequence) or isinstance(axes_raw, str) or not axes_raw:
        raise ConfigError("axes: expected a non-empty list")
    axes = tuple(_parse_axis(i, a, paths, base) for i, a in enumerate(axes_raw))
    seen: set[str] = set()
    for a in axes:
        for p in a.params:
            if p in seen:
                raise ConfigError(f"axes: {p} appears on two axes")
            seen.add(p)
    params = [p for a in axes for p in a.params]
    maps = _parse_maps(data.get("maps"), params, METRIC_NAMES)
    return AtlasSpec(str(model), base, metrics, axes, maps, str(data.get("title") or ""),
                     str(data.get("description") or ""), source)
