"""``nicert batch SPEC --out results.jsonl``: certify a family, resumable, in parallel.

Exit status: 0 when every member is certified NI (a family-wide ``k_h`` exists), 1 when some
member blocks the family certificate, 2 for bad input — a usage or file error before the run,
or a member whose model could not be read (the run goes on, its row says why, and the exit
status tells a script that the input was bad, not the plant) — and 130 (``SIGINT``, Ctrl-C)
or 143 (``SIGTERM``) when interrupted: the worker processes are stopped, the rows finished so
far are on disk, and a re-run with ``--resume`` certifies only the members without one.

Progress goes to stderr: a ``tqdm`` bar on a terminal, and a plain line every 10 s (done /
total, rate, ETA) when stderr is a log file or a pipe.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TextIO

from nicert.batch import (
    BACKENDS,
    BatchResult,
    Progress,
    certify_family,
    write_csv,
)
from nicert.batch.auto import SMALL
from nicert.batch.modelsets import members_from_spec, parse_spec
from nicert.batch.pool import default_jobs
from nicert.batch.worker import mp_context

__all__ = ["ProgressLine", "format_summary", "main", "register", "run"]

SPEC_HELP = """\
SPEC names the family:
  random:n=10,count=1000,seed=1[,m=2,damping=1e-3:1e-1,decades=2,lag_fraction=0.2,
         feedthrough=1,condition=100,lossless=1,structure=mechanical,badly_scaled=1]
  non-ni:n=4,count=50,seed=0[,m=2,reason=phase]
  mems-tolerance[:points=5,stiffness=0.1,damping=0.5,sampling=grid|random|corners]
  a .jsonl file (one plant per line), an .npz file with stacked A/B/C/D,
  a .json/.npz/.mat plant file, or a directory of such files

exit status:
  0    every member is certified NI (the family certificate holds)
  1    some member is not certified NI (not_ni, inconclusive, timeout, crash)
  2    bad input: usage, the spec, a file, or a member that cannot be read
  130  interrupted; the finished rows are in --out, continue with --resume
"""


def _fmt_time(s: float | None) -> str:
    if s is None or not math.isfinite(s):
        return "--"
    if s < 60:
        return f"{s:4.1f}s"
    if s < 3600:
        return f"{int(s // 60)}m{int(s % 60):02d}s"
    return f"{int(s // 3600)}h{int(s % 3600 // 60):02d}m"


class ProgressLine:
    """A one-line progress bar on a stream: count, percent, rate and ETA.

    Parameters
    ----------
    stream : text stream
        Usually ``sys.stderr``.
    tty : bool
        Redraw in place (``\\r``); otherwise print a line at most every ``interval`` seconds.
    interval : float
        Seconds between lines when not redrawing in place.
    """

    def __init__(self, stream: TextIO, *, tty: bool, interval: float = 10.0) -> None:
        self.stream = stream
        self.tty = tty
        self.interval = interval
        self._last = -math.inf
        self._drawn = False

    def __call__(self, p: Progress) -> None:
        now = time.monotonic()
        final = p.done >= p.total
        if not self.tty and not final and now - self._last < self.interval:
            return
        self._last = now
        frac = p.done / p.total if p.total else 1.0
        width = 24
        fill = round(frac * width)
        bar = "#" * fill + "." * (width - fill)
        c = p.counts
        line = (f"[{bar}] {p.done}/{p.total} {100 * frac:5.1f}%  {p.rate:7.1f}/s  "
                f"ETA {_fmt_time(p.eta_s)}  ni {c.get('ni', 0)}  not_ni {c.get('not_ni', 0)}  "
                f"inconclusive {c.get('inconclusive', 0)}")
        if self.tty:
            self.stream.write("\r" + line)
            self._drawn = True
            if final:
                self.stream.write("\n")
                self._drawn = False
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End a line left open by an in-place redraw."""
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False


