"""Batch certification of plant families: serial, local processes, or Dask; resumable.

:func:`certify_family` runs :func:`nicert.certify` on every member and returns a
:class:`BatchResult`: one :class:`ResultRow` per member and a :class:`FamilySummary` that
answers the family-level question of Theorem 2 — which single HIGS gain ``k_h`` is admissible
for every member (the smallest ``sup k_h = 1 / lambda_max(G(0))`` over the certified
members), which member limits it, and which members block a family certificate.

Back ends
---------
``"serial"``
    In this process, with BLAS limited to one thread while a chunk runs (``threadpoolctl``,
    when installed: small dense problems are several times faster that way). The
    per-member time limit uses ``SIGALRM`` (main thread only) and can only interrupt Python
    code, not a long call inside a compiled solver.
``"processes"`` (default)
    ``jobs`` worker processes (default: all cores), each started with one BLAS / OpenMP
    thread (``OMP_NUM_THREADS=1`` etc. in its environment). Each worker is supervised by a
    thread of this process: a member that runs past ``time_limit`` gets a soft ``SIGALRM``
    inside the worker, and if it still has not returned after a grace period the worker is
    killed (``SIGKILL``) and replaced, the member becomes a ``timeout`` row, and the rest of
    the chunk goes on in the new worker. A worker that dies (segfault, out of memory) costs
    only the member it was running (``worker_crash`` row).
``"dask"``
    Chunks are tasks on a ``distributed`` cluster: an existing scheduler (``scheduler=
    "tcp://host:port"``), an existing ``client``, or a ``LocalCluster`` started for the run.
    With a ``time_limit`` each Dask worker thread runs its chunks in a supervised child
    process exactly as above (so a hung member is killed, not leaked); with
    ``time_limit=None`` the chunks run in the Dask worker threads directly.

Work is sent in chunks (``chunk_size``; by default about four chunks per worker, at most 64
members each) so that per-task overhead does not dominate small plants. Each chunk goes first
to :func:`nicert.certify_many`, which certifies same-size plants on stacked arrays (and the
plants it cannot settle one by one); if that call raises, hangs past twice the time limit or
kills its worker, the chunk is certified again member by member with :func:`nicert.certify`,
so the per-member guarantees above hold either way.

Resuming
--------
With ``out="results.jsonl"`` every finished chunk's rows are appended to the file as JSON
lines and flushed to disk (``flush`` + ``fsync``) before the next chunk is recorded. With
``resume=True`` a re-run reads the rows already there, drops a torn last line (a run killed
while writing; the file is truncated to its last complete line), and certifies only the
members whose id has no row. Rows are whole lines written by this process only, so a run
killed at any moment loses no recorded row and leaves no duplicate or corrupt one.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import io
import math
import os
import pickle
import queue
import select
import signal
import struct
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from nicert.errors import FamilySpecError
from nicert.modelsets import Member, as_members
from nicert.results import (
    BatchResult,
    FamilySummary,
    Progress,
    ResultRow,
    ResultsFileError,
    read_results,
    summarize,
    write_csv,
    write_jsonl,
)

__all__ = [
    "BACKENDS",
    "BatchResult",
    "FamilySummary",
    "Progress",
    "ResultRow",
    "ResultsFileError",
    "WorkerPool",
    "certify_family",
    "certify_member",
    "read_results",
    "summarize",
    "write_csv",
    "write_jsonl",
]

BACKENDS = ("serial", "processes", "dask")

#: Environment of worker processes: one BLAS / OpenMP thread each.
SINGLE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "RAYON_NUM_THREADS": "1",
}

DEFAULT_FUNC = "nicert:certify"
DEFAULT_STACKED = "nicert:certify_many"


# ----------------------------------------------------------------- one member
class _MemberTimeout(BaseException):
    """Raised by the ``SIGALRM`` handler (a BaseException: certifiers' ``except Exception``
    blocks must not swallow it)."""


def _on_alarm(signum: int, frame: Any) -> None:
    raise _MemberTimeout


def _resolve(func: str | Callable[..., Any]) -> Callable[..., Any]:
    if callable(func):
        return func
    module, _, qual = func.partition(":")
    obj: Any = importlib.import_module(module)
    for part in qual.split("."):
        obj = getattr(obj, part)
    if not callable(obj):
        raise FamilySpecError(f"certifier {func!r} is not callable")
    return obj


def _error_row(member: Member, error: str, reason: str, elapsed: float = 0.0) -> ResultRow:
    plant = member.plant
    return ResultRow(id=member.id, status="inconclusive", reason=reason, error=error,
                     n_states=None if plant is None else plant.n_states,
                     n_io=None if plant is None else plant.n_io, time_s=elapsed,
                     params=dict(member.params), name="" if plant is None else plant.name)


def _finite_dict(d: Mapping[str, Any]) -> dict[str, float]:
    out: dict[str, float] = {}
    for k, v in d.items():
        try:
            out[str(k)] = float(v)
        except (TypeError, ValueError):
            continue
    return out


@contextlib.contextmanager
def _alarm(seconds: float | None) -> Iterator[None]:
    """Raise :class:`_MemberTimeout` after ``seconds`` (main thread with ``setitimer`` only)."""
    limit = 0.0 if seconds is None else float(seconds)
    if not (limit > 0 and threading.current_thread() is threading.main_thread()
            and hasattr(signal, "setitimer")):
        yield
        return
    old = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, limit)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def certify_member(member: Member, *, func: str | Callable[..., Any] = DEFAULT_FUNC,
                   verify: bool = True, time_limit: float | None = None,
                   keep_certificate: bool = False) -> tuple[ResultRow, str | None]:
    """Certify one member and summarize the certificate as a row; never raises.

    Parameters
    ----------
    member : Member
    func : callable or str
        The certifier, ``plant -> NICertificate`` (default :func:`nicert.certify`); a string
        ``"module:qualname"`` is imported.
    verify : bool
        Re-check every ``ni`` / ``not_ni`` certificate with
        :meth:`~nicert.NICertificate.verify`; one that fails becomes an ``unverified``
        inconclusive row.
    time_limit : float or None
        Seconds; enforced with ``SIGALRM`` when called in the main thread (Python code only).
    keep_certificate : bool
        Also return the certificate as JSON.

    Returns
    -------
    ResultRow
    str or None
        The certificate JSON (``keep_certificate=True`` and a certificate was made).
    """
    if member.plant is None:
        return _error_row(member, "malformed", member.error or "no plant"), None
    plant = member.plant
    t0 = time.perf_counter()
    try:
        with _alarm(time_limit):
            cert = _resolve(func)(plant)
            report = cert.verify() if verify and str(cert.status) in ("ni", "not_ni") else None
    except _MemberTimeout:
        elapsed = time.perf_counter() - t0
        return _error_row(member, "timeout", f"no answer within the time limit of "
                                             f"{time_limit:g} s", elapsed), None
    except Exception as exc:
        elapsed = time.perf_counter() - t0
        return _error_row(member, "exception", f"{type(exc).__name__}: {exc}", elapsed), None
    elapsed = time.perf_counter() - t0
    return _finish_row(member, cert, report, elapsed, keep_certificate)


def _finish_row(member: Member, cert: Any, report: Any, elapsed: float, keep: bool,
                G0: Any = None) -> tuple[ResultRow, str | None]:
    try:
        row = _row_from_certificate(member, cert, report, elapsed, G0)
        text = cert.to_json() if keep else None
    except Exception as exc:  # a certifier that returned something else
        return _error_row(member, "exception",
                          f"{type(exc).__name__} while reading the certificate: {exc}",
                          elapsed), None
    return row, text


def _dc_gains(plants: Sequence[Any]) -> list[Any]:
    """``G(0) = D - C A^{-1} B`` of each plant, one stacked solve per size.

    Only for plants whose ``A`` is known to be invertible (certified NI: Lemma 1 includes
    ``det A != 0``); ``None`` where the stacked solve fails, so the caller falls back to
    :meth:`nicert.Plant.dc_gain`.
    """
    out: list[Any] = [None] * len(plants)
    groups: dict[tuple[int, int], list[int]] = {}
    for i, p in enumerate(plants):
        groups.setdefault((p.n_states, p.n_io), []).append(i)
    for idx in groups.values():
        try:
            X = np.linalg.solve(np.stack([plants[i].A for i in idx]),
                                np.stack([plants[i].B for i in idx]))
        except np.linalg.LinAlgError:  # some A is singular: one at a time
            continue
        for j, i in enumerate(idx):
            G0 = plants[i].D - plants[i].C @ X[j]
            if np.all(np.isfinite(G0)):
                out[i] = G0
    return out


def _row_from_certificate(member: Member, cert: Any, report: Any, elapsed: float,
                          G0: Any = None) -> ResultRow:
    plant = member.plant
    assert plant is not None
    status = str(cert.status)
    if status not in ("ni", "not_ni", "inconclusive"):
        raise TypeError(f"unknown certificate status {status!r}")
    error = ""
    verified = None if report is None else bool(report.passed)
    witness = None
    if cert.witness is not None:
        witness = asdict(cert.witness)
    if status == "ni":
        reason = f"Y found by route {cert.route!r}" + (", verified" if verified else "")
    elif status == "not_ni":
        w = cert.witness
        reason = (f"{w.kind} witness: {w.detail}" if w is not None else cert.message)
    else:
        reason = cert.message
    if verified is False:
        fails = ", ".join(c.name for c in report.failures())
        reason = f"{status} certificate failed its independent re-check ({fails})"
        status = "inconclusive"
        error = "unverified"
    g0: list[list[float]] | None = None
    g0_max: float | None = None
    kh: float | None = None
    try:
        if G0 is None:
            with warnings.catch_warnings():  # a singular A gives g0 = None, not a warning
                warnings.simplefilter("ignore")
                G0 = plant.dc_gain()
        G0 = np.asarray(G0, dtype=float)
        g0 = G0.tolist()
        g0_max = (float(G0[0, 0]) if G0.shape == (1, 1)
                  else float(np.max(np.linalg.eigvalsh(0.5 * (G0 + G0.T)))))
    except (ZeroDivisionError, np.linalg.LinAlgError):
        pass
    if status == "ni" and g0_max is not None:
        if np.any(plant.D != 0):
            reason += "; no k_h: Theorem 2 needs D = 0"
        else:
            kh = math.inf if g0_max <= 0 else 1.0 / g0_max
    return ResultRow(id=member.id, status=status, reason=reason, error=error, route=cert.route,
                     verified=verified, witness=witness, margins=_finite_dict(cert.margins),
                     residuals=_finite_dict(cert.residuals), g0=g0, g0_max_eig=g0_max,
                     kh_sup=kh, n_states=plant.n_states, n_io=plant.n_io, time_s=elapsed,
                     params=dict(member.params), name=plant.name)


def _safe_name(member_id: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_.=+" else "_" for c in member_id)
    return keep.lstrip(".") or "member"


class _Recorder:
    """Appends finished chunks to the results file and writes certificates (main thread)."""

    def __init__(self, out: Path | None, certificates: Path | None) -> None:
        self.out = out
        self.certificates = certificates
        self.fh: io.BufferedWriter | None = None
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
            self.fh = out.open("ab")
        if certificates is not None:
            certificates.mkdir(parents=True, exist_ok=True)

    def record(self, results: Sequence[tuple[ResultRow, str | None]]) -> None:
        if self.certificates is not None:
            for row, text in results:
                if text is None:
                    continue
                target = self.certificates / f"{_safe_name(row.id)}.json"
                tmp = target.with_suffix(".json.tmp")
                tmp.write_text(text)
                os.replace(tmp, target)
        if self.fh is not None:
            payload = "".join(r.to_json() + "\n" for r, _ in results).encode("utf-8")
            self.fh.write(payload)
            self.fh.flush()
            os.fsync(self.fh.fileno())

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()
            self.fh = None


# ------------------------------------------------------- worker process protocol
_HEADER = struct.Struct("!Q")


def _send(fh: Any, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fh.write(_HEADER.pack(len(data)) + data)
    fh.flush()


def _recv_blocking(fh: Any) -> Any:
    head = fh.read(_HEADER.size)
    if len(head) < _HEADER.size:
        raise EOFError
    (size,) = _HEADER.unpack(head)
    data = fh.read(size)
    if len(data) < size:
        raise EOFError
    return pickle.loads(data)


@dataclass(frozen=True)
class _Opts:
    """What every chunk needs to know (picklable: it travels to workers)."""

    func: str | Callable[..., Any] = DEFAULT_FUNC
    stacked: str | Callable[..., Any] | None = None
    verify: bool = True
    time_limit: float | None = None
    keep: bool = False

    @property
    def stacked_budget(self) -> float | None:
        """Seconds the chunk-level certifier may take before the chunk goes one by one."""
        return None if self.time_limit is None else 2.0 * self.time_limit


Results = list[tuple[ResultRow, str | None]]


def _stacked_results(members: Sequence[Member], opts: _Opts) -> Results | None:
    """Certify a chunk with the chunk-level certifier; ``None`` if that fails as a whole.

    The chunk's time is shared equally among its members (plus each one's verification).
    """
    assert opts.stacked is not None
    valid = [m for m in members if m.plant is not None]
    if not valid:
        return None
    t0 = time.perf_counter()
    try:
        with _alarm(opts.stacked_budget):
            certs = list(_resolve(opts.stacked)([m.plant for m in valid]))
    except (_MemberTimeout, Exception):
        return None
    if len(certs) != len(valid):
        return None
    share = (time.perf_counter() - t0) / len(valid)
    reports: list[Any] | None = None
    if opts.verify:
        try:
            with _alarm(opts.stacked_budget):
                from nicert.certify import verify_many

                reports = list(verify_many(certs))
        except (_MemberTimeout, Exception):
            reports = None  # fall back to one verification per member below
    ni = [getattr(c, "status", None) is not None and str(c.status) == "ni" for c in certs]
    gains = _dc_gains([m.plant for m, ok in zip(valid, ni, strict=True) if ok])
    by_id: dict[str, tuple[ResultRow, str | None]] = {}
    g_iter = iter(gains)
    for j, (m, cert, ok) in enumerate(zip(valid, certs, ni, strict=True)):
        G0 = next(g_iter) if ok else None
        t1 = time.perf_counter()
        try:
            if not (opts.verify and str(cert.status) in ("ni", "not_ni")):
                report = None
            elif reports is not None:
                report = reports[j]  # already re-checked, in a stack
            else:
                with _alarm(opts.time_limit):
                    report = cert.verify()
        except _MemberTimeout:
            by_id[m.id] = (_error_row(m, "timeout", "verification exceeded the time limit of "
                                                    f"{opts.time_limit:g} s", share), None)
            continue
        except Exception as exc:
            by_id[m.id] = (_error_row(m, "exception", f"{type(exc).__name__}: {exc}", share),
                           None)
            continue
        by_id[m.id] = _finish_row(m, cert, report, share + time.perf_counter() - t1, opts.keep,
                                  G0)
    return [by_id[m.id] if m.plant is not None
            else (_error_row(m, "malformed", m.error or "no plant"), None) for m in members]


def _run_chunk_here(members: Sequence[Member], opts: _Opts) -> Results:
    """A chunk in this process: chunk-level certifier first, then one member at a time."""
    if opts.stacked is not None:
        res = _stacked_results(members, opts)
        if res is not None:
            return res
    fn = _resolve(opts.func)
    return [certify_member(m, func=fn, verify=opts.verify, time_limit=opts.time_limit,
                           keep_certificate=opts.keep) for m in members]


def _worker_main() -> None:
    """Loop of a worker process: read ``(options, members, allow_stacked)``, send rows back.

    With a chunk-level certifier the worker first announces ``("stacked", budget)`` and
    answers the whole chunk with one ``("rows", ...)`` message, or announces
    ``("unstacked",)`` and falls back to one ``("row", i, ...)`` message per member. Messages
    are length-prefixed pickles on the original stdout; the worker's own stdout is
    redirected to stderr so stray prints cannot corrupt the stream. It exits at end of input
    (its supervisor closed the pipe or died).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the supervisor decides when to stop
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    inp = sys.stdin.buffer
    _send(out, ("ready", os.getpid()))
    while True:
        try:
            msg = _recv_blocking(inp)
        except EOFError:
            return
        opts, members, allow_stacked = msg
        if allow_stacked and opts.stacked is not None:
            _send(out, ("stacked", opts.stacked_budget))
            res = _stacked_results(members, opts)
            if res is not None:
                _send(out, ("rows", res))
                _send(out, ("done", len(members)))
                continue
            _send(out, ("unstacked",))
        fn = _resolve(opts.func)
        for i, member in enumerate(members):
            row, text = certify_member(member, func=fn, verify=opts.verify,
                                       time_limit=opts.time_limit, keep_certificate=opts.keep)
            _send(out, ("row", i, row, text))
        _send(out, ("done", len(members)))


