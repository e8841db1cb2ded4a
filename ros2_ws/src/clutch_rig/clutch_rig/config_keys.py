"""Strict keys in configuration mappings: an unknown or misspelt key is a :class:`ConfigError`.

The message names the key's path in the document (``frictions[1].friction.peak_factr``) and the
nearest valid key (:func:`difflib.get_close_matches`), so that a typo never silently changes the
physics by leaving a default in force.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from typing import Any

from .errors import ConfigError

__all__ = ["check_keys", "child", "item", "nearest_hint", "unknown_choice"]


def child(path: str, key: str) -> str:
    """Path of ``key`` inside the mapping at ``path`` (``""`` is the document root)."""
    return f"{path}.{key}" if path else key


def item(path: str, index: int) -> str:
    """Path of entry ``index`` of the list at ``path``."""
    return f"{path}[{index}]"


def nearest_hint(word: str, valid: Iterable[str]) -> str:
    """``"did you mean 'x'?"`` for the closest valid word, else the list of valid words."""
    choices = sorted({str(v) for v in valid})
    close = [c for c in choices if c.lower() == word.lower()]
    close = close or difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    if close:
        return f"did you mean {close[0]!r}?"
    return "valid: " + (", ".join(choices) if choices else "none")


def check_keys(d: Mapping[Any, Any], allowed: Iterable[str], path: str = "",
               what: str = "") -> None:
    """Raise :class:`ConfigError` for the first key of ``d`` not in ``allowed``.

    ``path`` locates ``d`` in its document; ``what`` (e.g. ``"friction element 'C1'"``) is added
    to the message.
    """
    valid = tuple(allowed)
    for k in d:
        if not (isinstance(k, str) and k in valid):
            name = str(k)
            where = f" in {what}" if what else ""
            raise ConfigError(f"{child(path, name)}: unknown key{where} "
                              f"({nearest_hint(name, valid)})")


def unknown_choice(path: str, value: Any, valid: Iterable[str], what: str) -> ConfigError:
    """The error for a ``type:`` / ``kind:`` value that names nothing (to raise)."""
    if value is None:
        return ConfigError(f"{path}: missing {what} (one of {', '.join(sorted(valid))})")
    return ConfigError(f"{path}: unknown {what} {value!r} ({nearest_hint(str(value), valid)})")
