"""Executors: where the chunks of a sweep run.

- :class:`SequentialExecutor`: in this process, one chunk after another (``workers = 1``).
- :class:`LocalExecutor`: worker processes on this machine (default: one per core), each
  given the sweep context once at start; chunks go out as workers free up.
- :class:`DaskExecutor`: a Dask ``distributed`` cluster, an existing one
  (``--scheduler tcp://HOST:PORT``) or a ``LocalCluster`` of N worker processes started for
  the sweep (``--dask-local N``).  The context is scattered to every worker once; a chunk
  whose worker is lost is rerun by Dask (``retries``), and the coordinator writes each
  chunk's rows once, when its result arrives.  At connect, every worker must run the same
  qbilateral version as the coordinator and load its C core, else the sweep is refused.

Every executor runs the same functions (:func:`qbilateral.sweep.evaluate.run_task`) on the
same inputs, so a spec gives bit-identical results on each.  ``imap`` yields the chunk
results in the order they finish.
"""

from __future__ import annotations

import multiprocessing as mp
import os

from .._errors import ParameterError
from . import evaluate

__all__ = ["SequentialExecutor", "LocalExecutor", "DaskExecutor", "default_workers", "local_cluster", "make_executor", "check_executor_options"]

#: retries of a Dask task whose worker was lost (the chunk is computed again elsewhere)
DASK_RETRIES = 3
#: seconds to wait for a Dask scheduler to answer
DASK_CONNECT_TIMEOUT_S = 10
#: seconds an aborted local pool gets to shut down by itself before its workers are killed
POOL_ABORT_WAIT_S = 5.0


def default_workers() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover (not Linux)
        return max(1, os.cpu_count() or 1)


class SequentialExecutor:
    """Run every chunk in this process."""

    name = "sequential"
    workers = 1

    def __init__(self, ctx: dict):
        self.ctx = ctx

    def imap(self, kind: str, tasks):
        for t in tasks:
            yield evaluate.run_task(kind, t, self.ctx)

    def close(self, abort: bool = False) -> None:
        pass


class LocalExecutor:
    """Worker processes on this machine (``fork`` where available: the workers start
    with the coordinator's imports, in milliseconds).  Workers ignore SIGINT; on Ctrl-C the
    coordinator terminates them (their chunks in flight are lost, nothing recorded is)."""

    name = "local"

    def __init__(self, ctx: dict, workers: int):
        self.workers = workers
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        if method == "fork":
            evaluate.preload()
        self.pool = mp.get_context(method).Pool(workers, initializer=evaluate.init_worker, initargs=(ctx,))

    def imap(self, kind: str, tasks):
        import functools

        yield from self.pool.imap_unordered(functools.partial(evaluate.run_task, kind), tasks)

    def close(self, abort: bool = False) -> None:
        if not abort:
            self.pool.close()
            self.pool.join()
            return
        # Pool.terminate() can hang for ever: its task handler may block on a queue lock that
        # a worker held when it was terminated, and terminate() then waits for that thread
        # (cpython #96995, #78178; it hung the Ctrl-C test once in CI).  So it runs
        # in a daemon thread, and a pool not finished within POOL_ABORT_WAIT_S has its
        # workers killed and its threads left behind: Ctrl-C must end the sweep, and every
        # finished chunk is already on disk.
        import threading

        stopper = threading.Thread(target=self.pool.terminate, name="qbilateral-pool-abort", daemon=True)
        stopper.start()
        stopper.join(POOL_ABORT_WAIT_S)
        if stopper.is_alive():
            workers = list(getattr(self.pool, "_pool", ()))  # the Pool's worker processes
            for proc in workers:
                if proc.exitcode is None:
                    proc.kill()
            for proc in workers:
                proc.join(POOL_ABORT_WAIT_S)