class _WorkerDiedError(Exception):
    pass


class _AbortedError(Exception):
    pass


class _Supervisor:
    """One worker process and the logic that enforces the per-member time limit.

    Used by one thread at a time.
    """

    STARTUP_TIMEOUT = 300.0

    def __init__(self, *, grace: float = 2.0) -> None:
        self.proc: subprocess.Popen[bytes] | None = None
        self.buf = bytearray()
        self.grace = grace
        self.aborted = False

    def abort(self) -> None:
        """Stop for good (from another thread): kill the worker, start no other."""
        self.aborted = True
        self.kill()

    # -- process management
    def _start(self) -> None:
        env = dict(os.environ)
        env.update(SINGLE_THREAD_ENV)
        path = [os.getcwd() if p == "" else p for p in sys.path]
        env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(path))
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "from nicert.batch import _worker_main; _worker_main()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=None if os.environ.get("NICERT_WORKER_STDERR") else subprocess.DEVNULL,
            env=env, close_fds=True)
        self.buf = bytearray()
        msg = self._recv(self.STARTUP_TIMEOUT)
        if msg is None or msg[0] != "ready":
            self.kill()
            raise _WorkerDiedError("worker process did not start")

    def kill(self) -> None:
        proc, self.proc = self.proc, None
        if proc is None:
            return
        with contextlib.suppress(OSError):
            proc.kill()
        for fh in (proc.stdin, proc.stdout):
            try:
                if fh is not None:
                    fh.close()
            except OSError:
                pass
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=10)

    def close(self) -> None:
        """Stop the worker (end of input, then kill if it does not exit)."""
        proc = self.proc
        if proc is None:
            return
        try:
            if proc.stdin is not None:
                proc.stdin.close()
            proc.wait(timeout=2)
        except (OSError, subprocess.TimeoutExpired):
            pass
        self.kill()

    def _recv(self, timeout: float | None) -> Any:
        """Next message, ``None`` on timeout; raises :class:`_WorkerDiedError` at end of file."""
        assert self.proc is not None and self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            if len(self.buf) >= _HEADER.size:
                (size,) = _HEADER.unpack_from(self.buf)
                if len(self.buf) >= _HEADER.size + size:
                    data = bytes(self.buf[_HEADER.size:_HEADER.size + size])
                    del self.buf[:_HEADER.size + size]
                    return pickle.loads(data)
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([fd], [], [], wait)
            if not ready:
                return None
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                raise _WorkerDiedError("worker process exited")
            self.buf.extend(chunk)

    # -- work
    def run_chunk(self, members: Sequence[Member], opts: _Opts) -> Results:
        """Certify ``members`` in the worker; a hang or crash costs only that member.

        If the chunk-level certifier hangs or kills the worker, the chunk is sent again to
        a fresh worker to be certified one member at a time.
        """
        results: Results = []
        todo = list(members)
        limit = opts.time_limit
        hard = None if limit is None else limit + max(self.grace, 0.5 * limit)
        allow_stacked = opts.stacked is not None
        while todo:
            if self.aborted:
                raise _AbortedError
            if self.proc is None:
                self._start()
            assert self.proc is not None and self.proc.stdin is not None
            try:
                _send(self.proc.stdin, (opts, todo, allow_stacked))
            except (BrokenPipeError, OSError):
                self.kill()
                if allow_stacked:
                    allow_stacked = False
                    continue
                results.append((_error_row(todo[0], "worker_crash",
                                           "the worker process died"), None))
                todo = todo[1:]
                continue
            got = 0
            stacked_phase = False
            t_member = time.perf_counter()
            try:
                while True:
                    if stacked_phase:
                        budget = opts.stacked_budget
                        wait = None if budget is None else budget + max(self.grace, 0.5 * budget)
                    else:
                        wait = hard
                    msg = self._recv(wait)
                    if msg is None:  # past the hard limit: kill and replace the worker
                        self.kill()
                        if stacked_phase:
                            allow_stacked = False  # again, one member at a time
                            break
                        elapsed = time.perf_counter() - t_member
                        results.append((_error_row(
                            todo[got], "timeout",
                            f"no answer within the time limit of {limit:g} s "
                            "(worker killed)", elapsed), None))
                        got += 1
                        break
                    kind = msg[0]
                    if kind == "stacked":
                        stacked_phase = True
                    elif kind == "unstacked":
                        stacked_phase = False
                        allow_stacked = False
                        t_member = time.perf_counter()
                    elif kind == "rows":
                        results.extend(msg[1])
                        got = len(todo)
                        stacked_phase = False
                    elif kind == "row":
                        results.append((msg[2], msg[3]))
                        got += 1
                        t_member = time.perf_counter()
                    elif kind == "done":
                        break
            except _WorkerDiedError:
                self.kill()
                if self.aborted:
                    raise _AbortedError from None
                if stacked_phase:
                    allow_stacked = False
                elif got < len(todo):
                    results.append((_error_row(todo[got], "worker_crash",
                                               "the worker process died while certifying "
                                               "this member"), None))
                    got += 1
            todo = todo[got:]
        return results


