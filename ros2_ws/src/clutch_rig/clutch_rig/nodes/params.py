"""Strict parameters for the rig's nodes: every problem is one line and exit code 2.

A node lists its parameters as :class:`Param` specs (name, default, check) and reads them with
:func:`read_parameters` right after ``Node.__init__`` (the node must be created with
``automatically_declare_parameters_from_overrides=True``, so every override given to it -- from
``-p`` or a parameter file -- is visible). Refused, with a :class:`~clutch_rig.errors.ConfigError`
naming the parameter:

* a name that is not a parameter of the node (with the nearest valid name);
* a value of the wrong type. An integer for a float parameter is accepted as that float
  (``physics_dt: 1`` is 1.0); a bool, a string or a list for a number is refused, and so is a
  float for an integer;
* a value its check refuses (e.g. a zero rate).

Parameter files are checked before rcl reads them (:func:`check_parameter_files`: the file exists,
is YAML, maps node names to ``ros__parameters``) and again once the node's name is known
(:func:`check_files_address_node`): a file none of whose sections addresses this node (by its
full name or an rcl wildcard, ``/**`` or ``*``) is an error, not a silently nominal run. An rcl
error at ``rclpy.init`` is cut to its first line (:func:`rcl_error_line`).

Every parameter is then declared with its value and a descriptor (:func:`descriptor`: the
description, the range of a number as a ``FloatingPointRange`` / ``IntegerRange``, and
``read_only`` unless the spec says ``live``). A read-only parameter is one the node reads once at
start (the model, the loop rate, ...): rclpy itself refuses a later ``ros2 param set``, rather
than the node silently ignoring it. A ``live`` one takes effect at run time through
:func:`on_live_change`: the new values are checked like the start-up ones (type, check, range),
then by the node (e.g. limits that must stay ordered), and refused with the reason in the
``SetParametersResult`` when they are not acceptable.
"""

from __future__ import annotations

import contextlib
import difflib
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..errors import ConfigError

__all__ = [
    "DEFAULT_NAMESPACE",
    "Param",
    "at_least",
    "check_files_address_node",
    "check_parameter_files",
    "descriptor",
    "finite",
    "held_stderr",
    "namespace_from_args",
    "nearest",
    "on_live_change",
    "one_of",
    "parameter_files",
    "positive",
    "rcl_error_line",
    "read_parameters",
]

Value = bool | int | float | str
#: the rig's namespace when no ``-r __ns:=...`` remapping is given (a code default: a bare
#: ``ros2 run clutch_rig sim`` joins the same rig as the launch file; README "Names")
DEFAULT_NAMESPACE = "/clutch_rig"
#: parameters every rclpy node has (declared by rclpy itself)
BUILTIN = frozenset({"use_sim_time", "start_type_description_service"})


@dataclass(frozen=True)
class Param:
    """One parameter: its type is the default's; ``check`` returns a problem or None; a number
    may have a ``range`` (inclusive bounds, also in its descriptor); ``live``: it can be changed
    while the node runs (else read-only)."""

    name: str
    default: Value
    description: str = ""
    check: Callable[[Any], str | None] | None = None
    range: tuple[float, float] | None = None
    live: bool = False

    def __post_init__(self) -> None:
        if self.range is not None and type(self.default) not in (int, float):
            raise TypeError(f"parameter {self.name}: only a number has a range")


