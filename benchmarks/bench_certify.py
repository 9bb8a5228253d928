"""Benchmark: nicert.certify against the naive cvxpy formulation and against eig(A).

Three suites, each measured in one run on the same plants:

``core`` (issue 2)
    Random NI plants from :func:`nicert.families.random_ni_plant` (sums of modes in random
    coordinates, damping 1e-3..1e-1, modes over 1-3 decades, SISO and MIMO, n = 2..40):
    fraction certified *and verified*, median time per plant, for nicert and for the naive
    formulation (one fresh cvxpy + Clarabel problem per plant). Plus the non-NI set: every
    verdict there must not be ``ni``.
``scale`` (issue 9)
    The lemma pipeline at n = 200, 400, 800, 2000 on random NI plants (random coordinates,
    cond(T) = 1e2) and on sums of lightly damped modes in Gaussian coordinates (T with
    i.i.d. N(0, 1/n) entries), and on spring-mass chains of N = 10..200 masses in physical
    coordinates ``[q; dq/dt]`` (both ends grounded, or the right end free; no, proportional or
    non-proportional damping). Per plant: one ``eig(A)`` (the reference), the route time
    (``prepare`` + the routes until the first candidate that passes — the one ``eig`` is
    inside it), and the ``check_lemma`` time, separately, as ratios to ``eig(A)``; with
    ``--memory``, the peak resident memory of ``eig(A)``, of the route and of the whole
    ``certify`` (fresh processes).
``growth`` (issue 5)
    n = 10..500, SISO and MIMO, modal and mechanical (non-proportional damping) plants:
    median time of one ``numpy.linalg.eig(A)`` (the reference cost), of nicert's verified
    certificate, their ratio, the routes used, the fraction verified, the naive formulation
    where it finishes (n <= 40), and the exponent of nicert's time growth fitted over
    n = 20..200.

``small`` (issues 8 and 9, n <= 40)
    Spring-mass chains (N = 10, 20) and random NI plants (n = 10, 20, 40): per plant, the
    LAPACK work a sound ``certify`` cannot skip (the pole screen's ``eig`` with left and right
    eigenvectors, the QZ of the Definition-1 pencil) and the whole ``certify`` /
    ``certify_many`` as ratios to one ``eig(A)``, and the Python-level calls of one
    ``certify``: where the time goes when ``eig(A)`` itself takes tens of microseconds.

``stack`` (issue 25)
    NI plants and not-NI plants of the same sizes (n = 10, 20, 40, 100; the not-NI ones are
    the same family with one mode of negative gain, ``random_non_ni_plant(...,
    reason="negative_residue")``): the whole ``certify`` per plant (best of 3 from cold, the
    two kinds timed interleaved), and ``certify_many`` on stacks of 1, 10, 100 and 1000
    plants (per plant; best of 3 from cold up to 100 plants, one run of 1000), as ratios to
    one ``eig(A)`` of plants of the size (median over both kinds, best of 7 each, same run),
    the ratio not-NI / NI of the median ``certify`` times,
    ``verify_many`` of the largest stack's certificates (the batch re-check), per plant, and
    how many members of the largest stack the stacked stages of ``certify_many``
    (:mod:`nicert.ni.stack`, :mod:`nicert.ni.stack_ni`) decide themselves (the rest go to
    ``certify``).

Run ``python benchmarks/bench_certify.py --suite core``, ``--suite scale``, ``--suite small``
or ``--suite growth``
(``--quick`` for a smoke run). Timings are CPU times of this process (``--clock wall`` for
elapsed time), baseline and nicert alike, on a shared machine: compare ratios, not absolute
times.
"""

from __future__ import annotations

import os

# one BLAS thread, as in nicert's batch workers: on 2 shared cores multi-threaded BLAS makes
# timings of small matrices erratic. Baseline and nicert run under the same setting.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import json
import math
import resource
import statistics
import subprocess
import sys
import time
import warnings
from collections import Counter
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from naive import naive_certify  # benchmarks/naive.py

import nicert
from nicert.models.families import random_ni_plant, random_non_ni_plant
from nicert.ni.certificate import check_lemma
from nicert.ni.check import Tolerances
from nicert.ni.enclosures import _cached_block_pole_bounds
from nicert.ni.lemma.routes import candidates, prepare
from nicert.ni.stack import stacked_stage
from nicert.ni.stack_ni import ni_stacked

