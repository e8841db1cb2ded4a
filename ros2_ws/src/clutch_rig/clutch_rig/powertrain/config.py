"""Loading ``configs/at13.yaml`` into a :class:`~clutch_rig.network.Network`.

The YAML is an ordinary network description plus three sections the engine does not read:

* ``torque_converter`` -- the static converter (:mod:`.torque_converter`); the source
  ``turbine_torque`` (``generated: torque_converter``) becomes a speed table of T_t(omega_turbine);
* ``vehicle`` -- road load (:mod:`.vehicle`); ``road_load_*`` sources (``generated: vehicle``)
  become speed tables of half of eq 32 per wheel coordinate;
* ``friction_curves`` -- the positive / negative Fig 9 curves; ``friction=`` picks one for C1.

Its keys are as strict as a network file's (:func:`~clutch_rig.network.network_from_dict`):
an unknown or misspelt key in these sections, in a ``generated:`` source or in ``initial`` (which
holds only ``stuck``: the rest of the initial state is computed) is a :class:`ConfigError` naming
its path and the nearest valid key.

The initial state is the steady 2nd-gear state: B1 stuck, C1 open, every coordinate at its
2nd-gear kinematic speed for ``omega_turbine_0`` and every shaft twisted for the uniformly
accelerating (quasi-static) equilibrium under the t = 0 turbine torque and road load -- the
engine's ``equilibrium_mu`` initialisation (rigid directions carry the mean acceleration, the
elastic ones are in static balance; no initial oscillation).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import os
import re
import struct
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from ..assembly import assemble
from ..config_keys import check_keys, child, item, unknown_choice
from ..errors import ConfigError
from ..friction import friction_model_from_dict
from ..network import (
    InitialState,
    Network,
    _make_resolver,
    network_from_dict,
    yaml_error_text,
)
from ..profiles import Profile, profile_from_dict
from .ravigneaux import RavigneauxSet
from .torque_converter import StaticTorqueConverter, torque_converter_from_dict
from .vehicle import Vehicle, vehicle_from_dict

__all__ = [
    "At13Model",
    "FrictionCurve",
    "at13_path",
    "file_key",
    "gear_speeds",
    "load_at13",
    "load_at13_dict",
    "with_profile_overrides",
]

FrictionCurve = Literal["positive", "negative"]
_SAFE_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


@functools.lru_cache(maxsize=1)
def at13_path() -> Path:
    """The packaged ``configs/at13.yaml`` (fixed for the life of the process)."""
    return Path(str(resources.files("clutch_rig") / "configs" / "at13.yaml"))


def load_at13_dict(path: str | Path | None = None) -> dict[str, Any]:
    """The parsed YAML document (a fresh copy the caller may change)."""
    return _copy_tree(_parsed(path))


def _copy_tree(node: Any) -> Any:
    """A deep copy of parsed YAML (mappings, lists and scalars, which are immutable): what
    ``copy.deepcopy`` gives for such a tree, ~4x faster (it is taken for every point of a sweep);
    anything else is handed to ``copy.deepcopy``."""
    t = type(node)
    if t is dict:
        return {k: _copy_tree(v) for k, v in node.items()}
    if t is list:
        return [_copy_tree(v) for v in node]
    if t in (str, int, float, bool) or node is None:
        return node
    return copy.deepcopy(node)


#: a file version: device, inode, size and modification time (ns) of what the path names
FileKey = tuple[int, int, int, int]


def file_key(st: os.stat_result) -> FileKey:
    """The :data:`FileKey` of a file's ``stat()``: the file itself (its device and inode, not
    the path's spelling: no ``resolve()``, ~0.07 ms a call, per point) and its version."""
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def _parsed(path: str | Path | None) -> dict[str, Any]:
    """The parsed document, shared: kept per process keyed by the file's :func:`file_key`
    (every shift of a sweep loads the same file: the parse is ~2.8 ms, a deep copy of its
    result ~0.5 ms). Callers copy before changing it."""
    return _parsed_keyed(path)[1]


