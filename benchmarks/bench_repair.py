"""Benchmark (issue 24): ``nicert.enforce_ni`` on the stored repair cases, one table.

The cases are ``tests/data/repair_cases.npz`` (recipe ``repair_cases`` of ``tests/stored.py``,
judged by the oracle in ``tests/test_repair_stored.py``). Columns:

``violation``
    ``Repair.change.floor``: the larger of the size the violation report gives the given
    plant's witness (``||skew G(0)||`` for a skew ``G(0)``, ``max -lambda_min(j(G - G^*)) / 2``
    sampled for a frequency witness) and that maximum on the repair's grid, relative to the
    sampled ``||G||_inf`` there. No NI model changes ``G`` by less. (Code without
    ``Change.floor``: ``cert.violation.size`` over the bench's own sampled ``||G||_inf``.)
``change``
    ``Repair.change.value``: a proved bound on the edit plus the sampled modal-form error,
    never below the sampled change, relative to the same ``||G||_inf``.
``ratio``
    ``change / violation`` (the issue asks for at most 2 on rounding-level cases).
``x certify``
    ``enforce_ni`` wall time over ``certify`` of the given plant, timed in the same run (the
    baseline).

``--band-rows`` adds rows with a ``band``: the in-band change bound (``Change.in_band``)
against that of the repair without a band, sampled on the band.

Usage: ``python benchmarks/bench_repair.py [--cases asym-1e-8 ...] [--band-rows]``.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

import nicert
from nicert import Plant

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "repair_cases.npz"
CASES = ["asym-1e-9", "asym-1e-8", "asym-1e-7", "asym-1e-6", "asym3-1e-7", "negres-1e-4",
         "integrated-23", "integrated-269", "integrated-269-masked", "far-0.5"]
BANDS = {"negres-1e-4": (0.01, 0.5), "integrated-23": (0.5, 3.0)}


def load(case: str) -> Plant:
    with np.load(DATA) as f:
        return Plant(*(f[f"{case}/{k}"] for k in "ABCD"), name=case)


def _quiet(fn, *a, **k):  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


def _gscale(p: Plant) -> float:
    """Sampled ``||G||_inf`` when the repair does not report its own (older versions)."""
    from nicert.ni.violation import sample_grid

    return float(np.max(np.linalg.norm(p.freqresp(sample_grid(p, points=300, per_pole=5)), 2,
                                       axis=(1, 2))))


def _in_band(rep: nicert.Repair, plant: Plant, band: tuple[float, float]) -> float:
    w = np.geomspace(band[0], band[1], 400)
    assert rep.plant is not None
    d = np.linalg.norm(rep.plant.freqresp(w) - plant.freqresp(w), 2, axis=(1, 2))
    return float(np.max(d))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=CASES)
    ap.add_argument("--band-rows", action="store_true")
    args = ap.parse_args()
    _quiet(nicert.enforce_ni, load("negres-1e-4"))  # warm-up: imports, first solver calls
    print(f"{'case':<21} {'n':>4} {'given':<13} {'violation':>10} {'result':<10} "
          f"{'method':<16} {'change':>10} {'ratio':>6} {'certificate':<22} {'seconds':>8} "
          f"{'x certify':>9}")
    for case in args.cases:
        p = load(case)
        t = time.perf_counter()
        given = _quiet(nicert.certify, p)
        base = time.perf_counter() - t
        rep = _quiet(nicert.enforce_ni, p)
        ch = rep.change
        scale = (getattr(ch, "scale", 0.0) if ch is not None else 0.0) or _gscale(p)
        viol = given.violation
        vrel = viol.size / scale if viol is not None and scale > 0 else float("nan")
        # the repair's own floor also covers a plant without a proved witness (sampled)
        vrel = getattr(ch, "floor", 0.0) or vrel
        val = ch.value if ch is not None else float("nan")
        ratio = val / vrel if vrel > 0 else float("nan")
        cert = "--"
        if rep.certificate is not None and str(rep.certificate.status) == "ni":
            ok = rep.certificate.verify().passed
            cert = f"ni ({rep.certificate.route}{', verify ok' if ok else ', VERIFY FAILED'})"
        kind = f"{given.status}" + (f" ({viol.kind})" if viol is not None else "")
        method = getattr(ch, "method", "") or "-"
        print(f"{case:<21} {p.n_states:>4} {kind[:13]:<13} {vrel:>10.3g} {rep.status:<10} "
              f"{method[:16]:<16} {val:>10.3g} {ratio:>6.3g} {cert:<22} {rep.seconds:>8.2f} "
              f"{rep.seconds / base:>9.1f}")
    if args.band_rows:
        print()
        print(f"{'case':<15} {'band (rad/s)':<14} {'in-band bound':>13} {'sampled':>10} "
              f"{'no-band sampled':>15} {'method':<12}")
        for case, band in BANDS.items():
            p = load(case)
            free = _quiet(nicert.enforce_ni, p)
            inb = _quiet(nicert.enforce_ni, p, band=band)
            c = inb.change
            assert c is not None
            ib = getattr(c, "in_band", None)
            sc = getattr(c, "scale", 0.0)
            print(f"{case:<15} {band!s:<14} "
                  f"{(ib * sc if ib is not None else float('nan')):>13.3g} "
                  f"{_in_band(inb, p, band):>10.3g} {_in_band(free, p, band):>15.3g} "
                  f"{getattr(c, 'method', '-'):<12}")
        print("(absolute ||dG(jw)||_2; sampled on 400 log-spaced points of the band)")


if __name__ == "__main__":
    main()
