"""The ``auto`` back end: where the members go, decided from a measured pilot of this family.

Nothing is guessed from the machine's load. For a family worth a pool (more than
:data:`SMALL` pending members, and on a resume more than :data:`MIN_WORK_S` of work left by
the ``time_s`` of the rows already written), :func:`choose`

1. starts the worker pool without waiting for it: from the fork server at once (its
   start-up overlaps step 2), or, when this process runs one thread and forks its workers
   itself (:func:`~nicert.batch.worker.fork_safe`, milliseconds), after the first chunk
   here, so that they inherit what that chunk loaded;
2. certifies chunks in this process while the pool starts — the pilot here, which costs
   no time, since the rows it writes are real rows and the pool could not have run them
   sooner — and measures this process's seconds per member (wall clock, rows recorded),
   leaving out the first chunk, which pays the process's one-off costs (at least one more
   chunk is measured; with forked workers, which are up at once, exactly one, of about
   :data:`WORKER_PILOT_S` of work, as much as a worker's pilot chunk);
3. once every worker has answered (the pool's start-up, measured), gives each worker one
   chunk of about :data:`WORKER_PILOT_S` of work to warm it (a worker's first chunk pays its
   one-off costs, as this process's did; not measured, skipped when little is left), then
   one more chunk each — the workers' pilot, real rows again — and measures the workers'
   seconds per member (wall clock of the whole pilot over its
   members, everything included: pickling, the stacks' round trip, recording);
4. keeps the workers when they certify at least :data:`MIN_GAIN` times as fast as this
   process, and otherwise stops them and goes on here.

A loaded machine shows in both measurements, as it does in the run that follows; what the
pilot measured and why it chose is :attr:`Choice.reason`, printed in the run's summary.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from nicert.batch.member import Opts, Results
from nicert.batch.modelsets import Member
from nicert.batch.plan import FIRST_CHUNK, MAX_CHUNK, Planner, run_serial
from nicert.batch.pool import WorkerPool
from nicert.batch.worker import fork_safe

__all__ = ["MIN_GAIN", "MIN_WORK_S", "SMALL", "WORKER_PILOT_S", "Choice", "choose"]

#: Families with at most this many pending members run in this process (no pool).
SMALL = 64
#: A resumed run whose pending members take less than this many seconds here (by the
#: ``time_s`` of the rows already written) runs in this process: a pool would not pay off.
#: Measured (2026-12-22, ``nicert batch --resume``, 2 workers, mixed n = 10 family): with
#: 300 members left (1.2 s by the rows' ``time_s``, about 0.5 s of work) a pool and this
#: process tie (1.64-1.96 s against 1.72-2.07 s); with 130 left the pool lost (up to 1.81 s
#: against 1.30-1.44 s); with 1000 left (1.9 s by the rows) this process took 0.58x the fresh
#: run's rate where the fresh run's pool ran at 1.6x. (It was 2 s.)
MIN_WORK_S = 1.0
#: Seconds of work (at this process's measured cost) in each worker's pilot chunk.
WORKER_PILOT_S = 0.4
#: Seconds of work in a chunk certified here while the pool starts (small, so the switch to
#: the workers comes soon after they are up).
WAIT_CHUNK_S = 0.15
#: The workers must certify at least this many times as fast as this process to be kept.
MIN_GAIN = 1.15


@dataclass(frozen=True)
class Choice:
    """What :func:`choose` decided.

    Attributes
    ----------
    backend : {"serial", "processes"}
    reason : str
        What was measured, and why.
    pool : WorkerPool or None
        The started pool, for ``"processes"`` (the caller closes it).
    """

    backend: str
    reason: str
    pool: WorkerPool | None = None


def _ms(seconds: float) -> str:
    return f"{1e3 * seconds:.3g} ms"


def choose(planner: Planner, emit: Callable[[Results], None], opts: Opts, hard: Opts,
           blas_threads: int | None, jobs: int, *, resumed: int = 0) -> Choice:
    """Certify a pilot of the family here and on workers, then choose where the rest goes.

    Parameters
    ----------
    planner : Planner
        The pending members (its cost seeded from earlier rows on a resume).
    emit : callable
        Receives every finished chunk's rows (the pilots' rows are real rows).
    opts : Opts
        For chunks certified in this process.
    hard : Opts
        For chunks certified by workers (``limit="hard"``).
    blas_threads : int or None
        BLAS threads in this process.
    jobs : int
        Worker processes.
    resumed : int
        Rows already written (a resume): their cost seeded ``planner``.

    Returns
    -------
    Choice
    """
    left = planner.left()
    if jobs <= 1:
        return Choice("serial", "auto: one job")
    if left <= SMALL:
        return Choice("serial", f"auto: {left} members (at most {SMALL}: not worth workers)")
    prior = planner.cost
    seeded = ""
    if prior is not None and resumed:
        seeded = (f"resume: cost from the time_s of {planner.measured} rows already written "
                  f"({_ms(prior)} each); ")
        if prior * left < MIN_WORK_S:
            return Choice("serial", f"auto: {seeded}the {left} members left take about "
                                    f"{prior * left:.2g} s here (under {MIN_WORK_S:g} s: not "
                                    "worth a pool)")
    t0 = time.perf_counter()
    try:
        pool = WorkerPool(jobs=jobs, warm=False)
    except OSError as exc:  # no process can be started here (limits, a sandbox)
        return Choice("serial", f"auto: {seeded}no worker pool could be started "
                                f"({type(exc).__name__}: {exc})")
    try:
        return _pilots(planner, emit, opts, hard, blas_threads, pool, prior, seeded, t0)
    except BaseException:
        pool.close()
        raise


def _after(calls: int, then: Callable[[], bool] | None = None) -> Callable[[], bool]:
    """A stop test for :func:`~nicert.batch.plan.run_serial`: not before ``calls`` chunks,
    then ``then()`` (``None``: stop)."""
    seen = [0]

    def stop() -> bool:
        seen[0] += 1
        return seen[0] > calls and (then is None or then())

    return stop


def _pilots(planner: Planner, emit: Callable[[Results], None], opts: Opts, hard: Opts,
            blas_threads: int | None, pool: WorkerPool, prior: float | None, seeded: str,
            t0: float) -> Choice:
    total = planner.left()
    answered: list[float] = []
    pings: list[cf.Future[int]] = []

    def start() -> None:
        pings.extend(pool.warming())
        for f in pings:
            f.add_done_callback(lambda _f: answered.append(time.perf_counter()))

    def up() -> bool:
        return all(f.done() for f in pings)

    # 2. the pilot here, while the pool starts: a first chunk (it pays this process's
    # one-off costs: the first certify of a process loads and sets up more than later
    # ones), then chunks until the pool is up, at least one: those are measured. Workers
    # forked from this process (fork_safe) start after the first chunk, in milliseconds,
    # and inherit what it loaded; from the fork server they start at once, its start-up
    # overlapping the pilot here.
    forked = fork_safe()
    if not forked:
        start()
    size = FIRST_CHUNK if prior is None else max(1, math.ceil(WAIT_CHUNK_S / max(prior, 1e-6)))
    t = time.perf_counter()
    # the first chunk only pays the one-off costs (not measured): small, also on a resume,
    # since workers forked from here wait for it
    first = run_serial(planner, emit, opts, blas_threads, size=min(size, FIRST_CHUNK),
                       until=_after(1))
    first_s = time.perf_counter() - t
    if forked and planner.left():
        t0 = time.perf_counter()
        start()
        # forked workers are up in milliseconds, so one chunk is measured here: as much
        # work as a worker's pilot chunk (by the first chunk's cost, an over-estimate), so
        # that both sides are measured on stacks of about one size and over more than a
        # moment (16 members, 0.08 s, read 1.7-2.5x the steady cost here on a loaded
        # machine, and the workers were kept at 0.7-0.8x)
        est = first_s / max(1, first)
        size = max(size, math.ceil(WORKER_PILOT_S / max(est, 1e-6)))
    t = time.perf_counter()
    here = run_serial(planner, emit, opts, blas_threads, size=size, until=_after(1, up))
    here_s = time.perf_counter() - t
    if here:
        cost_here = here_s / here
        pilot_here = (f"pilot here {here} members at {_ms(cost_here)} each (after a first "
                      f"{first} at {_ms(first_s / first)}: one-off costs)")
    else:  # the family ended with the first chunk
        cost_here = first_s / max(1, first)
        pilot_here = f"pilot here {first} members at {_ms(cost_here)} each"
    if not planner.left():
        pool.close()
        return Choice("serial", f"auto: {seeded}{pilot_here}: the family was done before "
                                "the worker pool had started")
    failed = [f.exception() for f in pings if f.done() and f.exception() is not None]
    if failed:
        pool.close()
        return Choice("serial", f"auto: {seeded}{pilot_here}; the worker pool did not start "
                                f"({type(failed[0]).__name__}: {failed[0]})")
    for f in pings:  # waits only when the family ran out of chunks small enough to wait on
        f.result()
    startup = max(answered, default=time.perf_counter()) - t0

    # 3. the workers' pilot: one chunk a worker
    per = max(4, math.ceil(WORKER_PILOT_S / max(cost_here, 1e-6)))
    per = min(per, MAX_CHUNK, max(1, planner.left() // (2 * pool.jobs)))
    def one_round() -> Callable[[], list[Member] | None]:
        handed = [0]

        def feed() -> list[Member] | None:
            if handed[0] >= pool.jobs:
                return None
            handed[0] += 1
            return planner.next_chunk(per)

        return feed

    # a first round warms the workers (their first certify pays one-off costs, as this
    # process's first chunk did: seen 2x their later cost from the CLI); it is not measured,
    # its rows are real rows
    if planner.left() > 4 * per * pool.jobs:
        pool.run(one_round(), hard, emit, in_flight=pool.jobs, cost=lambda: planner.cost)
    t = time.perf_counter()
    before = planner.pos
    pool.run(one_round(), hard, emit, in_flight=pool.jobs, cost=lambda: planner.cost)
    workers_s = time.perf_counter() - t
    on_workers = planner.pos - before
    cost_workers = workers_s / max(1, on_workers)
    gain = cost_here / cost_workers if cost_workers > 0 else math.inf
    rest = planner.left()
    elapsed = time.perf_counter() - t0
    whole = (cost_here * total) / (elapsed + rest * cost_workers)
    measured = (f"{seeded}{pilot_here} while the pool started ({startup:.2g} s), the "
                f"workers' pilot {on_workers} members at {_ms(cost_workers)} each")
    if gain >= MIN_GAIN:
        return Choice("processes", f"auto: {pool.jobs} workers: {measured}; predicted "
                                   f"{gain:.2g}x this process from here on, {whole:.2g}x for "
                                   f"the run ({rest} members left)", pool)
    pool.close()
    return Choice("serial", f"auto: this process: {measured}: {gain:.2g}x, under the "
                            f"{MIN_GAIN:g}x the workers must beat ({rest} members left)")
