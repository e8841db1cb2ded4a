"""Complete ``ros2msg`` schema text for a message type, as rosbag2's MCAP plugin writes it.

The text is the type's own ``.msg`` file followed, for every type it depends on (recursively, each
once), by a line of exactly 80 ``=``, a line ``MSG: pkg/Type`` and that type's ``.msg`` text.
Dependency names are spelled the way the fields spell them (``std_msgs/Header``, i.e. without the
``/msg/`` infix); relative names inside a package resolve to that package.  The ``.msg`` files are
found under ``<prefix>/share/<pkg>/msg/`` for the prefixes on ``AMENT_PREFIX_PATH`` -- the same
lookup rosbag2 uses.
"""

from __future__ import annotations

import os
import re
from functools import cache
from pathlib import Path

from ..errors import SchemaError

SEPARATOR = "=" * 80

PRIMITIVES = frozenset(
    {
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
        "int32", "uint32", "int64", "uint64", "string", "wstring",
    }
)

_ARRAY = re.compile(r"\[[^\]]*\]$")
_BOUNDED_STRING = re.compile(r"^(w?string)<=\d+$")


def normalize_type_name(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, Type)``."""
    parts = [p for p in type_name.strip().split("/") if p]
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise SchemaError(f"not a message type name: {type_name!r}")


def _prefixes() -> list[Path]:
    return [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def find_msg_file(pkg: str, name: str) -> Path:
    """Locate ``<prefix>/share/<pkg>/msg/<name>.msg`` (ament index first, then the prefixes)."""
    candidates: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(pkg)) / "msg" / f"{name}.msg")
    except Exception:
        pass
    candidates += [prefix / "share" / pkg / "msg" / f"{name}.msg" for prefix in _prefixes()]
    for cand in candidates:
        if cand.is_file():
            return cand
    raise SchemaError(
        f"no definition for {pkg}/msg/{name} (looked for share/{pkg}/msg/{name}.msg under "
        f"AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '')!r})"
    )


def field_dependencies(pkg: str, text: str) -> list[tuple[str, str]]:
    """Non-primitive field types of a ``.msg`` text as ``(pkg, Type)``, in order of appearance."""
    deps: list[tuple[str, str]] = []
    for raw_line in text.splitlines():
        line = raw_line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2:
            continue
        ftype = parts[0]
        if "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
            continue  # constant: always primitive
        ftype = _ARRAY.sub("", ftype)
        m = _BOUNDED_STRING.match(ftype)
        if m:
            ftype = m.group(1)
        if ftype in PRIMITIVES:
            continue
        if ftype == "Header":
            dep = ("std_msgs", "Header")
        elif "/" in ftype:
            dep = normalize_type_name(ftype)
        else:
            dep = (pkg, ftype)
        if dep not in deps:
            deps.append(dep)
    return deps


@cache
def _msg_text(pkg: str, name: str) -> str:
    return find_msg_file(pkg, name).read_text(encoding="utf-8")


def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition of ``type_name`` with every dependency appended."""
    pkg, name = normalize_type_name(type_name)
    root = _msg_text(pkg, name)
    parts = [root.rstrip("\n")]
    seen: set[tuple[str, str]] = {(pkg, name)}
    queue = field_dependencies(pkg, root)
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_text(*dep)
        parts.append(f"{SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{text.rstrip(chr(10))}")
        queue.extend(d for d in field_dependencies(dep[0], text) if d not in seen)
    return "\n".join(parts) + "\n"


def schema_name(type_name: str) -> str:
    """The MCAP schema name rosbag2 uses: ``pkg/msg/Type``."""
    pkg, name = normalize_type_name(type_name)
    return f"{pkg}/msg/{name}"


def installed_type_hash(type_name: str) -> str:
    """The RIHS01 hash rosidl generated (``share/<pkg>/msg/<Type>.json``), or ``""``."""
    import json

    pkg, name = normalize_type_name(type_name)
    try:
        path = find_msg_file(pkg, name).with_suffix(".json")
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (SchemaError, OSError, ValueError):
        return ""
    for entry in doc.get("type_hashes", []):
        if entry.get("type_name") == f"{pkg}/msg/{name}":
            return str(entry.get("hash_string", ""))
    return ""
