"""The local parallel back end: chunks as tasks on a :class:`pebble.ProcessPool`.

pebble does what the batch needs from a process pool and ``concurrent.futures`` does not:
a per-task timeout that kills the worker running a hung task and starts a new one, and a
worker that dies (segfault, out of memory, ``SIGKILL``) costs only its task
(:class:`pebble.ProcessExpired`) instead of breaking the pool. On top of that this module
keeps the batch's per-member guarantees:

* inside a worker each member has a soft limit (``SIGALRM``: pebble runs tasks in the
  worker's main thread), so a slow member in Python code becomes a ``timeout`` row and the
  chunk goes on;
* a chunk task has a hard limit (the soft limits of its members plus a grace period or,
  once the cost per member is measured, the limits of as many members as four times the
  expected work covers: :func:`chunk_timeout`); a chunk that runs past it, dies, or fails as
  a whole is certified again one member per task, each with the hard limit
  ``time_limit + max(2 s, time_limit / 2)``: a member hung in compiled code becomes a
  ``timeout`` row (worker killed), one that kills its worker a ``worker_crash`` row.

A member that reaches its hard limit (its worker was stuck, or killed for it) is retried
once on a fresh worker process (a pool of workers that each run one task) before it becomes
a ``timeout`` row: a worker stuck by something other than the member costs no verdict.

Workers are forked from the calling process while it runs one thread, and otherwise
started by a fork server (:mod:`nicert.batch.worker`: forking the calling process after its
solvers started thread pools gave workers that hung in their first SDP), run with one
BLAS / OpenMP / rayon thread, and die with the process that owns the pool.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from nicert.batch.member import Opts, Results, error_row, run_chunk
from nicert.batch.modelsets import Member
from nicert.batch.results import ResultRow
from nicert.batch.wire import encode, run_encoded
from nicert.batch.worker import fork_safe, init_worker, mp_context
from nicert.errors import FamilySpecError

__all__ = ["WorkerPool", "default_jobs", "drive"]

Emit = Callable[[Results], None]

#: Seconds :meth:`WorkerPool.close` waits for a pool that is still starting.
START_WAIT_S = 120.0

#: Name of the Dask worker plugin that holds a :class:`WorkerPool` per Dask worker.
PLUGIN_NAME = "nicert-worker-pool"


def default_jobs() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _ping(delay: float = 0.0) -> int:
    time.sleep(delay)
    return os.getpid()


def _chain(out: cf.Future[Any], fut: cf.Future[Any]) -> None:
    """Give ``out`` the outcome of ``fut``."""
    if fut.cancelled():
        out.cancel()
    elif fut.exception() is not None:
        out.set_exception(fut.exception())
    else:
        out.set_result(fut.result())


def grace(limit: float) -> float:
    """Seconds past a member's soft limit before its worker is killed.

    Parameters
    ----------
    limit : float
    """
    return max(2.0, 0.5 * limit)


def chunk_timeout(opts: Opts, size: int, cost: float | None = None) -> float | None:
    """Hard limit of a chunk task of ``size`` members.

    Every member's soft limit plus grace (and the chunk-level certifier's budget) — or,
    once the cost per member is measured, the limits of only as many members as four times
    the expected work covers: a chunk expected to take a second that is still running a
    minute later holds a hung member, and is better certified again one member per task
    (where each member gets its full limit) than waited for.

    Parameters
    ----------
    opts : Opts
    size : int
    cost : float, optional
        Measured seconds per member.
    """
    if opts.time_limit is None:
        return None
    lim = opts.time_limit
    stacked = (opts.stacked_budget or 0.0) if opts.stacked is not None else 0.0
    members = size
    if cost is not None:
        members = min(size, max(1, math.ceil(4.0 * cost * size / lim)))
    return stacked + members * lim + grace(lim)


def new_pool(workers: int, *, max_tasks: int = 0) -> Any:
    """A :class:`pebble.ProcessPool` of workers owned by this process
    (:class:`~nicert.batch.worker.StartContext`: forked from here, or by the fork server).

    Parameters
    ----------
    workers : int
    max_tasks : int
        Tasks per worker before it is replaced (``0``: no limit; ``1``: a fresh process for
        every task).
    """
    import pebble

    return pebble.ProcessPool(max_workers=workers, max_tasks=max_tasks,
                              initializer=init_worker, initargs=(os.getpid(),),
                              context=mp_context())


def _is_timeout(exc: BaseException) -> bool:
    return isinstance(exc, TimeoutError | cf.TimeoutError)


def _member_row(member: Member, exc: BaseException, limit: float | None) -> ResultRow:
    import pebble

    if _is_timeout(exc):
        lim = "?" if limit is None else f"{limit:g}"
        row = error_row(member, "timeout", f"no answer within the time limit of {lim} s, "
                                           "twice: in its worker and again in a fresh worker "
                                           "(both killed)", 0.0)
    elif isinstance(exc, pebble.ProcessExpired):
        row = error_row(member, "worker_crash", "the worker process died while certifying "
                                                f"this member (exit code {exc.exitcode})")
    else:
        row = error_row(member, "exception", f"{type(exc).__name__}: {exc}")
    return replace(row, limit="hard" if limit is not None else "")


def drive(pool: Any, next_chunk: Callable[[], list[Member] | None], opts: Opts, emit: Emit,
          *, in_flight: int, cost: Callable[[], float | None] | None = None,
          retry_workers: int = 1, first: int | None = None) -> None:
    """Run chunks on a pebble pool until ``next_chunk`` returns ``None``.

    Parameters
    ----------
    pool : pebble.ProcessPool
    next_chunk : callable
        Returns the next chunk, or ``None`` when there is no more work (called in this
        thread, as tasks finish: it may size chunks from what finished so far).
    opts : Opts
    emit : callable
        Receives the rows of every finished chunk (or fallback member) in this thread.
    in_flight : int
        Chunks scheduled at once (bounds memory; keeps every worker busy).
    cost : callable, optional
        Returns the measured seconds per member so far (tightens each chunk's hard limit:
        :func:`chunk_timeout`).
    retry_workers : int
        Workers of the pool (started on the first retry) that retries members past their
        hard limit, each on a fresh process.
    first : int, optional
        Chunks scheduled at once while ``cost`` returns ``None`` (default ``in_flight``):
        before any cost is measured every chunk is a small first one, so only as many as
        there are workers are handed out, and the rest are sized from what they measure.
    """
    pending: dict[cf.Future[Any], tuple[str, Any]] = {}
    fresh: Any = None
    exhausted = False
    hard = None if opts.time_limit is None else opts.time_limit + grace(opts.time_limit)

    def fill() -> None:
        nonlocal exhausted
        while not exhausted:
            limit = in_flight
            if first is not None and cost is not None and cost() is None:
                limit = min(in_flight, max(1, first))
            if sum(k == "chunk" for k, _ in pending.values()) >= limit:
                return
            chunk = next_chunk()
            if chunk is None:
                exhausted = True
                return
            fut = pool.schedule(run_encoded, args=(encode(chunk), opts),
                                timeout=chunk_timeout(opts, len(chunk),
                                                      None if cost is None else cost()))
            pending[fut] = ("chunk", chunk)

    try:
        fill()
        while pending:
            done, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
            for fut in done:
                kind, payload = pending.pop(fut)
                try:
                    results = fut.result()
                except Exception as exc:
                    if kind == "chunk":  # again, one member per task
                        for m in payload:
                            f = pool.schedule(run_chunk, args=([m], opts),
                                              kwargs={"stacked": False}, timeout=hard)
                            pending[f] = ("member", m)
                        continue
                    if kind == "member" and _is_timeout(exc):  # once more, on a new process
                        if fresh is None:
                            fresh = new_pool(retry_workers, max_tasks=1)
                        f = fresh.schedule(run_chunk, args=([payload], opts),
                                           kwargs={"stacked": False}, timeout=hard)
                        pending[f] = ("retry", payload)
                        continue
                    results = [(_member_row(payload, exc, opts.time_limit), None)]
                emit(results)
            fill()
    except BaseException:  # interrupted (SIGINT, SIGTERM): keep what has already arrived
        for fut in list(pending):
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                pending.pop(fut)
                with contextlib.suppress(Exception):
                    emit(fut.result())
        raise
    finally:
        for fut in pending:
            fut.cancel()  # a running task's worker is stopped
        if fresh is not None:
            fresh.stop()
            fresh.join(timeout=10)


class WorkerPool:
    """Worker processes kept alive across :func:`certify_family` calls.

    ``certify_family(..., backend="processes")`` starts its workers and stops them at the
    end; a pool lets a session that certifies many families pay the start-up once::

        with WorkerPool(jobs=4) as pool:
            for fam in families:
                certify_family(fam, backend="processes", pool=pool)

    One :func:`certify_family` call may use a pool at a time.

    Parameters
    ----------
    jobs : int, optional
        Number of workers (default: all cores). Each runs with one BLAS / OpenMP thread.
    warm : bool
        Start every worker now (otherwise on first use).

    Raises
    ------
    FamilySpecError
        If ``jobs < 1``.
    """

    def __init__(self, jobs: int | None = None, *, warm: bool = True) -> None:
        n = default_jobs() if jobs is None else jobs
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise FamilySpecError(f"argument 'jobs': need an integer >= 1, got {jobs!r}")
        self._jobs = n
        self._pool = new_pool(n)
        self._closed = False
        self._busy = threading.Lock()
        self._starter: threading.Thread | None = None
        if warm:
            self.pids()

    @property
    def jobs(self) -> int:
        """Number of workers."""
        return self._jobs

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def warming(self, delay: float = 0.0) -> list[cf.Future[int]]:
        """Start every worker without waiting: a round of no-op tasks, two per worker.

        Returns at once: pebble starts a pool's workers inside its first ``schedule``, in
        the calling thread. When this process may fork its workers
        (:func:`~nicert.batch.worker.fork_safe`) that takes milliseconds and is done here;
        otherwise the workers come from the fork server, whose start-up (its imports) the
        first ``schedule`` would wait for, and a thread of its own schedules the round, so
        the caller can work meanwhile (the ``auto`` pilot certifies members).

        Parameters
        ----------
        delay : float
            Seconds each no-op task sleeps (long enough, and every idle worker takes one).

        Returns
        -------
        list of concurrent.futures.Future
            Done once the workers run; each gives the process id that ran it (or the
            error that kept the pool from starting).
        """
        outs: list[cf.Future[int]] = [cf.Future() for _ in range(2 * self._jobs)]

        def start() -> None:
            for out in outs:
                try:
                    fut = self._pool.schedule(_ping, args=(delay,))
                except BaseException as exc:  # closed meanwhile, or no process could start
                    out.set_exception(exc)
                    continue
                fut.add_done_callback(lambda f, out=out: _chain(out, f))

        if fork_safe():  # a thread would make this process unsafe to fork
            start()
            return outs
        self._starter = threading.Thread(target=start, daemon=True, name="nicert-pool-start")
        self._starter.start()
        return outs

    def pids(self) -> set[int]:
        """Process ids of the workers that answer a round of no-op tasks (starts them)."""
        return {f.result() for f in self.warming(delay=0.05)}

    def run(self, next_chunk: Callable[[], list[Member] | None], opts: Opts, emit: Emit,
            *, in_flight: int | None = None,
            cost: Callable[[], float | None] | None = None) -> None:
        """Certify chunks until ``next_chunk`` returns ``None`` (see :func:`drive`).

        Parameters
        ----------
        next_chunk : callable
        opts : Opts
        emit : callable
        in_flight : int, optional
            Default: two chunks per worker.
        cost : callable, optional
            Measured seconds per member so far (see :func:`drive`).

        Raises
        ------
        FamilySpecError
            If the pool is closed or in use by another call.
        """
        if self._closed:
            raise FamilySpecError("argument 'pool': the worker pool is closed")
        if not self._busy.acquire(blocking=False):
            raise FamilySpecError("argument 'pool': the worker pool is in use by another call")
        try:
            drive(self._pool, next_chunk, opts, emit, in_flight=in_flight or 2 * self._jobs,
                  cost=cost, retry_workers=self._jobs, first=self._jobs)
        finally:
            self._busy.release()

    def close(self) -> None:
        """Stop every worker."""
        if self._closed:
            return
        self._closed = True
        if self._starter is not None:  # a pool stopped while it starts would leave workers
            self._starter.join(timeout=START_WAIT_S)
        self._pool.stop()
        self._pool.join(timeout=10)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