def descriptor(spec: Param) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: description, range, read-only unless live."""
    d = ParameterDescriptor(description=spec.description, read_only=not spec.live)
    if spec.range is not None:
        lo, hi = spec.range
        if type(spec.default) is float:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
        else:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


# -- checks ----------------------------------------------------------------------------------------
def finite(v: float) -> str | None:
    return None if math.isfinite(v) else "must be a finite number"


def positive(v: float) -> str | None:
    return None if math.isfinite(v) and v > 0 else "must be a positive number"


def at_least(low: float) -> Callable[[float], str | None]:
    def check(v: float) -> str | None:
        return None if math.isfinite(v) and v >= low else f"must be a number >= {low:g}"
    return check


def one_of(*choices: str) -> Callable[[str], str | None]:
    def check(v: str) -> str | None:
        return None if v in choices else f"must be one of {', '.join(choices)}"
    return check


# -- values ----------------------------------------------------------------------------------------
def _kind(v: object) -> str:
    return {bool: "a bool", int: "an integer", float: "a float", str: "a string"}.get(
        type(v), "a list" if isinstance(v, list | tuple) else type(v).__name__)


def _show(v: object) -> str:
    text = repr(v)
    return text if len(text) <= 60 else f"{text[:60]}..."


def _coerce(spec: Param, v: object) -> Value:
    want = type(spec.default)
    if want is float and type(v) is int:
        v = float(v)
    if type(v) is not want:
        hint = ""
        if want is float and isinstance(v, str):
            try:
                float(v)
                hint = " (a quoted number is a string: write it without quotes)"
            except ValueError:
                pass
        raise ConfigError(f"parameter {spec.name}: expected {_kind(spec.default)}, got "
                          f"{_kind(v)} {_show(v)}{hint}")
    if spec.check is not None:
        problem = spec.check(v)
        if problem is not None:
            raise ConfigError(f"parameter {spec.name} {problem}, got {_show(v)}")
    if spec.range is not None:
        lo, hi = spec.range
        if not lo <= v <= hi:  # type: ignore[operator]
            raise ConfigError(f"parameter {spec.name} must be within [{lo:g}, {hi:g}], "
                              f"got {_show(v)}")
    return v


def nearest(name: str, valid: Iterable[str]) -> str:
    """', did you mean X?' for the closest valid name, or ''."""
    match = difflib.get_close_matches(name, sorted(valid), n=1, cutoff=0.6)
    return f"; did you mean {match[0]}?" if match else ""


def read_parameters(node: Node, specs: Sequence[Param]) -> dict[str, Any]:
    """Validate the node's overrides against ``specs``, declare every parameter with its value
    and :func:`descriptor`, return ``{name: value}``. Raises ConfigError (one line) on the first
    problem."""
    by_name = {s.name: s for s in specs}
    given = node.get_parameters_by_prefix("")
    for name in sorted(given):
        if name not in by_name and name not in BUILTIN:
            raise ConfigError(f"unknown parameter {name!r} for node "
                              f"{node.get_fully_qualified_name()}{nearest(name, by_name)}")
    values: dict[str, Any] = {}
    for spec in specs:
        values[spec.name] = (_coerce(spec, given[spec.name].value) if spec.name in given
                             else spec.default)
    for spec in specs:
        if spec.name in given:
            node.undeclare_parameter(spec.name)
        node.declare_parameter(spec.name, values[spec.name], descriptor(spec),
                               ignore_override=True)
    return values


def on_live_change(node: Node, specs: Sequence[Param],
                   apply: Callable[[dict[str, Any]], str | None]) -> None:
    """Register the node's set-parameters callback (after :func:`read_parameters`): the new
    values of the ``live`` parameters among ``specs`` are checked as at start (one problem: the
    change is refused with that reason), then ``apply({name: value})`` checks what only the node
    can (returns the reason to refuse, or None) and makes them take effect. rclpy has refused a
    read-only parameter, a wrong type and a value out of range before this runs."""
    by_name = {s.name: s for s in specs}

    def on_set(params: list[Parameter[Any]]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for p in params:
            spec = by_name.get(p.name)
            if spec is None:
                continue  # rclpy's own (use_sim_time, ...)
            if not spec.live:
                return SetParametersResult(
                    successful=False, reason=f"parameter {p.name} cannot change at run time")
            try:
                changes[p.name] = _coerce(spec, p.value)
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        problem = apply(changes) if changes else None
        return SetParametersResult(successful=problem is None, reason=problem or "")

    node.add_on_set_parameters_callback(on_set)


# -- parameter files -------------------------------------------------------------------------------
def parameter_files(argv: Sequence[str]) -> list[Path]:
    """The ``--params-file`` arguments inside the ``--ros-args`` sections of ``argv``."""
    files: list[Path] = []
    in_ros = False
    it = iter(argv)
    for arg in it:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg == "--params-file":
            path = next(it, None)
            if path is None:
                raise ConfigError("--params-file needs a file name")
            files.append(Path(path))
    return files


def namespace_from_args(argv: Sequence[str], node: str,
                        default: str = DEFAULT_NAMESPACE) -> str:
    """The namespace rcl will give node ``node``: the last ``-r [node:]__ns:=NS`` remapping in the
    ``--ros-args`` sections of ``argv``, else ``default``. For what must be known before
    ``rclpy.init`` (the middleware profile of the command readers, named by topic)."""
    ns = default
    in_ros = False
    it = iter(argv)
    for arg in it:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in ("-r", "--remap"):
            rule = next(it, "")
            target, sep, value = rule.partition(":=")
            if sep and target in ("__ns", f"{node}:__ns"):
                ns = value
    return "/" + ns.strip("/") if ns.strip("/") else "/"


def _sections(doc: dict[Any, Any], prefix: str = "") -> Iterable[str]:
    """Node names (as written, joined by '/') of the ``ros__parameters`` sections."""
    for key, value in doc.items():
        if not isinstance(value, dict):
            continue
        name = f"{prefix}/{str(key).strip('/')}" if prefix else str(key)
        if "ros__parameters" in value:
            yield name
        yield from _sections({k: v for k, v in value.items() if k != "ros__parameters"}, name)


def _load(path: Path) -> dict[Any, Any]:
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"parameter file {path}: {exc.strerror or exc}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ConfigError(f"parameter file {path} is not valid YAML{where}: {problem}") from None
    if not isinstance(doc, dict) or not any(True for _ in _sections(doc)):
        raise ConfigError(f"parameter file {path} has no '<node name>: ros__parameters:' section")
    return doc


def check_parameter_files(argv: Sequence[str]) -> None:
    """Before ``rclpy.init``: every ``--params-file`` exists and is a parameter YAML."""
    for path in parameter_files(argv):
        _load(path)


def _matches(pattern: str, fqn: str) -> bool:
    """rcl's node-name match: ``*`` one name token, ``**`` any number of them."""
    pat = [t for t in pattern.strip().split("/") if t]
    name = [t for t in fqn.split("/") if t]

    def match(i: int, j: int) -> bool:
        if i == len(pat):
            return j == len(name)
        if pat[i] == "**":
            return any(match(i + 1, k) for k in range(j, len(name) + 1))
        return j < len(name) and pat[i] in ("*", name[j]) and match(i + 1, j + 1)

    return match(0, 0)


def check_files_address_node(argv: Sequence[str], fqn: str) -> None:
    """Every ``--params-file`` has a section for the node ``fqn`` (e.g. /clutch_rig/sim)."""
    for path in parameter_files(argv):
        names = list(_sections(_load(path)))
        if not any(_matches(n, fqn) for n in names):
            raise ConfigError(f"parameter file {path} does not address node {fqn} (its sections: "
                              f"{', '.join(_show(n) for n in names[:5])})")


def rcl_error_line(exc: BaseException) -> str:
    """The first line of an rcl error, without its C source locations."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text.split(", at /")[0].rstrip(" ,.")


@contextlib.contextmanager
def held_stderr() -> Iterator[None]:
    """Hold back what C code writes to stderr (file descriptor 2) inside the block: replayed if
    the block succeeds, dropped if it raises. rcl logs its own ``[ERROR] ... Failed to parse``
    line before ``rclpy.init`` raises; the caller prints the one line that says what is wrong."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                held.seek(0)
                data = held.read()
                if data:
                    sys.stderr.buffer.write(data)
                    sys.stderr.flush()
