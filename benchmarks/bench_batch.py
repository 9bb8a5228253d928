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
    started and warmed before the clock (as a running cluster addressed with
    ``--scheduler``). The cluster start-up time is printed separately.

Every nicert row is checked: ``ni`` and ``verified``. The floor of the issue: nicert's best
batch throughput >= 50x the naive loop's at n = 10.

Back-end table (issue 10, ``--backends``; ``--backends-only`` skips the table above)
    For ``--backend-counts`` (default 2000 and 20000) random SISO NI plants with n = 10:
    ``serial`` (the baseline, measured in the same run), ``processes`` on a running
    :class:`nicert.batch.WorkerPool` and ``processes`` starting its own pool inside the
    call, ``dask`` on a running ``LocalCluster`` of ``--jobs`` workers (one thread each,
    non-daemonic so that each worker's pebble pool can enforce the time limit; the cluster
    is warmed with a 10-member family first) and ``auto`` (the default back end). Every
    figure is members per second and its ratio to the serial baseline; the issue's bar is
    ``dask / processes >= 0.8`` at 20000 members.

Mixed family (issue 25, ``--suite mixed``)
    ``--mixed-count`` (default 2000) members with n = 10, every third one not NI
    (:func:`nicert.families.non_ni_family`, cycling through its reasons), the others NI
    (:func:`nicert.families.ni_family`); this process is warmed on 40 members first, so
    every figure pays the same imports. Measured in the same run, in this order:
    ``serial``; ``processes`` (``--jobs``, default 2, workers started inside the call: the
    start-up is paid); ``processes`` on a :class:`nicert.batch.WorkerPool` started before
    the clock (its start-up printed apart); ``auto``; then the CLI on the family written as
    a ``.jsonl`` model file: a fresh ``nicert batch`` and a ``--resume`` of a copy of its
    results cut to the first half of the rows (each a whole CLI process: interpreter,
    imports, reading, writing), and the same resume of half in this process (``auto``,
    against the fresh ``auto`` figure). Printed: members/s, the ratio to ``serial``, the
    CPU seconds of this process and its reaped children (workers forked from here; a
    load-free measure of the work each figure did), the load average before and after
    each figure, how the workers were started, how busy the workers were kept (the rows'
    ``time_s`` over ``jobs`` x the wall time: what start-up and scheduling leave idle,
    whatever the load), where the wall time of the ``processes`` run went
    (the members' own ``time_s``, pool start-up, pickling the stacks, writing the rows),
    and the floors of the issue: ``processes`` >= 1.8x serial and >= 300 members/s, the
    resume's rate >= 0.9x the fresh run's. ``--reps`` repeats the in-process figures
    (interleaved) and keeps each one's best.

Run ``python benchmarks/bench_batch.py`` (``--count 200 --naive-sample 20`` for a quick run,
``--json FILE`` to keep the numbers; ``--backends-only`` for the back-end table alone;
``--suite mixed`` for the mixed family alone). Times are wall clock on whatever machine
runs it.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import nicert
from nicert.batch import WorkerPool, certify_family, read_results
from nicert.batch.modelsets import Member, parse_spec, write_models
from nicert.batch.worker import fork_safe
from nicert.models.families import ni_family, non_ni_family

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
            "rate": len(members) / dt, "verified_rate": verified / dt,
            "backend": res.backend}


def _warm_cluster(jobs: int) -> tuple[Any, Any, float]:
    from distributed import Client

    from nicert.batch.dask_backend import local_cluster

    t = time.perf_counter()
    cluster = local_cluster(jobs)  # as backend="dask" starts one for a run with a time limit
    client = Client(cluster)
    certify_family(list(ni_family(10, 10, seed=1)), backend="dask", client=client)
    return cluster, client, time.perf_counter() - t


def backend_table(counts: list[int], jobs: int, client: Any, cluster_start: float
                  ) -> dict[int, dict[str, dict[str, Any]]]:
    """Throughput of every back end on ``count`` plants with n = 10; serial is the baseline."""
    out: dict[int, dict[str, dict[str, Any]]] = {}
    for count in counts:
        members = list(ni_family(count, 10, seed=2000 + count))
        row: dict[str, dict[str, Any]] = {}
        row["serial"] = bench_nicert(members, backend="serial")
        t = time.perf_counter()
        pool = WorkerPool(jobs=jobs)
        pool_start = time.perf_counter() - t
        try:
            row["processes"] = bench_nicert(members, backend="processes", pool=pool)
        finally:
            pool.close()
        row["processes"]["startup_s"] = pool_start
        row["processes+start"] = bench_nicert(members, backend="processes", jobs=jobs)
        row["dask"] = bench_nicert(members, backend="dask", client=client)
        row["dask"]["startup_s"] = cluster_start
        row["auto"] = bench_nicert(members, backend="auto", jobs=jobs)
        out[count] = row
        print(f"back ends, {count} members: done", file=sys.stderr, flush=True)
    return out


