"""Batch results: one :class:`ResultRow` per member, the family summary, and their files.

The rows and the :class:`FamilySummary` answer the family-level question of Theorem 2 —
which single HIGS gain ``k_h`` is admissible for every certified member. Rows are written as
JSON lines (one complete line per row, the resumable format of :mod:`nicert.batch`) or CSV.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from nicert.errors import ResultsFileError

__all__ = [
    "BatchResult",
    "FamilySummary",
    "Progress",
    "ResultRow",
    "ResultsFile",
    "ResultsFileError",
    "read_results",
    "read_results_file",
    "summarize",
    "write_csv",
    "write_jsonl",
]

#: Key of the first line of a results file: the identity of the run that wrote it.
HEADER_KEY = "nicert_results"


# ------------------------------------------------------------------------- rows
def _enc(x: Any) -> Any:
    """JSON-safe copy: non-finite floats become the strings ``"inf"``, ``"-inf"``, ``"nan"``."""
    if isinstance(x, float | np.floating):
        v = float(x)
        if math.isfinite(v):
            return v
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(x, dict):
        return {str(k): _enc(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_enc(v) for v in x]
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _dec_float(x: Any, what: str = "value") -> float | None:
    if x is None:
        return None
    if isinstance(x, bool) or not isinstance(x, int | float | str):
        raise ResultsFileError(f"field {what!r}: expected a number, got {x!r}")
    if isinstance(x, str) and x not in ("inf", "-inf", "nan"):
        raise ResultsFileError(f"field {what!r}: expected a number, got the string {x!r}")
    return float(x)


def _dec_dict(x: Any, what: str) -> dict[str, float]:
    if x is None:
        return {}
    if not isinstance(x, Mapping):
        raise ResultsFileError(f"field {what!r}: expected an object of numbers, got {x!r:.60}")
    out: dict[str, float] = {}
    for k, v in x.items():
        f = _dec_float(v, f"{what}.{k}")
        out[str(k)] = math.nan if f is None else f
    return out


_ROW_TYPES: dict[str, tuple[type, ...]] = {
    "id": (str,), "status": (str,), "reason": (str,), "error": (str,), "route": (str,),
    "name": (str,), "plant_hash": (str,), "limit": (str,), "verified": (bool, type(None)),
    "witness": (dict, type(None)), "g0": (list, type(None)),
    "n_states": (int, type(None)), "n_io": (int, type(None)),
}


@dataclass(frozen=True)
class ResultRow:
    """The outcome for one member.

    Attributes
    ----------
    id : str
        Member id.
    status : str
        ``"ni"``, ``"not_ni"`` or ``"inconclusive"`` (every error row is inconclusive).
    reason : str
        A sentence: the route and verification (``ni``), the witness (``not_ni``), the
        certifier's message or the error (``inconclusive``).
    error : str
        ``""``, or ``"malformed"`` (no plant), ``"exception"`` (the certifier raised),
        ``"timeout"`` (past the time limit), ``"worker_crash"`` (the worker process died),
        ``"unverified"`` (the certificate failed its independent re-check).
    route : str
        How the certificate was found (see :class:`nicert.NICertificate`).
    verified : bool or None
        Result of :meth:`nicert.NICertificate.verify` (``None`` when not run).
    witness : dict or None
        The not-NI witness (fields of :class:`nicert.Witness`).
    margins, residuals : dict of str to float
        From the certificate.
    g0 : list of list of float, or None
        ``G(0)``, shape ``(m, m)`` (``None`` when there is a pole at the origin).
    g0_max_eig : float or None
        ``lambda_max`` of the symmetric part of ``G(0)``.
    kh_sup : float or None
        ``sup k_h = 1 / lambda_max(G(0))`` of Theorem 2 (``inf`` when ``lambda_max <= 0``);
        only for certified members with ``D = 0``.
    n_states, n_io : int or None
        Size of the plant.
    time_s : float
        Wall time of certification and verification in the worker, in seconds (members
        certified together by the chunk-level certifier share its time equally).
    params : dict of str to float
        Parameters of a parametric member.
    name : str
        Name of the plant.
    plant_hash : str
        SHA-256 of the plant's matrices (:func:`nicert.batch.plant_digest`): a resumed run
        reuses a row only for a member with the same id *and* the same plant.
    limit : str
        How the per-member time limit was enforced for this row (``""``: no limit):
        ``"hard"`` (a worker process, killed past the limit), ``"cooperative"``
        (``certify(time_limit=...)`` checked between stages, where no process can be started:
        a plain Dask worker) or ``"soft"`` (``SIGALRM`` in the calling process: Python code
        only). See :data:`nicert.batch.member.LIMITS`.
    """

    id: str
    status: str
    reason: str = ""
    error: str = ""
    route: str = ""
    verified: bool | None = None
    witness: dict[str, Any] | None = None
    margins: dict[str, float] = field(default_factory=dict)
    residuals: dict[str, float] = field(default_factory=dict)
    g0: list[list[float]] | None = None
    g0_max_eig: float | None = None
    kh_sup: float | None = None
    n_states: int | None = None
    n_io: int | None = None
    time_s: float = 0.0
    params: dict[str, float] = field(default_factory=dict)
    name: str = ""
    plant_hash: str = ""
    limit: str = ""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (non-finite floats as strings)."""
        return dict(_enc(asdict(self)))

    def to_json(self) -> str:
        """One line of JSON (no newline).

        The same text as ``json.dumps(self.to_dict(), ...)``; rows whose values are all
        finite and JSON-native (nearly all) skip :meth:`to_dict`'s deep copy, which cost
        the calling process a few hundred microseconds a row (it writes every row of every
        worker).
        """
        shallow = {name: getattr(self, name) for name in _FIELD_NAMES}
        try:
            return json.dumps(shallow, allow_nan=False, separators=(",", ":"))
        except (TypeError, ValueError):  # inf / nan, or numpy scalars: the full encoding
            return json.dumps(self.to_dict(), allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ResultRow:
        """Rebuild a row from :meth:`to_dict` output.

        Parameters
        ----------
        data : mapping
            A parsed JSON object (unknown keys are ignored).

        Raises
        ------
        ResultsFileError
            If ``id`` or ``status`` is missing or the status is unknown.
        """
        if not isinstance(data, Mapping) or "id" not in data or "status" not in data:
            raise ResultsFileError("a result row needs the keys 'id' and 'status'")
        if data["status"] not in ("ni", "not_ni", "inconclusive"):
            raise ResultsFileError(f"field 'status': unknown status {data['status']!r}")
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in data.items() if k in known}
        for key, types in _ROW_TYPES.items():
            if key in kw and (not isinstance(kw[key], types)
                              or (bool not in types and isinstance(kw[key], bool))):
                raise ResultsFileError(f"field {key!r}: expected "
                                       f"{' or '.join(t.__name__ for t in types)}, got "
                                       f"{kw[key]!r:.60}")
        for key in ("g0_max_eig", "kh_sup"):
            if key in kw:
                kw[key] = _dec_float(kw[key], key)
        for key in ("margins", "residuals", "params"):
            if key in kw:
                kw[key] = _dec_dict(kw[key], key)
        if kw.get("witness"):
            kw["witness"] = {k: (_dec_float(v, f"witness.{k}") if k in (
                "omega", "eigenvalue", "pole_real", "pole_imag") else v)
                             for k, v in kw["witness"].items()}
        if kw.get("g0") is not None:
            try:
                kw["g0"] = np.asarray(kw["g0"], dtype=float).reshape(
                    len(kw["g0"]), -1).tolist()
            except (TypeError, ValueError) as exc:
                raise ResultsFileError(f"field 'g0': expected a matrix of numbers ({exc})") \
                    from None
        kw["time_s"] = float(_dec_float(kw.get("time_s", 0.0), "time_s") or 0.0)
        return cls(**kw)

    @property
    def certified(self) -> bool:
        """Whether the member is certified NI (and the certificate re-checked)."""
        return self.status == "ni" and not self.error