# ------------------------------------------------------------------ back ends
def _chunks(items: Sequence[Member], size: int) -> Iterator[list[Member]]:
    for i in range(0, len(items), size):
        yield list(items[i:i + size])


def _default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


Emit = Callable[[list[tuple[ResultRow, str | None]]], None]


def _blas_limit(threads: int | None) -> contextlib.AbstractContextManager[Any]:
    """Limit BLAS / OpenMP threads of this process (``threadpoolctl``, when installed).

    Small plants are several times faster with one BLAS thread than with a pool that
    fights for the cores.
    """
    if threads is None:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: without it the process keeps its BLAS threads
        return contextlib.nullcontext()
    return threadpool_limits(limits=threads)


def _run_serial(chunks: Iterable[list[Member]], emit: Emit, *, opts: _Opts,
                blas_threads: int | None) -> None:
    stacked: Callable[..., Any] | None = None
    if opts.stacked is not None:
        try:
            stacked = _resolve(opts.stacked)
        except (ImportError, AttributeError, FamilySpecError):  # then one member at a time
            stacked = None
    opts = replace(opts, func=_resolve(opts.func), stacked=stacked)
    for chunk in chunks:
        with _blas_limit(blas_threads):
            results = _run_chunk_here(chunk, opts)
        emit(results)


