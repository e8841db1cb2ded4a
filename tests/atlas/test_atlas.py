"""The atlas (clutch_rig.atlas): strict specs, point hashes, a 3 x 3 sweep through the process
pool and on a real Dask cluster (``dask scheduler`` / ``dask worker`` processes on localhost),
a worker killed mid-sweep, the sweep process killed mid-run and resumed, failed points as rows,
maps.  Base case: the 4-DOF rig (cheap, with stick-slip in part of the grid)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

import clutch_rig
from clutch_rig.atlas.backends import DaskBackend, PoolBackend
from clutch_rig.atlas.spec import load_spec, parse_spec
from clutch_rig.atlas.sweep import run_sweep
from clutch_rig.atlas.table import PARTS, TABLE, comparable, part_rows
from clutch_rig.errors import ConfigError

SRC = str(Path(clutch_rig.__file__).resolve().parents[1])
VENV_BIN = Path(sys.executable).parent
TIMEOUT = 900.0  # generous: a shared, loaded machine; a cold JIT cache compiles the kernel

# 3 x 3: static coefficient x oscillation frequency; 3 s at dt 2e-4 (~0.2-0.5 s of CPU per
# point) so that a sweep lasts long enough to be interrupted
SPEC: dict[str, Any] = {
    "model": "fourdof",
    "base": {"t_end": 3.0, "dt": 2.0e-4,
             "pressure_oscillation": {"amplitude_pct": 10, "frequency_hz": 88.5}},
    "axes": [{"param": "set.mu_static", "values": [0.13, 0.14, 0.15]},
             {"param": "pressure_oscillation.frequency_hz", "values": [35.6, 60.0, 88.5]}],
    "maps": [{"metric": "stick_slip_burst_span", "x": "pressure_oscillation.frequency_hz",
              "y": "set.mu_static"},
             {"metric": "break_aways", "x": "pressure_oscillation.frequency_hz"}],
}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    env["OMP_NUM_THREADS"] = "1"
    return env


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("spec") / "spec.yaml"
    p.write_text(yaml.safe_dump(SPEC))
    return p


@pytest.fixture(scope="module")
def reference(spec_file: Path, tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    """The uninterrupted pool sweep (2 workers)."""
    out = tmp_path_factory.mktemp("ref")
    rep = _pool_sweep(load_spec(spec_file), out, 2)
    assert (rep.points, rep.present, rep.ran, rep.failed) == (9, 0, 9, 0)
    table = pq.read_table(out / TABLE)
    assert table.column("point").to_pylist() == list(range(9))
    assert not (out / PARTS).exists()
    rows = comparable(table)
    # the grid has both sides of the stick-slip boundary
    assert {r["m.stick_slip"] for r in rows} == {0.0, 1.0}
    return rows


def _pool_sweep(spec: Any, out: Path, workers: int, **kw: Any) -> Any:
    with PoolBackend(workers) as backend:
        return run_sweep(spec, out, backend, progress=False, **kw)


def _same(rows: list[dict[str, Any]], reference: list[dict[str, Any]]) -> None:
    assert len(rows) == len(reference)
    for a, b in zip(rows, reference, strict=True):
        diff = {k: (a[k], b[k]) for k in b if a[k] != b[k]}
        assert not diff, f"point {b['point']}: {diff}"


def _parts(out: Path) -> int:
    return part_rows(out)


def _wait(cond: Any, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


# ------------------------------------------------------------------------ spec ----------------

def test_spec_points_hashes_and_order() -> None:
    s = parse_spec(SPEC)
    pts = s.points()
    assert len(pts) == 9 and [p.index for p in pts] == list(range(9))
    # last axis fastest
    assert [p.params["pressure_oscillation.frequency_hz"] for p in pts[:3]] == [35.6, 60.0, 88.5]
    assert len({p.hash for p in pts}) == 9
    assert [p.hash for p in parse_spec(SPEC).points()] == [p.hash for p in pts]
    cfg = json.loads(pts[4].config)
    assert cfg["set"] == {"mu_static": 0.14}
    assert cfg["options"]["pressure_oscillation"] == {"amplitude_pct": 10.0, "frequency_hz": 60.0}


def test_spec_axes_kinds_and_lhs() -> None:
    s = parse_spec({"model": "shift", "base": {"pressure_oscillation":
                                               {"amplitude_pct": 2.5, "frequency_hz": 80}},
                    "axes": [{"param": "pressure_oscillation.frequency_hz",
                              "logspace": [10, 1000, 3]},
                             {"param": "ramp_at", "linspace": [1.2, 1.6, 5]},
                             {"lhs": {"samples": 8, "seed": 3,
                                      "params": {"set.neg_slope": [-1e-4, 0.0],
                                                 "set.C1_slope": [2e5, 3e5]}}}]})
    assert [v[0] for v in s.axes[0].values] == pytest.approx([10.0, 100.0, 1000.0])
    assert [v[0] for v in s.axes[1].values] == pytest.approx([1.2, 1.3, 1.4, 1.5, 1.6])
    lhs = s.axes[2].values
    assert len(lhs) == 8
    # Latin hypercube: exactly one sample in each of the 8 strata of every parameter
    for j, (lo, hi) in enumerate([(-1e-4, 0.0), (2e5, 3e5)]):
        strata = sorted(int((v[j] - lo) / (hi - lo) * 8) for v in lhs)
        assert strata == list(range(8))
    again = parse_spec({"model": "shift", "axes": [{"lhs": {"samples": 8, "seed": 3, "params": {
        "set.neg_slope": [-1e-4, 0.0], "set.C1_slope": [2e5, 3e5]}}}]})
    assert again.axes[0].values == lhs  # same seed, same samples
    assert len(s.points()) == 3 * 5 * 8


def test_log_grids_are_exact_and_not_numpys_vectorised_math(monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    """Logspace axes and log-sampled Latin hypercubes come from decimal arithmetic, never from
    numpy's exp / log / power, which are vectorised per CPU: on a machine with AVX-512 the same
    spec gave 4 of 25 frequencies of at13_pressure_oscillation.yaml another last bit, hence other
    point hashes, so the shipped table did not resume here. Closed forms: decades and powers of
    two are exact doubles; the geometric mean of 1 and 2 is sqrt(2), which IEEE 754 rounds
    correctly."""
    def refuse(*_a: Any, **_k: Any) -> None:
        raise AssertionError("a log grid used numpy's vectorised math")

    for name in ("geomspace", "logspace", "exp", "log", "log10", "log2", "power"):
        monkeypatch.setattr(np, name, refuse)
    lhs_bounds = (1e-3, 1e3)
    s = parse_spec({"model": "shift", "base": {"pressure_oscillation":
                                               {"amplitude_pct": 2.5, "frequency_hz": 80}},
                    "axes": [{"param": "pressure_oscillation.frequency_hz",
                              "logspace": [1, 1e6, 7]},
                             {"param": "pressure_oscillation.amplitude_pct",
                              "logspace": [1, 1024, 11]},
                             {"param": "ramp_at", "logspace": [1, 2, 3]},
                             {"lhs": {"samples": 6, "seed": 5, "log": ["set.C1_slope"],
                                      "params": {"set.C1_slope": list(lhs_bounds)}}}]})
    assert [v[0] for v in s.axes[0].values] == [10.0 ** k for k in range(7)]
    assert [v[0] for v in s.axes[1].values] == [2.0 ** k for k in range(11)]
    assert [v[0] for v in s.axes[2].values] == [1.0, math.sqrt(2.0), 2.0]
    # log-uniform Latin hypercube: one sample in each of the 6 strata of log10 (1e-3 .. 1e3)
    strata = sorted(int((math.log10(v[0]) + 3.0) / 6.0 * 6) for v in s.axes[3].values)
    assert strata == list(range(6))


REPO = Path(__file__).resolve().parents[2]
SHIPPED = ("fourdof_pressure_oscillation", "at13_slope_ramp_burst", "at13_pressure_oscillation")


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_tables_hold_exactly_their_specs_points(name: str) -> None:
    """The README's atlas commands only redraw the shipped maps: each shipped table holds one row
    for every point its spec gives on this machine, keyed by the same hash (a table another CPU
    had made used to hold 16 points this one does not give, and the command refused it)."""
    spec = load_spec(REPO / "ros2_ws/src/clutch_rig/specs" / f"{name}.yaml")
    rows = pq.read_table(REPO / "docs/atlas" / name / TABLE, columns=["point", "hash"]).to_pylist()
    assert sorted((r["point"], r["hash"]) for r in rows) == [(p.index, p.hash)
                                                             for p in spec.points()]


@pytest.mark.parametrize(("change", "message"), [
    ({"modle": "shift"}, r"modle: unknown key.*did you mean 'model'"),
    ({"base": {"t_edn": 1.0}}, r"base\.t_edn: unknown key.*did you mean 't_end'"),
    ({"base": {"set": {"mu_statc": 0.1}}}, r"base\.set\.mu_statc.*did you mean 'mu_static'"),
    ({"axes": [{"param": "set.mu_statik", "values": [1]}]}, r"axes\[0\]\.param.*'set.mu_static'"),
    ({"axes": [{"param": "set.F", "linspace": [1, 2]}]}, r"axes\[0\]\.linspace.*\[start, stop"),
    ({"axes": [{"param": "set.F", "values": [1], "valus": [2]}]}, r"valus.*did you mean"),
    ({"base": {}, "axes": [{"param": "pressure_oscillation.frequency_hz", "values": [1]}]},
     r"needs base\.pressure_oscillation"),
    ({"maps": [{"metric": "brake_aways", "x": "set.mu_static"}]}, r"did you mean 'break_aways'"),
    ({"base": {"tint": "exakt"}}, r"base\.tint: unknown tint 'exakt'"),
])
def test_spec_refuses_bad_keys_with_path_and_nearest(change: dict[str, Any], message: str
                                                     ) -> None:
    doc = {**SPEC, **change}
    if "modle" in change:
        doc.pop("model")
    with pytest.raises(ConfigError, match=message):
        parse_spec(doc)


# ------------------------------------------------------------------------ sweeps --------------

def test_failed_point_is_a_row_not_a_crash(tmp_path: Path) -> None:
    doc = {"model": "fourdof", "base": {"t_end": 0.3, "dt": 1e-3},
           "axes": [{"param": "dt", "values": [1e-3, 0.0]}]}
    rep = _pool_sweep(parse_spec(doc), tmp_path, 1)
    assert (rep.ran, rep.failed) == (2, 1)
    rows = pq.read_table(tmp_path / TABLE).to_pylist()
    assert rows[0]["status"] == "ok" and rows[0]["error"] is None
    assert rows[1]["status"] == "invalid" and "dt" in rows[1]["error"]
    assert rows[1]["m.lockup"] != rows[1]["m.lockup"]  # NaN metrics
    # a rerun keeps the failed row (it is in the table) unless asked to retry it
    again = _pool_sweep(parse_spec(doc), tmp_path, 1)
    assert (again.present, again.ran) == (2, 0)
    retry = _pool_sweep(parse_spec(doc), tmp_path, 1, retry_failed=True)
    assert (retry.present, retry.ran, retry.failed) == (1, 1, 1)


def test_other_spec_in_out_dir_is_refused(tmp_path: Path) -> None:
    axis: dict[str, Any] = {"param": "set.mu_static", "values": [0.13]}
    doc = {"model": "fourdof", "base": {"t_end": 0.2, "dt": 1e-3}, "axes": [axis]}
    _pool_sweep(parse_spec(doc), tmp_path, 1)
    axis["values"] = [0.14]
    with pytest.raises(ConfigError, match="not in this spec"):
        _pool_sweep(parse_spec(doc), tmp_path, 1)


@pytest.mark.parametrize("base", [
    {"friction": "negative", "t_end": 1.4, "pressure_oscillation":
     {"amplitude_pct": 2.5, "frequency_hz": 80.0}},
    {"t_end": 1.1, "turbine_oscillation": 10.0},   # the per-step turbine command
])
def test_shift_point_row_is_the_cli_run_and_its_metrics(base: dict[str, Any]) -> None:
    """A shift point's row (worker path: simulate_shift, result without energy, the trace of
    the role elements only) holds exactly what the CLI's path gives: run_shift, the full result,
    the trace of every element, shift_metrics -- the reference, compared bit for bit."""
    from clutch_rig import metrics as mt
    from clutch_rig.atlas.runner import run_point
    from clutch_rig.powertrain.shift import ShiftOptions, run_shift

    spec = parse_spec({"model": "shift", "base": base,
                       "axes": [{"param": "set.C1_slope", "values": [2.4e5]}]})
    row = run_point(spec.points()[0].config)
    assert row["status"] == "ok", row["error"]
    po = base.get("pressure_oscillation")
    opts = ShiftOptions(friction=base.get("friction", "positive"), t_end=base["t_end"],
                        event_tol=1e-6, turbine_oscillation=base.get("turbine_oscillation"),
                        pressure_oscillation=None if po is None else
                        (po["amplitude_pct"], po["frequency_hz"]),
                        overrides={"C1_slope": 2.4e5})
    _rep, res, sim = run_shift(opts)
    assert res is not None
    area = mt.friction_area(sim.network.friction("C1").geometry)
    want = mt.shift_metrics(mt.trace_from_result(res, mt.AT13_ROLES, area),
                            mt.MetricOptions(forcing_hz=None if po is None
                                             else po["frequency_hz"]))
    assert row["metrics"].keys() == want.keys()
    diff = {k: (row["metrics"][k], v) for k, v in want.items()
            if not (row["metrics"][k] == v or (math.isnan(v) and math.isnan(row["metrics"][k])))}
    assert not diff
    assert [(e["time"], e["element"], e["kind"]) for e in row["events"]] == [
        (e.time, e.element, e.kind.value) for e in res.events]
    assert row["events"], "the case has events"


def test_journal_rows_torn_line_corrupt_line_and_old_parquet_parts(tmp_path: Path) -> None:
    """Rows in flight as journal lines: the exact floats (NaN too) come back; a last line torn
    by a kill (no newline) is ignored; a corrupt complete line is refused with its place; a
    one-row Parquet part of an older version is still read."""
    import pyarrow as pa

    from clutch_rig.atlas.table import AtlasTable, row_record
    from clutch_rig.metrics import METRIC_NAMES

    doc = {"model": "fourdof", "base": {"t_end": 0.2, "dt": 1e-3},
           "axes": [{"param": "set.mu_static", "values": [0.13, 0.14, 0.15]}]}
    spec = parse_spec(doc)
    pts = spec.points()
    metrics = {**dict.fromkeys(METRIC_NAMES, 0.5), "lockup": 0.1 + 0.2, "locks": math.nan}
    row = {"metrics": metrics, "status": "ok",
           "error": None, "wall_time": 1.0, "config": pts[0].config,
           "events": [{"time": 1 / 3, "element": "clutch", "kind": "lock", "tint": -0.0,
                       "tst": math.nan}]}
    table = AtlasTable(tmp_path, spec)
    table.append(pts[0], row)
    table.close()
    journal = next((tmp_path / PARTS).glob("rows-*.jsonl"))
    with open(journal, "a") as f:  # the kill tore the next line
        f.write('{"point": 1, "hash": "')
    assert part_rows(tmp_path) == 1
    back = AtlasTable(tmp_path, spec).existing()
    assert list(back) == [pts[0].hash]
    r = back[pts[0].hash]
    assert r["m.lockup"] == 0.1 + 0.2 and math.isnan(r["m.locks"])
    assert r["events"][0]["time"] == 1 / 3 and math.isnan(r["events"][0]["tst"])
    old = AtlasTable(tmp_path, spec)  # an older version's part file of point 2
    pq.write_table(pa.Table.from_pylist([row_record(old.schema, pts[2], row)],
                                        schema=old.schema),
                   tmp_path / PARTS / f"{pts[2].hash}.parquet")
    assert set(AtlasTable(tmp_path, spec).existing()) == {pts[0].hash, pts[2].hash}
    assert part_rows(tmp_path) == 2
    rep = _pool_sweep(spec, tmp_path, 1)  # runs only point 1
    assert (rep.present, rep.ran) == (2, 1)
    final = pq.read_table(tmp_path / TABLE).to_pylist()
    assert [f["point"] for f in final] == [0, 1, 2] and final[0]["m.lockup"] == 0.1 + 0.2
    assert not (tmp_path / PARTS).exists()
    bad = tmp_path / "bad"
    AtlasTable(bad, spec).append(pts[0], row)
    with open(next((bad / PARTS).glob("rows-*.jsonl")), "a") as f:
        f.write("{not json}\n")
    with pytest.raises(ConfigError, match=r"rows-.*\.jsonl:2: unreadable"):
        AtlasTable(bad, spec).existing()


def test_cli_command_and_maps(spec_file: Path, reference: list[dict[str, Any]], tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    from clutch_rig.commands import atlas as cmd

    parser = argparse.ArgumentParser(prog="clutch-rig")
    cmd.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["atlas", str(spec_file), "--out", str(tmp_path), "--workers", "2",
                              "--quiet"])
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "9 point(s): 0 already in the table, 9 run now" in printed
    _same(comparable(pq.read_table(tmp_path / TABLE)), reference)
    index = (tmp_path / "maps" / "index.md").read_text()
    pngs = sorted((tmp_path / "maps").glob("*.png"))
    assert len(pngs) == 2
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.name in index
    # --maps overrides the spec's maps; --maps-only runs nothing
    args = parser.parse_args(["atlas", str(spec_file), "--out", str(tmp_path), "--maps-only",
                              "--maps", "min_holding_margin:set.mu_static"])
    assert args.func(args) == 0
    assert "min_holding_margin" in (tmp_path / "maps" / "index.md").read_text()
    with pytest.raises(ConfigError, match="not an axis"):
        cmd.parse_map_arg("break_aways:set.F", load_spec(spec_file))


@pytest.fixture()
def dask_cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """A scheduler and two single-threaded workers, each its own process (the dask CLI), on
    random free localhost ports; yields (address, [worker processes])."""
    sched_file = tmp_path / "scheduler.json"
    env = _env()
    log = open(tmp_path / "dask.log", "wb")
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs.append(subprocess.Popen(
            [str(VENV_BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sched_file)],
            env=env, stdout=log, stderr=log))
        _wait(lambda: sched_file.exists() and sched_file.stat().st_size > 0, TIMEOUT,
              "the scheduler file")
        address = json.loads(sched_file.read_text())["address"]
        workers = [subprocess.Popen(
            [str(VENV_BIN / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
             "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
            env=env, stdout=log, stderr=log) for _ in range(2)]
        procs += workers
        from distributed import Client

        with Client(address, timeout="60s") as c:
            c.wait_for_workers(2, timeout=TIMEOUT)
        yield address, workers
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()


def test_dask_cluster_gives_the_pool_table(spec_file: Path, reference: list[dict[str, Any]],
                                           dask_cluster: Any, tmp_path: Path) -> None:
    """One point per task (the default for 9 points on 2 workers: backends.dask_batch) and
    tasks of 4 points (4 + 4 + 1) give the pool's table."""
    from clutch_rig.atlas.backends import dask_batch

    assert dask_batch(9, 2) == 1 and dask_batch(24, 2) == 3 and dask_batch(700, 2) == 8
    address, _workers = dask_cluster
    for batch in (None, 4):
        backend = DaskBackend(address, batch=batch)
        try:
            rep = run_sweep(load_spec(spec_file), tmp_path / f"out{batch}", backend,
                            progress=False)
        finally:
            backend.close()
        assert (rep.ran, rep.failed) == (9, 0)
        _same(comparable(pq.read_table(tmp_path / f"out{batch}" / TABLE)), reference)


