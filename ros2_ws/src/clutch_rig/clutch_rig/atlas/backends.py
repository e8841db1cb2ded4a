"""Where the points run: a local process pool or a Dask distributed cluster.

Both receive point configurations (JSON text) and call :func:`clutch_rig.atlas.runner.run_point`
in the worker; rows stream back as they finish, in completion order.  A worker process that
dies takes no row with it: the pool starts another and sends the dead one's points again (Dask
reschedules them itself); when workers keep dying (a point that kills its worker) the points
left become ``crashed`` rows.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .point import PointConfig, config_hash
from .runner import failed_row, run_point, run_points, warm_up

__all__ = ["MAX_DASK_BATCH", "Backend", "DaskBackend", "PoolBackend", "dask_batch",
           "default_workers"]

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
#: the most points in one Dask task (:func:`dask_batch`)
MAX_DASK_BATCH = 8


def dask_batch(points: int, workers: int) -> int:
    """Points per Dask task: each task costs the scheduler (in the sweep process for a
    LocalCluster) several ms of CPU, about a fifth of a shift's, so a sweep's points go in
    tasks of up to :data:`MAX_DASK_BATCH`, but at least four tasks per worker (the sweep's end:
    the last tasks are spread over the workers)."""
    return max(1, min(MAX_DASK_BATCH, points // (4 * max(1, workers))))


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
    too.  The caller's own environment is restored.

    The server also gets the directory of this ``clutch_rig`` package first on its
    ``PYTHONPATH``: Python 3.11's fork server preloads its modules with the path its environment
    gives (``multiprocessing.forkserver.main`` ignores the ``sys_path`` it is passed), and the
    workers it forks keep those modules, so a sweep process that imported the package from
    elsewhere than its environment says (a source tree put on ``sys.path``, as the tests do)
    would otherwise get workers running another copy."""
    home = str(Path(__file__).resolve().parents[2])
    with _environ_restored([*WORKER_ENV, "PYTHONPATH"]):
        for v, value in WORKER_ENV.items():
            os.environ.setdefault(v, value)
        os.environ["PYTHONPATH"] = os.pathsep.join(
            [home, *(x for x in os.environ.get("PYTHONPATH", "").split(os.pathsep) if x)])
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


def _serve(conn: Any) -> None:
    """A pool worker: point configurations in, rows out, over its own pipe, until the pipe
    closes or a ``None`` arrives.  ``(function, args)`` tuples run that function instead (the
    pool's :meth:`PoolBackend.call`, for tests and probes)."""
    _init_worker()
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        if isinstance(job, str):
            conn.send(run_point(job))
        else:
            fn, args = job
            conn.send(fn(*args))


class _Worker:
    """One pool worker process, its end of the pipe and the points sent to it (in order)."""

    def __init__(self, ctx: Any) -> None:
        parent, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_serve, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.conn = parent
        self.sent: deque[PointConfig] = deque()

    def stop(self, timeout: float = 10.0) -> None:
        """End the process: asked to (a ``None``) when it is idle, killed when it still runs
        points (their rows are not wanted) or does not exit within ``timeout`` s."""
        if not self.sent:
            try:
                self.conn.send(None)
            except OSError:
                pass
            self.proc.join(timeout)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


