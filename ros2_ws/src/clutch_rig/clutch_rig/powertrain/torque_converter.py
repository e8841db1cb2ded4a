"""Static three-element torque-converter model giving the turbine torque (paper section 3.3).

The paper obtains the turbine torque "from a static torque converter model" and gives no numbers.
Assumed model (numbers in ``configs/at13.yaml``, section ``torque_converter``):

* full-throttle engine torque ``T_e(omega_e)``, a table (engine speed rad/s -> Nm);
* capacity factor ``K(SR) = omega_p / sqrt(T_p)`` (rad/s per sqrt(Nm)), a table in the speed ratio
  ``SR = omega_t / omega_p``; pump torque ``T_p = (omega_p / K(SR))^2``;
* torque ratio ``TR(SR)``, a table; turbine torque ``T_t = TR(SR) T_p``.

Static engine/pump balance (the engine and pump inertias sit in J1, paper assumption 1): for a
turbine speed ``omega_t`` the pump speed is the root of ``T_e(omega_p) = (omega_p / K(SR))^2``
with ``SR = omega_t / omega_p``; the turbine torque is then a function of the turbine speed only,
tabulated on a grid for the engine as a speed-dependent torque source.

A table is solved once per user: it is kept in the per-user cache directory
(:func:`clutch_rig.physics.jit.user_cache_dir` ``("converter")``; the environment variable
``CLUTCH_RIG_CONVERTER_CACHE``, when set and not empty, names another directory, e.g. a test's
own) under a digest of everything it depends on (the converter, the speeds, this module's
source, numpy's and scipy's versions), so a warm process reads it back bit for bit and never
imports scipy.optimize (~0.15-0.3 s of a ``clutch-rig shift``). A stored table that is
unreadable or does not match is solved again; a cache directory that cannot be written only
costs the solve. What is read back is trusted, so the store is used only where no one else can
have written it: the directory (created 0o700) and the table file must be owned by this user
and neither group- nor other-writable (:func:`clutch_rig.physics.jit.private`); otherwise the
table is solved and nothing is stored.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import stat
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError

__all__ = ["OperatingPoint", "StaticTorqueConverter", "torque_converter_from_dict"]


def _interp(x: float, xs: np.ndarray, ys: np.ndarray) -> float:
    return float(np.interp(x, xs, ys))


@dataclass(frozen=True)
class OperatingPoint:
    turbine_speed: float
    pump_speed: float
    speed_ratio: float
    pump_torque: float
    turbine_torque: float
    torque_ratio: float


@dataclass(frozen=True)
class StaticTorqueConverter:
    engine_speed: tuple[float, ...]
    engine_torque: tuple[float, ...]
    sr: tuple[float, ...]
    capacity_factor: tuple[float, ...]
    torque_ratio: tuple[float, ...]
    coast_speed: float = 0.0   # above the engine's last table speed the torque is held (clamped)

    def __post_init__(self) -> None:
        for name, xs, ys in (("engine", self.engine_speed, self.engine_torque),
                             ("K", self.sr, self.capacity_factor),
                             ("TR", self.sr, self.torque_ratio)):
            if len(xs) != len(ys) or len(xs) < 2:
                raise ConfigError(f"torque converter {name} table needs >= 2 equal-length rows")
            if any(b <= a for a, b in itertools.pairwise(xs)):
                raise ConfigError(f"torque converter {name} table abscissae must increase")
        if min(self.capacity_factor) <= 0:
            raise ConfigError("capacity factor must be > 0")

    def engine(self, omega_e: float) -> float:
        return _interp(omega_e, np.asarray(self.engine_speed), np.asarray(self.engine_torque))

    def k(self, sr: float) -> float:
        return _interp(sr, np.asarray(self.sr), np.asarray(self.capacity_factor))

    def tr(self, sr: float) -> float:
        return _interp(sr, np.asarray(self.sr), np.asarray(self.torque_ratio))

    def operating_point(self, omega_t: float) -> OperatingPoint:
        """Pump speed from the static engine/pump torque balance at turbine speed ``omega_t``."""
        wt = max(float(omega_t), 0.0)

        def balance(wp: float) -> float:
            sr = wt / wp
            return self.engine(wp) - (wp / self.k(sr)) ** 2

        lo = max(wt * (1.0 + 1e-9), 1e-6)
        hi = max(wt / max(self.sr[0], 1e-3), 10.0 * lo, self.engine_speed[-1] * 2.0)
        if balance(lo) <= 0.0:   # engine cannot even hold the turbine speed: coupling, no torque
            wp = lo
        else:
            while balance(hi) > 0.0:
                hi *= 2.0
                if hi > 1e6:
                    raise ConfigError("torque converter balance has no root")
            from scipy.optimize import brentq  # only here: a warm process reads its tables

            wp = float(brentq(balance, lo, hi, xtol=1e-10, rtol=1e-12))
        sr = wt / wp
        tp = (wp / self.k(sr)) ** 2
        tr = self.tr(sr)
        return OperatingPoint(wt, wp, sr, tp, tr * tp, tr)

    def turbine_torque(self, omega_t: float) -> float:
        return self.operating_point(omega_t).turbine_torque

    def table(self, speeds: Sequence[float]) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(turbine speeds, turbine torques) for a speed-dependent torque source."""
        return _converter_table(self, tuple(float(w) for w in speeds))


