"""Point configuration of one atlas run: the fully resolved options as canonical JSON and its hash.

The JSON text is all a worker receives (never a simulator object); the hash of that text keys the
row in the table, so a rerun recognises the points it already has.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["PointConfig", "canonical_json", "config_hash", "point_config"]


def canonical_json(obj: Any) -> str:
    """Sorted keys, no whitespace, floats by ``repr`` (exact round trip)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def config_hash(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class PointConfig:
    index: int
    hash: str
    config: str                      # canonical JSON: {"model", "options", "set", "metrics"}
    params: Mapping[str, Any]        # the axis values of this point, by path


def point_config(index: int, model: str, base: Mapping[str, Any], metrics: Mapping[str, float],
                 assign: Mapping[str, Any]) -> PointConfig:
    """Base options with the axis values ``assign`` (paths ``opt``, ``block.key``, ``set.NAME``)
    applied.  Nothing of ``base`` is changed: a block an axis sets a key of is a new dict, the
    rest is only read (serialised), so a shallow copy is enough."""
    opts = dict(base)
    sets = dict(opts.pop("set", {}))
    for path, v in assign.items():
        if path.startswith("set."):
            sets[path[4:]] = v
        elif "." in path:
            block, key = path.split(".", 1)
            opts[block] = {**opts[block], key: v}
        else:
            opts[path] = v
    text = canonical_json({"model": model, "options": opts, "set": sets,
                           "metrics": dict(metrics)})
    return PointConfig(index, config_hash(text), text, dict(assign))
