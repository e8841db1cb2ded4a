"""The driveline as data: inertias, shafts, gear constraints, friction elements, torque sources.

A :class:`Network` is a set of frozen dataclasses; :func:`load_network` / :func:`network_from_dict`
build one from YAML.  Conventions (SI units):

* every inertia is a coordinate (angle theta, speed omega); a shaft or element with ``b: null`` (or
  ``ground``) is tied to the fixed ground;
* a shaft (a, b) exerts ``k (theta_a - theta_b) + c (omega_a - omega_b)`` on b, the opposite on a;
* a gear constraint is ``sum(coef_i * omega_i) = 0`` (holonomic, also on angles): a fixed ratio
  ``omega_out = omega_in / n`` is ``[(in, 1), (out, -n)]``; a Willis relation of a planetary set is
  ``[(sun, 1), (ring, R/S), (carrier, -(1 + R/S))]``;
* a friction element (a, b) transmits torque ``T`` from a to b (``-T`` on a, ``+T`` on b); while
  sliding ``T = sgn(omega_a - omega_b) * capacity(mu(|slip|), F)``; a normal force <= 0 opens it;
* a torque source applies ``gain * model(t or omega_node)`` to its node (positive accelerates).

YAML layout (numbers may be parameter names or arithmetic of them, e.g. ``"J10A + nFD**2*J10B"``)::

    name: fourdof
    parameters: {J1: 0.2, ...}
    inertias: [{name: engine, J: J1}, ...]
    shafts: [{name: k1, a: engine, b: drum, k: k1, c: 0}, ...]
    gears: [{name: final_drive, terms: [[ring, 1], [diff, -3.1]]}]
    frictions:
      - {name: clutch, kind: clutch, a: drum, b: hub,
         geometry: {ro: ro, ri: ri, surfaces: Ns},       # or {cgeo: 0.5748}: Ns Rm (m)
         # band geometry: {radius, wrap_angle_deg, energizing_direction}
         friction: {type: linear, mu0: mu0, slope: mu_slope},
         mu_static: mu_static,                             # or peak_factor: 1.1
         normal_force: F,                                  # a profile (N); or pressure + area:
         # pressure: {type: ramp, ...}, area: 4.0e-3
         input: clutch}                                    # override / command name
    sources: [{name: T1, node: engine, torque: T1},
              {name: T4, node: driveline, torque: T4, gain: -1},
              {name: drag, node: x, speed_table: {speed: [...], torque: [...]}}]
    initial:
      omega: {engine: 630, ...}
      angle: {engine: 0.0}                     # optional
      equilibrium_mu: {clutch: 0.0881}         # optional: shaft twists for quasi-static sliding

Keys are strict: an unknown or misspelt key anywhere (``peak_factr``, a top-level section the
loader does not read) is a :class:`ConfigError` naming its path (``frictions[0].peak_factr``) and
the nearest valid key, and so are two keys of which one would be ignored (``normal_force`` and
``pressure``, ``mu_static`` and ``peak_factor``, ``torque`` and ``speed_table``, ``cgeo`` and
``ro``/``ri``/``surfaces``, ``area`` without ``pressure``).
"""

from __future__ import annotations

import ast
import functools
import math
import operator
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml

from .config_keys import check_keys, child, item, nearest_hint, unknown_choice
from .errors import ConfigError, UnknownElementError
from .friction import (
    BandGeometry,
    ClutchGeometry,
    CoefficientGeometry,
    FrictionModel,
    Geometry,
    friction_model_from_dict,
)
from .model.table import Table
from .profiles import Profile, profile_from_dict

__all__ = [
    "FrictionElement",
    "GearConstraint",
    "Inertia",
    "InitialState",
    "Network",
    "Shaft",
    "SpeedTable",
    "TorqueSource",
    "load_network",
    "network_from_dict",
    "packaged_config",
    "replace_friction",
    "replace_source",
]

GROUND_NAMES = (None, "ground", "GROUND")


@dataclass(frozen=True)
class Inertia:
    name: str
    J: float


@dataclass(frozen=True)
class Shaft:
    name: str
    a: str
    b: str | None
    k: float
    c: float = 0.0


