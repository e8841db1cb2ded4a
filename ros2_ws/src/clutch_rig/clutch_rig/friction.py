"""Friction laws and friction-element torque capacities (Crowther et al. 2004, eqs 8-11, 18, 28-29).

All friction models are functions of the slip-speed magnitude ``s = |omega_a - omega_b| >= 0``;
the sign of the transmitted torque is handled by the engine.

* :class:`ConstantMu` -- mu(s) = mu.
* :class:`LinearMu` -- eq 10, mu(s) = mu0 + mu' s (clamped at 0).
* :class:`TabulatedMu` -- mu(s) interpolated linearly in a table, clamped at the ends.

Clutch (eqs 8, 9, 18): T = Ns Rm mu F, Rm = 2 (ro^3 - ri^3) / (3 (ro^2 - ri^2)); or, given
directly, T = cgeo mu F (:class:`CoefficientGeometry`, cgeo = Ns Rm in m).
Band (eqs 28, 29): energized T = r_B F (e^{mu beta} - 1) while the drum's motion agrees with the
apply (energizing) direction, else de-energized T = r_B F (1 - e^{-mu beta}).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from .config_keys import check_keys, child, unknown_choice
from .errors import ConfigError
from .model.table import Table

__all__ = [
    "FRICTION_MODEL_KEYS",
    "BandGeometry",
    "ClutchGeometry",
    "CoefficientGeometry",
    "ConstantMu",
    "FrictionModel",
    "Geometry",
    "LinearMu",
    "TabulatedMu",
    "band_capacity",
    "clutch_torque",
    "friction_model_from_dict",
    "friction_slope",
    "mean_radius",
]


def mean_radius(ro: float, ri: float) -> float:
    """Clutch mean radius, eq 9: 2 (ro^3 - ri^3) / (3 (ro^2 - ri^2)) (ri == ro gives ro)."""
    if ro <= 0 or ri < 0 or ri > ro:
        raise ConfigError(f"clutch radii need 0 <= ri <= ro, ro > 0 (got ro={ro}, ri={ri})")
    if ro == ri:
        return ro
    return 2.0 * (ro**3 - ri**3) / (3.0 * (ro**2 - ri**2))


def clutch_torque(mu: float, normal_force: float, surfaces: float, rm: float) -> float:
    """Clutch sliding / holding torque, eqs 8 and 18: Ns Rm mu F (0 for F <= 0)."""
    if normal_force <= 0.0:
        return 0.0
    return surfaces * rm * mu * normal_force


def band_capacity(mu: float, apply_force: float, radius: float, wrap_angle: float,
                  energized: bool) -> float:
    """Band torque capacity, eqs 28 (energized) and 29 (de-energized); 0 for F <= 0."""
    if apply_force <= 0.0:
        return 0.0
    if energized:
        return radius * apply_force * (math.exp(mu * wrap_angle) - 1.0)
    return radius * apply_force * (1.0 - math.exp(-mu * wrap_angle))


@dataclass(frozen=True)
class ConstantMu:
    mu: float

    def __call__(self, s: float) -> float:
        return self.mu

    def slope_at(self, s: float) -> float:
        return 0.0


@dataclass(frozen=True)
class LinearMu:
    """Eq 10: mu = mu0 + slope * s, s the slip-speed magnitude (rad/s); clamped at 0."""

    mu0: float
    slope: float

    def __call__(self, s: float) -> float:
        m = self.mu0 + self.slope * s
        return m if m > 0.0 else 0.0

    def slope_at(self, s: float) -> float:
        return self.slope if self.mu0 + self.slope * s > 0.0 else 0.0


@dataclass(frozen=True)
class TabulatedMu:
    """mu(s) by linear interpolation in (slip, mu); clamped outside the table (``table``: the one
    :class:`~clutch_rig.model.table.Table` of (slip, mu))."""

    slip: tuple[float, ...]
    mu: tuple[float, ...]
    table: Table = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        table = Table.of(self.slip, self.mu, "tabulated friction (slip, mu)")
        if any(m < 0 for m in table.ys):
            raise ConfigError("friction coefficients must be >= 0")
        object.__setattr__(self, "table", table)

    def __call__(self, s: float) -> float:
        return self.table(s)

    def slope_at(self, s: float) -> float:
        return self.table.slope(s)


FrictionModel = ConstantMu | LinearMu | TabulatedMu


def friction_slope(model: FrictionModel, s: float) -> float:
    """d mu / d s of a friction model at slip magnitude s."""
    return model.slope_at(s)


@dataclass(frozen=True)
class ClutchGeometry:
    """Multiplate clutch: outer / inner radius (m) and number of friction surfaces Ns."""

    ro: float
    ri: float
    surfaces: float
    factor: float = field(init=False, repr=False, compare=False)  # Ns Rm (m), eq 8

    def __post_init__(self) -> None:
        rm = mean_radius(self.ro, self.ri)
        if self.surfaces <= 0:
            raise ConfigError("clutch needs surfaces > 0")
        object.__setattr__(self, "factor", self.surfaces * rm)

    @property
    def mean_radius(self) -> float:
        return mean_radius(self.ro, self.ri)

    def capacity(self, mu: float, normal_force: float, direction: float) -> float:
        """Torque magnitude at coefficient mu (eqs 8 / 18: Ns Rm mu F, 0 for F <= 0);
        ``direction`` is unused."""
        if normal_force <= 0.0:
            return 0.0
        return self.factor * mu * normal_force

    def dcapacity_dmu(self, mu: float, normal_force: float, direction: float) -> float:
        return self.surfaces * self.mean_radius * max(normal_force, 0.0)


@dataclass(frozen=True)
class BandGeometry:
    """Band brake: drum radius r_B (m), wrap angle beta (rad) and the drum rotation sense
    (+1 / -1, sign of omega_a - omega_b) in which the band is self-energizing."""

    radius: float
    wrap_angle: float
    energizing_direction: float = 1.0

    def __post_init__(self) -> None:
        if self.radius <= 0 or self.wrap_angle <= 0:
            raise ConfigError("band needs radius > 0 and wrap_angle > 0")
        if self.energizing_direction not in (1.0, -1.0):
            raise ConfigError("band energizing_direction must be +1 or -1")

    def capacity(self, mu: float, normal_force: float, direction: float) -> float:
        """Eqs 28/29: energized if ``direction`` (drum motion or torque flow) agrees."""
        return band_capacity(mu, normal_force, self.radius, self.wrap_angle,
                             direction * self.energizing_direction > 0.0)

    def dcapacity_dmu(self, mu: float, normal_force: float, direction: float) -> float:
        f = max(normal_force, 0.0)
        b = self.wrap_angle
        if direction * self.energizing_direction > 0.0:
            return self.radius * f * b * math.exp(mu * b)
        return self.radius * f * b * math.exp(-mu * b)


@dataclass(frozen=True)
class CoefficientGeometry:
    """Clutch with its geometry coefficient given directly: capacity cgeo mu F, cgeo (m) in
    place of Ns Rm of eq 8 (a textbook's ``T = mu cgeo F``)."""

    cgeo: float
    factor: float = field(init=False, repr=False, compare=False)  # = cgeo, as ClutchGeometry's

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cgeo) and self.cgeo > 0):
            raise ConfigError(f"clutch needs a finite cgeo > 0, got {self.cgeo!r}")
        object.__setattr__(self, "factor", float(self.cgeo))

    def capacity(self, mu: float, normal_force: float, direction: float) -> float:
        """Torque magnitude cgeo mu F (0 for F <= 0); ``direction`` is unused."""
        if normal_force <= 0.0:
            return 0.0
        return self.factor * mu * normal_force

    def dcapacity_dmu(self, mu: float, normal_force: float, direction: float) -> float:
        return self.factor * max(normal_force, 0.0)


