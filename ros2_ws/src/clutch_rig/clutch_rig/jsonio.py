"""The one JSON writer of the project: strict JSON (RFC 8259), never ``NaN`` / ``Infinity``.

Every JSON document clutch_rig writes or prints goes through :func:`dumps` / :func:`write_json`:
:func:`to_jsonable` turns numpy scalars and arrays into Python numbers and lists, tuples into
lists, mapping keys into strings, and a missing or non-finite number (NaN, +-inf) into ``null``;
the encoder then runs with ``allow_nan=False``, so a value that slipped through is an error here
rather than a file that ``jq`` or a browser refuses.  :func:`loads_strict` is the matching
reader (it refuses ``NaN`` / ``Infinity`` literals).
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Mapping
from pathlib import Path, PurePath
from typing import Any

import numpy as np

__all__ = ["dumps", "loads_strict", "to_jsonable", "write_json"]


def to_jsonable(x: Any) -> Any:
    """``x`` as plain JSON data: dict / list / str / int / float (finite) / bool / None."""
    if isinstance(x, Mapping):
        return {_key(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, np.generic):
        return to_jsonable(x.item())
    if isinstance(x, bool) or x is None or isinstance(x, str | int):
        return x
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, enum.Enum):
        return to_jsonable(x.value)
    if isinstance(x, PurePath):
        return str(x)
    raise TypeError(f"cannot write {type(x).__name__} {x!r} as JSON")


def _key(k: Any) -> str:
    if isinstance(k, enum.Enum):
        k = k.value
    if isinstance(k, np.generic):
        k = k.item()
    return str(k)


def dumps(obj: Any, *, indent: int | None = 1) -> str:
    """Strict JSON text of ``obj`` (see :func:`to_jsonable`)."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False)


def write_json(path: str | Path, obj: Any, *, indent: int | None = 1) -> Path:
    """Write ``obj`` as strict JSON (with a final newline) to ``path``; returns the path."""
    p = Path(path)
    p.write_text(dumps(obj, indent=indent) + "\n", encoding="utf-8")
    return p


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"not strict JSON: {name}")


def loads_strict(text: str | bytes) -> Any:
    """Parse JSON, refusing the non-standard ``NaN``, ``Infinity`` and ``-Infinity``."""
    return json.loads(text, parse_constant=_refuse_constant)
