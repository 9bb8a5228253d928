"""Benchmark (issue 4): batch throughput, certificates per second, all measured in one run.

For each n in 4, 10, 20: a family of ``--count`` (default 1000) random SISO NI plants from
:func:`nicert.families.ni_family` (modes with damping 1e-3..1e-1 over 2 decades, random
coordinates with cond(T) = 100), certified by

``naive``
    the naive loop: one fresh cvxpy problem per plant (``Y >> eps I``,
    ``A Y + Y A^T << 0``, ``B + A Y C^T == 0``) solved by Clarabel, then
    :func:`nicert.check_lemma`. It is slow, so it runs on the first ``--naive-sample`` plants
    (default 50) and its throughput is extrapolated (throughput = sample / time): said so in
    the output.
``serial``
    :func:`nicert.certify_family` with ``backend="serial"`` (each chunk through
    :func:`nicert.certify_many`, every certificate re-checked with
    :meth:`nicert.NICertificate.verify`).
``serial-cv``
    the same with ``verify=False``: every ``ni`` certificate is still verified inside the
    certifier (``certify_many`` accepts ``Y`` only after the checks of
    :func:`nicert.check_lemma`, evaluated on the stack), but not re-checked one by one; that
    re-check is done after the clock stops and reported.
``processes``
    ``backend="processes"`` on a :class:`nicert.batch.WorkerPool` (all cores) started
    before the clock; its start-up time is printed separately.
``dask``
    ``backend="dask"`` on a ``LocalCluster`` (one worker per core, one thread each) that is
    started before the clock (as a running cluster addressed with ``--scheduler``); the
    supervised child processes of its workers are started inside the first timed call. The
    cluster start-up time is printed separately.

Every nicert row is checked: ``ni`` and ``verified``. The floor of the issue: nicert's best
batch throughput >= 50x the naive loop's at n = 10.

Run ``python benchmarks/bench_batch.py`` (``--count 200 --naive-sample 20`` for a quick run,
``--json FILE`` to keep the numbers). Times are wall clock on whatever machine runs it.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import nicert
from nicert.batch import WorkerPool, certify_family
from nicert.families import ni_family

warnings.simplefilter("ignore")


def _naive():
    from naive import naive_certify  # benchmarks/naive.py

    return naive_certify


def _blas1() -> Any:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def bench_naive(plants: list[nicert.Plant]) -> dict[str, Any]:
    naive_certify = _naive()
    naive_certify(plants[0])  # the one-off cvxpy import and compilation caches
    with _blas1():  # the same one-thread BLAS as nicert's serial back end
        t = time.perf_counter()
        verified = sum(bool(naive_certify(p).verified) for p in plants)
        dt = time.perf_counter() - t
    return {"members": len(plants), "verified": verified, "seconds": dt,
            "rate": len(plants) / dt, "verified_rate": verified / dt}


def bench_nicert(members: list[tuple[str, nicert.Plant]], **kw: Any) -> dict[str, Any]:
    t = time.perf_counter()
    res = certify_family(members, **kw)
    dt = time.perf_counter() - t
    if kw.get("verify", True):
        verified = sum(r.status == "ni" and bool(r.verified) for r in res.rows)
    else:  # re-check every certificate one by one, after the clock
        again = certify_family(members, backend="serial", stacked=None, verify=True)
        verified = sum(a.status == "ni" and bool(a.verified) and r.status == "ni"
                       for r, a in zip(res.rows, again.rows, strict=True))
    bad = [r for r in res.rows if r.status != "ni" or r.verified is False]
    if bad:
        print(f"  {len(bad)} rows not verified NI, e.g. {bad[0].id}: {bad[0].status} "
              f"{bad[0].error} {bad[0].reason}", file=sys.stderr)
    return {"members": len(members), "verified": verified, "seconds": dt,
            "rate": len(members) / dt, "verified_rate": verified / dt}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--naive-sample", type=int, default=50)
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 10, 20])
    ap.add_argument("--jobs", type=int, default=None, help="default: all cores")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    jobs = args.jobs or len(os.sched_getaffinity(0))

    from distributed import Client, LocalCluster

    t = time.perf_counter()
    cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    cluster_start = time.perf_counter() - t
    t = time.perf_counter()
    pool = WorkerPool(jobs=jobs)
    pool_start = time.perf_counter() - t

    results: dict[int, dict[str, dict[str, Any]]] = {}
    try:
        for n in args.sizes:
            members = list(ni_family(args.count, n, seed=1000 + n))
            plants = [p for _, p in members]
            row: dict[str, dict[str, Any]] = {}
            row["naive"] = bench_naive(plants[:args.naive_sample])
            row["serial"] = bench_nicert(members, backend="serial")
            row["serial-cv"] = bench_nicert(members, backend="serial", verify=False)
            row["processes"] = bench_nicert(members, backend="processes", pool=pool)
            row["dask"] = bench_nicert(members, backend="dask", client=client)
            results[n] = row
            print(f"n = {n}: done", file=sys.stderr, flush=True)
    finally:
        pool.close()
        client.close()
        cluster.close()

    load = os.getloadavg()[0]
    print(f"\nbatch throughput, {args.count} random SISO NI plants per size, {jobs} cores "
          f"(load average {load:.1f}; not in the table: Dask LocalCluster start-up "
          f"{cluster_start:.1f} s, WorkerPool start-up {pool_start:.1f} s)")
    print("serial-cv: verify=False (certificates verified inside the certifier only); its "
          "'verified' column is a one-by-one re-check done after the clock")
    print(f"naive loop measured on the first {args.naive_sample} plants of each family and "
          "extrapolated as throughput")
    print("plants/s counts every answer; verified/s only certificates that pass "
          "check_lemma / verify(); 'x naive' compares plants/s (the naive loop's best case)")
    head = (f"{'n':>3}  {'method':<10} {'members':>8} {'verified':>9} {'seconds':>9} "
            f"{'plants/s':>9} {'verified/s':>10} {'x naive':>8} {'x serial':>9}")
    print(head)
    print("-" * len(head))
    floor_ok = True
    for n, row in results.items():
        base = row["naive"]["rate"]
        ser = row["serial"]["rate"]
        for name, r in row.items():
            print(f"{n:>3}  {name:<10} {r['members']:>8} {r['verified']:>9} "
                  f"{r['seconds']:>9.2f} {r['rate']:>9.1f} {r['verified_rate']:>10.1f} "
                  f"{r['rate'] / base:>8.1f} {r['rate'] / ser:>9.2f}")
        if n == 10:
            for label, keys in (("re-checking every certificate", ("serial", "processes",
                                                                   "dask")),
                                ("certifier-verified (serial-cv)", ("serial-cv",))):
                best = max(row[k]["rate"] for k in keys)
                ok = all(row[k]["verified"] == row[k]["members"] for k in keys)
                passed = best / base >= 50 and ok
                floor_ok = floor_ok and passed if label.startswith("re-") else floor_ok
                print(f"     floor at n = 10, {label}: best / naive = {best / base:.1f}x "
                      f"(need >= 50x; every certificate verified: {ok}) -> "
                      f"{'PASS' if passed else 'FAIL'}")
    if args.json is not None:
        args.json.write_text(json.dumps({"count": args.count, "jobs": jobs,
                                         "naive_sample": args.naive_sample,
                                         "cluster_start_s": cluster_start,
                                         "pool_start_s": pool_start,
                                         "results": results}, indent=2))
    return 0 if floor_ok else 1


if __name__ == "__main__":
    sys.exit(main())