def print_backend_table(table: dict[int, dict[str, dict[str, Any]]], jobs: int) -> bool:
    load = os.getloadavg()[0]
    print(f"\nback-end throughput, random SISO NI plants with n = 10, {jobs} workers "
          f"(load average {load:.1f}); baseline: serial in the same run")
    print("processes: on a WorkerPool started before the clock; processes+start: the pool "
          "is started inside the call; dask: LocalCluster started and warmed before the "
          "clock (start-up in the last column)")
    head = (f"{'members':>8}  {'back end':<16} {'seconds':>8} {'plants/s':>9} "
            f"{'x serial':>9} {'x processes':>12} {'start-up s':>11}")
    print(head)
    print("-" * len(head))
    ok = True
    for count, row in table.items():
        base = row["serial"]["rate"]
        proc = row["processes"]["rate"]
        for name, r in row.items():
            start = r.get("startup_s")
            label = f"auto ({r['backend']})" if name == "auto" else name
            print(f"{count:>8}  {label:<16} {r['seconds']:>8.2f} {r['rate']:>9.1f} "
                  f"{r['rate'] / base:>9.2f} {r['rate'] / proc:>12.2f} "
                  f"{'' if start is None else f'{start:.2f}':>11}")
        if count >= 20000:
            ratio = row["dask"]["rate"] / proc
            passed = ratio >= 0.8
            ok = ok and passed
            print(f"          bar at {count} members: dask / processes = {ratio:.2f} "
                  f"(need >= 0.8) -> {'PASS' if passed else 'FAIL'}")
    return ok


# ------------------------------------------------------------------ mixed family (issue 25)
def mixed_family(count: int, n: int, seed: int = 25) -> list[Member]:
    """``count`` members with ``n`` states; every third one not NI."""
    bad = count // 3  # = the number of i < count with i % 3 == 2
    good = iter(ni_family(count - bad, n, seed=seed))
    worse = iter(non_ni_family(bad, n, seed=seed + 1))
    out = []
    for i in range(count):
        mid, p, *_ = next(worse) if i % 3 == 2 else next(good)
        out.append(Member(mid, p))
    return out


def _load() -> float:
    return os.getloadavg()[0]


def _cpu() -> float:
    """CPU seconds of this process and of its children that have ended (workers forked
    from here are reaped when their pool stops; the CLI's count through the CLI)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _timed(members: list[Member], count: int | None = None, **kw: Any) -> dict[str, Any]:
    load = _load()
    cpu = _cpu()
    t = time.perf_counter()
    res = certify_family(members, **kw)
    dt = time.perf_counter() - t
    count = len(members) if count is None else count
    return {"seconds": dt, "rate": count / dt, "backend": res.backend,
            "reason": res.backend_reason, "time_s": sum(r.time_s for r in res.rows),
            "cpu_s": _cpu() - cpu, "count": count,
            "load": (load, _load()), "rows": {r.id: (r.status, r.error) for r in res.rows}}


def _cli(args: list[str]) -> tuple[float, float, subprocess.CompletedProcess[str], float]:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    load = _load()
    cpu = _cpu()
    t = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "nicert", "batch", *args,
                           "--progress", "never"], capture_output=True, text=True, env=env,
                          timeout=1800)
    return time.perf_counter() - t, load, done, _cpu() - cpu


def _overheads(members: list[Member], chunk: int) -> dict[str, float]:
    """Seconds the calling process and the workers spend outside ``certify_many``: the
    stacks' pickles both ways (encode here, decode there) and the rows written."""
    from nicert.batch.files import Recorder
    from nicert.batch.member import Opts, run_chunk
    from nicert.batch.wire import decode, encode

    chunks = [members[i:i + chunk] for i in range(0, len(members), chunk)]
    t = time.perf_counter()
    payloads = [encode(c) for c in chunks]
    enc = time.perf_counter() - t
    t = time.perf_counter()
    for pl in payloads:
        decode(pl)
    dec = time.perf_counter() - t
    rows = run_chunk(members[:chunk], Opts(stacked="nicert:certify_many", verify=True))
    import pickle

    t = time.perf_counter()
    back = pickle.loads(pickle.dumps(rows))
    rows_pickle = (time.perf_counter() - t) * len(members) / chunk
    with tempfile.TemporaryDirectory() as tmp:
        rec = Recorder(Path(tmp) / "r.jsonl", "{}", None, {})
        t = time.perf_counter()
        for _ in range(len(chunks)):
            rec.record(back)
        write = (time.perf_counter() - t) * len(members) / (chunk * len(chunks))
        rec.close()
    return {"encode_s": enc, "decode_s": dec, "rows_pickle_s": rows_pickle,
            "write_s": write, "chunks": len(chunks), "chunk": chunk}