warnings.simplefilter("ignore")

#: The clock of every timing (``--clock``): CPU time of this process by default, which other
#: work on a shared machine does not inflate (one BLAS thread, so CPU time is the work done).
_CLOCK: dict[str, Callable[[], float]] = {"cpu": time.process_time, "wall": time.perf_counter}
_now = _CLOCK["cpu"]


def _time(fn: Callable[[], Any], repeat: int = 1) -> tuple[float, Any]:
    best = float("inf")
    out = None
    for _ in range(repeat):
        t = _now()
        out = fn()
        best = min(best, _now() - t)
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


def growth(count: int, ns: tuple[int, ...]) -> None:
    print("== growth: time of a verified certificate vs one numpy.linalg.eig(A)")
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


# ------------------------------------------------------------------ scale (issue 9)
def gauss_modes(n: int, seed: int) -> nicert.Plant:
    """Lightly damped modes (zeta 1e-3..1e-2, 2 decades) in Gaussian coordinates."""
    rng = np.random.default_rng(seed)
    p = random_ni_plant(n, 1, rng=rng, damping=(1e-3, 1e-2), decades=2.0, condition=None)
    T = rng.standard_normal((n, n)) / np.sqrt(n)
    Ti = np.linalg.inv(T)
    return nicert.Plant(T @ p.A @ Ti, T @ p.B, p.C @ Ti, p.D, name=f"gauss-modes(n={n})")


def random_plant(n: int, seed: int) -> nicert.Plant:
    """A random NI plant (sums of modes, damping 1e-3..1e-1, 2 decades, cond(T) = 1e2)."""
    return random_ni_plant(n, 1, rng=seed, damping=(1e-3, 1e-1), decades=2.0, condition=1e2)


def spring_mass_chain(N: int, *, ends: str = "grounded", damping: str = "none",
                      seed: int = 0, inputs: int = 1) -> nicert.Plant:
    """``N`` masses in a line, collocated force and position, coordinates ``[q; dq/dt]``.

    Masses and springs are 1 +- 10 % (seeded); ``ends``: "grounded" (springs to the ground at
    both ends) or "free" (the right end free; no rigid-body mode). ``damping``: "none",
    "proportional" (``1e-3 (M + K)``) or "non-proportional" (dampers on ~30 % of the links).
    """
    rng = np.random.default_rng(seed)
    mass = rng.uniform(0.9, 1.1, N)
    k = rng.uniform(0.9, 1.1, N + 1)
    if ends == "free":
        k[-1] = 0.0
    K = np.diag(k[:-1] + k[1:]) - np.diag(k[1:-1], 1) - np.diag(k[1:-1], -1)
    if damping == "none":
        Dd = np.zeros((N, N))
    elif damping == "proportional":
        Dd = 1e-3 * (K + np.diag(mass))
    else:
        c = rng.uniform(0.0, 0.05, N + 1) * (rng.random(N + 1) < 0.3)
        Dd = np.diag(c[:-1] + c[1:]) - np.diag(c[1:-1], 1) - np.diag(c[1:-1], -1)
    F = np.zeros((N, inputs))
    F[rng.choice(N, inputs, replace=False), np.arange(inputs)] = 1.0
    Mi = np.diag(1.0 / mass)
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Mi @ K, -Mi @ Dd]])
    B = np.vstack([np.zeros((N, inputs)), Mi @ F])
    C = np.hstack([F.T, np.zeros((inputs, N))])
    return nicert.Plant(A, B, C, name=f"chain(N={N},{ends},{damping})")


def _route_run(p: nicert.Plant) -> tuple[float, float, str, bool, str]:
    """(route s, check s, route name, passed, reason): prepare + routes to the first pass."""
    route_s = check_s = 0.0
    t = _now()
    prep = prepare(p)
    route_s += _now() - t
    it = candidates(prep)
    reasons = []
    while True:
        t = _now()
        cand = next(it, None)
        route_s += _now() - t
        if cand is None:
            return route_s, check_s, "-", False, "; ".join(reasons)
        if cand.Y is None:
            reasons.append(f"{cand.route}: {cand.reason}")
            continue
        t = _now()
        chk = check_lemma(p, cand.Y)
        check_s += _now() - t
        if chk.report.passed:
            return route_s, check_s, cand.route, True, ""
        reasons.append(f"{cand.route}: check failed")


