"""Where the points run: a local process pool or a Dask distributed cluster.

Both receive point configurations (JSON text) and call :func:`clutch_rig.atlas.runner.run_point`
in the worker; rows stream back as they finish (``as_completed``), in completion order.
A worker process that dies takes no row with it: the pool is restarted and the points still
pending are resubmitted (Dask reschedules them itself); a point that keeps killing its worker
becomes a ``crashed`` row.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

from .point import PointConfig
from .runner import failed_row, run_point, warm_up

__all__ = ["Backend", "DaskBackend", "PoolBackend", "default_workers"]

#: single-threaded BLAS in the workers: the points are the parallelism
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: glibc malloc in the workers: blocks up to 32 MB (the largest threshold glibc takes on 64-bit)
#: from the heap, and the heap not trimmed below 256 MB, so a point's result arrays (~15 MB for
#: a 2.5 s shift) reuse the pages of the previous point instead of fresh mmaps: 3300-5000 page
#: faults and ~7-11 ms of kernel time per shift -> ~20 faults and ~1 ms (a warm worker, medians)
_MALLOC_VARS = {"MALLOC_MMAP_THRESHOLD_": str(32 << 20), "MALLOC_TRIM_THRESHOLD_": str(256 << 20)}
#: the environment a worker process starts with (a caller's own setting of a variable wins)
WORKER_ENV = {**dict.fromkeys(_THREAD_VARS, "1"), **_MALLOC_VARS}
MAX_POOL_RESTARTS = 3


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _init_worker() -> None:
    for v in _THREAD_VARS:
        os.environ.setdefault(v, "1")


@contextmanager
def _environ_restored(names: Iterable[str]) -> Iterator[None]:
    """On leaving, the variables ``names`` are as they were on entry (set to the same value, or
    unset), whatever the body did to them."""
    saved = {v: os.environ.get(v) for v in names}
    try:
        yield
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


def _start_forkserver(ctx: Any) -> None:
    """Start the pool's fork server with :data:`WORKER_ENV` (single-threaded BLAS, the malloc
    settings) in its environment.

    The server imports numpy (and warms the kernel) before it forks the workers, so the thread
    count must be in the environment the server starts with: set in a worker's initializer it
    comes too late (OpenBLAS has started its threads: two workers on two cores would run four
    BLAS threads, spinning against each other); glibc reads its malloc settings at process start
    too.  The caller's own environment is restored."""
    with _environ_restored(WORKER_ENV):
        for v, value in WORKER_ENV.items():
            os.environ.setdefault(v, value)
        ctx.set_forkserver_preload(["clutch_rig.atlas.warm"])
        from multiprocessing import forkserver

        forkserver.ensure_running()


