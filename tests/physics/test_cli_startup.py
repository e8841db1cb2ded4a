"""What a warm ``clutch-rig shift`` process does before and after its run (issue 10: a warm shift
in < 1.5 s wall; the speed itself is printed by ``scripts/bench at13``, never asserted here):
it imports only its own subcommand's module, reads the torque converter's turbine-torque table
back from the per-user cache instead of importing scipy.optimize and solving it, never imports
matplotlib, pyarrow or dask, and numba does not import ``coverage`` when no coverage session can
be running.

A stored table is read only from a store no one else can have written (directory and file
owned by this user, neither group- nor other-writable); the directories the store creates are
0o700.

Reference values: a stored table must equal a fresh solve (``operating_point``) bit for bit; the
full parser is the reference of the one-subcommand parser."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

import clutch_rig
from clutch_rig.cli import _GC_THRESHOLD, build_parser
from clutch_rig.powertrain.shift import ShiftOptions, build_shift
from clutch_rig.powertrain.torque_converter import (
    STORE_ENV,
    StaticTorqueConverter,
    _converter_table,
)

_PKG = str(Path(clutch_rig.__file__).resolve().parents[1])
SPEEDS = (0.0, 50.0, 150.0, 300.0)

_CHILD = """
import json, sys
before = {m: m in sys.modules for m in ("coverage", "scipy.optimize")}
from clutch_rig.cli import main
rc = main(["shift", "--t-end", "0.002", "--quiet"])
mods = ("clutch_rig.bag", "clutch_rig.bag.analyze", "mcap", "coverage", "scipy.optimize",
        "matplotlib", "pyarrow", "dask")