def test_killing_a_dask_worker_mid_sweep(spec_file: Path, reference: list[dict[str, Any]],
                                         dask_cluster: Any, tmp_path: Path) -> None:
    address, workers = dask_cluster
    out = tmp_path / "out"
    backend = DaskBackend(address)
    result: dict[str, Any] = {}

    def sweep() -> None:
        try:
            result["report"] = run_sweep(load_spec(spec_file), out, backend, progress=False)
        except BaseException as exc:  # pragma: no cover - reported by the assertion below
            result["error"] = exc

    th = threading.Thread(target=sweep)
    th.start()
    try:
        _wait(lambda: _parts(out) >= 2 or not th.is_alive(), TIMEOUT, "two finished points")
        done_at_kill = _parts(out)
        workers[0].send_signal(signal.SIGKILL)
        workers[0].wait(timeout=30)
        th.join(TIMEOUT)
        assert not th.is_alive(), "the sweep did not finish after a worker was killed"
    finally:
        backend.close()
    assert "error" not in result, result.get("error")
    assert done_at_kill < 9, "the sweep finished before the worker could be killed"
    assert (result["report"].ran, result["report"].failed) == (9, 0)
    _same(comparable(pq.read_table(out / TABLE)), reference)


def test_killed_sweep_resumes_only_missing_points(spec_file: Path,
                                                  reference: list[dict[str, Any]],
                                                  tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "clutch_rig.commands.atlas", str(spec_file), "--out", str(out),
         "--workers", "1", "--quiet", "--maps", "none"],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        _wait(lambda: _parts(out) >= 3 or proc.poll() is not None, TIMEOUT,
              "three finished points")
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep, its forkserver and its pool worker
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    done = _parts(out)
    assert 3 <= done < 9 and not (out / TABLE).exists()
    rep = _pool_sweep(load_spec(spec_file), out, 2)
    assert (rep.present, rep.ran) == (done, 9 - done)
    _same(comparable(pq.read_table(out / TABLE)), reference)