@functools.lru_cache(maxsize=16)
def _converter_table(tc: StaticTorqueConverter, ws: tuple[float, ...]
                     ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The turbine-torque table of a converter: one root solve per speed (~15 ms for the 201
    speeds of an at13 shift, plus ~0.15-0.3 s to import scipy.optimize). Cached per process
    because a sweep builds the same converter for every point, and per user on disk
    (:func:`_stored_table`); a pure function of frozen, hashable inputs, so a hit equals a fresh
    solve."""
    key = _table_key(tc, ws)
    stored = None if key is None else _stored_table(key, len(ws))
    if stored is not None:
        return ws, stored
    torques = tuple(tc.turbine_torque(w) for w in ws)
    if key is not None:
        _store_table(key, torques)
    return ws, torques


_TABLE_FORMAT = 1   # the stored table's layout; a new layout is a new key


def _table_key(tc: StaticTorqueConverter, ws: tuple[float, ...]) -> str | None:
    """Digest of what a table depends on: the converter's fields and the speeds (exact, as hex
    floats), the solver and balance (this module's source) and numpy's interpolation and
    scipy's root finder (their versions); None when the source cannot be read (no store)."""
    import scipy  # its version only (the package itself imports nothing heavy)

    try:
        source = Path(__file__).read_bytes()
    except OSError:
        return None
    parts = {"format": _TABLE_FORMAT, "numpy": np.__version__, "scipy": scipy.__version__,
             "source": hashlib.sha256(source).hexdigest(),
             "converter": {f.name: _hex(getattr(tc, f.name)) for f in dataclasses.fields(tc)},
             "speeds": _hex(ws)}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def _hex(x: float | tuple[float, ...]) -> str | list[str]:
    return [float(v).hex() for v in x] if isinstance(x, tuple) else float(x).hex()


#: names the converter store's directory instead of the per-user cache (module docstring)
STORE_ENV = "CLUTCH_RIG_CONVERTER_CACHE"


def _table_path(key: str) -> Path:
    """The table file of ``key`` in the store's directory (created 0o700); OSError when that
    cannot be created or is not private to this user."""
    from ..physics.jit import make_private_dir, user_cache_dir  # imported by the engine already

    given = os.environ.get(STORE_ENV)
    if given:
        make_private_dir(Path(given))
        return Path(given) / f"{key}.json"
    return user_cache_dir("converter") / f"{key}.json"


def _read_private(path: Path) -> str:
    """The text of ``path``, a regular file private to this user (else OSError); checked on the
    open file, so it is the file that is read."""
    from ..physics.jit import private

    with open(path, encoding="utf-8") as f:
        st = os.fstat(f.fileno())
        if not (stat.S_ISREG(st.st_mode) and private(st)):
            raise OSError(f"{path}: not a file of this user that only it may write")
        return f.read()


def _stored_table(key: str, n: int) -> tuple[float, ...] | None:
    """The stored table of ``key``, or None (none, unreadable, not private to this user, or not
    ``n`` finite numbers)."""
    try:
        doc = json.loads(_read_private(_table_path(key)))
        torques = tuple(float.fromhex(v) for v in doc["turbine_torque"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if doc.get("key") != key or len(torques) != n or not all(map(math.isfinite, torques)):
        return None
    return torques


def _store_table(key: str, torques: tuple[float, ...]) -> None:
    """Write the table atomically (a reader sees the whole file or none); a directory that
    cannot be written is left alone."""
    try:
        path = _table_path(key)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".table-", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump({"key": key, "turbine_torque": _hex(torques)}, f)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        return


def torque_converter_from_dict(d: Mapping[str, Any]) -> StaticTorqueConverter:
    """YAML: engine: {speed_rpm: [...], torque: [...]}, converter: {sr, K_rpm, TR} (K in
    rpm/sqrt(Nm) as converter data sheets give it; converted to SI here)."""
    try:
        eng = d["engine"]
        cv = d["converter"]
        rpm = 2.0 * math.pi / 60.0
        return StaticTorqueConverter(
            engine_speed=tuple(float(v) * rpm for v in eng["speed_rpm"]),
            engine_torque=tuple(float(v) for v in eng["torque"]),
            sr=tuple(float(v) for v in cv["sr"]),
            capacity_factor=tuple(float(v) * rpm for v in cv["K_rpm"]),
            torque_ratio=tuple(float(v) for v in cv["TR"]),
        )
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"torque_converter section is incomplete: {exc}") from exc
