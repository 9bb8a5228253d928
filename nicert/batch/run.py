"""The run loop of a batch: check the options and the results file, choose the back end
(:mod:`nicert.batch.auto`), run the chunks (:mod:`nicert.batch.plan`), record every chunk,
and summarize."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from nicert.batch.auto import SMALL, choose
from nicert.batch.files import (
    Recorder,
    certificate_names,
    check_certificate_dir,
    check_identity,
    plant_digest,
    run_identity,
)
from nicert.batch.member import DEFAULT_FUNC, DEFAULT_STACKED, Opts, Results
from nicert.batch.modelsets import Member, as_members
from nicert.batch.plan import Planner, run_serial
from nicert.batch.pool import WorkerPool, default_jobs
from nicert.batch.results import (
    BatchResult,
    Progress,
    ResultRow,
    header_line,
    read_results_file,
    summarize,
)
from nicert.batch.worker import mp_context
from nicert.errors import FamilySpecError, ResultsFileError, ResultsIdentityError

__all__ = ["BACKENDS", "certify_family"]

BACKENDS = ("auto", "serial", "processes", "dask")

def _check_options(backend: str, jobs: int | None, chunk_size: int | None,
                   time_limit: float | None) -> None:
    if backend not in BACKENDS:
        raise FamilySpecError(f"argument 'backend': expected one of {BACKENDS}, got {backend!r}")
    for name, value in (("jobs", jobs), ("chunk_size", chunk_size)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                  or value < 1):
            raise FamilySpecError(f"argument {name!r}: need an integer >= 1, got {value!r}")
    if time_limit is not None and (isinstance(time_limit, bool)
                                   or not isinstance(time_limit, int | float)
                                   or not (0 < time_limit < math.inf)):
        raise FamilySpecError(f"argument 'time_limit': need a finite number of seconds > 0, "
                              f"or None for no limit; got {time_limit!r}")


def _resume_rows(out: Path, identity: dict[str, Any], members: Sequence[Member]
                 ) -> dict[str, ResultRow] | None:
    """Rows of ``out`` to keep; ``None`` when the file holds nothing (a torn first line)."""
    rf = read_results_file(out, repair=True)
    if rf.header is None and not rf.rows:
        return None
    check_identity(out, rf.header, identity)
    by_id = {m.id: m for m in members}
    existing: dict[str, ResultRow] = {}
    for r in rf.rows:
        m = by_id.get(r.id)
        if m is None:
            raise ResultsIdentityError(f"argument 'out': {str(out)!r} has a row for member "
                                       f"{r.id!r}, which is not in this family")
        want = "" if m.plant is None else plant_digest(m.plant)
        if r.plant_hash != want:
            raise ResultsIdentityError(
                f"argument 'out': {str(out)!r} has a row for member {r.id!r} computed for a "
                f"different plant (plant_hash {r.plant_hash[:12] or 'missing'}..., the member's "
                f"is {want[:12]}...)")
        existing[r.id] = r
    return existing


def certify_family(members: Iterable[Any], *, backend: str = "auto",
                   jobs: int | None = None, chunk_size: int | None = None,
                   time_limit: float | None = 60.0, out: str | Path | None = None,
                   resume: bool = False, certificates: str | Path | None = None,
                   progress: Callable[[Progress], None] | None = None,
                   scheduler: str | None = None, client: Any = None,
                   func: str | Callable[..., Any] = DEFAULT_FUNC,
                   stacked: str | Callable[..., Any] | None = "auto",
                   verify: bool = True, blas_threads: int | None = 1,
                   pool: WorkerPool | None = None, family: str | None = None,
                   family_params: dict[str, Any] | None = None) -> BatchResult:
    """Certify every member of a family; the family-wide admissible ``k_h``.

    Parameters
    ----------
    members : iterable
        Plants, ``(id, Plant)`` tuples, :class:`~nicert.batch.modelsets.Member` or
        :class:`~nicert.families.ParametricMember` objects (see
        :func:`~nicert.batch.modelsets.as_members`). Ids must be unique; at least one member.
    backend : {"auto", "processes", "serial", "dask"}
        Where members are certified (see :mod:`nicert.batch`). ``"auto"`` certifies a
        small family in this process, and otherwise keeps worker processes when a measured
        pilot of this family says they certify faster (:mod:`nicert.batch.auto`; with
        ``pool`` or ``scheduler`` / ``client`` it uses those).
    jobs : int, optional
        Worker processes (``processes``) or workers of a started ``LocalCluster``
        (``dask``); default: all cores.
    chunk_size : int, optional
        Members per task; default: sized from the measured cost per member (about
        half a second of work per chunk, at most 4096, and at least two chunks per worker
        left for balance, though not fewer than 16 members a chunk while that many are left).
    time_limit : float or None
        Seconds per member before it becomes a ``timeout`` row (``None``: no limit). Worker
        processes enforce it hard (a member past it is killed with its worker and retried
        once on a fresh one), this process softly (``SIGALRM``: Python code only), plain
        Dask workers cooperatively (``certify(time_limit=...)``); each row's ``limit`` says
        which ran.
    out : str or Path, optional
        JSON-lines file: an identity line, then the rows appended as each chunk finishes.
    resume : bool
        Continue ``out``: keep its rows and certify only members without one. Without it an
        existing non-empty ``out`` is an error; with it, ``out`` must come from the same
        family and options (:class:`~nicert.ResultsIdentityError` otherwise).
    certificates : str or Path, optional
        Directory for one certificate file per member (``<id>.json``, or a sanitized id
        plus a hash of the id; see :func:`nicert.batch.files.certificate_names`). Existing
        files are never overwritten, except those of pending members on a resume.
    progress : callable, optional
        Called with a :class:`Progress` after every chunk (in the calling thread).
    scheduler : str, optional
        Address of a Dask scheduler, e.g. ``"tcp://10.0.0.5:8786"`` (``dask`` back end).
    client : distributed.Client, optional
        An existing Dask client (``dask`` back end; takes precedence over ``scheduler``).
    func : callable or str
        The per-member certifier (default :func:`nicert.certify`). Worker processes need it
        importable: a module-level function or a ``"module:qualname"`` string.
    stacked : callable, str or None
        A chunk-level certifier ``plants -> list of NICertificate`` tried first on every
        chunk (``"auto"``: :func:`nicert.certify_many` when ``func`` is the default, else
        none). If it raises, or takes more than twice ``time_limit``, the chunk is certified
        again one member at a time with ``func``, so a misbehaving member still costs only
        its own row.
    verify : bool
        Re-check every certificate independently (:meth:`nicert.NICertificate.verify`).
    blas_threads : int or None
        BLAS / OpenMP threads while this process certifies a chunk (through
        ``threadpoolctl`` when it is installed; ``None`` leaves them alone). Worker processes
        always run with one thread.
    pool : WorkerPool, optional
        Running workers for the ``processes`` back end (``jobs`` is then the pool's size);
        they stay alive after the call.
    family : str, optional
        The spec the members came from, recorded in ``out``'s identity line.
    family_params : dict, optional
        The spec's parsed options (:func:`nicert.batch.modelsets.parse_spec`), compared on resume.

    Returns
    -------
    BatchResult
        Rows in member order (resumed and new), the :class:`FamilySummary`, and the back
        end and chunk size used.

    Raises
    ------
    FamilySpecError
        For an unknown back end, bad options, an empty family, duplicate member ids, or
        member ids that would share a certificate file.
    ResultsFileError
        If ``out`` exists and is not empty without ``resume``, or holds a corrupt row, or
        ``certificates`` already holds a file this run would write.
    ResultsIdentityError
        If ``resume`` meets a results file of another family, nicert version, tolerances or
        certifier, or a row computed for a different plant.

    References
    ----------
    Lemma 1 (what a certificate proves) and Theorem 2 (``k_h G(0) < 1``) of the paper.
    """
    _check_options(backend, jobs, chunk_size, time_limit)
    mems = as_members(members)
    if not mems:
        raise FamilySpecError("argument 'members': the family is empty (nothing to certify)")
    if stacked == "auto":
        stacked = DEFAULT_STACKED if func == DEFAULT_FUNC else None
    n_jobs = pool.jobs if pool is not None else (jobs or default_jobs())
    identity = run_identity(mems, family=family, family_params=family_params, func=func,
                            stacked=stacked, verify=verify)
    out_path = None if out is None else Path(out)
    if out_path is not None and out_path.is_dir():
        raise ResultsFileError(f"argument 'out': {str(out_path)!r} is a directory")
    started: WorkerPool | None = None
    if backend == "processes" and pool is None:
        # workers start (fork server imports, forks) while the results file is read and
        # the run set up: pebble would start them inside the first chunk's schedule
        started = WorkerPool(jobs=n_jobs, warm=False)
        started.warming()
    recorder: Recorder | None = None
    try:
        existing: dict[str, ResultRow] = {}
        resuming = False
        if out_path is not None and out_path.exists() and out_path.stat().st_size > 0:
            if not resume:
                raise ResultsFileError(f"argument 'out': results file {str(out_path)!r} "
                                       "exists; resume it (resume=True, --resume) or choose "
                                       "another file")
            kept = _resume_rows(out_path, identity, mems)
            resuming = kept is not None
            existing = kept or {}
        pending = [m for m in mems if m.id not in existing]
        resumed = len(mems) - len(pending)
        if _may_start_workers(backend, n_jobs, len(pending), pool, scheduler, client):
            mp_context()  # a fork server needed (threads here) imports while this process pilots
        cert_dir = None if certificates is None else Path(certificates)
        names = certificate_names(m.id for m in mems) if cert_dir is not None else {}
        if cert_dir is not None:
            check_certificate_dir(cert_dir, names, pending, resume=resuming)

        why = "chosen by the caller"
        if backend == "auto":
            if pool is not None:
                backend, why = "processes", "auto: a worker pool was given"
            elif scheduler or client is not None:
                backend, why = "dask", "auto: a Dask scheduler or client was given"
        workers = 1 if backend == "serial" else n_jobs
        planner = Planner(pending, chunk_size=chunk_size, workers=workers)
        planner.seed(existing.values())  # a resume sizes its chunks from the rows' time_s
        new: dict[str, ResultRow] = {}
        recorder = Recorder(out_path, header_line(identity), cert_dir, names,
                            replace=resuming)
        t0 = time.perf_counter()
        counts = {"ni": 0, "not_ni": 0, "inconclusive": 0}

        def emit(results: Results) -> None:
            assert recorder is not None
            recorder.record(results)
            planner.observe(results)
            for row, _ in results:
                new[row.id] = row
                counts[row.status] = counts.get(row.status, 0) + 1
            if progress is not None:
                progress(Progress(done=len(new), total=len(pending), resumed=resumed,
                                  elapsed_s=time.perf_counter() - t0, counts=dict(counts)))

        opts = Opts(func=func, stacked=stacked, verify=verify, time_limit=time_limit,
                    keep=cert_dir is not None)
        hard = replace(opts, limit="hard")
        if backend == "auto":
            if not pending:
                backend, why = "serial", "auto: nothing left to certify"
            else:
                choice = choose(planner, emit, opts, hard, blas_threads, n_jobs,
                                resumed=resumed)
                backend, why, started = choice.backend, choice.reason, choice.pool
            planner.workers = 1 if backend == "serial" else n_jobs
        if planner.left():
            if backend == "serial":
                run_serial(planner, emit, opts, blas_threads)
            elif backend == "processes":
                run_on = pool if pool is not None else started
                assert run_on is not None
                run_on.run(planner.next_chunk, hard, emit, cost=lambda: planner.cost)
            else:
                from nicert.batch.dask_backend import run_dask

                run_dask(planner.next_chunk, emit, jobs=n_jobs, scheduler=scheduler,
                         client=client, opts=opts)
    finally:
        if started is not None:
            started.close()
        if recorder is not None:
            recorder.close()
    elapsed = time.perf_counter() - t0
    rows = tuple(existing.get(m.id) or new[m.id] for m in mems)
    return BatchResult(rows=rows, summary=summarize(rows, elapsed_s=elapsed, new_rows=len(new)),
                       out=out_path, resumed=resumed, backend=backend,
                       chunk_cost_s=planner.cost, backend_reason=why)


def _may_start_workers(backend: str, jobs: int, members: int, pool: WorkerPool | None,
                       scheduler: str | None, client: Any) -> bool:
    """Whether this run may start local worker processes (then their fork server, if they
    need one, is started at once, so that its imports overlap the pilot here)."""
    if pool is not None or jobs <= 1:
        return False
    if backend == "processes":
        return True
    return backend == "auto" and not (scheduler or client is not None) and members > SMALL
