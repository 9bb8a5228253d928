"""Benchmark: nicert.certify against the naive cvxpy formulation and against eig(A).

Two suites, both measured in one run on the same plants:

``core`` (issue 2)
    Random NI plants from :func:`nicert.families.random_ni_plant` (sums of modes in random
    coordinates, damping 1e-3..1e-1, modes over 1-3 decades, SISO and MIMO, n = 2..40):
    fraction certified *and verified*, median time per plant, for nicert and for the naive
    formulation (one fresh cvxpy + Clarabel problem per plant). Plus the non-NI set: every
    verdict there must not be ``ni``.
``scale`` (issue 5)
    n = 10..500, SISO and MIMO, modal and mechanical (non-proportional damping) plants:
    median time of one ``numpy.linalg.eig(A)`` (the reference cost), of nicert's verified
    certificate, their ratio, the routes used, the fraction verified, the naive formulation
    where it finishes (n <= 40), and the exponent of nicert's time growth fitted over
    n = 20..200.

Run ``python benchmarks/bench_certify.py --suite core`` or ``--suite scale`` (``--quick`` for
a smoke run). Timings are wall-clock medians on a shared machine: compare ratios, not
absolute times.
"""

from __future__ import annotations

import os

# one BLAS thread, as in nicert's batch workers: on 2 shared cores multi-threaded BLAS makes
# timings of small matrices erratic. Baseline and nicert run under the same setting.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import statistics
import time
import warnings
from collections import Counter
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from naive import naive_certify  # benchmarks/naive.py

import nicert
from nicert.families import random_ni_plant, random_non_ni_plant

warnings.simplefilter("ignore")


def _time(fn: Callable[[], Any], repeat: int = 1) -> tuple[float, Any]:
    best = float("inf")
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def _eig_time(A: np.ndarray) -> float:
    reps = 5 if A.shape[0] <= 100 else 2
    return _time(lambda: np.linalg.eig(A), reps)[0]


def _plant(n: int, m: int, seed: int, *, structure: str = "modal") -> nicert.Plant:
    rng = np.random.default_rng(seed)
    decades = float(rng.uniform(1.0, 3.0))
    p = random_ni_plant(n, m, rng=rng, damping=(1e-3, 1e-1), decades=decades,
                        structure=structure, condition=1e2)
    assert isinstance(p, nicert.Plant)
    return p