class WorkerPool:
    """Worker processes kept alive across :func:`certify_family` calls.

    ``certify_family(..., backend="processes")`` starts its workers and stops them at the
    end; a pool lets a session that certifies many families pay the start-up (about half a
    second per worker: a fresh interpreter importing nicert) once::

        with WorkerPool(jobs=4) as pool:
            for fam in families:
                certify_family(fam, backend="processes", pool=pool)

    One :func:`certify_family` call may use a pool at a time.

    Parameters
    ----------
    jobs : int, optional
        Number of workers (default: all cores). Each runs with one BLAS / OpenMP thread.

    Raises
    ------
    FamilySpecError
        If ``jobs < 1``.
    """

    def __init__(self, jobs: int | None = None) -> None:
        n = jobs or _default_jobs()
        if n < 1:
            raise FamilySpecError(f"argument 'jobs': need >= 1, got {jobs!r}")
        self._sups = [_Supervisor() for _ in range(n)]
        self._closed = False
        self._busy = threading.Lock()
        starters = [threading.Thread(target=self._warm, args=(s,), daemon=True)
                    for s in self._sups]
        for t in starters:
            t.start()
        for t in starters:
            t.join()

    @staticmethod
    def _warm(sup: _Supervisor) -> None:
        with contextlib.suppress(_WorkerDiedError):
            sup._start()

    @property
    def jobs(self) -> int:
        """Number of workers."""
        return len(self._sups)

    def close(self) -> None:
        """Stop every worker."""
        self._closed = True
        for sup in self._sups:
            sup.close()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _run_processes(chunks: Iterable[list[Member]], emit: Emit, *, jobs: int,
                   opts: _Opts, pool: WorkerPool | None = None) -> None:
    todo: queue.Queue[list[Member] | None] = queue.Queue()
    done: queue.Queue[tuple[str, Any]] = queue.Queue()
    n_chunks = 0
    for c in chunks:
        todo.put(c)
        n_chunks += 1
    stop = threading.Event()
    if pool is not None:
        if pool._closed:
            raise FamilySpecError("argument 'pool': the worker pool is closed")
        if not pool._busy.acquire(blocking=False):
            raise FamilySpecError("argument 'pool': the worker pool is in use by another call")
        sups = pool._sups[:max(1, min(pool.jobs, n_chunks))]
    else:
        sups = [_Supervisor() for _ in range(min(jobs, max(n_chunks, 1)))]
    for _ in sups:
        todo.put(None)

    def work(sup: _Supervisor) -> None:
        try:
            while not stop.is_set():
                chunk = todo.get()
                if chunk is None:
                    return
                done.put(("ok", sup.run_chunk(chunk, opts)))
        except _AbortedError:
            return
        except BaseException as exc:  # pragma: no cover - reported in the main thread
            done.put(("fail", exc))
        finally:
            if pool is None:
                sup.close()

    threads = [threading.Thread(target=work, args=(s,), daemon=True, name=f"nicert-sup-{i}")
               for i, s in enumerate(sups)]
    for t in threads:
        t.start()
    finished = False
    try:
        received = 0
        while received < n_chunks:
            kind, payload = done.get()
            if kind == "fail":
                raise RuntimeError(f"batch worker supervisor failed: {payload!r}") from payload
            received += 1
            emit(payload)
        finished = True
    finally:
        stop.set()
        if pool is None or not finished:
            for sup in sups:
                sup.abort()
        for t in threads:
            t.join(timeout=5)
        if pool is not None:
            for sup in sups:  # killed workers restart on the pool's next use
                sup.aborted = False
            pool._busy.release()


