"""``nicert certify`` and ``nicert verify``: NI certificates from the command line.

Thin layer over :func:`nicert.certify`, :meth:`nicert.NICertificate.verify`,
:func:`nicert.admissible_kh` and :func:`nicert.storage_matrix`; every number printed comes
from the public API. The default plant is the MEMS nanopositioner of Section IV of the paper.

Exit status of ``certify``: 0 ``ni``, 1 ``not_ni``, 3 ``inconclusive``, 2 for a usage or file
error. Exit status of ``verify``: 0 when the independent re-check passes, 1 otherwise, 2 for a
usage or file error. A certificate file carries the tolerances it was made with; ``verify``
combines them with the defaults so that a file can only make the check stricter, and rejects
non-finite, zero, negative or unknown tolerances (exit 2).
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from nicert.cli.argtypes import positive_float
from nicert.errors import CertificateFormatError, ParameterError

__all__ = ["EXIT_CODES", "PAPER_KH", "register"]

#: HIGS gain used in Section IV of the paper (the default ``--kh`` for the built-in MEMS model).
PAPER_KH = 0.4939

#: Largest state dimension for which ``Y`` is printed in full.
MAX_PRINTED_STATES = 8

#: Exit code of ``nicert certify`` for each certificate status.
EXIT_CODES: dict[str, int] = {"ni": 0, "not_ni": 1, "inconclusive": 3}


def register(subparsers: Any) -> None:
    """Add the ``certify`` and ``verify`` sub-commands to an argparse sub-parser set.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The object returned by :meth:`argparse.ArgumentParser.add_subparsers`.
    """
    p = subparsers.add_parser(
        "certify", help="certify that a plant is negative imaginary (or show it is not)",
        description="Run nicert.certify on a plant and print what was proved: status, route, "
                    "the independent re-check, margins, Y, G(0), the admissible HIGS gains "
                    "of Theorem 2 and whether the storage matrix of W is positive definite. "
                    "Exit code 0 ni, 1 not_ni, 3 inconclusive, 2 error.")
    p.add_argument("plant_file", metavar="PLANT_FILE", nargs="?", default=None,
                   help="plant file (.json/.npz/.mat with A, B, C[, D]); default: the MEMS "
                        "nanopositioner of Section IV")
    p.add_argument("--json", action="store_true",
                   help="print the certificate JSON instead of the summary (default: the "
                        "summary)")
    p.add_argument("--out", metavar="CERT.json", default=None,
                   help="write the certificate JSON to this file (default: not written)")
    p.add_argument("--time-limit", type=positive_float, default=None, metavar="SECONDS",
                   help="stop starting new work after this many seconds; the answer is then "
                        "inconclusive with 'time limit' in its message (default: no limit)")
    p.add_argument("--kh", type=positive_float, default=None, metavar="K",
                   help="HIGS gain k_h for the storage-matrix check (default: half the "
                        "supremum; 0.4939, the paper's value, for the built-in MEMS model)")
    p.add_argument("--free-body", action="store_true",
                   help="judge by the extended NI definition of Mabrok, Kallapur, Petersen "
                        "and Lanzon (IEEE TAC 2014), which admits rigid-body modes (double "
                        "poles at the origin with a PSD lim s^2 G(s)); default: Definition 1 "
                        "of the paper")
    p.add_argument("--ts", type=positive_float, default=None, metavar="T",
                   help="sample time in s: certify the ZOH sampling of the plant ZOH-NI "
                        "(--json / --out then give the ZOH-NI certificate; exit 0 zoh_ni, "
                        "3 inconclusive; default: the continuous-time certificate)")
    p.set_defaults(func=_cmd_certify)

    q = subparsers.add_parser(
        "verify", help="re-check a certificate file without any solver",
        description="Load a certificate written by 'nicert certify --out', recompute every "
                    "condition from the plant and Y (or the witness) alone and print each "
                    "check. Exit code 0 if it passes, 1 otherwise, 2 for a bad file.")
    q.add_argument("cert_file", metavar="CERT.json", help="certificate file")
    q.set_defaults(func=_cmd_verify)


# ----------------------------------------------------------------------- formatting
def _fmt_matrix(M: Any, indent: str = "    ") -> str:
    """A matrix as indented rows of ``%.6g`` numbers."""
    arr = np.atleast_2d(np.asarray(M, dtype=float))
    rows = ["  ".join(f"{v:>13.6g}" for v in row) for row in arr]
    return "\n".join(indent + r for r in rows)


def _fmt_value(M: Any) -> str:
    """A 1x1 matrix as a number, anything larger as indented rows."""
    arr = np.atleast_2d(np.asarray(M, dtype=float))
    if arr.shape == (1, 1):
        return f"{arr[0, 0]:.6g}"
    return "\n" + _fmt_matrix(arr)


def _print_checks(report: Any) -> None:
    verdict = "passed" if report.passed else "FAILED"
    print(f"verification   {verdict} (recomputed from the plant alone)")
    for c in report.checks:
        mark = "ok  " if c.passed else "FAIL"
        print(f"  [{mark}] {c.name:<38} value {c.value:>11.3e}   limit {c.limit:>9.1e}"
              + (f"   ({c.meaning})" if c.meaning else ""))


def _print_dict(title: str, d: dict[str, float]) -> None:
    if not d:
        return
    print(title)
    for k, v in d.items():
        print(f"  {k:<22} {v:.3e}")


def _print_witness(w: Any) -> None:
    print(f"witness        {w.kind}: {w.detail}")
    if w.omega is not None:
        print(f"  omega        {w.omega:.9g} rad/s")
    if w.eigenvalue is not None:
        print(f"  eigenvalue   {w.eigenvalue:.6g}")
    if w.pole is not None:
        print(f"  pole         {w.pole:.9g}")


def _print_closed_loop(cert: Any, kh: float | None, is_paper: bool) -> None:
    """G(0), sup k_h (Theorem 2) and the storage matrix P of W at one k_h."""
    from nicert import admissible_kh, storage_matrix

    plant = cert.plant
    try:
        g0 = plant.dc_gain()
    except ZeroDivisionError as exc:
        print(f"G(0)           undefined: {exc}")
        print("HIGS           not covered: Theorem 2 needs a finite G(0) (no admissible k_h, "
              "no storage function W for a pole at the origin)")
        return
    print(f"G(0)           {_fmt_value(g0)}")
    if not cert.is_ni:
        return
    try:
        sup = admissible_kh(plant)
    except ValueError as exc:  # ParameterError: G(0) not positive beyond rounding
        print(f"sup k_h        undefined: {exc}")
        return
    sup_text = "inf (lambda_max(G(0)) <= 0)" if math.isinf(sup) else f"{sup:.6g}"
    print(f"sup k_h        {sup_text}   (Theorem 2: k_h lambda_max(G(0)) < 1)")
    if kh is None:
        kh = PAPER_KH if is_paper else (1.0 if math.isinf(sup) else 0.5 * sup)
        origin = "paper, Section IV" if is_paper else "default"
    else:
        origin = "--kh"
    try:
        sm = storage_matrix(cert, kh)
    except ValueError as exc:
        print(f"storage W      not evaluated at k_h = {kh:.6g}: {exc}")
        return
    verdict = "positive definite" if sm.is_pd else "NOT positive definite"
    print(f"storage W      k_h = {kh:.6g} ({origin}): P = [[Y^-1, -C^T], [-C, I/k_h]] is "
          f"{verdict}")
    print(f"               lambda_min(I/k_h - C Y C^T) = {sm.schur_min_eig:.6g}, "
          f"lambda_min(P) / lambda_max(P) = {sm.min_eig_rel:.3g}")


def _print_summary(cert: Any, report: Any, kh: float | None, is_paper: bool,
                   source: str) -> None:
    plant = cert.plant
    name = plant.name or source
    size = f"n = {plant.n_states} states, m = {plant.n_io} input(s)/output(s)"
    print(f"plant          {name} ({size})")
    if cert.reduced_from is not None:
        print(f"               reduced from a non-minimal realization with "
              f"{cert.reduced_from} states")
    print(f"status         {cert.status}")
    print(f"route          {cert.route or '--'}")
    print(f"message        {cert.message}")
    _print_checks(report)
    _print_dict("margins", cert.margins)
    _print_dict("residuals", cert.residuals)
    if cert.Y is not None:
        if plant.n_states <= MAX_PRINTED_STATES:
            print("Y")
            print(_fmt_matrix(cert.Y))
        else:
            print(f"Y              {plant.n_states} x {plant.n_states} (use --json to see it)")
    if cert.witness is not None:
        _print_witness(cert.witness)
        if getattr(cert, "violation", None) is not None:
            print(f"violation      {cert.violation.summary()}")
    _print_closed_loop(cert, kh, is_paper)
    if cert.attempts:
        print("attempts")
        for a in cert.attempts:
            print(f"  {a}")


# ------------------------------------------------------------------------- commands
def _cmd_certify(args: argparse.Namespace) -> int:
    from nicert import Plant, certify
    from nicert.models import examples

    if args.free_body and args.ts is not None:
        raise ParameterError("argument '--free-body': cannot be combined with '--ts' (ZOH-NI "
                             "is certified under Definition 1 only)")
    if args.plant_file is None:
        plant = examples.mems_nanopositioner()
        is_paper, source = True, "built-in MEMS model"
    else:
        plant = Plant.from_file(args.plant_file)
        is_paper, source = False, str(args.plant_file)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cert = certify(plant, time_limit=args.time_limit, free_body=args.free_body)
    for w in caught:
        print(f"nicert: warning: {w.message}", file=sys.stderr)
    if args.ts is not None:  # ZOH-NI certificate of the sampled plant
        from nicert.cli.digital_cmd import certify_sampled

        return certify_sampled(args, cert)
    report = cert.verify()
    if args.out is not None:
        Path(args.out).write_text(cert.to_json(indent=2) + "\n")
    if args.json:
        print(cert.to_json(indent=2))
        if args.out is not None:
            print(f"nicert: certificate written to {args.out}", file=sys.stderr)
    else:
        _print_summary(cert, report, args.kh, is_paper, source)
        if args.out is not None:
            print(f"wrote          {args.out}")
    return EXIT_CODES[str(cert.status)]


def _differs(tol: Any) -> list[str]:
    """Tolerances of a certificate that differ from the defaults."""
    from dataclasses import fields

    from nicert import Tolerances

    default = Tolerances()
    return [f"{f.name} = {getattr(tol, f.name):.3g} (default {getattr(default, f.name):.3g})"
            for f in fields(default) if getattr(tol, f.name) != getattr(default, f.name)]


def _cmd_verify(args: argparse.Namespace) -> int:
    from nicert import NICertificate
    from nicert.ni.certificate import load_json

    path = Path(args.cert_file)
    if path.is_dir():
        raise CertificateFormatError(f"argument 'CERT.json': {path} is a directory, not a file")
    if not path.exists():
        raise CertificateFormatError(f"argument 'CERT.json': {path} does not exist")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CertificateFormatError(f"argument 'CERT.json': {path} is not UTF-8 text "
                                     "(certificates are UTF-8 JSON)") from None
    from nicert.cli.digital_cmd import verify_zoh
    from nicert.digital.certificate import ZOH_FORMAT

    try:
        data = load_json(text)  # once: huge integers, NaN, deep nesting are named errors
        if isinstance(data, dict) and data.get("format") == ZOH_FORMAT:
            return verify_zoh(args, data)  # dispatch on the file's "format" field
        cert = NICertificate.from_dict(data)
    except CertificateFormatError as exc:
        raise type(exc)(f"{path}: {exc}") from None
    # verify() combines the file's tolerances with the defaults: a file can only tighten them
    report = cert.verify()
    plant = cert.plant
    print(f"certificate    {args.cert_file}")
    print(f"plant          {plant.name or '--'} (n = {plant.n_states}, m = {plant.n_io})")
    print(f"status         {cert.status} (route {cert.route or '--'})")
    if cert.witness is not None:
        _print_witness(cert.witness)
    _print_checks(report)
    other = _differs(cert.tolerances)
    if other:
        print(f"tolerances     the file's differ from the defaults: {'; '.join(other)}")
        print("               judged with the stricter of the two, field by field")
    return 0 if report.passed else 1
