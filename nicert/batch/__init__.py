"""Batch certification of plant families: in this process, on local worker processes, or
on Dask; resumable.

:func:`certify_family` runs :func:`nicert.certify` on every member and returns a
:class:`BatchResult`: one :class:`ResultRow` per member and a :class:`FamilySummary` that
answers the family-level question of Theorem 2 — which single HIGS gain ``k_h`` is admissible
for every member (the smallest ``sup k_h = 1 / lambda_max(G(0))`` over the certified
members), which member limits it, and which members block a family certificate.

The package, one concept a module:

* :mod:`nicert.batch.member` — one member and one chunk certified where the work runs
  (certificate to row, soft ``SIGALRM`` limit, chunk-level certifier with fallback);
* :mod:`nicert.batch.files` — the results file's identity line, plant digests, certificate
  file names, the recorder that appends rows (``fsync`` per chunk);
* :mod:`nicert.batch.pool` — the ``processes`` back end on :class:`pebble.ProcessPool`
  (per-task hard limits, a retry on a fresh worker, crash isolation, worker restart) and
  :class:`WorkerPool`;
* :mod:`nicert.batch.worker` — how workers start (forked from the calling process while
  it runs one thread, else from a fork server) and how they die with the process that
  owns them;
* :mod:`nicert.batch.dask_backend` — the ``dask`` back end;
* :mod:`nicert.batch.plan` — chunks (stacks of members) sized from the measured cost per
  member, and the loop that certifies them in this process;
* :mod:`nicert.batch.auto` — the ``auto`` back end's choice, from a measured pilot of the
  family (here while the pool starts, then on the workers);
* :mod:`nicert.batch.run` — :func:`certify_family`: checks, resume, the run loop.

Back ends
---------
``"auto"`` (default)
    Small families (at most 64 pending members) run here. Otherwise the worker pool starts
    while members are certified here (the pilot here); once the workers are up each gets
    one chunk (the workers' pilot), and the workers are kept when they certified at least
    1.15 times as fast as this process, measured on this family (no load average). Both
    pilots write real rows. A resume seeds the cost per member from the ``time_s`` of the
    rows already written (chunks right-sized at once, and no pool for little work left).
    The run's ``backend_reason`` says what was measured (:mod:`nicert.batch.auto`).
``"serial"``
    In this process, with BLAS limited to one thread while a chunk runs. The per-member
    time limit uses ``SIGALRM`` (main thread only) and can only interrupt Python code.
``"processes"``
    ``jobs`` worker processes (default: all cores) of a pebble pool, one BLAS thread each,
    fed stacks of members (:mod:`nicert.batch.wire`) that each certifies with
    :func:`nicert.certify_many` (a stack that fails as a whole, hangs or kills its worker is
    certified again one member per task);
    a member past ``time_limit`` is interrupted in its worker, one hung in compiled code is
    killed (worker replaced) and retried once on a fresh worker, and one that kills its
    worker costs only its own row.
``"dask"``
    Chunks as tasks on a ``distributed`` cluster; with a time limit each Dask worker that
    may start processes runs them on its own pebble pool (a worker plugin), as above, and a
    daemonic one (plain ``dask worker``) in its threads with ``certify(time_limit=...)``
    checked between stages. Each row's ``limit`` says which ran.

Resuming
--------
With ``out="results.jsonl"`` the file starts with an identity line (family, parameters,
members digest, nicert version, tolerances, certifier) and every finished chunk's rows are
appended as JSON lines and flushed to disk (``flush`` + ``fsync``). With ``resume=True`` a
re-run checks the identity, drops a torn last line (a run killed while writing), and
certifies only the members without a row; a row is reused only if its ``plant_hash`` is the
digest of the member's plant. A run killed at any moment loses no recorded row and leaves no
duplicate or corrupt one.
"""

from __future__ import annotations

from nicert.batch.files import certificate_names, plant_digest
from nicert.batch.member import certify_member
from nicert.batch.pool import WorkerPool
from nicert.batch.results import (
    BatchResult,
    FamilySummary,
    Progress,
    ResultRow,
    read_results,
    read_results_file,
    summarize,
    write_csv,
    write_jsonl,
)
from nicert.batch.run import BACKENDS, certify_family
from nicert.errors import ResultsFileError, ResultsIdentityError

__all__ = [
    "BACKENDS",
    "BatchResult",
    "FamilySummary",
    "Progress",
    "ResultRow",
    "ResultsFileError",
    "ResultsIdentityError",
    "WorkerPool",
    "certificate_names",
    "certify_family",
    "certify_member",
    "plant_digest",
    "read_results",
    "read_results_file",
    "summarize",
    "write_csv",
    "write_jsonl",
]