Geometry = ClutchGeometry | CoefficientGeometry | BandGeometry


#: the keys each friction-model ``type`` reads (besides ``type``); any other key is an error
FRICTION_MODEL_KEYS: dict[str, tuple[str, ...]] = {
    "constant": ("mu",),
    "linear": ("mu0", "slope"),
    "table": ("slip", "mu"),
}


def friction_model_from_dict(spec: Any, resolve: Callable[[Any], float],
                             path: str = "friction") -> FrictionModel:
    """YAML: a number (constant), {type: constant, mu}, {type: linear, mu0, slope},
    {type: table, slip: [...], mu: [...]}; ``path`` locates ``spec`` for key errors."""
    if not isinstance(spec, Mapping):
        return ConstantMu(resolve(spec))
    kind = spec.get("type")
    if not isinstance(kind, str) or kind not in FRICTION_MODEL_KEYS:
        raise unknown_choice(child(path, "type"), kind, FRICTION_MODEL_KEYS, "friction model type")
    check_keys(spec, ("type", *FRICTION_MODEL_KEYS[kind]), path, f"a {kind} friction model")
    try:
        if kind == "constant":
            return ConstantMu(resolve(spec["mu"]))
        if kind == "linear":
            return LinearMu(resolve(spec["mu0"]), resolve(spec.get("slope", 0.0)))
        if kind == "table":
            return TabulatedMu(tuple(resolve(v) for v in spec["slip"]),
                               tuple(resolve(v) for v in spec["mu"]))
    except KeyError as exc:
        raise ConfigError(f"{path}: friction model {kind!r} is missing {exc.args[0]!r}") from exc
    raise ConfigError(f"unknown friction model type {kind!r}")