_DASK_POOL: list[_Supervisor] = []
_DASK_POOL_LOCK = threading.Lock()
_DASK_POOL_ATEXIT = False


def _dask_task(chunk: list[Member], opts: _Opts) -> Results:
    """One Dask task: a chunk, in a supervised child process when there is a time limit."""
    global _DASK_POOL_ATEXIT
    if opts.time_limit is None:
        with _blas_limit(1):
            return _run_chunk_here(chunk, opts)
    with _DASK_POOL_LOCK:
        sup = _DASK_POOL.pop() if _DASK_POOL else _Supervisor()
        if not _DASK_POOL_ATEXIT:  # idle children must not outlive this process
            atexit.register(_shutdown_dask_pool)
            _DASK_POOL_ATEXIT = True
    try:
        return sup.run_chunk(chunk, opts)
    finally:
        with _DASK_POOL_LOCK:
            _DASK_POOL.append(sup)


def _shutdown_dask_pool() -> None:
    with _DASK_POOL_LOCK:
        while _DASK_POOL:
            _DASK_POOL.pop().close()


def _run_dask(chunks: Iterable[list[Member]], emit: Emit, *, jobs: int, scheduler: str | None,
              client: Any, opts: _Opts) -> None:
    from distributed import Client, LocalCluster, as_completed  # lazy: only for this back end

    own_cluster = None
    own_client = None
    if client is None:
        if scheduler:
            own_client = Client(scheduler)
        else:
            import logging

            own_cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
            own_client = Client(own_cluster)
        client = own_client
    try:
        it = iter(chunks)
        nthreads = sum(client.nthreads().values()) or jobs
        in_flight = max(2, 3 * nthreads)
        chunk_of: dict[str, list[Member]] = {}

        def submit(chunk: list[Member]) -> Any:
            fut = client.submit(_dask_task, chunk, opts, pure=False)
            chunk_of[fut.key] = chunk
            return fut

        futures = []
        for chunk in it:
            futures.append(submit(chunk))
            if len(futures) >= in_flight:
                break
        ac = as_completed(futures)
        for fut in ac:
            chunk = chunk_of.pop(fut.key)
            try:
                results = fut.result()
            except Exception as exc:  # the task failed for good (e.g. KilledWorker)
                why = f"Dask task failed: {type(exc).__name__}: {exc}"
                results = [(_error_row(m, "worker_crash", why), None) for m in chunk]
            emit(results)
            fut.release()
            nxt = next(it, None)
            if nxt is not None:
                ac.add(submit(nxt))
    finally:
        if own_client is not None:
            with contextlib.suppress(Exception):  # best effort on shutdown
                own_client.run(_shutdown_dask_pool)
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()