_FIELD_NAMES = tuple(f.name for f in fields(ResultRow))


# ------------------------------------------------------------------- summary
@dataclass(frozen=True)
class FamilySummary:
    """The family-level answer.

    Attributes
    ----------
    total : int
        Members in the family.
    counts : dict of str to int
        Rows by status (``ni``, ``not_ni``, ``inconclusive``).
    errors : dict of str to int
        Rows by error kind (``timeout``, ``exception``, ...).
    family_kh : float or None
        The smallest ``sup k_h`` over the certified members: every ``0 < k_h < family_kh``
        is admissible for each of them (Theorem 2). ``None`` when no member has one.
    limiting_member : str or None
        The member that attains ``family_kh`` (the first one in member order on a tie).
    blocking : tuple of str
        Members that prevent a family certificate: not certified NI, or NI without a
        Theorem-2 gain (``D != 0`` or a pole at the origin).
    certified_for_all : bool
        Every member is certified and ``family_kh`` holds for all of them.
    elapsed_s : float
        Wall time of this run (without resumed rows).
    new_rows : int
        Rows computed by this run (the others were read from the results file).
    limits : dict of str to int
        Rows by how their time limit was enforced (the ``limit`` field; rows without a
        limit are not counted).
    timeout_runs : tuple of (str, str, int)
        Runs of at least :data:`TIMEOUT_RUN` consecutive members (in member order) that all
        timed out: first id, last id, length. Chunks are contiguous runs of members, so
        timeouts that cluster like this point at stuck workers, not at slow members.
    """

    total: int
    counts: dict[str, int]
    errors: dict[str, int]
    family_kh: float | None
    limiting_member: str | None
    blocking: tuple[str, ...]
    certified_for_all: bool
    elapsed_s: float = 0.0
    new_rows: int = 0
    limits: dict[str, int] = field(default_factory=dict)
    timeout_runs: tuple[tuple[str, str, int], ...] = ()

    @property
    def timeouts(self) -> int:
        """Rows that timed out."""
        return self.errors.get("timeout", 0)

    @property
    def rate(self) -> float:
        """Members certified per second by this run."""
        return self.new_rows / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary."""
        d = asdict(self)
        d["blocking"] = list(self.blocking)
        d["timeout_runs"] = [list(t) for t in self.timeout_runs]
        d["rate"] = self.rate
        return dict(_enc(d))


#: Consecutive timed-out members that :func:`summarize` reports as a cluster.
TIMEOUT_RUN = 3


def _timeout_runs(rows: Sequence[ResultRow]) -> tuple[tuple[str, str, int], ...]:
    runs: list[tuple[str, str, int]] = []
    start = -1
    for i, r in enumerate([*rows, None]):
        hit = r is not None and r.error == "timeout"
        if hit and start < 0:
            start = i
        elif not hit and start >= 0:
            if i - start >= TIMEOUT_RUN:
                runs.append((rows[start].id, rows[i - 1].id, i - start))
            start = -1
    return tuple(runs)


def summarize(rows: Sequence[ResultRow], *, elapsed_s: float = 0.0,
              new_rows: int = 0) -> FamilySummary:
    """The :class:`FamilySummary` of ``rows``.

    Parameters
    ----------
    rows : sequence of ResultRow
    elapsed_s : float
        Wall time to report.
    new_rows : int
        Rows computed in the reported time.

    References
    ----------
    Theorem 2: ``W > 0`` iff ``k_h G(0) < 1``; a gain below every member's ``sup k_h`` is
    admissible for the whole family.
    """
    counts = {"ni": 0, "not_ni": 0, "inconclusive": 0}
    errors: dict[str, int] = {}
    best: float | None = None
    limiting: str | None = None
    blocking: list[str] = []
    limits: dict[str, int] = {}
    for r in rows:
        counts[r.status] = counts.get(r.status, 0) + 1
        if r.error:
            errors[r.error] = errors.get(r.error, 0) + 1
        if r.limit:
            limits[r.limit] = limits.get(r.limit, 0) + 1
        if r.certified and r.kh_sup is not None:
            if best is None or r.kh_sup < best:
                best, limiting = r.kh_sup, r.id
        else:
            blocking.append(r.id)
    ok = bool(rows) and not blocking
    return FamilySummary(total=len(rows), counts=counts, errors=errors, family_kh=best,
                         limiting_member=limiting, blocking=tuple(blocking),
                         certified_for_all=ok, elapsed_s=elapsed_s, new_rows=new_rows,
                         limits=limits, timeout_runs=_timeout_runs(rows))


@dataclass(frozen=True)
class BatchResult:
    """Rows (in member order) and the family summary of :func:`certify_family`.

    Attributes
    ----------
    rows : tuple of ResultRow
    summary : FamilySummary
    out : Path or None
        The JSON-lines file the rows were appended to.
    resumed : int
        Rows read back from ``out`` instead of computed.
    backend : str
        The back end that certified the new rows (``auto`` resolved).
    chunk_cost_s : float or None
        Measured seconds per member (worker time), from which chunks were sized.
    backend_reason : str
        Why that back end ran (for ``auto``: what the pilot measured, or why none ran).
    """

    rows: tuple[ResultRow, ...]
    summary: FamilySummary
    out: Path | None = None
    resumed: int = 0
    backend: str = ""
    chunk_cost_s: float | None = None
    backend_reason: str = ""

    def row(self, member_id: str) -> ResultRow:
        """The row of one member.

        Parameters
        ----------
        member_id : str

        Raises
        ------
        KeyError
            If no member has that id.
        """
        for r in self.rows:
            if r.id == member_id:
                return r
        raise KeyError(member_id)


@dataclass(frozen=True)
class Progress:
    """Reported to the ``progress`` callback after every chunk.

    Attributes
    ----------
    done : int
        Members finished in this run.
    total : int
        Members to certify in this run (without those resumed).
    resumed : int
        Members skipped because their rows were already in the results file.
    elapsed_s : float
        Seconds since the run started.
    counts : dict of str to int
        Rows of this run by status.
    """

    done: int
    total: int
    resumed: int
    elapsed_s: float
    counts: dict[str, int]

    @property
    def rate(self) -> float:
        """Members per second so far."""
        return self.done / self.elapsed_s if self.elapsed_s > 0 else 0.0

    @property
    def eta_s(self) -> float | None:
        """Estimated seconds left (``None`` before the first chunk)."""
        r = self.rate
        return (self.total - self.done) / r if r > 0 else None


# --------------------------------------------------------------- files
def write_jsonl(rows: Iterable[ResultRow], path: str | Path) -> None:
    """Write rows to a JSON-lines file (replacing it)."""
    with Path(path).open("w") as fh:
        for r in rows:
            fh.write(r.to_json() + "\n")


CSV_COLUMNS = ("id", "status", "error", "reason", "route", "verified", "g0", "g0_max_eig",
               "kh_sup", "n_states", "n_io", "time_s", "witness_kind", "witness_omega",
               "witness_eigenvalue", "margins", "residuals", "params", "name", "limit")


def write_csv(rows: Iterable[ResultRow], path: str | Path) -> None:
    """Write rows to a CSV file with the columns :data:`CSV_COLUMNS`.

    ``g0`` is a number for SISO members and a JSON matrix otherwise; ``margins``,
    ``residuals`` and ``params`` are JSON objects; ``inf`` is written as ``inf``.
    """
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            d = r.to_dict()
            wit = r.witness or {}
            g0 = r.g0
            g0_cell = "" if g0 is None else (repr(float(g0[0][0])) if len(g0) == 1
                                            else json.dumps(_enc(g0)))
            w.writerow([r.id, r.status, r.error, r.reason, r.route,
                        "" if r.verified is None else str(r.verified).lower(), g0_cell,
                        "" if r.g0_max_eig is None else repr(r.g0_max_eig),
                        "" if r.kh_sup is None else repr(r.kh_sup),
                        "" if r.n_states is None else r.n_states,
                        "" if r.n_io is None else r.n_io, f"{r.time_s:.6g}",
                        wit.get("kind", ""),
                        "" if wit.get("omega") is None else repr(wit["omega"]),
                        "" if wit.get("eigenvalue") is None else repr(wit["eigenvalue"]),
                        json.dumps(d["margins"]), json.dumps(d["residuals"]),
                        json.dumps(d["params"]), r.name, r.limit])


@dataclass(frozen=True)
class ResultsFile:
    """What :func:`read_results_file` read.

    Attributes
    ----------
    header : dict or None
        The identity line (``{"nicert_results": 1, ...}``) the writing run put first, or
        ``None`` for a file without one.
    rows : list of ResultRow
        In file order.
    """

    header: dict[str, Any] | None
    rows: list[ResultRow]


def header_line(identity: Mapping[str, Any]) -> str:
    """The first line of a results file: ``identity`` under :data:`HEADER_KEY` (no newline).

    Parameters
    ----------
    identity : mapping
        JSON-ready description of the run (family, parameters, nicert version, ...).
    """
    return json.dumps({HEADER_KEY: 1, **_enc(dict(identity))}, allow_nan=False,
                      separators=(",", ":"), sort_keys=True)


def read_results(path: str | Path, *, repair: bool = False) -> list[ResultRow]:
    """Read the rows of a results JSON-lines file (its identity line is skipped).

    Parameters
    ----------
    path : str or Path
    repair : bool
        Truncate the file after its last complete line when the last line is torn (no
        newline, or not valid JSON) — what a run killed while writing leaves behind.

    Returns
    -------
    list of ResultRow
        In file order. A torn last line is ignored.

    Raises
    ------
    ResultsFileError
        If a line other than the last is not a valid row, or an id occurs twice.
    """
    return read_results_file(path, repair=repair).rows


def read_results_file(path: str | Path, *, repair: bool = False) -> ResultsFile:
    """Read a results JSON-lines file: its identity line and its rows.

    Parameters
    ----------
    path : str or Path
    repair : bool
        As in :func:`read_results`.

    Returns
    -------
    ResultsFile

    Raises
    ------
    ResultsFileError
        If ``path`` is not a readable file, a line other than the last is not a valid row,
        or an id occurs twice.
    """
    p = Path(path)
    if p.is_dir():
        raise ResultsFileError(f"results file {str(p)!r} is a directory")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ResultsFileError(f"results file {str(p)!r} cannot be read: {exc}") from None
    rows: list[ResultRow] = []
    header: dict[str, Any] | None = None
    seen: set[str] = set()
    good_end = 0
    pos = 0
    lineno = 0
    while pos < len(data):
        nl = data.find(b"\n", pos)
        lineno += 1
        line = data[pos:] if nl < 0 else data[pos:nl]
        end = len(data) if nl < 0 else nl + 1
        if not line.strip():
            pos = end
            good_end = end if nl >= 0 else good_end
            continue
        try:
            if nl < 0:
                raise ValueError("no newline: the write was cut off")
            obj = json.loads(line.decode("utf-8"))
        except (ValueError, UnicodeDecodeError, RecursionError) as exc:
            if nl < 0 or not data[end:].strip():  # (looked at only here: linear time)
                break  # a torn last line: cut off while it was written
            raise ResultsFileError(f"{p}: line {lineno} is not a result row ({exc})") from None
        if lineno == 1 and isinstance(obj, dict) and HEADER_KEY in obj:
            header = obj
            good_end = end
            pos = end
            continue
        try:
            row = ResultRow.from_dict(obj)
        except (ResultsFileError, TypeError, ValueError) as exc:  # complete but not a row
            raise ResultsFileError(f"{p}: line {lineno} is not a result row ({exc})") from None
        if row.id in seen:
            raise ResultsFileError(f"{p}: member {row.id!r} has two rows (line {lineno})")
        seen.add(row.id)
        rows.append(row)
        good_end = end
        pos = end
    if repair and good_end < len(data):
        with p.open("r+b") as fh:
            fh.truncate(good_end)
            fh.flush()
            os.fsync(fh.fileno())
    return ResultsFile(header=header, rows=rows)