def core(count: int, naive_count: int) -> None:
    print("== core: random NI plants in random coordinates (damping 1e-3..1e-1, 1-3 decades)")
    print(f"   {count} plants per row for nicert, the first {naive_count} of them for naive")
    hdr = (f"{'n':>4} {'m':>2} | {'nicert verified':>16} {'median ms':>10} "
           f"{'stacked ms':>10} | {'naive verified':>15} {'median ms':>10} | {'speed-up':>8}")
    print(hdr)
    print("-" * len(hdr))
    total = ok_total = 0
    for n in (2, 4, 10, 20, 40):
        for m in (1, 2):
            if m > n // 2:
                continue
            times, ntimes = [], []
            ok = nok = 0
            plants = [_plant(n, m, 1000 * n + 10 * m + i) for i in range(count)]
            ts, many = _time(partial(nicert.certify_many, plants))
            ok_many = sum(c.status is nicert.Status.NI and c.verify().passed for c in many)
            for i, p in enumerate(plants):
                dt, cert = _time(partial(nicert.certify, p))
                times.append(dt)
                good = cert.status is nicert.Status.NI and cert.verify().passed
                ok += good
                if i < naive_count:
                    res = naive_certify(p)
                    ntimes.append(res.seconds)
                    nok += res.verified
            total += 2 * count
            ok_total += ok + ok_many
            tm, ntm = statistics.median(times), statistics.median(ntimes)
            print(f"{n:>4} {m:>2} | {ok:>7}/{count:<8} {tm * 1e3:>10.2f} "
                  f"{ts / count * 1e3:>10.3f} | "
                  f"{nok:>6}/{naive_count:<8} {ntm * 1e3:>10.2f} | {ntm / tm:>7.1f}x")
    print(f"nicert: {ok_total}/{total} certified and verified ({100 * ok_total / total:.2f} %),"
          " certify and certify_many counted separately")
    # non-NI set: zero false certificates allowed
    verdicts: Counter[str] = Counter()
    false_certs = 0
    unverified_witness = 0
    reasons = ("negative_residue", "phase", "rhp_pole", "origin_pole")
    for reason in reasons:
        for n in (2, 4, 10, 20):
            for i in range(max(count // 10, 3)):
                p, _why = random_non_ni_plant(n, 1 + i % 2, rng=7919 * n + i, reason=reason)
                cert = nicert.certify(p)
                verdicts[f"{reason}:{cert.status.value}"] += 1
                false_certs += cert.status is nicert.Status.NI
                if cert.status is nicert.Status.NOT_NI and not cert.verify().passed:
                    unverified_witness += 1
    print("non-NI set verdicts:", dict(sorted(verdicts.items())))
    print(f"false certificates: {false_certs}; not_ni witnesses failing re-check: "
          f"{unverified_witness}")


def scale(count: int, ns: tuple[int, ...]) -> None:
    print("== scale: time of a verified certificate vs one numpy.linalg.eig(A)")
    print("   one = nicert.certify per plant; stacked = nicert.certify_many on the row's plants")
    hdr = (f"{'n':>4} {'kind':>7} | {'eig ms':>8} {'one ms':>8} {'ratio':>6} "
           f"{'stacked ms':>10} {'ratio':>6} | {'verified':>9} {'routes':<26} | "
           f"{'naive ms':>8} {'naive ok':>8}")
    print(hdr)
    print("-" * len(hdr))
    fit: dict[int, list[float]] = {}
    fit_all: dict[int, list[float]] = {}
    for n in ns:
        for kind, m, structure in (("siso", 1, "modal"), ("mimo-3", 3, "modal"),
                                   ("mech-2", 2, "mechanical")):
            reps = count if n <= 100 else max(2, count // 4)
            plants = [_plant(n, m, 31 * n + 7 * m + i, structure=structure)
                      for i in range(reps)]
            eigs, times = [], []
            ok = 0
            routes: Counter[str] = Counter()
            ntimes: list[float] = []
            nok = 0
            for i, p in enumerate(plants):
                eigs.append(_eig_time(p.A))
                dt, cert = _time(partial(nicert.certify, p))
                times.append(dt)
                good = cert.status is nicert.Status.NI and cert.verify().passed
                ok += good
                routes[cert.route or cert.status.value] += 1
                if n <= 40 and i < 3:
                    res = naive_certify(p)
                    ntimes.append(res.seconds)
                    nok += res.verified
            ts, many = _time(partial(nicert.certify_many, plants))
            ok_many = sum(c.status is nicert.Status.NI and c.verify().passed for c in many)
            ts /= reps
            te, tn = statistics.median(eigs), statistics.median(times)
            fit_all.setdefault(n, []).append(tn)
            if structure == "modal":
                fit.setdefault(n, []).append(tn)
            rstr = ",".join(f"{k}:{v}" for k, v in routes.most_common())
            naive = (f"{statistics.median(ntimes) * 1e3:>8.1f} {nok:>4}/{len(ntimes):<3}"
                     if ntimes else f"{'-':>8} {'-':>8}")
            ver = f"{ok}+{ok_many}/{2 * reps}"
            print(f"{n:>4} {kind:>7} | {te * 1e3:>8.3f} {tn * 1e3:>8.2f} {tn / te:>6.1f} "
                  f"{ts * 1e3:>10.3f} {ts / te:>6.1f} | {ver:>9} {rstr:<26} | {naive}")
    for label, data in (("all kinds", fit_all), ("modal kinds", fit)):
        pts = [(n, statistics.median(v)) for n, v in data.items() if 20 <= n <= 200]
        if len(pts) >= 2:
            x = np.log([p[0] for p in pts])
            y = np.log([p[1] for p in pts])
            slope = float(np.polyfit(x, y, 1)[0])
            print(f"fitted exponent of nicert.certify time over n = 20..200 ({label}): "
                  f"n^{slope:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suite", choices=("core", "scale", "all"), default="all")
    ap.add_argument("--count", type=int, default=100, help="plants per row (core)")
    ap.add_argument("--naive-count", type=int, default=10, help="naive solves per row (core)")
    ap.add_argument("--quick", action="store_true", help="a small smoke run")
    args = ap.parse_args()
    if args.quick:
        args.count, args.naive_count = 6, 2
    if args.suite in ("core", "all"):
        core(args.count, args.naive_count)
    if args.suite in ("scale", "all"):
        ns = (10, 20, 40, 100, 200) if args.quick else (10, 20, 40, 100, 200, 500)
        scale(3 if args.quick else 8, ns)


if __name__ == "__main__":
    main()
