"""How the pending members are cut into chunks (stacks), and the loop that certifies them
in this process.

A chunk is a stack of members handed to one certifier call (:func:`nicert.certify_many`
in this process or in a worker, the stack travelling in the format of
:mod:`nicert.batch.wire`). Its size follows the measured cost per member: about
:data:`CHUNK_SECONDS` of work, so that per-task overhead is negligible and stacks are large
enough for a stacked checker, yet progress, balance and a kill lose little.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from nicert.batch.member import Opts, Results, run_chunk
from nicert.batch.modelsets import Member
from nicert.batch.results import ResultRow

__all__ = ["CHUNK_SECONDS", "FIRST_CHUNK", "MAX_CHUNK", "MIN_TAIL", "Planner", "blas_limit",
           "row_cost", "run_serial"]

#: Seconds of work a chunk should hold once the cost per member is known: long enough that
#: per-task overhead (pickling, scheduling: about a millisecond) is negligible, short enough
#: that progress, load balance and a kill lose little.
CHUNK_SECONDS = 0.5
#: Members in a chunk before any cost is measured.
FIRST_CHUNK = 16
#: Largest chunk.
MAX_CHUNK = 4096
#: Smallest chunk the balance rule cuts the tail into (unless fewer members are left): a
#: stack pays a fixed cost per call (measured at n = 10 on the mixed family: a stack of one
#: costs about twice a member of a stack of 64, one of 16 within 10 to 30 percent of it), so
#: the last members go in stacks of this size rather than of one or two.
MIN_TAIL = FIRST_CHUNK


def row_cost(rows: Iterable[ResultRow]) -> tuple[float, int]:
    """Seconds and count of the rows that carry a measured time (``time_s > 0``).

    Error rows of members that never ran (``malformed``, a killed worker's ``timeout``)
    carry ``0`` and say nothing about the cost of a member, so they are left out.

    Parameters
    ----------
    rows : iterable of ResultRow
    """
    spent = 0.0
    count = 0
    for r in rows:
        if r.time_s > 0 and math.isfinite(r.time_s):
            spent += r.time_s
            count += 1
    return spent, count


class Planner:
    """Hands out chunks of the pending members, sized from the measured cost per member.

    Parameters
    ----------
    pending : sequence of Member
    chunk_size : int or None
        A fixed size (``None``: sized from the cost).
    workers : int
        Workers that share the rest (at least two chunks each are kept for balance, in
        chunks of at least :data:`MIN_TAIL` members while that many are left).
    """

    def __init__(self, pending: Sequence[Member], *, chunk_size: int | None,
                 workers: int) -> None:
        self.todo = pending
        self.pos = 0
        self.fixed = chunk_size
        self.workers = max(1, workers)
        self.spent = 0.0
        self.measured = 0

    def observe(self, results: Results) -> None:
        """Count the time of finished rows into the cost per member.

        Parameters
        ----------
        results : list of (ResultRow, str or None)
        """
        spent, count = row_cost(row for row, _ in results)
        self.spent += spent
        self.measured += count

    def seed(self, rows: Iterable[ResultRow]) -> None:
        """Start from the cost measured by earlier rows (a resumed run's results file).

        Parameters
        ----------
        rows : iterable of ResultRow
        """
        spent, count = row_cost(rows)
        self.spent += spent
        self.measured += count

    @property
    def cost(self) -> float | None:
        """Seconds per member so far (``None`` before any row)."""
        return self.spent / self.measured if self.measured else None

    def size(self) -> int:
        """Members of the next chunk."""
        if self.fixed is not None:
            return self.fixed
        left = len(self.todo) - self.pos
        cost = self.cost
        base = FIRST_CHUNK if cost is None else math.ceil(CHUNK_SECONDS / max(cost, 1e-6))
        balance = math.ceil(left / (2 * self.workers)) if self.workers > 1 else left
        return max(1, min(base, max(balance, min(MIN_TAIL, left)), MAX_CHUNK))

    def next_chunk(self, size: int | None = None) -> list[Member] | None:
        """The next chunk (``None`` when every member was handed out).

        Parameters
        ----------
        size : int, optional
            At most this many members (default :meth:`size`).
        """
        if self.pos >= len(self.todo):
            return None
        n = self.size() if size is None else max(1, min(size, self.size()))
        chunk = list(self.todo[self.pos:self.pos + n])
        self.pos += len(chunk)
        return chunk

    def left(self) -> int:
        """Members not handed out yet."""
        return len(self.todo) - self.pos


def blas_limit(threads: int | None) -> contextlib.AbstractContextManager[Any]:
    """Limit BLAS / OpenMP threads of this process (``threadpoolctl``, when installed).

    Parameters
    ----------
    threads : int or None
        ``None`` leaves them alone.
    """
    if threads is None:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: without it the process keeps its BLAS threads
        return contextlib.nullcontext()
    return threadpool_limits(limits=threads)


def run_serial(planner: Planner, emit: Callable[[Results], None], opts: Opts,
               blas_threads: int | None, *, until: Callable[[], bool] | None = None,
               size: int | None = None) -> int:
    """Certify chunks in this process; returns the members certified.

    Parameters
    ----------
    planner : Planner
    emit : callable
        Receives each chunk's rows.
    opts : Opts
    blas_threads : int or None
        BLAS threads while a chunk runs (:func:`blas_limit`).
    until : callable, optional
        Checked before every chunk: stop once it returns ``True`` (``auto``: the worker
        pool has started).
    size : int, optional
        At most this many members a chunk (small chunks react to ``until`` soon).
    """
    done = 0
    while until is None or not until():
        chunk = planner.next_chunk(size)
        if chunk is None:
            break
        with blas_limit(blas_threads):
            results = run_chunk(chunk, opts)
        done += len(chunk)
        emit(results)
    return done