def _parsed_keyed(path: str | Path | None) -> tuple[FileKey, dict[str, Any]]:
    """:func:`_parsed`'s key and document."""
    p = Path(path) if path is not None else at13_path()
    try:
        key = file_key(p.stat())
    except OSError as exc:
        raise ConfigError(f"cannot load {p}: {exc}") from exc
    hit = _PARSED.get(key)
    if hit is not None:
        return key, hit
    try:
        # libyaml's loader where PyYAML has it: the same documents as yaml.safe_load, ~6x
        # faster on at13.yaml (17 -> 2.8 ms)
        data = yaml.load(p.read_text(), Loader=_SAFE_LOADER)
    except OSError as exc:
        raise ConfigError(f"cannot load {p}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: invalid YAML{yaml_error_text(exc)}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: not a mapping")
    if len(_PARSED) >= 16:
        _PARSED.clear()
    _PARSED[key] = data
    return key, data


_PARSED: dict[FileKey, dict[str, Any]] = {}


class At13Model:
    """The loaded powertrain: the network plus the assumed-input models it was built from."""

    def __init__(self, network: Network, converter: StaticTorqueConverter, vehicle: Vehicle,
                 gearset: RavigneauxSet, data: Mapping[str, Any], friction: FrictionCurve,
                 params: Mapping[str, float]) -> None:
        self.network = network
        self.converter = converter
        self.vehicle = vehicle
        self.gearset = gearset
        self.data = data
        self.friction = friction
        self.params = dict(params)


#: top-level sections of the at13 file read here, not by network_from_dict
AT13_SECTIONS = ("torque_converter", "vehicle", "friction_curves")
_TC_KEYS = {"engine": ("speed_rpm", "torque"), "converter": ("sr", "K_rpm", "TR"),
            "table": ("speed_max", "step")}
_VEHICLE_KEYS = ("rolling_resistance", "drag_coefficient", "frontal_area", "air_density", "mass")
_CURVE_KEYS = ("slip", "mu", "mu_static")
_GENERATED_SOURCE_KEYS = ("name", "node", "gain", "generated")
_GENERATORS = ("torque_converter", "vehicle")


def _mapping(d: Mapping[str, Any], key: str, path: str) -> Mapping[str, Any]:
    v = d.get(key)
    if not isinstance(v, Mapping):
        raise ConfigError(f"{child(path, key)}: missing or not a mapping")
    return v


def check_at13_keys(raw: Mapping[str, Any]) -> None:
    """Refuse unknown keys in the at13-specific parts of the file (the network part is checked
    by :func:`network_from_dict`)."""
    tc = _mapping(raw, "torque_converter", "")
    check_keys(tc, tuple(_TC_KEYS), "torque_converter", "the torque converter")
    for key, allowed in _TC_KEYS.items():
        if key in tc:
            sec = _mapping(tc, key, "torque_converter")
            check_keys(sec, allowed, child("torque_converter", key))
    check_keys(_mapping(raw, "vehicle", ""), _VEHICLE_KEYS, "vehicle", "the vehicle")
    curves = _mapping(raw, "friction_curves", "")
    for name in curves:
        check_keys(_mapping(curves, name, "friction_curves"), _CURVE_KEYS,
                   child("friction_curves", str(name)), f"friction curve {name!r}")
    for i, s in enumerate(raw.get("sources") or []):
        if isinstance(s, Mapping) and "generated" in s:
            check_keys(s, _GENERATED_SOURCE_KEYS, item("sources", i),
                       f"generated source {s.get('name')!r}")
            if s["generated"] not in _GENERATORS:
                raise unknown_choice(child(item("sources", i), "generated"), s["generated"],
                                     _GENERATORS, "generator")
    ini = raw.get("initial") or {}
    if isinstance(ini, Mapping):
        check_keys(ini, ("stuck",), "initial",
                   "an at13 initial state (only 'stuck': speeds and twists are computed)")


def _resolved_params(data: Mapping[str, Any], overrides: Mapping[str, float]) -> dict[str, float]:
    # resolve the parameter expressions with the engine's own resolver via a tiny network
    probe = {"name": "probe", "parameters": data.get("parameters") or {},
             "inertias": [{"name": "x", "J": 1.0}]}
    net = network_from_dict(probe, overrides)
    return dict(net.parameters)


def load_at13(path: str | Path | None = None, *, friction: FrictionCurve = "positive",
              damping: bool = True, overrides: Mapping[str, float] | None = None,
              data: Mapping[str, Any] | None = None, initial_gear_state: bool = True
              ) -> At13Model:
    """Build the 13-DOF network from the YAML (``data`` replaces the file if given).

    ``friction`` selects the Fig 9 curve for C1; ``damping=False`` zeroes every damper (the
    paper's judder runs); ``overrides`` replace named parameters (e.g. ``C1_t_ramp``).
    """
    where = "at13 data" if data is not None else str(path if path is not None else at13_path())
    raw = _copy_tree(dict(data) if data is not None else _parsed(path))
    try:
        return _load_at13(raw, friction, damping, dict(overrides or {}), initial_gear_state)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