def mixed_suite(count: int, jobs: int, reps: int) -> dict[str, Any]:
    """The figures of the mixed-family table (see the module docstring)."""
    members = mixed_family(count, 10)
    certify_family(members[:40], backend="serial")  # imports paid before any clock
    best: dict[str, dict[str, Any]] = {}

    def keep(name: str, r: dict[str, Any]) -> None:
        if name not in best or r["rate"] > best[name]["rate"]:
            best[name] = r

    pool_start = []
    ratios = []
    fork = fork_safe()
    for _ in range(reps):
        ser = _timed(members, backend="serial")
        proc = _timed(members, backend="processes", jobs=jobs)
        ratios.append(proc["rate"] / ser["rate"])
        keep("serial", ser)
        keep("processes", proc)
        t = time.perf_counter()
        pool = WorkerPool(jobs=jobs, warm=False)
        for f in pool.warming():  # start-up to every no-op task answered
            f.result()
        pool_start.append(time.perf_counter() - t)
        cpu = _cpu()
        try:
            warm = _timed(members, backend="processes", pool=pool)
        finally:
            pool.close()
        warm["cpu_s"] = _cpu() - cpu  # with its workers, reaped once the pool is closed
        keep("processes (pool warm)", warm)
        keep("auto", _timed(members, backend="auto", jobs=jobs))
    ref = best["serial"]["rows"]
    for r in best.values():
        r["agrees"] = r.pop("rows") == ref
    cli: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        models = Path(tmp) / "mixed.jsonl"
        write_models(models, members)
        fresh = Path(tmp) / "fresh.jsonl"
        dt, load, done, cpu = _cli([str(models), "--out", str(fresh), "--jobs", str(jobs)])
        cli["fresh"] = {"seconds": dt, "rate": count / dt, "load": (load, _load()),
                        "code": done.returncode, "cpu_s": cpu,
                        "backend": [ln for ln in done.stdout.splitlines()
                                    if ln.startswith("back end")]}
        lines = fresh.read_text().splitlines(keepends=True)
        half = 1 + (len(lines) - 1) // 2
        resumed = Path(tmp) / "resumed.jsonl"
        resumed.write_text("".join(lines[:half]))
        dt, load, done, cpu = _cli([str(models), "--out", str(resumed), "--jobs", str(jobs),
                                    "--resume"])
        added = len(read_results(resumed)) - (half - 1)
        cli["resume"] = {"seconds": dt, "rate": added / dt, "added": added,
                         "load": (load, _load()), "code": done.returncode, "cpu_s": cpu,
                         "backend": [ln for ln in done.stdout.splitlines()
                                     if ln.startswith("back end")]}
        same = {r.id: (r.status, r.error) for r in read_results(resumed)} == \
            {r.id: (r.status, r.error) for r in read_results(fresh)}
        cli["resume"]["agrees"] = same
        dt, load, done, cpu = _cli([str(models), "--out", str(resumed), "--jobs", str(jobs),
                                    "--resume"])  # nothing left: what every run pays first
        cli["nothing left"] = {"seconds": dt, "load": (load, _load()), "code": done.returncode,
                               "cpu_s": cpu}
        # the same resume in this process (auto), against the in-process figures above
        here = Path(tmp) / "here.jsonl"
        here.write_text("".join(lines[:half]))
        name, params = parse_spec(str(models))  # the identity the CLI wrote
        r = _timed(members, count=len(lines) - half, backend="auto", jobs=jobs, out=here,
                   resume=True, family=str(models), family_params={"family": name, **params})
        r["agrees"] = r.pop("rows") == ref
        best["auto, resume of half"] = r
        shutil.rmtree(tmp, ignore_errors=True)
    cost = best["processes"]["time_s"] / count
    chunk = max(1, min(4096, round(0.5 / max(cost, 1e-6))))
    return {"count": count, "jobs": jobs, "reps": reps, "best": best, "cli": cli,
            "ratios": ratios, "fork": fork,
            "pool_start_s": min(pool_start), "overheads": _overheads(members, chunk)}


