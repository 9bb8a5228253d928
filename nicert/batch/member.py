"""One member, and one chunk of members, certified in this process: certificate to row.

Everything here runs where the work runs (the calling process for the ``serial`` back end,
a worker process otherwise) and never raises for a misbehaving member: an exception, a
timeout or a certificate that fails its re-check becomes an error row.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import math
import signal
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from nicert.batch.files import plant_digest
from nicert.batch.modelsets import Member
from nicert.batch.results import ResultRow
from nicert.batch.worker import quiet
from nicert.errors import FamilySpecError

__all__ = ["DEFAULT_FUNC", "DEFAULT_STACKED", "LIMITS", "Opts", "Results", "certify_member",
           "run_chunk"]

#: How a per-member time limit is enforced, as recorded in each row's ``limit`` field:
#: ``hard`` — in a worker process that is killed past the limit (plus ``SIGALRM`` inside it);
#: ``cooperative`` — ``certify(time_limit=...)`` checked between its stages, where no process
#: can be started (a daemonic Dask worker): a stage that hangs is not interrupted;
#: ``soft`` — ``SIGALRM`` in the calling process (interrupts Python code only).
LIMITS = ("hard", "cooperative", "soft")

DEFAULT_FUNC = "nicert:certify"
DEFAULT_STACKED = "nicert:certify_many"

#: Rows with the certificate JSON (when kept) of a chunk.
Results = list[tuple[ResultRow, str | None]]


class MemberTimeout(BaseException):
    """Raised by the ``SIGALRM`` handler (a BaseException: certifiers' ``except Exception``
    blocks must not swallow it)."""


def _on_alarm(signum: int, frame: Any) -> None:
    raise MemberTimeout


@contextlib.contextmanager
def alarm(seconds: float | None) -> Iterator[None]:
    """Raise :class:`MemberTimeout` after ``seconds`` (main thread with ``setitimer`` only).

    Parameters
    ----------
    seconds : float or None
        The limit; ``None`` or ``0`` for none.
    """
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


def resolve(func: str | Callable[..., Any]) -> Callable[..., Any]:
    """The callable named by ``"module:qualname"`` (or ``func`` itself).

    Parameters
    ----------
    func : callable or str

    Raises
    ------
    FamilySpecError
        If the name does not lead to a callable.
    """
    if callable(func):
        return func
    module, _, qual = str(func).partition(":")
    try:
        obj: Any = importlib.import_module(module)
        for part in qual.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError, ValueError) as exc:
        raise FamilySpecError(f"argument 'func': cannot import {func!r} ({exc})") from None
    if not callable(obj):
        raise FamilySpecError(f"argument 'func': {func!r} is not callable")
    return obj


@dataclass(frozen=True)
class Opts:
    """What every chunk needs to know (picklable: it travels to workers).

    Attributes
    ----------
    func : callable or str
        Per-member certifier.
    stacked : callable, str or None
        Chunk-level certifier tried first.
    verify : bool
        Re-check every certificate.
    time_limit : float or None
        Seconds per member.
    keep : bool
        Return each certificate's JSON.
    limit : {"hard", "cooperative", "soft"}
        How ``time_limit`` is enforced where the chunk runs (:data:`LIMITS`).
    """

    func: str | Callable[..., Any] = DEFAULT_FUNC
    stacked: str | Callable[..., Any] | None = None
    verify: bool = True
    time_limit: float | None = None
    keep: bool = False
    limit: str = "soft"

    @property
    def stacked_budget(self) -> float | None:
        """Seconds the chunk-level certifier may take before the chunk goes one by one."""
        return None if self.time_limit is None else 2.0 * self.time_limit


def error_row(member: Member, error: str, reason: str, elapsed: float = 0.0) -> ResultRow:
    """An ``inconclusive`` row for a member that produced no usable certificate.

    Parameters
    ----------
    member : Member
    error : str
        The error kind (``malformed``, ``exception``, ``timeout``, ``worker_crash``).
    reason : str
        The sentence for the row.
    elapsed : float
        Seconds spent on it.
    """
    plant = member.plant
    return ResultRow(id=member.id, status="inconclusive", reason=reason, error=error,
                     n_states=None if plant is None else plant.n_states,
                     n_io=None if plant is None else plant.n_io, time_s=elapsed,
                     params=dict(member.params), name="" if plant is None else plant.name,
                     plant_hash="" if plant is None else plant_digest(plant))


def _finite_dict(d: Mapping[str, Any]) -> dict[str, float]:
    out: dict[str, float] = {}
    for k, v in d.items():
        try:
            out[str(k)] = float(v)
        except (TypeError, ValueError):
            continue
    return out


def takes_time_limit(func: Callable[..., Any]) -> bool:
    """Whether ``func`` accepts a ``time_limit`` keyword (as :func:`nicert.certify` does).

    Parameters
    ----------
    func : callable
    """
    try:
        params = inspect.signature(func).parameters
    except (TypeError, ValueError):
        return False
    p = params.get("time_limit")
    return p is not None and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)


def certify_member(member: Member, *, func: str | Callable[..., Any] = DEFAULT_FUNC,
                   verify: bool = True, time_limit: float | None = None,
                   keep_certificate: bool = False,
                   cooperative: bool = False) -> tuple[ResultRow, str | None]:
    """Certify one member and summarize the certificate as a row; never raises.

    Parameters
    ----------
    member : Member
        The member (one without a plant gives a ``malformed`` row).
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
    cooperative : bool
        Also pass ``time_limit`` to ``func`` (which must accept it: :func:`takes_time_limit`),
        which stops between its stages once the time is up; an inconclusive answer after the
        limit is then a ``timeout`` row.

    Returns
    -------
    ResultRow
        The row.
    str or None
        The certificate JSON (``keep_certificate=True`` and a certificate was made).
    """
    if member.plant is None:
        return error_row(member, "malformed", member.error or "no plant"), None
    plant = member.plant
    t0 = time.perf_counter()
    try:
        with alarm(time_limit):
            fn = resolve(func)
            cert = fn(plant, time_limit=time_limit) if cooperative and time_limit else fn(plant)
            report = cert.verify() if verify and str(cert.status) in ("ni", "not_ni") else None
    except MemberTimeout:
        elapsed = time.perf_counter() - t0
        return error_row(member, "timeout", f"no answer within the time limit of "
                                            f"{time_limit:g} s", elapsed), None
    except Exception as exc:
        elapsed = time.perf_counter() - t0
        return error_row(member, "exception", f"{type(exc).__name__}: {exc}", elapsed), None
    elapsed = time.perf_counter() - t0
    if (cooperative and time_limit and elapsed > time_limit
            and str(getattr(cert, "status", "")) == "inconclusive"):
        return error_row(member, "timeout", f"no answer within the time limit of "
                                            f"{time_limit:g} s (cooperative limit, checked "
                                            f"between stages): {getattr(cert, 'message', '')}",
                         elapsed), None
    return _finish_row(member, cert, report, elapsed, keep_certificate)


def _finish_row(member: Member, cert: Any, report: Any, elapsed: float, keep: bool,
                G0: Any = None) -> tuple[ResultRow, str | None]:
    try:
        row = _row_from_certificate(member, cert, report, elapsed, G0)
        text = cert.to_json() if keep else None
    except Exception as exc:  # a certifier that returned something else
        return error_row(member, "exception",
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
                     params=dict(member.params), name=plant.name,
                     plant_hash=plant_digest(plant))


def _stacked_results(members: Sequence[Member], opts: Opts) -> Results | None:
    """Certify a chunk with the chunk-level certifier; ``None`` if that fails as a whole.

    The chunk's time (the certifier's and, when it re-checks the stack, the stacked
    re-check's) is shared equally among its members, so the rows' ``time_s`` add up to the
    work done; a member verified on its own adds its own verification time.
    """
    assert opts.stacked is not None
    valid = [m for m in members if m.plant is not None]
    if not valid:
        return None
    t0 = time.perf_counter()
    try:
        with alarm(opts.stacked_budget):
            certs = list(resolve(opts.stacked)([m.plant for m in valid]))
    except (MemberTimeout, Exception):
        return None
    if len(certs) != len(valid):
        return None
    reports: list[Any] | None = None
    if opts.verify:
        try:
            with alarm(opts.stacked_budget):
                from nicert.ni.pipeline import verify_many

                reports = list(verify_many(certs))
        except (MemberTimeout, Exception):
            reports = None  # fall back to one verification per member below
    share = (time.perf_counter() - t0) / len(valid)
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
                with alarm(opts.time_limit):
                    report = cert.verify()
        except MemberTimeout:
            by_id[m.id] = (error_row(m, "timeout", "verification exceeded the time limit of "
                                                   f"{opts.time_limit:g} s", share), None)
            continue
        except Exception as exc:
            by_id[m.id] = (error_row(m, "exception", f"{type(exc).__name__}: {exc}", share),
                           None)
            continue
        by_id[m.id] = _finish_row(m, cert, report, share + time.perf_counter() - t1, opts.keep,
                                  G0)
    return [by_id[m.id] if m.plant is not None
            else (error_row(m, "malformed", m.error or "no plant"), None) for m in members]


def run_chunk(members: Sequence[Member], opts: Opts, *, stacked: bool = True) -> Results:
    """A chunk in this process: the chunk-level certifier first, then one member at a time.

    Parameters
    ----------
    members : sequence of Member
    opts : Opts
    stacked : bool
        Try ``opts.stacked`` first (``False``: straight to one member at a time; also with
        a cooperative limit, which needs the per-member certifier's ``time_limit``).

    Returns
    -------
    list of (ResultRow, str or None)
        In member order; with a time limit each row's ``limit`` says how it was enforced.
        Warnings raised while certifying are not shown (:func:`nicert.batch.worker.quiet`).
    """
    with quiet():
        res = _run_chunk(members, opts, stacked=stacked)
    if opts.time_limit is None:
        return res
    return [(replace(row, limit=opts.limit), text) for row, text in res]


def _run_chunk(members: Sequence[Member], opts: Opts, *, stacked: bool) -> Results:
    fn = resolve(opts.func)
    cooperative = opts.limit == "cooperative" and takes_time_limit(fn)
    if stacked and opts.stacked is not None and not cooperative:
        res = _stacked_results(members, opts)
        if res is not None:
            return res
    return [certify_member(m, func=fn, verify=opts.verify, time_limit=opts.time_limit,
                           keep_certificate=opts.keep, cooperative=cooperative)
            for m in members]