@dataclass(frozen=True)
class GearConstraint:
    """sum(coef * omega[name]) = 0 over ``terms``."""

    name: str
    terms: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class SpeedTable:
    """Torque as a tabulated function of the node's speed (linear interpolation, clamped;
    ``table``: the one :class:`~clutch_rig.model.table.Table` of (speed, torque))."""

    speed: tuple[float, ...]
    torque: tuple[float, ...]
    table: Table = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "table",
                           Table.of(self.speed, self.torque, "speed_table (speed, torque)"))

    def __call__(self, omega: float) -> float:
        return self.table(omega)


@dataclass(frozen=True)
class TorqueSource:
    """Applies ``gain * profile(t)`` (time model) or ``gain * table(omega_node)`` to ``node``."""

    name: str
    node: str
    model: Profile | SpeedTable
    gain: float = 1.0

@dataclass(frozen=True)
class FrictionElement:
    """A clutch (between two inertias) or a brake / band (inertia to ground, or between two).

    ``normal_force`` is a time profile of the normal (clutch) or apply (band) force in N, or of a
    pressure in Pa when ``area`` (m^2) is given (F = p * area).  ``input`` names the profile for
    overrides / commands.  The static coefficient is ``mu_static`` if given, else
    ``peak_factor * mu(0)`` if given, else ``mu(0)``.
    """

    name: str
    a: str
    b: str | None
    kind: Literal["clutch", "band"]
    geometry: Geometry
    friction: FrictionModel
    normal_force: Profile
    input: str = ""
    mu_static: float | None = None
    peak_factor: float | None = None
    area: float | None = None

    @property
    def input_name(self) -> str:
        return self.input or self.name

    @property
    def static_mu(self) -> float:
        if self.mu_static is not None:
            return self.mu_static
        if self.peak_factor is not None:
            return self.peak_factor * self.friction(0.0)
        return self.friction(0.0)

    def force(self, t: float) -> float:
        """Normal / apply force (N) at time t from the built-in profile."""
        v = self.normal_force(t)
        return v * self.area if self.area is not None else v


@dataclass(frozen=True)
class InitialState:
    omega: tuple[tuple[str, float], ...] = ()
    angle: tuple[tuple[str, float], ...] = ()
    equilibrium_mu: tuple[tuple[str, float], ...] = ()
    stuck: tuple[str, ...] = ()