#: the parameters :func:`_load_at13` reads itself (not through the document's expressions):
#: the vehicle's inertia and tyre radius, the gear set's ratios, the initial turbine speed
_PY_PARAMS = ("J12", "r_w", "ZR_over_ZSf", "ZR_over_ZSr", "omega_turbine_0")


def _effective_overrides(damping: bool, overrides: Mapping[str, float]) -> dict[str, float]:
    """The parameter overrides a load applies: ``overrides``, and ``damping = 0`` without
    damping."""
    ov = dict(overrides)
    if not damping:
        ov["damping"] = 0.0
    return ov


def _load_at13(raw: dict[str, Any], friction: FrictionCurve, damping: bool,
               ov: dict[str, float], initial_gear_state: bool) -> At13Model:
    check_at13_keys(raw)
    ov = _effective_overrides(damping, ov)
    params = _resolved_params(raw, ov)
    py = {k: params[k] for k in _PY_PARAMS}  # a name read here and not listed: KeyError
    curves = raw.get("friction_curves") or {}
    if friction not in curves:
        raise ConfigError(f"unknown friction curve {friction!r} (have {sorted(curves)})")
    curve = curves[friction]
    res = _make_resolver(params)
    tc = torque_converter_from_dict(raw["torque_converter"])
    veh = vehicle_from_dict(raw["vehicle"], py["J12"], py["r_w"])
    grid = raw["torque_converter"].get("table", {})
    ws = np.arange(0.0, float(grid.get("speed_max", 800.0)) + 1e-9, float(grid.get("step", 4.0)))
    t_speed, t_torque = tc.table([float(x) for x in ws])
    v_speed, v_torque = veh.per_wheel_table()
    for s in raw.get("sources") or []:
        gen = s.pop("generated", None)
        if gen == "torque_converter":
            s["speed_table"] = {"speed": list(t_speed), "torque": list(t_torque)}
        elif gen == "vehicle":
            s["speed_table"] = {"speed": list(v_speed), "torque": list(v_torque)}
        elif gen is not None:
            raise ConfigError(f"source {s.get('name')!r}: unknown generator {gen!r}")
    for i, fr in enumerate(raw.get("frictions") or []):
        if isinstance(fr, dict) and fr.get("name") == "C1":
            if "friction" in fr:  # replaced by the curve: still refuse a misspelt block
                friction_model_from_dict(fr["friction"], res,
                                         child(item("frictions", i), "friction"))
            fr["friction"] = {"type": "table", "slip": [res(v) for v in curve["slip"]],
                              "mu": [res(v) for v in curve["mu"]]}
            fr["mu_static"] = res(curve["mu_static"])
    ini = raw.get("initial") or {}
    stuck = list(ini.get("stuck") or [])
    raw["initial"] = {"stuck": stuck}
    net = network_from_dict(raw, ov, extra_keys=AT13_SECTIONS)
    gearset = RavigneauxSet(py["ZR_over_ZSf"], py["ZR_over_ZSr"])
    if initial_gear_state:
        w = gear_speeds(net, frozenset(stuck), "turbine", py["omega_turbine_0"])
        net = _with_initial(net, w, stuck)
    return At13Model(net, tc, veh, gearset, raw, friction, params)


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_PROFILE_KEYS = ("pressure", "normal_force")


def _names(node: Any, out: set[str]) -> set[str]:
    """Every identifier-like word of every string in a parsed YAML tree (keys and values): a
    superset of the parameter names its expressions read."""
    if isinstance(node, str):
        out.update(_NAME.findall(node))
    elif isinstance(node, Mapping):
        for k, v in node.items():
            _names(k, out)
            _names(v, out)
    elif isinstance(node, list | tuple):
        for v in node:
            _names(v, out)
    return out