class Backend:
    """``run(points)`` yields ``(point, row)`` as points finish; ``close()`` (or ``with``)
    releases the workers."""

    description = ""

    def run(self, points: Sequence[PointConfig]) -> Iterator[tuple[PointConfig, dict[str, Any]]]:
        raise NotImplementedError

    def close(self) -> None:
        """Release what the backend started (pool, LocalCluster)."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class PoolBackend(Backend):
    def __init__(self, workers: int | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        self.workers = workers or default_workers()
        if self.workers < 1:
            from ..errors import ConfigError

            raise ConfigError(f"--workers must be >= 1 (got {self.workers})")
        self.description = f"process pool, {self.workers} worker(s)"
        self._log = log or (lambda s: print(s, file=sys.stderr))
        self._executor: ProcessPoolExecutor | None = None

    def _pool(self) -> ProcessPoolExecutor:
        if self._executor is None:
            ctx = multiprocessing.get_context("forkserver")
            _start_forkserver(ctx)
            self._executor = ProcessPoolExecutor(self.workers, mp_context=ctx,
                                                 initializer=_init_worker)
        return self._executor

    def worker_cpu(self) -> float:
        """CPU time (user + system, s) the pool's live worker processes have used so far (Linux
        ``/proc``; 0 without a pool), for benchmarks: unlike wall time it does not count the
        time a loaded machine keeps a worker waiting."""
        procs = getattr(self._executor, "_processes", None) or {}
        tick = os.sysconf("SC_CLK_TCK")
        total = 0.0
        for pid in list(procs):
            try:
                with open(f"/proc/{pid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:  # exited meanwhile
                continue
            total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
        return total

    def _drop_pool(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    def close(self) -> None:
        self._drop_pool()

    def run(self, points: Sequence[PointConfig]) -> Iterator[tuple[PointConfig, dict[str, Any]]]:
        pending = {p.hash: p for p in points}
        restarts = 0
        while pending:
            pool = self._pool()
            futs: dict[Future[dict[str, Any]], PointConfig] = {}
            broken = False
            try:
                # a bounded queue: points are handed out as workers free up, so a broken pool
                # only takes the points in flight
                queue = list(pending.values())
                queue.reverse()
                limit = 2 * self.workers
                while queue or futs:
                    while queue and len(futs) < limit and not broken:
                        try:
                            futs[pool.submit(run_point, queue[-1].config)] = queue[-1]
                        except BrokenProcessPool:
                            broken = True
                            break
                        queue.pop()
                    if not futs:
                        break
                    done, _ = wait(list(futs), return_when=FIRST_COMPLETED)
                    for f in done:
                        p = futs.pop(f)
                        try:
                            row = f.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        del pending[p.hash]
                        yield p, row
                    if broken:
                        break
            finally:
                for f in futs:  # only if the consumer stopped early or the pool broke
                    f.cancel()
                if broken:
                    self._drop_pool()
            if broken:
                restarts += 1
                self._log(f"atlas: a pool worker died; restarting the pool "
                          f"({len(pending)} point(s) left)")
                if restarts > MAX_POOL_RESTARTS:
                    for p in list(pending.values()):
                        yield p, failed_row(p.config, "crashed",
                                            "worker process died (pool broke "
                                            f"{restarts} times)")
                    return


class DaskBackend(Backend):
    """``address``: ``tcp://HOST:PORT`` of a running scheduler, or ``local`` (a LocalCluster of
    ``workers`` single-threaded worker processes)."""

    def __init__(self, address: str, workers: int | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        from distributed import Client, LocalCluster

        self._log = log or (lambda s: print(s, file=sys.stderr))
        self._cluster: Any = None
        if address == "local":
            import dask

            n = workers or default_workers()
            # the pool's worker environment, set before the nannies spawn the workers (Dask's
            # own default trims the heap at 64 kB: every point's arrays freshly page-faulted).
            # A nanny runs in this process and applies it with os.environ.update (and
            # PYTHONHASHSEED) before it spawns its worker: the caller's own environment is
            # restored once the cluster is up. (A worker the nanny restarts later, after it
            # died, sets them here again.)
            env = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **WORKER_ENV}
            with (_environ_restored([*env, "PYTHONHASHSEED"]),
                  dask.config.set({"distributed.nanny.pre-spawn-environ": env})):
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1,
                                             processes=True, dashboard_address=":0")
            self.client = Client(self._cluster)
            self.description = f"Dask LocalCluster, {n} worker(s)"
        else:
            self.client = Client(address, timeout="60s")
            self.description = f"Dask cluster at {address}"
        services = self.client.scheduler_info().get("services", {})
        link = self.client.dashboard_link if "dashboard" in services else None
        self._log(f"atlas: Dask dashboard: {link or 'none (the scheduler serves no dashboard)'}")
        self.dashboard = link
        # load the compiled kernel on every worker now, not inside the first points
        self.client.run(warm_up)

    def run(self, points: Sequence[PointConfig]) -> Iterator[tuple[PointConfig, dict[str, Any]]]:
        from distributed import as_completed

        futs = {self.client.submit(run_point, p.config, key=f"atlas-{p.hash}", pure=False,
                                   retries=1): p for p in points}
        for fut in as_completed(list(futs)):
            p = futs[fut]
            try:
                row = fut.result()
            except Exception as exc:  # KilledWorker etc.: the point itself is the suspect
                row = failed_row(p.config, "crashed", f"{type(exc).__name__}: {exc}")
            fut.release()
            yield p, row

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
