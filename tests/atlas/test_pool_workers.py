"""The process pool's workers (clutch_rig.atlas.backends.PoolBackend: own pipes, no executor):
a worker killed mid-sweep costs no row and changes none (the uninterrupted sweep's table), and
workers that keep dying end the sweep with ``crashed`` rows instead of a crash."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from clutch_rig.atlas.backends import MAX_POOL_RESTARTS, PoolBackend
from clutch_rig.atlas.spec import parse_spec
from clutch_rig.atlas.sweep import run_sweep
from clutch_rig.atlas.table import TABLE, comparable

TIMEOUT = 900.0  # generous: a shared, loaded machine

# 4-DOF rig, Fig 4 settings (paper section 2.3): 2 x 3 points of ~0.1-0.3 s CPU each, long
# enough for a worker to be killed while it runs one
SPEC: dict[str, Any] = {
    "model": "fourdof",
    "base": {"t_end": 2.0, "dt": 2.0e-4,
             "pressure_oscillation": {"amplitude_pct": 10, "frequency_hz": 88.5}},
    "axes": [{"param": "set.mu_static", "values": [0.13, 0.15]},
             {"param": "pressure_oscillation.frequency_hz", "values": [35.6, 60.0, 88.5]}],
}


def _wait(cond: Any, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def test_killed_pool_worker_loses_and_changes_no_row(tmp_path: Path) -> None:
    spec = parse_spec(SPEC)
    with PoolBackend(2) as b:
        rep = run_sweep(spec, tmp_path / "ref", b, progress=False)
    assert (rep.ran, rep.failed) == (6, 0)
    reference = comparable(pq.read_table(tmp_path / "ref" / TABLE))
    log: list[str] = []
    rows = [0]
    killed: list[int] = []
    with PoolBackend(2, log=log.append) as b:
        def killer() -> None:
            _wait(lambda: rows[0] >= 1 and b._procs and b._procs[0].sent, TIMEOUT,
                  "a row written and a worker with points in flight")
            pid = b._procs[0].proc.pid
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

        th = threading.Thread(target=killer, daemon=True)
        th.start()
        rep = run_sweep(spec, tmp_path / "out", b, progress=False,
                        on_row=lambda n: rows.__setitem__(0, n))
        th.join(TIMEOUT)
        assert killed, "the killer did not run"
        assert killed[0] not in [w.proc.pid for w in b._procs]
    assert (rep.ran, rep.failed) == (6, 0)
    assert any("a pool worker died" in s for s in log), log
    assert comparable(pq.read_table(tmp_path / "out" / TABLE)) == reference


def test_workers_that_keep_dying_give_crashed_rows(tmp_path: Path) -> None:
    spec = parse_spec(SPEC)
    log: list[str] = []
    with PoolBackend(1, log=log.append) as b:
        stop = threading.Event()

        def killer() -> None:  # every worker dies as soon as it has a point
            while not stop.is_set():
                for w in list(b._procs):
                    if w.sent and w.proc.is_alive():
                        try:
                            os.kill(w.proc.pid, signal.SIGKILL)
                        except ProcessLookupError:
                            pass
                time.sleep(0.001)

        th = threading.Thread(target=killer, daemon=True)
        th.start()
        try:
            rep = run_sweep(spec, tmp_path, b, progress=False)
        finally:
            stop.set()
            th.join(TIMEOUT)
    rows = pq.read_table(tmp_path / TABLE).to_pylist()
    assert [r["point"] for r in rows] == list(range(6))
    crashed = [r for r in rows if r["status"] == "crashed"]
    assert crashed and {r["status"] for r in rows} <= {"ok", "crashed"}
    assert rep.failed == len(crashed)
    assert all("pool workers died" in r["error"] for r in crashed)
    assert sum("a pool worker died" in s for s in log) == MAX_POOL_RESTARTS + 1