print(json.dumps({"rc": rc, "before": before, "after": {m: m in sys.modules for m in mods}}))
"""


def _converter() -> StaticTorqueConverter:
    return build_shift(ShiftOptions()).model.converter


def _fresh(tc: StaticTorqueConverter) -> tuple[float, ...]:
    return tuple(tc.operating_point(w).turbine_torque for w in SPEEDS)


def _no_solve(self: StaticTorqueConverter, omega_t: float) -> float:
    raise AssertionError("solved although the table is stored")


@pytest.fixture
def cache_home(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv(STORE_ENV, raising=False)
    return tmp_path / "cache" / "clutch_rig" / "converter"


def _entries(cache_home: Path) -> set[Path]:
    return set(cache_home.glob("*.json"))


def test_stored_table_is_read_back_bit_for_bit(cache_home, monkeypatch):
    tc = _converter()  # (a first build_shift in this process stores the shift's own table)
    known = _entries(cache_home)
    solved = _converter_table.__wrapped__(tc, SPEEDS)  # the per-process cache bypassed
    assert len(_entries(cache_home) - known) == 1
    monkeypatch.setattr(StaticTorqueConverter, "turbine_torque", _no_solve)
    stored = _converter_table.__wrapped__(tc, SPEEDS)
    monkeypatch.undo()
    assert stored == solved and stored[1] == _fresh(tc)


def test_another_converter_or_grid_is_its_own_entry(cache_home):
    tc = _converter()
    known = _entries(cache_home)
    _converter_table.__wrapped__(tc, SPEEDS)
    _converter_table.__wrapped__(tc, SPEEDS[:3])
    other = StaticTorqueConverter(tc.engine_speed, tuple(1.1 * t for t in tc.engine_torque),
                                  tc.sr, tc.capacity_factor, tc.torque_ratio)
    more = _converter_table.__wrapped__(other, SPEEDS)[1]
    assert len(_entries(cache_home) - known) == 3
    assert more == _fresh(other) != _fresh(tc)


@pytest.mark.parametrize("damage", ["garbage", "short", "nan", "other key"])
def test_a_damaged_entry_is_solved_again_and_replaced(cache_home, damage):
    tc = _converter()
    known = _entries(cache_home)
    _converter_table.__wrapped__(tc, SPEEDS)
    (entry,) = _entries(cache_home) - known
    doc = json.loads(entry.read_text())
    if damage == "garbage":
        entry.write_text('{"key": "')  # cut short, as by a full disk
    elif damage == "short":
        entry.write_text(json.dumps({**doc, "turbine_torque": doc["turbine_torque"][:-1]}))
    elif damage == "nan":
        entry.write_text(json.dumps({**doc, "turbine_torque": ["nan"] * len(SPEEDS)}))
    else:
        entry.write_text(json.dumps({**doc, "key": "0" * 64}))
    assert _converter_table.__wrapped__(tc, SPEEDS)[1] == _fresh(tc)
    assert json.loads(entry.read_text()) == doc


def test_an_unwritable_cache_only_costs_the_solve(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))     # ~/.cache cannot be created
    monkeypatch.setattr(tempfile, "tempdir", str(blocker))  # nor the temporary fallback
    tc = _converter()
    assert _converter_table.__wrapped__(tc, SPEEDS)[1] == _fresh(tc)


def test_a_module_without_readable_source_solves_and_stores_nothing(cache_home, monkeypatch):
    # e.g. an install of .pyc files only: the key covers the source, so no key, no store
    from clutch_rig.powertrain import torque_converter

    tc = _converter()
    known = _entries(cache_home)
    monkeypatch.setattr(torque_converter, "__file__", str(cache_home / "missing" / "tc.py"))
    assert _converter_table.__wrapped__(tc, SPEEDS)[1] == _fresh(tc)
    assert _entries(cache_home) == known


# -- the store trusts only what this user alone can have written -----------------------------------
def _store_one(tc: StaticTorqueConverter, store: Path, monkeypatch) -> Path:
    """Solve SPEEDS into the private store ``store`` (STORE_ENV); the one new table file."""
    monkeypatch.setenv(STORE_ENV, str(store))
    known = _entries(store)
    _converter_table.__wrapped__(tc, SPEEDS)
    (entry,) = _entries(store) - known
    return entry


def _solves(tc: StaticTorqueConverter, monkeypatch) -> int:
    """How many speeds the next table of SPEEDS solves (0: read back from the store)."""
    calls = []
    solve = StaticTorqueConverter.turbine_torque

    def counting(self: StaticTorqueConverter, omega_t: float) -> float:
        calls.append(omega_t)
        return solve(self, omega_t)

    with monkeypatch.context() as m:
        m.setattr(StaticTorqueConverter, "turbine_torque", counting)
        assert _converter_table.__wrapped__(tc, SPEEDS)[1] == _fresh(tc)
    return len(calls)


def test_the_store_creates_its_directories_0o700(cache_home, tmp_path, monkeypatch):
    tc = _converter()
    _converter_table.__wrapped__(tc, SPEEDS)
    for d in (cache_home.parent, cache_home):  # .../clutch_rig and .../clutch_rig/converter
        assert d.stat().st_mode & 0o777 == 0o700, oct(d.stat().st_mode)
    store = tmp_path / "given" / "store"
    entry = _store_one(tc, store, monkeypatch)
    assert store.stat().st_mode & 0o777 == 0o700
    assert entry.stat().st_mode & 0o077 == 0  # mkstemp: 0o600
    assert _solves(tc, monkeypatch) == 0  # and read back


def test_a_store_directory_others_may_write_is_ignored(tmp_path, monkeypatch):
    tc = _converter()
    store = tmp_path / "store"
    entry = _store_one(tc, store, monkeypatch)
    assert _solves(tc, monkeypatch) == 0
    store.chmod(0o777)  # anyone may now have put (or replaced) the table
    before = entry.read_bytes()
    entry.unlink()
    entry.write_bytes(before)
    assert _solves(tc, monkeypatch) == len(SPEEDS)
    entry.unlink()  # and nothing is stored there
    assert _solves(tc, monkeypatch) == len(SPEEDS) and not _entries(store)
    store.chmod(0o770)  # group-writable: the same
    entry.write_bytes(before)
    assert _solves(tc, monkeypatch) == len(SPEEDS)
    store.chmod(0o700)
    assert _solves(tc, monkeypatch) == 0


def test_a_cache_home_others_may_write_is_ignored(cache_home, tmp_path, monkeypatch):
    tmp = tmp_path / "tmp"  # the temporary fallback's place (not the machine's /tmp)
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    fallback = tmp / f"clutch_rig-converter-{os.getuid()}"
    tc = _converter()
    known = _entries(cache_home)
    _converter_table.__wrapped__(tc, SPEEDS)
    (entry,) = _entries(cache_home) - known
    assert _solves(tc, monkeypatch) == 0 and not fallback.exists()
    cache_home.chmod(0o777)
    stored = {e: e.stat().st_ino for e in _entries(cache_home)}
    assert _solves(tc, monkeypatch) == len(SPEEDS)  # not read from there: solved, and stored
    # not there (a store replaces the file: a new inode) but in the private fallback instead
    assert {e: e.stat().st_ino for e in _entries(cache_home)} == stored
    assert [e.name for e in _entries(fallback)] == [entry.name]
    assert _solves(tc, monkeypatch) == 0


def test_a_table_file_others_may_write_is_ignored(tmp_path, monkeypatch):
    tc = _converter()
    entry = _store_one(tc, tmp_path / "store", monkeypatch)
    entry.chmod(0o666)
    assert _solves(tc, monkeypatch) == len(SPEEDS)
    entry.chmod(0o600)
    assert _solves(tc, monkeypatch) == 0


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="giving a directory to another user needs root")
def test_a_store_of_another_user_is_ignored(tmp_path, monkeypatch):
    tc = _converter()
    store = tmp_path / "store"
    entry = _store_one(tc, store, monkeypatch)
    os.chown(store, 65534, -1)  # nobody (Debian's uid 65534), mode still 0o700
    assert _solves(tc, monkeypatch) == len(SPEEDS)
    os.chown(store, os.getuid(), -1)
    os.chown(entry, 65534, -1)
    assert _solves(tc, monkeypatch) == len(SPEEDS)
    os.chown(entry, os.getuid(), -1)
    assert _solves(tc, monkeypatch) == 0


def test_a_temporary_fallback_made_by_someone_else_is_ignored(tmp_path, monkeypatch):
    # ~/.cache unusable: the store falls back to tempdir/clutch_rig-converter-<uid>, a name
    # another user can predict and create first, here with mode 0o777 and a table in it
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    monkeypatch.delenv(STORE_ENV, raising=False)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    tc = _converter()
    fallback = tmp / f"clutch_rig-converter-{os.getuid()}"
    _converter_table.__wrapped__(tc, SPEEDS)  # a private fallback: created 0o700 and used
    assert fallback.stat().st_mode & 0o777 == 0o700 and _entries(fallback)
    assert _solves(tc, monkeypatch) == 0
    fallback.chmod(0o777)
    assert _solves(tc, monkeypatch) == len(SPEEDS)
    for e in _entries(fallback):
        e.unlink()
    _converter_table.__wrapped__(tc, SPEEDS)
    assert not _entries(fallback)


def test_one_subcommand_parser_parses_as_the_full_one():
    argv = ["shift", "--friction", "negative", "--ramp-at", "1.58", "--set", "C1_slope=5e4",
            "--quiet"]
    one, full = build_parser("shift").parse_args(argv), build_parser().parse_args(argv)
    assert vars(one).keys() == vars(full).keys()
    assert all(v == vars(full)[k] for k, v in vars(one).items() if k != "func")
    assert one.func is full.func


@pytest.mark.slow
def test_a_warm_shift_process_imports_only_what_it_runs(tmp_path):
    # interpreted kernel (NUMBA_DISABLE_JIT): the imports are the same, no compile in a fresh cache
    env = {**os.environ, "PYTHONPATH": _PKG, "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "NUMBA_DISABLE_JIT": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop(STORE_ENV, None)
    runs = []
    for _ in range(2):  # the first solves and stores the converter table, the second reads it
        r = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                           env=env, cwd=tmp_path, timeout=600, check=True)
        runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
    cold, warm = runs
    assert cold["rc"] == warm["rc"] == 0
    assert cold["after"]["scipy.optimize"] and not warm["after"]["scipy.optimize"]
    for run in runs:
        for module in ("clutch_rig.bag", "clutch_rig.bag.analyze", "mcap", "matplotlib",
                       "pyarrow", "dask"):
            assert not run["after"][module], module
        if not run["before"]["coverage"]:  # no coverage session in the child (e.g. pytest-cov)
            assert not run["after"]["coverage"]


_TUNED = """
import gc, json, os, sys
sys.argv = ["clutch-rig", "shift", "--t-end", "0.002", "--quiet"]
from clutch_rig import cli
rc = cli.main()  # argv None: this process' own command
print(json.dumps({"rc": rc, "blas": os.environ.get("OPENBLAS_NUM_THREADS"),
                  "threshold": gc.get_threshold(), "frozen": gc.get_freeze_count()}))
"""


@pytest.mark.slow
@pytest.mark.parametrize("given", [None, "2"])
def test_a_cli_process_runs_tuned_unless_told(tmp_path, given):
    # cli._tune_process: one OpenBLAS thread unless OPENBLAS_NUM_THREADS is set, the collector's
    # thresholds cli._GC_THRESHOLD, the survivors frozen before exit
    env = {**os.environ, "PYTHONPATH": _PKG, "NUMBA_DISABLE_JIT": "1",
           STORE_ENV: str(tmp_path / "converter-store")}  # not the user's store
    env.pop("OPENBLAS_NUM_THREADS", None)
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    r = subprocess.run([sys.executable, "-c", _TUNED], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=600, check=True)
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["rc"] == 0 and got["blas"] == (given or "1")
    assert tuple(got["threshold"]) == _GC_THRESHOLD and got["frozen"] > 10_000