def _fresh(p: nicert.Plant) -> nicert.Plant:
    """The same plant without any cached scaling or eigen-decomposition."""
    return nicert.Plant(p.A, p.B, p.C, p.D, name=p.name)


def _scale_row(label: str, n: int, p: nicert.Plant, *, reps: int,
               with_certify: bool = False) -> tuple[float, bool]:
    eig = statistics.median(_time(lambda: np.linalg.eig(p.A))[0] for _ in range(reps))
    runs = [_route_run(_fresh(p)) for _ in range(reps)]
    rt = statistics.median(r[0] for r in runs)
    ct = statistics.median(r[1] for r in runs)
    _, _, name, ok, why = runs[0]
    cert = ""
    if with_certify:  # the whole certify (lemma check and Definition 1), then verify()
        dt, c = _time(partial(nicert.certify, _fresh(p)))
        _cached_block_pole_bounds.cache_clear()  # verify from cold, as `nicert verify` runs
        vt, rep = _time(c.verify)
        good = c.status is nicert.Status.NI and rep.passed
        cert = (f" {dt * 1e3:>9.1f} {dt / eig:>6.1f} {vt * 1e3:>9.1f} {vt / eig:>6.1f} "
                f"{'ni' if good else c.status.value:>5}")
    print(f"{label:<28} {n:>5} | {eig * 1e3:>9.1f} {rt * 1e3:>9.1f} {rt / eig:>6.2f} "
          f"{ct * 1e3:>9.1f} {ct / eig:>6.2f} | {name:<14} {'yes' if ok else 'NO':>4}{cert}"
          + (f"  ({why[:120]})" if not ok else ""), flush=True)
    return rt / eig, ok