class PoolBackend(Backend):
    """``workers`` processes forked from a fork server that has loaded the engine; each has its
    own pipe (no executor threads: the sweep process sends configurations and reads rows
    itself, ~0.5 ms less of its CPU per point than a ``ProcessPoolExecutor``).  At most two
    points are in flight per worker (one running, one waiting in its pipe), so a worker never
    waits for the sweep process between points and a dead worker takes at most two points
    with it: they are sent again to a new worker; after :data:`MAX_POOL_RESTARTS` deaths the
    points left become ``crashed`` rows."""

    def __init__(self, workers: int | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        self.workers = workers or default_workers()
        if self.workers < 1:
            from ..errors import ConfigError

            raise ConfigError(f"--workers must be >= 1 (got {self.workers})")
        self.description = f"process pool, {self.workers} worker(s)"
        self._log = log or (lambda s: print(s, file=sys.stderr))
        self._ctx: Any = None
        self._procs: list[_Worker] = []

    def _pool(self) -> list[_Worker]:
        if len(self._procs) < self.workers:
            if self._ctx is None:
                self._ctx = multiprocessing.get_context("forkserver")
            _start_forkserver(self._ctx)  # (again, if the server itself died)
            while len(self._procs) < self.workers:
                self._procs.append(_Worker(self._ctx))
        return self._procs

    def call(self, fn: Callable[..., Any], *args: Any, timeout: float = 300.0) -> Any:
        """``fn(*args)`` in a pool worker (idle: not during :meth:`run`); its return value."""
        w = self._pool()[0]
        w.conn.send((fn, args))
        if not w.conn.poll(timeout):
            raise TimeoutError(f"pool worker: no answer within {timeout} s")
        return w.conn.recv()

    def worker_cpu(self) -> float:
        """CPU time (user + system, s) the pool's live worker processes have used so far (Linux
        ``/proc``; 0 without a pool), for benchmarks: unlike wall time it does not count the
        time a loaded machine keeps a worker waiting."""
        tick = os.sysconf("SC_CLK_TCK")
        total = 0.0
        for w in list(self._procs):
            try:
                with open(f"/proc/{w.proc.pid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:  # exited meanwhile
                continue
            total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
        return total

    def close(self) -> None:
        procs, self._procs = self._procs, []
        for w in procs:
            w.stop()

    def run(self, points: Sequence[PointConfig]) -> Iterator[tuple[PointConfig, dict[str, Any]]]:
        queue = list(points)
        queue.reverse()  # popped from the end: spec order
        restarts = 0
        try:
            while queue or any(w.sent for w in self._procs):
                dead: list[_Worker] = []
                yield from self._rows(self._feed(queue), dead)
                for w in dead:
                    self._procs.remove(w)
                    w.proc.join()
                    w.conn.close()
                    queue.extend(reversed(w.sent))  # sent again first, in their order
                    restarts += 1
                    self._log(f"atlas: a pool worker died (exit code {w.proc.exitcode}); "
                              f"starting another ({len(queue)} point(s) not run yet)")
                if restarts > MAX_POOL_RESTARTS:
                    why = f"worker process died ({restarts} pool workers died in this sweep)"
                    rest = [*reversed(queue), *(p for w in self._procs for p in w.sent)]
                    self.close()
                    for p in rest:
                        yield p, failed_row(p.config, "crashed", why)
                    return
        finally:
            if any(w.sent for w in self._procs):
                # the consumer stopped early: these workers still owe rows nobody reads
                self.close()

    def _feed(self, queue: list[PointConfig]) -> list[_Worker]:
        """Send points from the end of ``queue`` until every worker has two in flight."""
        workers = self._pool()
        for w in workers:
            while queue and len(w.sent) < 2:
                try:
                    w.conn.send(queue[-1].config)
                except OSError:  # it died idle: its sentinel reports it, the point goes again
                    pass
                w.sent.append(queue.pop())
        return workers

    @staticmethod
    def _rows(workers: list[_Worker], dead: list[_Worker]
              ) -> Iterator[tuple[PointConfig, dict[str, Any]]]:
        """The rows that are ready (waits for at least one event); the workers found dead are
        appended to ``dead`` (the rows a dead worker sent before it died are still read)."""
        from multiprocessing.connection import wait as wait_ready

        busy = [w for w in workers if w.sent]
        by_conn: dict[Any, _Worker] = {w.conn: w for w in busy}
        by_sentinel: dict[Any, _Worker] = {w.proc.sentinel: w for w in busy}
        ready = wait_ready([*by_conn, *by_sentinel])
        for w in [by_conn[r] for r in ready if r in by_conn]:
            try:
                row = w.conn.recv()
            except (EOFError, OSError):
                dead.append(w)
                continue
            yield w.sent.popleft(), row
        for w in [by_sentinel[r] for r in ready if r in by_sentinel]:
            if w in dead:
                continue
            while w.sent and w.conn.poll():
                try:
                    row = w.conn.recv()
                except (EOFError, OSError):
                    break
                yield w.sent.popleft(), row
            dead.append(w)


class DaskBackend(Backend):
    """``address``: ``tcp://HOST:PORT`` of a running scheduler, or ``local`` (a LocalCluster of
    ``workers`` single-threaded worker processes).  The points go in tasks of ``batch`` points
    (None: :func:`dask_batch` of the sweep and the workers connected when it starts); a task's
    rows come back together when it ends.  A task that fails (a killed worker, twice: the
    scheduler's retry) is run again one point per task, so only a point that itself kills its
    worker becomes a ``crashed`` row."""

    def __init__(self, address: str, workers: int | None = None,
                 log: Callable[[str], None] | None = None, batch: int | None = None) -> None:
        from distributed import Client, LocalCluster

        if batch is not None and batch < 1:
            from ..errors import ConfigError

            raise ConfigError(f"Dask batch must be >= 1 point (got {batch})")
        self.batch = batch  # points per task; None: dask_batch() of the sweep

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

        size = self.batch or dask_batch(len(points), self._workers())
        futs = {self._submit(list(points[i:i + size])): list(points[i:i + size])
                for i in range(0, len(points), size)}
        done = as_completed(list(futs))
        for fut in done:
            batch = futs.pop(fut)
            try:
                rows = fut.result()
            except Exception as exc:  # KilledWorker etc.: the points themselves are the suspects
                fut.release()
                if len(batch) > 1:  # each alone again: only one that kills its worker crashes
                    for p in batch:
                        single = self._submit([p])
                        futs[single] = [p]
                        done.add(single)
                    continue
                rows = [failed_row(batch[0].config, "crashed", f"{type(exc).__name__}: {exc}")]
            fut.release()
            yield from zip(batch, rows, strict=True)

    def _submit(self, batch: list[PointConfig]) -> Any:
        """One task of the points ``batch`` (key ``atlas-<hash>`` of a single point)."""
        key = batch[0].hash if len(batch) == 1 else config_hash("".join(p.hash for p in batch))
        return self.client.submit(run_points, [p.config for p in batch], key=f"atlas-{key}",
                                  pure=False, retries=1)

    def _workers(self) -> int:
        return max(1, len(self.client.scheduler_info().get("workers", {})))

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
