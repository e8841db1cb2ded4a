"""The pool's workers run single-threaded BLAS even when the caller's environment does not ask for
it (the fork server imports numpy before forking the workers, so the thread count has to be in
the environment the server starts with), and with the malloc settings of WORKER_ENV (glibc
reads them at process start); the caller's environment is left as it was. The same for the
Dask LocalCluster's workers (whose nannies, in the caller's process, set the variables there
before they spawn a worker)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import clutch_rig

SRC = str(Path(clutch_rig.__file__).resolve().parents[1])

_PROBE = textwrap.dedent("""
    import json, os
    import numpy as np
    from clutch_rig.atlas.backends import PoolBackend, WORKER_ENV

    def probe():
        # the environment this process was started with (the fork server's: fork keeps it),
        # and its threads after a product big enough for a threaded BLAS to split
        with open("/proc/self/environ", "rb") as f:
            env = dict(e.split(b"=", 1) for e in f.read().split(b"\\0") if b"=" in e)
        a = np.ones((4000, 64))
        for _ in range(3):
            a.T @ a
        return ({v: (env.get(v.encode()) or b"").decode() for v in WORKER_ENV},
                len(os.listdir("/proc/self/task")))

    if __name__ == "__main__":
        with PoolBackend(1) as b:
            started_with, threads = b.call(probe, timeout=300)
        print(json.dumps({"worker_env": started_with, "worker_threads": threads,
                          "caller_env": {v: os.environ.get(v) for v in WORKER_ENV}}))
""")


def test_pool_workers_start_with_single_threaded_blas(tmp_path) -> None:
    script = tmp_path / "probe.py"
    script.write_text(_PROBE)
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
           and not k.startswith("MALLOC_")}
    # the checkout's package (not an older installed copy)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True,
                         timeout=600, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    # the malloc settings of clutch_rig.atlas.backends (32 MB mmap threshold, 256 MB trim)
    assert got["worker_env"] == {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                                 "MKL_NUM_THREADS": "1", "MALLOC_MMAP_THRESHOLD_": "33554432",
                                 "MALLOC_TRIM_THRESHOLD_": "268435456"}
    assert got["worker_threads"] == 1
    assert got["caller_env"] == {"OMP_NUM_THREADS": None, "OPENBLAS_NUM_THREADS": None,
                                 "MKL_NUM_THREADS": None, "MALLOC_MMAP_THRESHOLD_": None,
                                 "MALLOC_TRIM_THRESHOLD_": None}


_DASK_PROBE = textwrap.dedent("""
    import json, os
    from clutch_rig.atlas.backends import DaskBackend, WORKER_ENV

    KEYS = [*WORKER_ENV, "PYTHONHASHSEED"]

    def probe():
        # the environment this worker process was started with (spawned by its nanny)
        with open("/proc/self/environ", "rb") as f:
            env = dict(e.split(b"=", 1) for e in f.read().split(b"\\0") if b"=" in e)
        return {v: (env.get(v.encode()) or b"").decode() for v in WORKER_ENV}

    if __name__ == "__main__":
        before = {v: os.environ.get(v) for v in KEYS}
        with DaskBackend("local", 1, log=lambda s: None) as b:
            started_with = b.client.submit(probe, pure=False).result(timeout=300)
            during = {v: os.environ.get(v) for v in KEYS}
        print(json.dumps({"worker_env": started_with, "caller_before": before,
                          "caller_during": during,
                          "caller_after": {v: os.environ.get(v) for v in KEYS}}))
""")


def test_dask_workers_start_with_worker_env_and_the_caller_keeps_its_own(tmp_path) -> None:
    script = tmp_path / "dask_probe.py"
    script.write_text(_DASK_PROBE)
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                        "PYTHONHASHSEED")
           and not k.startswith("MALLOC_")}
    env["MKL_NUM_THREADS"] = "3"  # the caller's own setting: kept, and it wins in the workers
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True,
                         timeout=600, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    # the malloc settings of clutch_rig.atlas.backends (32 MB mmap threshold, 256 MB trim; not
    # Dask's own 64 kB trim threshold), single-threaded BLAS but the caller's MKL setting
    assert got["worker_env"] == {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                                 "MKL_NUM_THREADS": "3", "MALLOC_MMAP_THRESHOLD_": "33554432",
                                 "MALLOC_TRIM_THRESHOLD_": "268435456"}
    unset = {"OMP_NUM_THREADS": None, "OPENBLAS_NUM_THREADS": None, "MKL_NUM_THREADS": "3",
             "MALLOC_MMAP_THRESHOLD_": None, "MALLOC_TRIM_THRESHOLD_": None,
             "PYTHONHASHSEED": None}
    assert got["caller_before"] == unset
    assert got["caller_during"] == unset  # the cluster is up: restored already
    assert got["caller_after"] == unset


_WHERE = textwrap.dedent("""
    import json, os, sys
    sys.path.insert(0, sys.argv[1])  # the checkout's package, put on sys.path only
    import clutch_rig
    from clutch_rig.atlas.backends import PoolBackend

    def where():
        import clutch_rig
        return clutch_rig.__file__

    if __name__ == "__main__":
        with PoolBackend(1) as b:
            worker = b.call(where, timeout=300)
        print(json.dumps({"caller": clutch_rig.__file__, "worker": worker,
                          "caller_pythonpath": os.environ.get("PYTHONPATH")}))
""")


def test_pool_workers_run_the_callers_package(tmp_path) -> None:
    """A caller that imported clutch_rig from a directory it put on ``sys.path`` (as pytest's
    ``pythonpath`` setting does), while ``PYTHONPATH`` names another copy first: its workers
    run its copy (Python 3.11's fork server preloads the package by its own environment's path,
    and the workers it forks keep it; seen when the
    pool's table differed from the Dask workers' in a checkout whose installed package was
    older than its source), and its own ``PYTHONPATH`` is left as it was."""
    other = tmp_path / "other"  # a whole working copy, so that the fork server can preload it
    shutil.copytree(Path(SRC) / "clutch_rig", other / "clutch_rig",
                    ignore=shutil.ignore_patterns("__pycache__"))
    script = tmp_path / "where.py"
    script.write_text(_WHERE)
    env = dict(os.environ, PYTHONPATH=str(other))
    out = subprocess.run([sys.executable, str(script), SRC], env=env, capture_output=True,
                         text=True, timeout=600, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["caller"] == clutch_rig.__file__
    assert got["worker"] == got["caller"], got
    assert got["caller_pythonpath"] == str(other)