def _rss_kb() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * (resource.getpagesize() // 1024)


def _peak_rss_child(path: str, what: str) -> None:
    import threading

    with np.load(path) as data:
        p = nicert.Plant(data["A"], data["B"], data["C"], data["D"])
    base = _rss_kb()
    peak = [base]
    done = threading.Event()

    def sample() -> None:  # resident set size, sampled every 0.2 ms
        while not done.is_set():
            peak[0] = max(peak[0], _rss_kb())
            time.sleep(2e-4)

    th = threading.Thread(target=sample)
    th.start()
    if what == "eig":
        np.linalg.eig(p.A)
    elif what == "certify":  # the whole certify: the lemma check and Definition 1 too
        nicert.certify(p)
    else:  # the route: prepare + routes up to the first candidate (the check not counted)
        for c in candidates(prepare(p)):
            if c.Y is not None:
                break
    done.set()
    th.join()
    print(json.dumps({"base_kb": base, "peak_kb": peak[0]}))


def _peak_rss(p: nicert.Plant, what: str) -> float:
    """Peak resident memory above the loaded plant's footprint (MB), in a fresh process.

    Sampled from ``/proc/self/statm`` (so LAPACK's workspace counts too, which tracemalloc
    does not see); large arrays are mmap-ed and returned on free, so the peak is the work's.
    """
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = f"{tmp}/plant.npz"
        np.savez(path, A=p.A, B=p.B, C=p.C, D=p.D)
        out = subprocess.run([sys.executable, __file__, "--child-memory", path, what],
                             check=True, capture_output=True, text=True).stdout
    data = json.loads(out.strip().splitlines()[-1])
    return (data["peak_kb"] - data["base_kb"]) / 1024.0


def scale(ns: tuple[int, ...], chains: tuple[int, ...], *, memory: bool) -> None:
    print("== scale: the lemma pipeline vs one numpy.linalg.eig(A) (medians, same run)")
    print("   route = prepare (scaling, the one eig, modal form) + routes until a candidate "
          "passes; check = check_lemma;")
    print("   cert = the whole nicert.certify (lemma check and the frequency-domain test), "
          "verify = its verify() (one run each)")
    hdr = (f"{'plant':<28} {'n':>5} | {'eig ms':>9} {'route ms':>9} {'ratio':>6} "
           f"{'check ms':>9} {'ratio':>6} | {'route':<14} {'pass':>4} "
           f"{'cert ms':>9} {'ratio':>6} {'verify ms':>9} {'ratio':>6} {'ok':>5}")
    print(hdr)
    print("-" * len(hdr))
    worst = 0.0
    fails = 0
    for n in ns:
        reps = 3 if n <= 400 else 1
        for label, make in (("random NI", random_plant), ("gauss lightly damped", gauss_modes)):
            r, ok = _scale_row(label, n, make(n, n), reps=reps, with_certify=True)
            worst, fails = max(worst, r), fails + (not ok)
    print(f"worst route ratio {worst:.2f} (target <= 5); candidates failing the check: {fails}")
    if memory and ns:
        for kind, make in (("random", random_plant), ("gauss", gauss_modes)):
            n = max(ns)
            p = make(n, n)
            me, mr = _peak_rss(p, "eig"), _peak_rss(p, "route")
            mc = _peak_rss(p, "certify")
            print(f"peak RSS above the plant, n = {n}, {kind}: eig {me:.0f} MB, route "
                  f"{mr:.0f} MB, ratio {mr / max(me, 1e-9):.2f}; whole certify {mc:.0f} MB, "
                  f"ratio {mc / max(me, 1e-9):.2f} (target <= 3)")
    print()
    print("== spring-mass chains in physical coordinates [q; dq/dt] "
          "(+ certify: ms, ratio to eig, verdict)")
    hdr = (f"{'plant':<28} {'n':>5} | {'eig ms':>9} {'route ms':>9} {'ratio':>6} "
           f"{'check ms':>9} {'ratio':>6} | {'route':<14} {'pass':>4} "
           f"{'cert ms':>9} {'ratio':>6} {'verify ms':>9} {'ratio':>6} {'ok':>5}")
    print(hdr)
    print("-" * len(hdr))
    worst = 0.0
    fails = 0
    for N in chains:
        for ends in ("grounded", "free"):
            for damping in ("none", "proportional", "non-proportional"):
                p = spring_mass_chain(N, ends=ends, damping=damping, seed=N)
                r, ok = _scale_row(f"N={N} {ends} {damping}", 2 * N, p,
                                   reps=3 if N <= 100 else 1, with_certify=True)
                worst, fails = max(worst, r), fails + (not ok)
    print(f"chains: worst route ratio {worst:.2f} (target <= 10); failing: {fails}")


# ------------------------------------------------------------------ small n (issues 8, 9)
def _best(fn: Callable[[], Any], repeat: int) -> float:
    return _time(fn, repeat)[0]


def small(count: int) -> None:
    """Where the time of a sound certify goes at n <= 40, against one ``eig(A)``.

    Per plant, each timed as the best of several runs in the same process: ``eig(A)`` (the
    reference); the LAPACK work a sound ``certify`` does not skip -- the pole screen's
    ``eig`` with left and right eigenvectors (of the balanced ``A``: the per-pole error
    bounds) and the QZ of the ``(2n + m)``-square pencil of ``G(s) - G(-s)^T`` (the exact
    frequency-domain test of Definition 1; not run for a sign-symmetric realization, whose
    ``G(jw)`` is real); the whole ``certify``; ``certify_many`` on the row (per plant); and
    the number of Python-level function calls of one ``certify`` (:mod:`cProfile`).
    """
    import cProfile
    import pstats

    import scipy.linalg as sla

    from nicert.ni.frequency import _pencil_eigs, even_by_signs

    print("== small: a sound certify at n <= 40 vs one numpy.linalg.eig(A) (medians per row)")
    print("   mandatory = eig + eig with left/right vectors (pole bounds) + pencil QZ "
          "(Definition 1); calls = Python function calls of one certify")
    hdr = (f"{'plant':<16} {'n':>3} | {'eig us':>7} {'eig-LR':>6} {'QZ':>5} {'mandatory':>9} | "
           f"{'certify':>7} {'many':>6} | {'calls':>6} {'verdicts'}")
    print(hdr)
    print("-" * len(hdr))
    rows: list[tuple[str, int, list[nicert.Plant]]] = []
    for N in (10, 20):
        rows.append((f"chain N={N}", 2 * N, [
            spring_mass_chain(N, ends=e, damping=d, seed=N + s)
            for e in ("grounded", "free") for d in ("none", "proportional", "non-proportional")
            for s in range(max(1, count // 6))]))
    for n in (10, 20, 40):
        rows.append((f"random n={n}", n, [random_ni_plant(n, 1 + i % 2, rng=1000 * n + i,
                                                          condition=1e2)
                                          for i in range(count)]))
    nicert.certify(rows[0][2][0])  # imports and caches warm
    for label, n, plants in rows:
        r_lr, r_qz, r_cert, r_many, calls = [], [], [], [], []
        eigs = []
        verdicts: Counter[str] = Counter()
        for p in plants:
            te = _best(lambda: np.linalg.eig(p.A), 7)  # noqa: B023 - called at once
            Ab, _ = sla.matrix_balance(p.A, permute=False, separate=True)
            t_lr = _best(lambda: sla.eig(Ab, left=True, right=True,  # noqa: B023
                                         check_finite=False), 7)
            ps, _ = p.scaled()
            t_qz = 0.0 if even_by_signs(p) else _best(lambda: _pencil_eigs(ps), 7)  # noqa: B023
            tc, cert = _time(lambda: nicert.certify(_fresh(p)), 3)  # noqa: B023
            prof = cProfile.Profile()
            prof.enable()
            nicert.certify(_fresh(p))
            prof.disable()
            calls.append(pstats.Stats(prof).total_calls)
            verdicts[cert.status.value] += 1
            eigs.append(te)
            r_lr.append(t_lr / te)
            r_qz.append(t_qz / te)
            r_cert.append(tc / te)
        fresh = [_fresh(p) for p in plants]
        tm = _time(partial(nicert.certify_many, fresh))[0] / len(plants)
        r_many = [tm / statistics.median(eigs)]
        med = statistics.median
        mand = med([1.0 + a + b for a, b in zip(r_lr, r_qz, strict=True)])
        print(f"{label:<16} {n:>3} | {med(eigs) * 1e6:>7.1f} {med(r_lr):>6.1f} {med(r_qz):>5.1f} "
              f"{mand:>9.1f} | {med(r_cert):>7.1f} {r_many[0]:>6.1f} | {int(med(calls)):>6} "
              f"{dict(verdicts)}", flush=True)


def _cold_certify(p: nicert.Plant, repeat: int) -> float:
    """Best of ``repeat`` runs of ``certify`` on a fresh copy, the pole-bound cache cleared."""
    best = math.inf
    for _ in range(repeat):
        _cached_block_pole_bounds.cache_clear()
        q = _fresh(p)
        t = _now()
        nicert.certify(q)
        best = min(best, _now() - t)
    return best


def stack(ns: tuple[int, ...], stacks: tuple[int, ...]) -> None:
    """certify and certify_many on NI and not-NI plants, against one ``eig(A)`` per plant.

    The NI and the not-NI plants of a size are timed interleaved (plant ``i`` of each kind
    in turn, each ``certify`` the best of 3 from cold), against one ``eig(A)`` reference of
    the size (median over both kinds, best of 7 each): on a shared machine the load then
    changes both kinds alike, and the not-NI / NI ratio is that of the two median times.
    """
    print("== stack: certify / certify_many per plant vs one eig(A) (best of 7), NI and not NI")
    head = " ".join(f"many({s:>4})" for s in stacks)
    print("   stacked = members the stacked stage decides (largest stack); verdicts = certify's "
          "on the first 20")
    print("   verify = verify_many of the largest stack's certificates, per plant")
    print(f"   n kind   |  eig us   certify  {head} |    verify |   stacked | verdicts")
    print("-" * (64 + 10 * len(stacks)))
    nicert.certify(random_ni_plant(10, 1, rng=0))  # imports and caches warm
    big = max(stacks)
    for n in ns:
        kinds = {
            "ni": [random_ni_plant(n, 1, rng=1000 + i, condition=1e2) for i in range(big)],
            "not-ni": [random_non_ni_plant(n, 1, rng=1000 + i, condition=1e2,
                                           reason="negative_residue")[0] for i in range(big)],
        }
        count = min(big, 20)
        eig = statistics.median(_best(lambda: np.linalg.eig(p.A), 7)  # noqa: B023
                                for ps in kinds.values() for p in ps[:count])
        times: dict[str, list[float]] = {k: [] for k in kinds}
        for i in range(count):  # interleaved
            for kind, plants in kinds.items():
                times[kind].append(_cold_certify(plants[i], 3))
        per_kind: dict[str, float] = {}
        for kind, plants in kinds.items():
            sample = plants[:count]
            one = statistics.median(times[kind])
            verdicts = Counter(nicert.certify(_fresh(p)).status.value for p in sample)
            many = []
            for s in stacks:  # best of 3 from cold (fresh plants, no memo) up to 100 plants
                best = math.inf
                for _ in range(3 if s <= 100 else 1):
                    fresh = [_fresh(p) for p in plants[:s]]
                    _cached_block_pole_bounds.cache_clear()
                    best = min(best, _time(partial(nicert.certify_many, fresh))[0] / s)
                many.append(best)
            # what the stacked stages decide on the largest stack (the rest goes to certify)
            fresh = [_fresh(p) for p in plants]
            stage = stacked_stage(fresh, Tolerances())
            ni = ni_stacked(fresh, [r and w is None for w, r in stage], Tolerances())
            decided = sum(w is not None or c is not None
                          for (w, _), c in zip(stage, ni, strict=True))
            # the batch re-check: verify_many of the largest stack's certificates, per plant
            certs = nicert.certify_many([_fresh(p) for p in plants])
            vm = _time(partial(nicert.verify_many, certs))[0] / len(plants)
            per_kind[kind] = one
            cells = " ".join(f"{m / eig:>9.1f}x" for m in many)
            print(f"{n:>4} {kind:<6} | {eig * 1e6:>7.1f} {one / eig:>8.1f}x {cells} | "
                  f"{vm / eig:>8.1f}x | {decided:>4}/{len(plants):<4} | {dict(verdicts)}",
                  flush=True)
        print(f"{n:>4} not-NI / NI certify ratio: {per_kind['not-ni'] / per_kind['ni']:.2f}",
              flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suite", choices=("core", "scale", "growth", "small", "stack", "all"),
                    default="all")
    ap.add_argument("--count", type=int, default=100, help="plants per row (core)")
    ap.add_argument("--naive-count", type=int, default=10, help="naive solves per row (core)")
    ap.add_argument("--quick", action="store_true", help="a small smoke run")
    ap.add_argument("--sizes", type=int, nargs="*", help="n for --suite scale or stack")
    ap.add_argument("--stacks", type=int, nargs="*", help="stack sizes for --suite stack")
    ap.add_argument("--memory", action="store_true",
                    help="scale: also the peak RSS of eig and of the route at the largest n")
    ap.add_argument("--clock", choices=tuple(_CLOCK), default="cpu",
                    help="cpu: this process's CPU time (default); wall: elapsed time")
    ap.add_argument("--child-memory", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    global _now
    _now = _CLOCK[args.clock]
    if args.child_memory:
        _peak_rss_child(*args.child_memory)
        return
    if args.quick:
        args.count, args.naive_count = 6, 2
    if args.suite in ("core", "all"):
        core(args.count, args.naive_count)
    if args.suite in ("scale", "all"):
        ns = tuple(args.sizes) if args.sizes else ((200, 400) if args.quick
                                                   else (200, 400, 800, 2000))
        chains = (10, 20, 50) if args.quick else (10, 20, 50, 100, 200)
        scale(ns, chains, memory=args.memory)
    if args.suite in ("small", "all"):
        small(6 if args.quick else 18)
    if args.suite in ("stack", "all"):
        stack(tuple(args.sizes) if args.sizes else (10, 20) if args.quick else (10, 20, 40, 100),
              tuple(args.stacks) if args.stacks else (1, 10) if args.quick
              else (1, 10, 100, 1000))
    if args.suite in ("growth", "all"):
        ns = (10, 20, 40, 100, 200) if args.quick else (10, 20, 40, 100, 200, 500)
        growth(3 if args.quick else 8, ns)


if __name__ == "__main__":
    main()
