"""The Dask back end: chunks as tasks on a ``distributed`` cluster.

An existing scheduler (``scheduler="tcp://host:port"``), an existing ``client``, or a
``LocalCluster`` started for the run. With a ``time_limit`` every Dask worker certifies its
chunks on a :class:`~nicert.batch.pool.WorkerPool` of its own (one process per worker
thread), held by a worker plugin and so started once per Dask worker, not per task: a hung
member is killed exactly as on the ``processes`` back end. With ``time_limit=None`` chunks
run in the Dask worker threads directly. ``distributed`` is imported only here.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable
from typing import Any

from nicert.batch.member import Opts, Results, error_row, run_chunk
from nicert.batch.pool import PLUGIN_NAME
from nicert.modelsets import Member

__all__ = ["run_dask"]


def _blas1() -> contextlib.AbstractContextManager[Any]:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def _dask_task(chunk: list[Member], opts: Opts) -> Results:
    """One Dask task: a chunk, on the worker's pool when there is a time limit."""
    if opts.time_limit is None:
        with _blas1():
            return run_chunk(chunk, opts)
    from distributed import get_worker

    from nicert.batch.pool import drive

    plugin = get_worker().plugins[PLUGIN_NAME]
    out: Results = []
    todo = [chunk]

    def next_chunk() -> list[Member] | None:
        return todo.pop() if todo else None

    drive(plugin.pool._pool, next_chunk, opts, out.extend, in_flight=1)
    order = {m.id: i for i, m in enumerate(chunk)}
    return sorted(out, key=lambda r: order[r[0].id])


def _has_plugin(dask_worker: Any) -> bool:
    return PLUGIN_NAME in dask_worker.plugins


def run_dask(next_chunk: Callable[[], list[Member] | None], emit: Callable[[Results], None], *,
             jobs: int, scheduler: str | None, client: Any, opts: Opts) -> None:
    """Certify chunks on a Dask cluster until ``next_chunk`` returns ``None``.

    Parameters
    ----------
    next_chunk : callable
        The next chunk or ``None`` (called as tasks finish).
    emit : callable
        Receives each finished chunk's rows (in this thread).
    jobs : int
        Workers of a ``LocalCluster`` started for the run.
    scheduler : str or None
        Address of a running scheduler.
    client : distributed.Client or None
        A running client (takes precedence).
    opts : Opts
    """
    from distributed import Client, LocalCluster, as_completed

    own_cluster = None
    own_client = None
    if client is None:
        if scheduler:
            own_client = Client(scheduler)
        else:
            own_cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
            own_client = Client(own_cluster)
        client = own_client
    try:
        if opts.time_limit is not None:
            have = client.run(_has_plugin)
            if not have or not all(have.values()):
                from nicert.batch.dask_plugin import PoolPlugin

                client.register_plugin(PoolPlugin(), name=PLUGIN_NAME)
        nthreads = sum(client.nthreads().values()) or jobs
        in_flight = max(2, 2 * nthreads)
        chunk_of: dict[str, list[Member]] = {}

        def submit(chunk: list[Member]) -> Any:
            fut = client.submit(_dask_task, chunk, opts, pure=False)
            chunk_of[fut.key] = chunk
            return fut

        futures = []
        while len(futures) < in_flight:
            chunk = next_chunk()
            if chunk is None:
                break
            futures.append(submit(chunk))
        ac = as_completed(futures)
        for fut in ac:
            chunk = chunk_of.pop(fut.key)
            try:
                results = fut.result()
            except Exception as exc:  # the task failed for good (e.g. KilledWorker)
                why = f"Dask task failed: {type(exc).__name__}: {exc}"
                results = [(error_row(m, "worker_crash", why), None) for m in chunk]
            emit(results)
            fut.release()
            nxt = next_chunk()
            if nxt is not None:
                ac.add(submit(nxt))
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