@functools.lru_cache(maxsize=16)
def _readers(key: FileKey) -> tuple[frozenset[str], tuple[frozenset[str], ...]]:
    """For the parsed document of ``key`` (:func:`_parsed_keyed`'s key): the names read anywhere but
    in the friction elements' pressure / normal-force profiles (every other section but
    ``parameters``, every other key of a friction element, and :data:`_PY_PARAMS`), and per
    friction element the names its profile reads."""
    raw = _PARSED[key]
    other: set[str] = set(_PY_PARAMS)
    for k, v in raw.items():
        if k not in ("parameters", "frictions"):
            _names(k, other)
            _names(v, other)
    per: list[frozenset[str]] = []
    for fr in raw.get("frictions") or []:
        if not isinstance(fr, Mapping):
            _names(fr, other)
            per.append(frozenset())
            continue
        prof: set[str] = set()
        for k, v in fr.items():
            _names(v, prof if k in _PROFILE_KEYS else other)
        per.append(frozenset(prof))
    return frozenset(other), tuple(per)


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


def with_profile_overrides(model: At13Model, path: str | Path | None, damping: bool,
                           overrides: Mapping[str, float]) -> At13Model | None:
    """``load_at13(path, friction=model.friction, damping=damping, overrides=overrides)``
    derived from ``model`` -- a load of the same file with the same curve and damping and other
    overrides -- when every parameter whose value differs (bit for bit) is read only by
    friction elements' pressure / normal-force profiles: those profiles built again
    (``profiles.profile_from_dict`` with the new parameters, what ``network_from_dict`` calls),
    the network's parameters replaced, everything else shared.  The same model as the load
    (tested: equal networks).  None when something else reads a changed parameter, or on any
    error (the caller then loads, and reports the error as a load does)."""
    try:
        key, raw = _parsed_keyed(path)
        ov = _effective_overrides(damping, overrides)
        params = _resolved_params(raw, ov)
        old = model.params
        if params.keys() != old.keys():
            return None
        changed = {k for k, v in params.items() if _bits(v) != _bits(old[k])}
        other, per = _readers(key)
        if changed & other:
            return None
        frs = raw.get("frictions") or []
        net = model.network
        if len(frs) != len(net.frictions):
            return None
        res = _make_resolver(params)
        els = list(net.frictions)
        for i, (fr, reads) in enumerate(zip(frs, per, strict=True)):
            if not changed & reads:
                continue
            pk = "pressure" if "pressure" in fr else "normal_force"
            if els[i].name != fr.get("name"):
                return None
            prof: Profile = profile_from_dict(fr[pk], res, child(item("frictions", i), pk))
            els[i] = dataclasses.replace(els[i], normal_force=prof)
        net = dataclasses.replace(net, frictions=tuple(els), parameters=tuple(params.items()))
    except ConfigError:
        return None
    return At13Model(net, model.converter, model.vehicle, model.gearset, model.data,
                     model.friction, params)


def gear_speeds(net: Network, stuck: frozenset[str], ref: str, omega_ref: float
                ) -> dict[str, float]:
    """Rigid-body speeds of a lock configuration (its zero-stiffness mode), ``ref`` scaled to
    ``omega_ref``.  Needs exactly one rigid mode that moves ``ref``."""
    asm = assemble(net)
    cfg = asm.configuration(stuck)
    evals, evecs = np.linalg.eig(np.linalg.solve(cfg.Mr, cfg.Kr))
    order = np.argsort(np.abs(evals))
    lam0 = abs(evals[order[0]])
    scale = max(float(np.max(np.abs(evals))), 1e-300)
    if lam0 > 1e-9 * scale:
        raise ConfigError(f"configuration {sorted(stuck)} has no rigid-body mode")
    if len(order) > 1 and abs(evals[order[1]]) <= 1e-9 * scale:
        raise ConfigError(f"configuration {sorted(stuck)} has more than one rigid-body mode "
                          "(e.g. a free clutch hub): speeds are not fixed by kinematics")
    phi = cfg.T @ np.real(evecs[:, order[0]])
    i = net.index(ref)
    if abs(phi[i]) < 1e-12:
        raise ConfigError(f"the rigid mode does not move {ref!r}")
    w = phi * (omega_ref / phi[i])
    return {name: float(v) for name, v in zip(net.coordinate_names, w, strict=True)}


def _with_initial(net: Network, omega: Mapping[str, float], stuck: list[str]) -> Network:
    import dataclasses

    # equilibrium_mu triggers the engine's quasi-static twist computation; its value only
    # matters for sliding elements with a normal force (C1 is open at t = 0).
    eq = tuple((e.name, 0.13) for e in net.frictions if e.name not in stuck)
    ini = InitialState(omega=tuple(omega.items()), angle=(), equilibrium_mu=eq,
                       stuck=tuple(stuck))
    return dataclasses.replace(net, initial=ini)