@dataclass(frozen=True)
class Network:
    name: str
    inertias: tuple[Inertia, ...]
    shafts: tuple[Shaft, ...] = ()
    gears: tuple[GearConstraint, ...] = ()
    frictions: tuple[FrictionElement, ...] = ()
    sources: tuple[TorqueSource, ...] = ()
    initial: InitialState = field(default_factory=InitialState)
    parameters: tuple[tuple[str, float], ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.inertias)

    def index(self, name: str) -> int:
        for i, inertia in enumerate(self.inertias):
            if inertia.name == name:
                return i
        raise UnknownElementError(f"unknown coordinate {name!r}")

    def friction(self, name: str) -> FrictionElement:
        for e in self.frictions:
            if e.name == name:
                return e
        raise UnknownElementError(f"unknown friction element {name!r}")

    def source(self, name: str) -> TorqueSource:
        for s in self.sources:
            if s.name == name:
                return s
        raise UnknownElementError(f"unknown torque source {name!r}")

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names accepted by :meth:`Simulator.set_override`: element inputs, then sources."""
        return tuple(e.input_name for e in self.frictions) + tuple(s.name for s in self.sources)

    def parameter(self, name: str) -> float:
        for k, v in self.parameters:
            if k == name:
                return v
        raise UnknownElementError(f"unknown parameter {name!r}")


def _check_node(known: set[str], owner: str, node: str | None, allow_ground: bool = True) -> None:
    if node is None:
        if not allow_ground:
            raise ConfigError(f"{owner}: needs a node")
        return
    if node not in known:
        raise ConfigError(f"{owner}: unknown inertia {node!r} (known: {sorted(known)})")


def _validate_shaft(known: set[str], s: Shaft) -> None:
    _check_node(known, f"shaft {s.name!r}", s.a, allow_ground=False)
    _check_node(known, f"shaft {s.name!r}", s.b)
    if s.a == s.b:
        raise ConfigError(f"shaft {s.name!r} connects {s.a!r} to itself")
    if not (math.isfinite(s.k) and s.k >= 0 and math.isfinite(s.c) and s.c >= 0):
        raise ConfigError(f"shaft {s.name!r}: k and c must be finite and >= 0")


def _validate_gear(known: set[str], g: GearConstraint) -> None:
    if not g.terms:
        raise ConfigError(f"gear constraint {g.name!r} has no terms")
    for node, coef in g.terms:
        _check_node(known, f"gear {g.name!r}", node, allow_ground=False)
        if not math.isfinite(coef):
            raise ConfigError(f"gear {g.name!r}: non-finite coefficient")


def _validate_friction(known: set[str], e: FrictionElement) -> None:
    _check_node(known, f"friction element {e.name!r}", e.a, allow_ground=False)
    _check_node(known, f"friction element {e.name!r}", e.b)
    if e.a == e.b:
        raise ConfigError(f"friction element {e.name!r} connects {e.a!r} to itself")
    if e.kind not in ("clutch", "band"):
        raise ConfigError(f"friction element {e.name!r}: kind must be clutch or band")
    if e.kind == "clutch" and not isinstance(e.geometry, ClutchGeometry | CoefficientGeometry):
        raise ConfigError(f"clutch {e.name!r} needs clutch geometry (ro, ri, surfaces; or cgeo)")
    if e.kind == "band" and not isinstance(e.geometry, BandGeometry):
        raise ConfigError(f"band {e.name!r} needs band geometry (radius, wrap angle)")
    if e.mu_static is not None and e.mu_static < 0:
        raise ConfigError(f"friction element {e.name!r}: mu_static must be >= 0")
    if e.area is not None and e.area <= 0:
        raise ConfigError(f"friction element {e.name!r}: area must be > 0")


def _validate_initial(known: set[str], net: Network) -> None:
    for node, v in net.initial.omega + net.initial.angle:
        _check_node(known, "initial state", node, allow_ground=False)
        if not math.isfinite(v):
            raise ConfigError(f"initial state of {node!r} is not finite")
    fnames = {e.name for e in net.frictions}
    for name, _mu in net.initial.equilibrium_mu:
        if name not in fnames:
            raise ConfigError(f"initial equilibrium_mu: unknown friction element {name!r}")
    for name in net.initial.stuck:
        if name not in fnames:
            raise ConfigError(f"initial stuck: unknown friction element {name!r}")


def _validate(net: Network) -> None:
    names = [i.name for i in net.inertias]
    if not names:
        raise ConfigError("a network needs at least one inertia")
    if len(set(names)) != len(names):
        raise ConfigError(f"duplicate inertia names in {names}")
    known = set(names)
    for i in net.inertias:
        if not (math.isfinite(i.J) and i.J >= 0):
            raise ConfigError(f"inertia {i.name!r}: J must be finite and >= 0 (got {i.J})")
    for s in net.shafts:
        _validate_shaft(known, s)
    for g in net.gears:
        _validate_gear(known, g)
    for e in net.frictions:
        _validate_friction(known, e)
    for src in net.sources:
        _check_node(known, f"torque source {src.name!r}", src.node, allow_ground=False)
    element_names = [x.name for group in (net.shafts, net.gears, net.frictions, net.sources)
                     for x in group]
    if len(set(element_names)) != len(element_names):
        raise ConfigError(f"duplicate element names in {element_names}")
    inputs = list(net.input_names)
    if len(set(inputs)) != len(inputs):
        raise ConfigError(f"duplicate input names in {inputs}")
    _validate_initial(known, net)


# ---------------------------------------------------------------- YAML ---------------------------

_BINOPS: dict[type, Callable[[float, float], float]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.Pow: operator.pow,
}


def _make_resolver(params: Mapping[str, float]) -> Callable[[Any], float]:
    def ev(node: ast.AST, text: str) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body, text)
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id in params:
                return params[node.id]
            if node.id == "pi":
                return math.pi
            raise ConfigError(f"unknown parameter {node.id!r} in {text!r}")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            v = ev(node.operand, text)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left, text), ev(node.right, text))
        raise ConfigError(f"unsupported expression {text!r}")

    def resolve(v: Any) -> float:
        if type(v) is float:  # the common case first (tables of hundreds of numbers)
            return v
        if isinstance(v, bool):
            raise ConfigError(f"expected a number, got {v!r}")
        if isinstance(v, int | float):
            return float(v)
        if isinstance(v, str):
            return float(ev(_parse_expression(v), v))
        raise ConfigError(f"expected a number or parameter expression, got {v!r}")

    return resolve


@functools.lru_cache(maxsize=4096)
def _parse_expression(text: str) -> ast.Expression:
    """The parsed expression of ``text`` (kept: a sweep loads the same file's ~90 expressions for
    every point; the tree is only read)."""
    try:
        return ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ConfigError(f"cannot parse {text!r} as a number or expression") from exc


def _node(v: Any) -> str | None:
    if v in GROUND_NAMES:
        return None
    if not isinstance(v, str):
        raise ConfigError(f"node names must be strings, got {v!r}")
    return v


def _req(d: Mapping[str, Any], key: str, what: str) -> Any:
    if key not in d:
        raise ConfigError(f"{what}: missing field {key!r}")
    return d[key]


def _list(data: Mapping[str, Any], key: str) -> list[Any]:
    v = data.get(key) or []
    if not isinstance(v, list):
        raise ConfigError(f"{key!r} must be a list")
    for i, entry in enumerate(v):
        if not isinstance(entry, Mapping):
            raise ConfigError(f"{item(key, i)}: every entry of {key!r} must be a mapping, "
                              f"got {entry!r}")
    return v


def _exclusive(d: Mapping[str, Any], path: str, *keys: str) -> None:
    given = [k for k in keys if k in d]
    if len(given) > 1:
        raise ConfigError(f"{path}: give only one of {', '.join(given)} (one would be ignored)")


#: the keys a network description may have, per section (docs: the module docstring)
TOP_KEYS = ("name", "description", "parameters", "inertias", "shafts", "gears", "frictions",
            "sources", "initial")
INERTIA_KEYS = ("name", "J")
SHAFT_KEYS = ("name", "a", "b", "k", "c")
GEAR_KEYS = ("name", "terms")
FRICTION_ELEMENT_KEYS = ("name", "kind", "a", "b", "geometry", "friction", "mu_static",
                         "peak_factor", "normal_force", "pressure", "area", "input")
CLUTCH_GEOMETRY_KEYS = ("ro", "ri", "surfaces", "cgeo")
BAND_GEOMETRY_KEYS = ("radius", "wrap_angle_deg", "wrap_angle", "energizing_direction")
SOURCE_KEYS = ("name", "node", "torque", "gain", "speed_table")
SPEED_TABLE_KEYS = ("speed", "torque")
INITIAL_KEYS = ("omega", "angle", "equilibrium_mu", "stuck")


def network_from_dict(data: Mapping[str, Any], overrides: Mapping[str, float] | None = None,
                      *, extra_keys: Iterable[str] = ()) -> Network:
    """Build a :class:`Network` from its YAML mapping; ``overrides`` replace named parameters.

    Every key is checked: an unknown or misspelt one is a :class:`ConfigError` naming its path
    (``frictions[1].peak_factr``) and the nearest valid key.  ``extra_keys`` are further
    top-level sections the caller reads itself (e.g. ``torque_converter`` of the at13 file).
    """
    if not isinstance(data, Mapping):
        raise ConfigError("a network description must be a mapping")
    check_keys(data, (*TOP_KEYS, *extra_keys), "", "the network description (top level)")
    raw_params = data.get("parameters") or {}
    if not isinstance(raw_params, Mapping):
        raise ConfigError("'parameters' must be a mapping")
    params: dict[str, float] = {}
    resolve0 = _make_resolver(params)
    for k, v in raw_params.items():  # parameters may refer to earlier ones
        params[str(k)] = resolve0(v)
    for k, v in (overrides or {}).items():
        if k not in params:
            raise ConfigError(f"unknown parameter {k!r} ({nearest_hint(k, params)})")
        params[k] = float(v)
    r = _make_resolver(params)

    inertias = []
    for i, d in enumerate(_list(data, "inertias")):
        check_keys(d, INERTIA_KEYS, item("inertias", i), "an inertia")
        inertias.append(Inertia(str(_req(d, "name", "inertia")), r(_req(d, "J", "inertia"))))
    shafts = []
    for i, d in enumerate(_list(data, "shafts")):
        check_keys(d, SHAFT_KEYS, item("shafts", i), "a shaft")
        shafts.append(Shaft(str(_req(d, "name", "shaft")), str(_req(d, "a", "shaft")),
                            _node(d.get("b")), r(d.get("k", 0.0)), r(d.get("c", 0.0))))
    gears = []
    for i, d in enumerate(_list(data, "gears")):
        check_keys(d, GEAR_KEYS, item("gears", i), "a gear constraint")
        terms = _req(d, "terms", "gear")
        try:
            tt = tuple((str(n), r(c)) for n, c in terms)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"gear {d.get('name')!r}: terms must be [[node, coef], ...]") from exc
        gears.append(GearConstraint(str(_req(d, "name", "gear")), tt))
    frictions = [_friction_element(d, item("frictions", i), r)
                 for i, d in enumerate(_list(data, "frictions"))]
    sources = [_source(d, item("sources", i), r) for i, d in enumerate(_list(data, "sources"))]
    ini = data.get("initial") or {}
    if not isinstance(ini, Mapping):
        raise ConfigError("'initial' must be a mapping")
    check_keys(ini, INITIAL_KEYS, "initial", "the initial state")

    def pairs(key: str) -> tuple[tuple[str, float], ...]:
        m = ini.get(key) or {}
        if not isinstance(m, Mapping):
            raise ConfigError(f"initial.{key} must be a mapping")
        return tuple((str(k), r(v)) for k, v in m.items())

    stuck = ini.get("stuck") or []
    if not isinstance(stuck, list):
        raise ConfigError(f"initial.stuck must be a list of friction elements, got {stuck!r}")
    initial = InitialState(pairs("omega"), pairs("angle"), pairs("equilibrium_mu"),
                           tuple(str(s) for s in stuck))
    return Network(
        name=str(data.get("name", "network")), inertias=tuple(inertias), shafts=tuple(shafts),
        gears=tuple(gears), frictions=tuple(frictions), sources=tuple(sources), initial=initial,
        parameters=tuple(params.items()), description=str(data.get("description", "")))


def _friction_element(d: Mapping[str, Any], path: str, r: Callable[[Any], float]
                      ) -> FrictionElement:
    name = str(_req(d, "name", f"{path} (friction element)"))
    what = f"friction element {name!r}"
    check_keys(d, FRICTION_ELEMENT_KEYS, path, what)
    _exclusive(d, path, "normal_force", "pressure")
    _exclusive(d, path, "mu_static", "peak_factor")
    if "area" in d and "pressure" not in d:
        raise ConfigError(f"{child(path, 'area')}: area is only read with a pressure profile "
                          f"(F = pressure * area); {what} has none")
    kind = d.get("kind", "clutch")
    geo = _req(d, "geometry", what)
    if not isinstance(geo, Mapping):
        raise ConfigError(f"{what}: geometry must be a mapping")
    gpath = child(path, "geometry")
    geometry: Geometry
    if kind == "clutch":
        check_keys(geo, CLUTCH_GEOMETRY_KEYS, gpath, f"the clutch geometry of {name!r}")
        geometry = _clutch_geometry(geo, gpath, what, r)
    elif kind == "band":
        check_keys(geo, BAND_GEOMETRY_KEYS, gpath, f"the band geometry of {name!r}")
        _exclusive(geo, gpath, "wrap_angle_deg", "wrap_angle")
        if "wrap_angle_deg" in geo:
            beta = math.radians(r(geo["wrap_angle_deg"]))
        else:
            beta = r(_req(geo, "wrap_angle", what))
        geometry = BandGeometry(r(_req(geo, "radius", what)), beta,
                                r(geo.get("energizing_direction", 1.0)))
    else:
        raise unknown_choice(child(path, "kind"), kind, ("clutch", "band"),
                             "friction element kind")
    if "pressure" in d:
        prof = profile_from_dict(d["pressure"], r, child(path, "pressure"))
        area: float | None = r(_req(d, "area", what))
    else:
        prof = profile_from_dict(_req(d, "normal_force", what), r, child(path, "normal_force"))
        area = None
    return FrictionElement(
        name=name, a=str(_req(d, "a", what)), b=_node(d.get("b")), kind=kind,
        geometry=geometry,
        friction=friction_model_from_dict(_req(d, "friction", what), r, child(path, "friction")),
        normal_force=prof, input=str(d.get("input", "")),
        mu_static=None if d.get("mu_static") is None else r(d["mu_static"]),
        peak_factor=None if d.get("peak_factor") is None else r(d["peak_factor"]),
        area=area)


def _clutch_geometry(geo: Mapping[str, Any], gpath: str, what: str, r: Callable[[Any], float]
                     ) -> ClutchGeometry | CoefficientGeometry:
    """Radii and surfaces (eqs 8-9), or the coefficient cgeo = Ns Rm given directly."""
    if "cgeo" not in geo:
        return ClutchGeometry(r(_req(geo, "ro", what)), r(_req(geo, "ri", what)),
                              r(_req(geo, "surfaces", what)))
    radii = [k for k in ("ro", "ri", "surfaces") if k in geo]
    if radii:
        raise ConfigError(f"{gpath}: give either cgeo or ro, ri, surfaces, not both "
                          f"(cgeo = Ns Rm; {', '.join(radii)} would be ignored)")
    try:
        return CoefficientGeometry(r(geo["cgeo"]))
    except ConfigError as e:
        raise ConfigError(f"{child(gpath, 'cgeo')}: {e}") from None


def _source(d: Mapping[str, Any], path: str, r: Callable[[Any], float]) -> TorqueSource:
    name = str(_req(d, "name", f"{path} (torque source)"))
    check_keys(d, SOURCE_KEYS, path, f"torque source {name!r}")
    _exclusive(d, path, "torque", "speed_table")
    model: Profile | SpeedTable
    if "speed_table" in d:
        st = d["speed_table"]
        if not isinstance(st, Mapping):
            raise ConfigError(f"{child(path, 'speed_table')}: must be a mapping {{speed, torque}}")
        check_keys(st, SPEED_TABLE_KEYS, child(path, "speed_table"), f"the speed table of {name!r}")
        model = SpeedTable(tuple(r(v) for v in _req(st, "speed", name)),
                           tuple(r(v) for v in _req(st, "torque", name)))
    else:
        model = profile_from_dict(_req(d, "torque", f"torque source {name!r}"), r,
                                  child(path, "torque"))
    return TorqueSource(name, str(_req(d, "node", name)), model, r(d.get("gain", 1.0)))


def load_network(path: str | Path, overrides: Mapping[str, float] | None = None) -> Network:
    """Load a network YAML file (see module docstring) with optional parameter overrides."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read network file {p}: {exc}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: invalid YAML{yaml_error_text(exc)}") from exc
    try:
        return network_from_dict(data, overrides)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def yaml_error_text(exc: yaml.YAMLError) -> str:
    """``" at line L, column C: <problem>"`` of a YAML error (its excerpt spans lines)."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if mark is None or problem is None:
        return ": " + " ".join(str(exc).split())
    return f" at line {mark.line + 1}, column {mark.column + 1}: {problem}"


def packaged_config(name: str) -> Path:
    """Path of a configuration shipped in ``clutch_rig/configs`` (``name`` without .yaml)."""
    p = Path(str(resources.files("clutch_rig") / "configs" / f"{name}.yaml"))
    if not p.exists():
        raise ConfigError(f"no packaged configuration {name!r}")
    return p


def replace_friction(net: Network, name: str, **changes: Any) -> Network:
    """A copy of ``net`` with friction element ``name`` changed (dataclasses.replace)."""
    import dataclasses

    net.friction(name)
    fr = tuple(dataclasses.replace(e, **changes) if e.name == name else e for e in net.frictions)
    return dataclasses.replace(net, frictions=fr)


def replace_source(net: Network, name: str, **changes: Any) -> Network:
    """A copy of ``net`` with torque source ``name`` changed."""
    import dataclasses

    net.source(name)
    ss = tuple(dataclasses.replace(s, **changes) if s.name == name else s for s in net.sources)
    return dataclasses.replace(net, sources=ss)