def local_cluster(n_workers: int, **kwargs):
    """A Dask ``LocalCluster`` of ``n_workers`` one-thread worker processes for sweeps
    (``--dask-local``; the benchmark starts its cluster here too).

    The workers' environment is Dask's ``distributed.nanny.pre-spawn-environ`` without
    ``MALLOC_TRIM_THRESHOLD_``.  Dask sets that variable so that workers hand freed memory
    back to the system; but setting it also fixes glibc's mmap threshold at 128 kB, so every
    point's log buffers (a 10 s run: ~10 MB) are mapped fresh and page-faulted in, and
    freed back, point after point: measured on the reference problem, 34-38 ms of CPU per
    point in a worker against 22 ms in this process, which is most of what a 2-worker
    cluster lost against the local executor.  A sweep worker's memory stays bounded by its
    chunk either way.  For a cluster of your own (``--scheduler``), start its workers with
    that variable unset for the same speed (docs/sweep.md).  ``kwargs`` go to LocalCluster.
    """
    import logging

    import dask
    import distributed

    opts = {"threads_per_worker": 1, "processes": True, "dashboard_address": ":0", "silence_logs": logging.ERROR, **kwargs}
    # None removes a variable from Dask's list (its documented way); the nannies read the
    # list when they are made, here, and keep it for a restarted worker.  A variable already
    # in this process's environment is inherited all the same (the user's choice, or left
    # behind by an earlier cluster of Dask's defaults: its nannies set it here)
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        return distributed.LocalCluster(n_workers=n_workers, **opts)


class DaskExecutor:
    """A Dask distributed cluster (see the module docstring)."""

    name = "dask"

    def __init__(self, ctx: dict, scheduler: str | None = None, local_workers: int | None = None):
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover (the package is a dependency of the sweep extra)
            raise ParameterError("scheduler", scheduler, "a Dask cluster, which needs the 'distributed' package installed") from None
        self.cluster = None
        self.option = "dask-local" if scheduler is None else "scheduler"
        if scheduler is None:
            self.cluster = local_cluster(local_workers)
            address = self.cluster.scheduler_address
        else:
            address = scheduler
        self.address = address
        try:
            self.client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            self._close_cluster()
            raise ParameterError("scheduler", scheduler, f"the address of a reachable Dask scheduler, tcp://HOST:PORT ({exc})") from None
        try:
            self._check_workers()
            self.ctx = self.client.scatter(ctx, broadcast=True)
        except BaseException:
            self.close()
            raise

    def _check_workers(self) -> None:
        value = self.address if self.option == "scheduler" else self.cluster and len(self.cluster.workers)
        infos = self.client.run(evaluate.worker_info)
        if not infos:
            raise ParameterError(self.option, value, "a cluster with at least one worker (the scheduler has none)")
        mine = evaluate.code_version()
        for addr, info in sorted(infos.items()):
            if info.get("version") != mine:
                raise ParameterError(
                    self.option, value, f"a cluster whose workers run {mine} like this coordinator (worker {addr} runs {info.get('version')})"
                )
            if info.get("core") != "ok":
                raise ParameterError(self.option, value, f"a cluster whose workers load the C core (worker {addr}: {info.get('core')})")
        self.workers = len(infos)

    def imap(self, kind: str, tasks):
        from distributed import as_completed

        futures = [self.client.submit(evaluate.run_remote_task, kind, t, self.ctx, pure=False, retries=DASK_RETRIES) for t in tasks]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            for fut in futures:
                if not fut.done():
                    fut.cancel()

    def _close_cluster(self) -> None:
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    def close(self, abort: bool = False) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
            self.client = None
        self._close_cluster()


def check_executor_options(workers: int | None = None, scheduler: str | None = None, dask_local: int | None = None) -> None:
    """Refuse bad executor options (before any work, even when nothing is left to compute)."""
    from .._errors import check_int_range

    if scheduler is not None and dask_local is not None:
        raise ParameterError("scheduler", scheduler, "not together with --dask-local (one executor)")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://"))):
        raise ParameterError("scheduler", scheduler, "a scheduler address tcp://HOST:PORT")
    if dask_local is not None:
        check_int_range("dask-local", dask_local, 1, 1024)
    if workers is not None:
        if scheduler is not None or dask_local is not None:
            which = "--scheduler (the cluster has its own workers)" if scheduler is not None else "--dask-local (give the worker count there)"
            raise ParameterError("workers", workers, f"not together with {which}")
        check_int_range("workers", workers, 1, 1024)


def make_executor(ctx: dict, workers: int | None = None, scheduler: str | None = None, dask_local: int | None = None):
    """The executor the options name (at most one of ``scheduler``/``dask_local``; else
    local processes, ``workers`` of them, default every core; ``workers=1``: sequential)."""
    from .._errors import check_int_range

    check_executor_options(workers, scheduler, dask_local)
    if scheduler is not None:
        return DaskExecutor(ctx, scheduler=scheduler)
    if dask_local is not None:
        return DaskExecutor(ctx, local_workers=check_int_range("dask-local", dask_local, 1, 1024))
    n = default_workers() if workers is None else check_int_range("workers", workers, 1, 1024)
    return SequentialExecutor(ctx) if n == 1 else LocalExecutor(ctx, n)
