"""The atlas table (Parquet, pyarrow): one row per point, written incrementally.

Layout of ``DIR``:

* ``parts/rows-<ns>-<pid>.jsonl`` -- the journal of one sweep run: one line per finished point
  (its record as JSON: floats by ``repr``, exact; NaN as ``NaN``), each line flushed before the
  next point is taken, so a killed sweep loses only the runs in flight (a last line without its
  newline, torn by the kill, is ignored); fsynced at most every :data:`FSYNC_INTERVAL` s and
  when the journal is closed.  ~0.1 ms of CPU per row, against ~4 ms for a one-row Parquet
  file.  (``parts/<hash>.parquet`` one-row files of older versions are
  still read.);
* ``atlas.parquet`` -- the whole table sorted by point index, written to a temporary name,
  fsynced and renamed when the sweep ends; the parts it contains are then removed.

Columns: ``point`` (int64, spec order), ``hash``, one ``p.<path>`` per axis parameter,
``m.<metric>`` (float64, NaN when undefined or failed), ``events`` (list of {time, element, kind,
tint, tst}), ``status``, ``error``, ``wall_time`` (s; the only machine-dependent column) and
``config`` (the point's canonical JSON).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import IO, Any

import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import ConfigError
from .point import PointConfig
from .spec import AtlasSpec

__all__ = ["FSYNC_INTERVAL", "PARTS", "TABLE", "AtlasTable", "comparable", "part_rows",
           "row_record", "table_schema"]

TABLE = "atlas.parquet"
PARTS = "parts"
JOURNAL_GLOB = "rows-*.jsonl"
EVENT_TYPE = pa.struct([("time", pa.float64()), ("element", pa.string()),
                        ("kind", pa.string()), ("tint", pa.float64()), ("tst", pa.float64())])
MACHINE_COLUMNS = ("wall_time",)
#: s between two fsyncs of the journal (each line is flushed at once: only a crash of the
#: machine itself, not of the sweep, can lose the lines of the last interval -- a rerun runs
#: those points again); one fsync per line cost the sweep process ~0.1-0.3 ms of CPU per point
FSYNC_INTERVAL = 0.1


def _param_type(values: Iterable[Any]) -> pa.DataType:
    vals = [v for v in values if v is not None]
    if vals and all(isinstance(v, bool) for v in vals):
        return pa.bool_()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return pa.float64()
    return pa.string()


def table_schema(spec: AtlasSpec) -> pa.Schema:
    from ..metrics import METRIC_NAMES

    fields = [pa.field("point", pa.int64()), pa.field("hash", pa.string())]
    for a in spec.axes:
        for j, p in enumerate(a.params):
            fields.append(pa.field(f"p.{p}", _param_type(v[j] for v in a.values)))
    fields += [pa.field(f"m.{m}", pa.float64()) for m in METRIC_NAMES]
    fields += [pa.field("events", pa.list_(EVENT_TYPE)), pa.field("status", pa.string()),
               pa.field("error", pa.string()), pa.field("wall_time", pa.float64()),
               pa.field("config", pa.string())]
    return pa.schema(fields)


def _param_fields(schema: pa.Schema) -> tuple[tuple[str, str, bool], ...]:
    """(column, axis path, string column?) of every ``p.<path>`` column, in schema order."""
    return tuple((f.name, f.name[2:], f.type == pa.string()) for f in schema
                 if f.name.startswith("p."))


def row_record(schema: pa.Schema, point: PointConfig, row: Mapping[str, Any],
               params: tuple[tuple[str, str, bool], ...] | None = None) -> dict[str, Any]:
    """The table record of a finished point (``params``: :func:`_param_fields` of ``schema``,
    when the caller keeps it)."""
    rec: dict[str, Any] = {"point": point.index, "hash": point.hash}
    for name, path, is_str in _param_fields(schema) if params is None else params:
        v = point.params[path]
        rec[name] = v if not is_str or v is None or isinstance(v, str) else str(v)
    for k, v in row["metrics"].items():
        rec[f"m.{k}"] = float(v)
    rec["events"] = list(row["events"])
    rec["status"] = row["status"]
    rec["error"] = row["error"]
    rec["wall_time"] = float(row["wall_time"])
    rec["config"] = row["config"]
    return rec


def _fsync_dir(d: Path) -> None:
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        pq.write_table(table, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class AtlasTable:
    """The table of one spec in ``out``: which points are done, appending, compacting."""

    def __init__(self, out: str | Path, spec: AtlasSpec) -> None:
        self.out = Path(out)
        self.spec = spec
        self.schema = table_schema(spec)
        self._params = _param_fields(self.schema)
        self.parts = self.out / PARTS
        self._jf: IO[str] | None = None
        self._jpath: Path | None = None
        self._written: dict[str, dict[str, Any]] = {}  # this run's journal lines, by hash
        self._synced = -math.inf  # time.monotonic() of the journal's last fsync

    # -- reading -------------------------------------------------------------------------------
    def _read(self, path: Path) -> pa.Table:
        try:
            t = pq.read_table(path)
        except (OSError, pa.ArrowInvalid) as exc:
            raise ConfigError(f"{path}: unreadable atlas table ({exc})") from exc
        if t.schema.remove_metadata() != self.schema:
            raise ConfigError(f"{path}: its columns do not match this spec's table; "
                              "use a new --out directory")
        return t

    def _journal(self, path: Path) -> list[dict[str, Any]]:
        names = set(self.schema.names)
        rows = []
        try:
            text = path.read_text()
        except OSError as exc:
            raise ConfigError(f"{path}: unreadable atlas journal ({exc})") from exc
        lines = text.split("\n")
        for k, line in enumerate(lines[:-1]):  # the last piece: "" or a line torn by a kill
            try:
                rec = json.loads(line)
            except ValueError as exc:
                raise ConfigError(f"{path}:{k + 1}: unreadable atlas journal line ({exc})"
                                  ) from exc
            if not isinstance(rec, dict) or set(rec) != names:
                raise ConfigError(f"{path}:{k + 1}: its columns do not match this spec's "
                                  "table; use a new --out directory")
            rows.append(rec)
        return rows

    def existing(self) -> dict[str, dict[str, Any]]:
        """Rows already on disk, by hash (final table, then the parts)."""
        rows: dict[str, dict[str, Any]] = {}
        main = self.out / TABLE
        if main.exists():
            for r in self._read(main).to_pylist():
                rows[r["hash"]] = r
        if self.parts.is_dir():
            for p in sorted(self.parts.glob("*.parquet")):
                for r in self._read(p).to_pylist():
                    rows[r["hash"]] = r
            for p in sorted(self.parts.glob(JOURNAL_GLOB)):
                if p != self._jpath:  # this run's own lines: in memory, the same records
                    for r in self._journal(p):
                        rows[r["hash"]] = r
        rows.update(self._written)
        return rows

    def check_same_spec(self, points: list[PointConfig], rows: Mapping[str, Any]) -> None:
        known = {p.hash for p in points}
        foreign = [h for h in rows if h not in known]
        if foreign:
            raise ConfigError(f"{self.out} holds {len(foreign)} row(s) of points not in this "
                              "spec (another spec's table?); use a new --out directory")

    # -- writing -------------------------------------------------------------------------------
    def append(self, point: PointConfig, row: Mapping[str, Any]) -> None:
        """Write one finished point: a line of this run's journal, flushed (a killed sweep
        keeps it), fsynced when :data:`FSYNC_INTERVAL` has passed since the last fsync (and on
        :meth:`close`)."""
        if self._jf is None:
            self.parts.mkdir(parents=True, exist_ok=True)
            path = self.parts / f"rows-{time.time_ns()}-{os.getpid()}.jsonl"
            self._jf = open(path, "x", encoding="utf-8")  # closed by close() / compact()
            self._jpath = path
            _fsync_dir(self.parts)
        rec = row_record(self.schema, point, row, self._params)
        self._jf.write(json.dumps(rec, allow_nan=True, separators=(",", ":")) + "\n")
        self._jf.flush()  # in the kernel's page cache: a killed sweep keeps the line
        now = time.monotonic()
        if now - self._synced >= FSYNC_INTERVAL:
            os.fsync(self._jf.fileno())
            self._synced = now
        # kept for compact(): json's exact round trip (floats by repr) reads back these values
        self._written[point.hash] = rec

    def close(self) -> None:
        """Close this run's journal (if any); its rows stay on disk."""
        if self._jf is not None:
            self._jf.flush()
            os.fsync(self._jf.fileno())
            self._jf.close()
            self._jf = None

    def compact(self, points: list[PointConfig]) -> pa.Table:
        """Write ``atlas.parquet`` (every point present, sorted by point index) and remove the
        parts; returns the table."""
        self.close()
        rows = self.existing()
        order = [rows[p.hash] for p in points if p.hash in rows]
        for p, r in zip((p for p in points if p.hash in rows), order, strict=True):
            r["point"] = p.index
        table = pa.Table.from_pylist(order, schema=self.schema)
        self.out.mkdir(parents=True, exist_ok=True)
        _write_atomic(table, self.out / TABLE)
        _fsync_dir(self.out)
        if self.parts.is_dir():
            for f in self.parts.iterdir():
                f.unlink()
            self.parts.rmdir()
        self._jpath, self._written = None, {}
        return table


def part_rows(out: str | Path) -> int:
    """Rows in ``out``'s parts (finished points not yet compacted into the table): complete
    journal lines and one-row Parquet parts (for watching a sweep, e.g. in tests)."""
    d = Path(out) / PARTS
    if not d.is_dir():
        return 0
    n = len(list(d.glob("*.parquet")))
    for p in d.glob(JOURNAL_GLOB):
        try:
            n += p.read_bytes().count(b"\n")
        except FileNotFoundError:  # compacted meanwhile
            pass
    return n


def comparable(table: pa.Table) -> list[dict[str, Any]]:
    """Rows without the machine-dependent columns, NaN as None: equal for equal sweeps."""
    keep = [c for c in table.column_names if c not in MACHINE_COLUMNS]

    def clean(v: Any) -> Any:
        if isinstance(v, float) and math.isnan(v):
            return None
        if isinstance(v, list):
            return [clean(x) for x in v]
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        return v

    return [clean(r) for r in table.select(keep).to_pylist()]