def print_mixed(res: dict[str, Any]) -> bool:
    count, jobs = res["count"], res["jobs"]
    best = res["best"]
    base = best["serial"]["rate"]
    print(f"\nmixed family: {count} members, n = 10, every third not NI; {jobs} workers; "
          f"best of {res['reps']} interleaved run(s); baseline: serial in the same run")
    print("workers " + ("forked from this process (it runs one thread)" if res["fork"] else
                        "started by the fork server (this process runs several threads)")
          + "; cpu s: this process and its reaped children (the workers), per member in ms")
    head = (f"{'run':<24} {'members':>7} {'seconds':>8} {'members/s':>10} {'x serial':>9} "
            f"{'sum time_s':>11} {'cpu s':>7} {'cpu ms':>7} {'cores':>6} "
            f"{'load before/after':>18}  agrees")
    print(head)
    print("-" * len(head))
    for name, r in best.items():
        print(f"{name:<24} {r['count']:>7} {r['seconds']:>8.2f} {r['rate']:>10.1f} "
              f"{r['rate'] / base:>9.2f} {r['time_s']:>11.2f} {r['cpu_s']:>7.2f} "
              f"{1e3 * r['cpu_s'] / r['count']:>7.2f} {r['cpu_s'] / r['seconds']:>6.2f} "
              f"{r['load'][0]:>8.2f}/{r['load'][1]:<8.2f}  {r['agrees']}")
    print("cores: cpu s over the wall time, the CPU this run's processes got on average "
          f"(at most {jobs} for the worker runs, 1 for serial)")
    for name in ("processes", "processes (pool warm)"):
        r = best[name]
        print(f"{name}: the workers were busy {r['time_s'] / (jobs * r['seconds']):.1%} of the "
              f"wall time (sum of the rows' time_s over {jobs} x wall; the rest is start-up, "
              "round trips and the tail; a loaded machine slows both alike) and got "
              f"{r['cpu_s'] / (jobs * r['seconds']):.1%} of {jobs} cores (cpu s over {jobs} x "
              "wall: what the machine gave them)")
    ser = best["serial"]
    print(f"serial got {ser['cpu_s'] / ser['seconds']:.1%} of one core; "
          f"cpu per member processes / serial = "
          f"{best['processes']['cpu_s'] / ser['cpu_s']:.2f} (the same work costs as much CPU "
          "in the workers as here when this is about 1)")
    res_here = best["auto, resume of half"]
    print(f"resume of half in this process (auto): {res_here['rate'] / best['auto']['rate']:.2f}x "
          f"the fresh auto rate; {res_here['reason']}")
    rs_ = sorted(res["ratios"])
    print("processes / serial, run by run (each pair back to back): "
          + ", ".join(f"{r:.2f}" for r in res["ratios"])
          + f"; median {rs_[len(rs_) // 2]:.2f}")
    print(f"WorkerPool start-up to every worker answering (before the clock of 'pool warm'): "
          f"{res['pool_start_s']:.3f} s")
    print(f"auto chose {best['auto']['backend']}: {best['auto']['reason']}")
    cli = res["cli"]
    fr, rs = cli["fresh"], cli["resume"]
    print(f"CLI fresh : {fr['seconds']:6.2f} s, {fr['rate']:6.1f} members/s = "
          f"{fr['rate'] / base:.2f}x serial, cpu {fr['cpu_s']:.2f} s (load "
          f"{fr['load'][0]:.2f}/{fr['load'][1]:.2f}) {' '.join(fr['backend'])}")
    print(f"CLI resume: {rs['seconds']:6.2f} s for {rs['added']} members, {rs['rate']:6.1f} "
          f"members/s = {rs['rate'] / base:.2f}x serial, cpu {rs['cpu_s']:.2f} s, "
          f"{rs['rate'] / fr['rate']:.2f}x the fresh rate (load "
          f"{rs['load'][0]:.2f}/{rs['load'][1]:.2f}); rows equal the fresh run's: "
          f"{rs['agrees']} {' '.join(rs['backend'])}")
    nl = cli["nothing left"]
    work = rs["seconds"] - nl["seconds"]
    print(f"CLI with nothing left (interpreter, imports, reading the family and the results, "
          f"digests): {nl['seconds']:.2f} s, cpu {nl['cpu_s']:.2f} s (load "
          f"{nl['load'][0]:.2f}); the resume's "
          f"{rs['added']} members past that: {rs['added'] / max(work, 1e-9):.1f} members/s")
    p = best["processes"]
    o = res["overheads"]
    print(f"where the {p['seconds']:.2f} s of 'processes' went: members' time_s "
          f"{p['time_s']:.2f} s ({p['time_s'] / jobs:.2f} s a worker), pool start-up about "
          f"{res['pool_start_s']:.2f} s, stacks pickled {o['encode_s']:.3f} s here and "
          f"unpickled {o['decode_s']:.3f} s there ({o['chunks']} stacks of {o['chunk']}), "
          f"rows pickled back about {o['rows_pickle_s']:.3f} s, rows written about "
          f"{o['write_s']:.3f} s")
    ratio = p["rate"] / base
    ok = ratio >= 1.8 and p["rate"] >= 300
    agree = all(r["agrees"] for r in best.values()) and rs["agrees"]
    print(f"floor: processes = {ratio:.2f}x serial (need >= 1.8) and {p['rate']:.1f} "
          f"members/s (need >= 300) -> {'PASS' if ok else 'FAIL'}")
    rok = rs["rate"] >= 0.9 * fr["rate"]
    print(f"floor: resume at {rs['rate'] / fr['rate']:.2f}x the fresh rate (need >= 0.9) -> "
          f"{'PASS' if rok else 'FAIL'}")
    print(f"every run's rows equal serial's: {agree}")
    return ok and rok and agree


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--naive-sample", type=int, default=50)
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 10, 20])
    ap.add_argument("--jobs", type=int, default=None, help="default: all cores")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--backends", action="store_true", help="also print the back-end table")
    ap.add_argument("--backends-only", action="store_true",
                    help="print only the back-end table")
    ap.add_argument("--backend-counts", type=int, nargs="+", default=[2000, 20000])
    ap.add_argument("--suite", choices=("sizes", "mixed"), default="sizes",
                    help="sizes: the tables above (default); mixed: the mixed family alone")
    ap.add_argument("--mixed-count", type=int, default=2000)
    ap.add_argument("--reps", type=int, default=1)
    args = ap.parse_args(argv)
    if args.suite == "mixed":
        res = mixed_suite(args.mixed_count, args.jobs or 2, args.reps)
        ok = print_mixed(res)
        if args.json is not None:
            args.json.write_text(json.dumps(res, indent=2, default=str))
        return 0 if ok else 1
    jobs = args.jobs or len(os.sched_getaffinity(0))

    cluster, client, cluster_start = _warm_cluster(jobs)
    t = time.perf_counter()
    pool = WorkerPool(jobs=jobs)
    pool_start = time.perf_counter() - t

    results: dict[int, dict[str, dict[str, Any]]] = {}
    table: dict[int, dict[str, dict[str, Any]]] = {}
    try:
        for n in [] if args.backends_only else args.sizes:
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
        pool.close()
        if args.backends or args.backends_only:
            table = backend_table(args.backend_counts, jobs, client, cluster_start)
    finally:
        pool.close()
        client.close()
        cluster.close()

    floor_ok = True
    if results:
        floor_ok = print_size_table(results, args, jobs, cluster_start, pool_start)
    table_ok = print_backend_table(table, jobs) if table else True
    if args.json is not None:
        args.json.write_text(json.dumps({"count": args.count, "jobs": jobs,
                                         "naive_sample": args.naive_sample,
                                         "cluster_start_s": cluster_start,
                                         "pool_start_s": pool_start,
                                         "results": results, "backends": table}, indent=2))
    return 0 if floor_ok and table_ok else 1


def print_size_table(results: dict[int, dict[str, dict[str, Any]]], args: Any, jobs: int,
                     cluster_start: float, pool_start: float) -> bool:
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
    return floor_ok


if __name__ == "__main__":
    sys.exit(main())