def format_summary(result: BatchResult, *, spec: str = "", max_blocking: int = 10) -> str:
    """The final summary table of a batch run, as text."""
    s = result.summary
    lines = []
    head = f"family: {spec}  " if spec else ""
    lines.append(f"{head}members: {s.total} (resumed {result.resumed}, new {s.new_rows})")
    lines.append(f"{'status':<14}{'count':>8}")
    for status in ("ni", "not_ni", "inconclusive"):
        extra = ""
        if status == "inconclusive" and s.errors:
            extra = "   (" + ", ".join(f"{k} {v}" for k, v in sorted(s.errors.items())) + ")"
        lines.append(f"{status:<14}{s.counts.get(status, 0):>8}{extra}")
    if s.family_kh is None:
        lines.append("family k_h: none (no certified member with D = 0 and finite G(0))")
    else:
        scope = "every member" if s.certified_for_all else "the certified members only"
        lines.append(f"family k_h: sup = {s.family_kh:.6g} (limited by {s.limiting_member}); "
                     f"every 0 < k_h < {s.family_kh:.6g} is admissible for {scope}")
    if s.blocking:
        by_id = {r.id: r for r in result.rows}
        shown = []
        for mid in s.blocking[:max_blocking]:
            r = by_id[mid]
            shown.append(f"  {mid}: {r.status}{' (' + r.error + ')' if r.error else ''} - "
                         f"{r.reason[:100]}")
        more = len(s.blocking) - len(shown)
        lines.append(f"blocking the family certificate: {len(s.blocking)} member(s)")
        lines.extend(shown)
        if more > 0:
            lines.append(f"  ... and {more} more (see the results file)")
    else:
        lines.append("family certificate: every member is certified NI")
    lines.extend(_run_lines(result))
    lines.append(f"time: {_fmt_time(s.elapsed_s)}, {s.rate:.1f} members/s")
    return "\n".join(lines)


_LIMIT_WORDS = {"hard": "hard (worker process killed past it)",
                "cooperative": "cooperative (certify stops between stages; no process could "
                               "be started)",
                "soft": "soft (SIGALRM in this process: Python code only)"}


def _run_lines(result: BatchResult) -> list[str]:
    """Where the rows were computed, how the time limit was enforced, and timeouts."""
    s = result.summary
    lines = []
    if result.backend:
        why = f" ({result.backend_reason})" if result.backend_reason else ""
        lines.append(f"back end: {result.backend}{why}")
    if s.limits:
        lines.append("time limit: " + "; ".join(f"{_LIMIT_WORDS.get(k, k)} for {v} row(s)"
                                                for k, v in sorted(s.limits.items())))
    if s.timeouts:
        clustered = sum(n for _, _, n in s.timeout_runs)
        line = f"timeouts: {s.timeouts}"
        if s.timeout_runs:
            runs = ", ".join(f"{a}..{b} ({n})" for a, b, n in s.timeout_runs[:3])
            line += (f", {clustered} of them in runs of consecutive members ({runs}): "
                     "timeouts that cluster point at stuck workers, not slow members "
                     "(a defect worth reporting)")
        lines.append(line)
    return lines