# --------------------------------------------------------------- the batch
def certify_family(members: Iterable[Any], *, backend: str = "processes",
                   jobs: int | None = None, chunk_size: int | None = None,
                   time_limit: float | None = 60.0, out: str | Path | None = None,
                   resume: bool = False, certificates: str | Path | None = None,
                   progress: Callable[[Progress], None] | None = None,
                   scheduler: str | None = None, client: Any = None,
                   func: str | Callable[..., Any] = DEFAULT_FUNC,
                   stacked: str | Callable[..., Any] | None = "auto",
                   verify: bool = True, blas_threads: int | None = 1,
                   pool: WorkerPool | None = None) -> BatchResult:
    """Certify every member of a family; the family-wide admissible ``k_h``.

    Parameters
    ----------
    members : iterable
        Plants, ``(id, Plant)`` tuples, :class:`~nicert.modelsets.Member` or
        :class:`~nicert.families.ParametricMember` objects (see
        :func:`~nicert.modelsets.as_members`). Ids must be unique.
    backend : {"processes", "serial", "dask"}
        Where members are certified (see the module docstring).
    jobs : int, optional
        Worker processes (``processes``) or workers of a started ``LocalCluster``
        (``dask``); default: all cores.
    chunk_size : int, optional
        Members per task; default about four chunks per worker, at most 64.
    time_limit : float or None
        Seconds per member before it becomes a ``timeout`` row (``None``: no limit).
    out : str or Path, optional
        JSON-lines file the rows are appended to as each chunk finishes.
    resume : bool
        Continue ``out``: keep its rows and certify only members without one. Without it an
        existing non-empty ``out`` is an error.
    certificates : str or Path, optional
        Directory for one certificate file per member (``<id>.json``, for ``nicert verify``).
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
        BLAS / OpenMP threads while the ``serial`` back end certifies a chunk (through
        ``threadpoolctl`` when it is installed; ``None`` leaves them alone). Worker processes
        always run with one thread.
    pool : WorkerPool, optional
        Running workers for the ``processes`` back end (``jobs`` is then the pool's size);
        they stay alive after the call.

    Returns
    -------
    BatchResult
        Rows in member order (resumed and new) and the :class:`FamilySummary`.

    Raises
    ------
    FamilySpecError
        For an unknown back end, bad options, or duplicate member ids.
    ResultsFileError
        If ``out`` exists and is not empty without ``resume``, or holds a corrupt row.

    References
    ----------
    Lemma 1 (what a certificate proves) and Theorem 2 (``k_h G(0) < 1``) of the paper.
    """
    if backend not in BACKENDS:
        raise FamilySpecError(f"argument 'backend': expected one of {BACKENDS}, got {backend!r}")
    if jobs is not None and jobs < 1:
        raise FamilySpecError(f"argument 'jobs': need >= 1, got {jobs!r}")
    if chunk_size is not None and chunk_size < 1:
        raise FamilySpecError(f"argument 'chunk_size': need >= 1, got {chunk_size!r}")
    if time_limit is not None and not time_limit > 0:
        raise FamilySpecError(f"argument 'time_limit': need > 0 or None, got {time_limit!r}")
    mems = as_members(members)
    out_path = None if out is None else Path(out)
    existing: dict[str, ResultRow] = {}
    if out_path is not None and out_path.exists() and out_path.stat().st_size > 0:
        if not resume:
            raise ResultsFileError(f"results file {str(out_path)!r} exists; resume it "
                                   "(resume=True, --resume) or choose another file")
        existing = {r.id: r for r in read_results(out_path, repair=True)}
    pending = [m for m in mems if m.id not in existing]
    resumed = len(mems) - len(pending)
    n_jobs = pool.jobs if pool is not None and backend == "processes" else (
        jobs or _default_jobs())
    workers = 1 if backend == "serial" else n_jobs
    size = chunk_size or max(1, min(64, math.ceil(len(pending) / (4 * workers))))
    new: dict[str, ResultRow] = {}
    recorder = _Recorder(out_path, None if certificates is None else Path(certificates))
    t0 = time.perf_counter()
    counts = {"ni": 0, "not_ni": 0, "inconclusive": 0}

    def emit(results: list[tuple[ResultRow, str | None]]) -> None:
        recorder.record(results)
        for row, _ in results:
            new[row.id] = row
            counts[row.status] = counts.get(row.status, 0) + 1
        if progress is not None:
            progress(Progress(done=len(new), total=len(pending), resumed=resumed,
                              elapsed_s=time.perf_counter() - t0, counts=dict(counts)))

    if stacked == "auto":
        stacked = DEFAULT_STACKED if func == DEFAULT_FUNC else None
    opts = _Opts(func=func, stacked=stacked, verify=verify, time_limit=time_limit,
                 keep=certificates is not None)
    try:
        if pending:
            chunks = _chunks(pending, size)
            if backend == "serial":
                _run_serial(chunks, emit, opts=opts, blas_threads=blas_threads)
            elif backend == "processes":
                _run_processes(chunks, emit, jobs=n_jobs, opts=opts, pool=pool)
            else:
                _run_dask(chunks, emit, jobs=n_jobs, scheduler=scheduler, client=client,
                          opts=opts)
    finally:
        recorder.close()
    elapsed = time.perf_counter() - t0
    rows = tuple(existing.get(m.id) or new[m.id] for m in mems)
    return BatchResult(rows=rows, summary=summarize(rows, elapsed_s=elapsed, new_rows=len(new)),
                       out=out_path, resumed=resumed)
