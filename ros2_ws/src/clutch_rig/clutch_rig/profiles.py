"""Time profiles for normal forces, pressures and torques: small pure records with ``__call__(t)``.

Every profile is a frozen dataclass, evaluable at a scalar time (seconds), and describable in YAML
(see :func:`profile_from_dict`).  Plain numbers are constants.

YAML forms::

    6000                                   # constant
    {type: constant, value: 6000}
    {type: piecewise_linear, times: [0, 0.1, 0.3], values: [0, 4e5, 4e5]}   # clamped at the ends
    {type: ramp, t0: 1.28, t1: 1.4, v0: 0.0, v1: 2e5}   # v0 before t0, v1 after t1
    {type: fluctuation, base: 6000, amplitude_pct: 10, frequency: 35.6, phase: 0, t_start: 0}
        # base(t) * (1 + amplitude_pct/100 * sin(2 pi f (t - t_start) + phase)) for t >= t_start
    {type: sine, amplitude: 20, frequency: 35.6, phase: 0, offset: 0, t_start: 0}
    {type: burst, amplitude: 2e5, frequency: 80, t0: 1.3, duration: 0.25, phase: 0}
        # amplitude * sin^2(pi (t-t0)/duration) * sin(2 pi f (t-t0) + phase) inside the window
    {type: sum, terms: [...]}
    {type: step, time: 0.1, before: 0, after: 6000}   # before for t < time, after for t >= time
    {type: clip, of: {...}, min: 0, max: 8000}        # of(t) limited to [min, max]; either bound
        # may be left out (not both): {type: clip, of: ..., min: 0} is max(0, of(t))
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from .config_keys import check_keys, child, item, unknown_choice
from .errors import ConfigError
from .model.table import Table

__all__ = [
    "PROFILE_KEYS",
    "Burst",
    "Clip",
    "Constant",
    "Fluctuation",
    "PiecewiseLinear",
    "Profile",
    "Ramp",
    "Sine",
    "Step",
    "Sum",
    "profile_from_dict",
]

TWO_PI = 2.0 * math.pi


@runtime_checkable
class Profile(Protocol):
    """Anything callable as ``profile(t) -> float``."""

    def __call__(self, t: float) -> float: ...


@dataclass(frozen=True)
class Constant:
    value: float

    def __call__(self, t: float) -> float:
        return self.value


@dataclass(frozen=True)
class PiecewiseLinear:
    """Linear interpolation through (times, values); clamped outside the range; at a step (two
    equal times) the value after it (``table``: the one :class:`~clutch_rig.model.table.Table`)."""

    times: tuple[float, ...]
    values: tuple[float, ...]
    table: Table = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "table", Table.of(self.times, self.values,
                                                   "piecewise_linear (times, values)",
                                                   strictly_increasing=False))

    def __call__(self, t: float) -> float:
        return self.table(t)


@dataclass(frozen=True)
class Ramp:
    """v0 before t0, linear to v1 at t1, v1 after."""

    t0: float
    t1: float
    v0: float
    v1: float

    def __post_init__(self) -> None:
        if self.t1 < self.t0:
            raise ConfigError("ramp needs t1 >= t0")

    def __call__(self, t: float) -> float:
        if t <= self.t0:
            return self.v0
        if t >= self.t1:
            return self.v1
        return self.v0 + (self.v1 - self.v0) * (t - self.t0) / (self.t1 - self.t0)


@dataclass(frozen=True)
class Fluctuation:
    """base(t) * (1 + amplitude_pct/100 * sin(2 pi f (t - t_start) + phase)) from t_start on."""

    base: Profile
    amplitude_pct: float
    frequency: float
    phase: float = 0.0
    t_start: float = 0.0

    def __call__(self, t: float) -> float:
        b = self.base(t)
        if t < self.t_start:
            return b
        return b * (
            1.0
            + 0.01
            * self.amplitude_pct
            * math.sin(TWO_PI * self.frequency * (t - self.t_start) + self.phase)
        )


@dataclass(frozen=True)
class Sine:
    """offset + amplitude * sin(2 pi f (t - t_start) + phase) for t >= t_start, else offset."""

    amplitude: float
    frequency: float
    phase: float = 0.0
    offset: float = 0.0
    t_start: float = 0.0

    def __call__(self, t: float) -> float:
        if t < self.t_start:
            return self.offset
        return self.offset + self.amplitude * math.sin(
            TWO_PI * self.frequency * (t - self.t_start) + self.phase
        )


@dataclass(frozen=True)
class Burst:
    """A transient oscillation growing and decaying over [t0, t0+duration] (sin^2 envelope)."""

    amplitude: float
    frequency: float
    t0: float
    duration: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.duration <= 0:
            raise ConfigError("burst duration must be > 0")

    def __call__(self, t: float) -> float:
        s = t - self.t0
        if s <= 0.0 or s >= self.duration:
            return 0.0
        env = math.sin(math.pi * s / self.duration) ** 2
        return self.amplitude * env * math.sin(TWO_PI * self.frequency * s + self.phase)


@dataclass(frozen=True)
class Sum:
    terms: tuple[Profile, ...]

    def __call__(self, t: float) -> float:
        return sum(p(t) for p in self.terms)


@dataclass(frozen=True)
class Step:
    """``before`` for t < time, ``after`` for t >= time: exact at the step time itself (a
    piecewise-linear step whose first row is the step is clamped to its first value there)."""

    time: float
    before: float
    after: float

    def __call__(self, t: float) -> float:
        return self.after if t >= self.time else self.before


@dataclass(frozen=True)
class Clip:
    """``of(t)`` limited to [lo, hi]; None leaves that side open (at least one bound)."""

    of: Profile
    lo: float | None = None
    hi: float | None = None

    def __post_init__(self) -> None:
        if self.lo is None and self.hi is None:
            raise ConfigError("clip needs 'min' or 'max' (or both)")
        for b in (self.lo, self.hi):
            if b is not None and not math.isfinite(b):
                raise ConfigError(f"clip bounds must be finite, got {b!r}")
        if self.lo is not None and self.hi is not None and self.lo > self.hi:
            raise ConfigError(f"clip needs min <= max, got min {self.lo!r} > max {self.hi!r}")

    def __call__(self, t: float) -> float:
        v = self.of(t)
        if self.lo is not None and v < self.lo:
            v = self.lo
        if self.hi is not None and v > self.hi:
            v = self.hi
        return v


def _num(d: Mapping[str, Any], key: str, resolve: Callable[[Any], float], default: Any = None
         ) -> float:
    if key not in d:
        if default is None:
            raise ConfigError(f"profile {d.get('type')!r} needs {key!r}")
        return float(default)
    return resolve(d[key])


def _default_resolve(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"expected a number, got {v!r}") from exc


#: the keys each profile ``type`` reads (besides ``type``); any other key is an error
PROFILE_KEYS: dict[str, tuple[str, ...]] = {
    "constant": ("value",),
    "piecewise_linear": ("times", "values"),
    "ramp": ("t0", "t1", "v0", "v1"),
    "fluctuation": ("base", "amplitude_pct", "frequency", "phase", "t_start"),
    "sine": ("amplitude", "frequency", "phase", "offset", "t_start"),
    "burst": ("amplitude", "frequency", "t0", "duration", "phase"),
    "sum": ("terms",),
    "step": ("time", "before", "after"),
    "clip": ("of", "min", "max"),
}


def _clip(spec: Mapping[str, Any], r: Callable[[Any], float], path: str) -> Clip:
    if "of" not in spec:
        raise ConfigError(f"{path}: clip needs 'of' (the profile to limit)")
    of = profile_from_dict(spec["of"], r, child(path, "of"))
    lo = r(spec["min"]) if "min" in spec else None
    hi = r(spec["max"]) if "max" in spec else None
    try:
        return Clip(of, lo, hi)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def profile_from_dict(spec: Any, resolve: Callable[[Any], float] | None = None,
                      path: str = "profile") -> Profile:
    """Build a profile from its YAML description (see module docstring).

    ``resolve`` turns a scalar YAML value (a number or a parameter name) into a float; ``path``
    locates ``spec`` in its document for the error of an unknown key or type.
    """
    r = resolve or _default_resolve
    if not isinstance(spec, Mapping):
        return Constant(r(spec))
    kind = spec.get("type")
    if not isinstance(kind, str) or kind not in PROFILE_KEYS:
        raise unknown_choice(child(path, "type"), kind, PROFILE_KEYS, "profile type")
    check_keys(spec, ("type", *PROFILE_KEYS[kind]), path, f"a {kind} profile")
    if kind == "constant":
        return Constant(_num(spec, "value", r))
    if kind == "piecewise_linear":
        times = tuple(r(v) for v in spec.get("times", ()))
        values = tuple(r(v) for v in spec.get("values", ()))
        return PiecewiseLinear(times, values)
    if kind == "ramp":
        return Ramp(_num(spec, "t0", r), _num(spec, "t1", r), _num(spec, "v0", r),
                    _num(spec, "v1", r))
    if kind == "fluctuation":
        if "base" not in spec:
            raise ConfigError("fluctuation needs 'base'")
        return Fluctuation(profile_from_dict(spec["base"], r, child(path, "base")),
                           _num(spec, "amplitude_pct", r),
                           _num(spec, "frequency", r), _num(spec, "phase", r, 0.0),
                           _num(spec, "t_start", r, 0.0))
    if kind == "sine":
        return Sine(_num(spec, "amplitude", r), _num(spec, "frequency", r),
                    _num(spec, "phase", r, 0.0), _num(spec, "offset", r, 0.0),
                    _num(spec, "t_start", r, 0.0))
    if kind == "burst":
        return Burst(_num(spec, "amplitude", r), _num(spec, "frequency", r), _num(spec, "t0", r),
                     _num(spec, "duration", r), _num(spec, "phase", r, 0.0))
    if kind == "sum":
        terms = spec.get("terms")
        if not isinstance(terms, list) or not terms:
            raise ConfigError("sum needs a non-empty list 'terms'")
        return Sum(tuple(profile_from_dict(t, r, item(child(path, "terms"), i))
                         for i, t in enumerate(terms)))
    if kind == "step":
        return Step(_num(spec, "time", r), _num(spec, "before", r), _num(spec, "after", r))
    if kind == "clip":
        return _clip(spec, r, path)
    raise ConfigError(f"unknown profile type {kind!r}")