def register(subparsers: Any) -> None:
    """Add the ``batch`` sub-command to an ``argparse`` sub-parser collection."""
    p = subparsers.add_parser(
        "batch", help="certify a family of plants (parallel, resumable, Dask)",
        description="Certify every member of a family and report the family-wide HIGS gain.",
        epilog=SPEC_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(func=run)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def _time_limit(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds (a number), got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(
            f"expected a finite number of seconds >= 0 (0: no limit), got {text!r}")
    return None if value == 0 else value


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``nicert batch``."""
    p.add_argument("spec", metavar="SPEC", help="family spec or model file/directory")
    p.add_argument("--out", required=True, type=Path,
                   help="results file (JSON lines, appended chunk by chunk)")
    p.add_argument("--resume", action="store_true",
                   help="continue OUT (same family and options): skip members that already "
                        "have a row")
    p.add_argument("--jobs", "-j", type=_positive_int, default=None,
                   help="worker processes / LocalCluster workers (default: all cores)")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="default: auto (this process for small or cheap families, worker "
                        "processes when a measured pilot says they are faster), or dask when "
                        "--scheduler is given")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="Dask scheduler address, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--chunk-size", type=_positive_int, default=None,
                   help="members per task (default: about 0.5 s of measured work)")
    p.add_argument("--time-limit", type=_time_limit, default=60.0,
                   help="seconds per member before it becomes a timeout row (0: no limit)")
    p.add_argument("--csv", type=Path, default=None, help="also write every row as CSV")
    p.add_argument("--certificates", type=Path, default=None, metavar="DIR",
                   help="write one certificate per member (DIR/<id>.json; an id that ends in "
                        ".json is the file name); never overwrites")
    p.add_argument("--progress", choices=("auto", "always", "never"), default="auto",
                   help="progress on stderr: a bar on a terminal, a line every 10 s otherwise "
                        "(auto and always; never: none)")


class _TqdmProgress:
    """A :class:`Progress` callback drawing a ``tqdm`` bar."""

    def __init__(self, stream: TextIO) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=None, file=stream, unit="member", dynamic_ncols=True,
                        smoothing=0.1)
        self.done = 0

    def __call__(self, p: Progress) -> None:
        if self.bar.total != p.total:
            self.bar.total = p.total
        self.bar.update(p.done - self.done)
        self.done = p.done
        c = p.counts
        self.bar.set_postfix_str(f"ni {c.get('ni', 0)} not_ni {c.get('not_ni', 0)} "
                                 f"inconclusive {c.get('inconclusive', 0)}", refresh=False)

    def close(self) -> None:
        self.bar.close()


def _progress(mode: str, err: TextIO) -> Any:
    if mode == "never":
        return None
    tty = bool(getattr(err, "isatty", lambda: False)())
    if tty:
        return _TqdmProgress(err)
    return ProgressLine(err, tty=False, interval=10.0)


def run(args: argparse.Namespace, *, stdout: TextIO | None = None,
        stderr: TextIO | None = None) -> int:
    """Execute ``nicert batch`` for parsed arguments; returns the exit status."""
    out = stdout or sys.stdout
    err = stderr or sys.stderr
    backend = args.backend or ("dask" if args.scheduler else "auto")
    name, params = parse_spec(args.spec)
    if backend in ("auto", "processes") and (args.jobs or default_jobs()) > 1 \
            and _family_size(args.spec, params) - _rows_written(args) > SMALL:
        mp_context()  # the workers' fork server imports nicert while the family is read
    members = members_from_spec(args.spec)
    bar = _progress(args.progress, err)
    try:
        with _terminate_as_interrupt():
            result = certify_family(members, backend=backend, jobs=args.jobs,
                                    chunk_size=args.chunk_size, time_limit=args.time_limit,
                                    out=args.out, resume=args.resume,
                                    certificates=args.certificates, progress=bar,
                                    scheduler=args.scheduler, family=args.spec,
                                    family_params={"family": name, **params})
    except KeyboardInterrupt as exc:
        if bar is not None:
            bar.close()
        sig = exc.signum if isinstance(exc, Terminated) else signal.SIGINT
        err.write(f"nicert batch: interrupted ({signal.Signals(sig).name}); the workers are "
                  f"stopped, finished rows are in {args.out}; re-run with --resume to "
                  "continue\n")
        return 128 + int(sig)
    if bar is not None:
        bar.close()
    if args.csv is not None:
        write_csv(result.rows, args.csv)
    out.write(format_summary(result, spec=args.spec) + "\n")
    out.flush()
    malformed = [r for r in result.rows if r.error == "malformed"]
    if malformed:
        err.write(f"nicert: error: {len(malformed)} member(s) could not be read (bad input; "
                  f"their rows say why), e.g. {malformed[0].id}: {malformed[0].reason}\n")
        return 2
    return 0 if result.summary.certified_for_all else 1


def _lines(path: Path) -> int:
    """Newlines in a file (``0`` if it cannot be read)."""
    try:
        with path.open("rb") as fh:
            return sum(block.count(b"\n") for block in iter(lambda: fh.read(1 << 20), b""))
    except OSError:
        return 0


def _family_size(spec: str, params: dict[str, Any]) -> int:
    """Members a spec names, as far as is known before reading it (``0``: unknown): the
    ``count`` of a built-in family, the entries of a directory, the lines of a ``.jsonl``."""
    if "count" in params:
        return int(params["count"])
    path = Path(spec)
    if path.is_dir():
        with contextlib.suppress(OSError):
            return sum(1 for _ in os.scandir(path))
    if path.suffix.lower() == ".jsonl":
        return _lines(path)
    return 0


def _rows_written(args: argparse.Namespace) -> int:
    """Lines of the results file a ``--resume`` continues (an upper bound of its rows)."""
    return _lines(Path(args.out)) if args.resume else 0


class Terminated(KeyboardInterrupt):
    """``SIGTERM`` (or ``SIGHUP``) received: unwinds like Ctrl-C, so the run's cleanup stops
    the workers and closes the results file."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(signum)


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """While the batch runs, ``SIGTERM`` / ``SIGHUP`` raise :class:`Terminated` (main thread
    only: elsewhere the handlers cannot be set)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signals = [signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    old = {s: signal.signal(s, _raise_terminated) for s in signals}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def main(argv: list[str] | None = None) -> int:
    """``nicert batch`` on its own (same options), e.g. ``python -m nicert.cli.batch_cmd``."""
    parser = argparse.ArgumentParser(prog="nicert batch", epilog=SPEC_HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    args = parser.parse_args(argv)
    from nicert.cli import report_error

    try:
        return run(args)
    except Exception as exc:
        code = report_error(exc)
        if code is None:
            raise
        return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
