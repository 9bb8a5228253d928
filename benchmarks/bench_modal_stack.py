"""Benchmark: stacked ``prepare`` + ``modal`` candidates against one ``eig(A)`` per member.

For ``n`` in ``--sizes`` and stack sizes in ``--stacks`` it times, per member,
:func:`nicert.ni.lemma.routes.prepare_many` followed by :func:`modal_candidates_many` on
stacks of random NI plants (``random_ni_plant(n, 1, rng=1000 + i, condition=1e2)``), as ratios
to one ``numpy.linalg.eig(A)`` of the same plants measured in the same run (best of 7 per
plant, the median over the plants; all times are CPU times of the process,
:func:`time.process_time`, since the machine is shared):

* ``cold``: fresh plants, so the per-member :meth:`Plant.scaling` and the ``eig`` of the scaled
  plant are part of the time;
* ``warm``: the plants' scaling and ``eig`` computed before the clock starts (what
  ``fill_caches`` of the stacked pipeline provides), the stacked functions' own cost.

``--check`` instead reports, per ``n``, how many of the stacked candidates (one stack of all
the plants) and of the per-plant route's pass :func:`nicert.ni.check.check_lemma`.

``--before PATH`` also runs the per-plant loop ``candidates(prepare(p), routes=("modal",))``
of the checkout at ``PATH`` (e.g. ``/work/main``) in a subprocess, with its own ``eig``
baseline, and prints its ratios (warm and cold). Run with
``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_modal_stack.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np

from nicert.models.families import random_ni_plant
from nicert.models.plant import Plant
from nicert.ni.lemma import routes

#: CPU time of this process: the machine is shared, and wall-clock times of the many short
#: calls vary with the other processes' load far more than the one eig baseline does.
_clock = time.process_time


def _plants(n: int, count: int) -> list[Plant]:
    return [random_ni_plant(n, 1, rng=1000 + i, condition=1e2)  # type: ignore[misc]
            for i in range(count)]


def _fresh(plants: list[Plant], warm: bool) -> list[Plant]:
    out = [Plant(p.A, p.B, p.C, p.D) for p in plants]
    if warm:
        for p in out:
            p.scaling()
            p.scaled()[0].eigen()
    return out


def eig_time(plants: list[Plant]) -> float:
    """Median over the plants of the best of 7 ``eig(A)``."""
    best = []
    for p in plants:
        ts = []
        for _ in range(7):
            t0 = _clock()
            np.linalg.eig(p.A)
            ts.append(_clock() - t0)
        best.append(min(ts))
    return statistics.median(best)


def _stacked(plants: list[Plant]) -> Any:
    routes.prepare_many(plants)
    return routes.modal_candidates_many(plants)


def _per_plant(plants: list[Plant]) -> Any:
    return [next(routes.candidates(routes.prepare(p), routes=("modal",))) for p in plants]


def per_member(fn: Any, plants: list[Plant], stack: int, warm: bool, reps: int) -> float:
    """Best over ``reps`` of the time per member of ``fn`` on consecutive stacks."""
    best = float("inf")
    for _ in range(reps):
        total = 0.0
        for s in range(0, len(plants), stack):
            batch = _fresh(plants[s:s + stack], warm)
            t0 = _clock()
            fn(batch)
            total += _clock() - t0
        best = min(best, total / len(plants))
    return best


def run(sizes: list[int], stacks: list[int], reps: int, per_plant: bool) -> dict[str, Any]:
    """Ratios per size (and stack size) to one eig."""
    res: dict[str, Any] = {}
    for n in sizes:
        plants = _plants(n, max(stacks))
        e = eig_time(plants)
        row: dict[str, Any] = {"eig_us": e * 1e6}
        if per_plant:
            for warm in (False, True):
                row["warm" if warm else "cold"] = per_member(_per_plant, plants, 1, warm,
                                                             reps) / e
        else:
            for k in stacks:
                for warm in (False, True):
                    row[f"{'warm' if warm else 'cold'}{k}"] = per_member(
                        _stacked, plants, k, warm, reps) / e
        res[str(n)] = row
    return res


def check_counts(sizes: list[int], count: int) -> None:
    """Print how many stacked and per-plant modal candidates pass ``check_lemma``."""
    from nicert.ni.check import check_lemma

    print(f"{'n':>4} {'plants':>7} {'stacked Y':>10} {'passed':>7} {'per-plant Y':>12} "
          f"{'passed':>7} {'same Y':>7}")
    for n in sizes:
        plants = _plants(n, count)
        stacked = routes.modal_candidates_many(_fresh(plants, False))
        single = [next(routes.candidates(routes.prepare(p), routes=("modal",)))
                  for p in _fresh(plants, False)]
        ok_s = [c.Y is not None and check_lemma(p, c.Y).report.passed
                for p, c in zip(plants, stacked, strict=True)]
        ok_p = [c.Y is not None and check_lemma(p, c.Y).report.passed
                for p, c in zip(plants, single, strict=True)]
        same = sum((a.Y is None and b.Y is None) or (a.Y is not None and b.Y is not None
                                                      and bool(np.array_equal(a.Y, b.Y)))
                   for a, b in zip(stacked, single, strict=True))
        print(f"{n:>4} {count:>7} {sum(c.Y is not None for c in stacked):>10} {sum(ok_s):>7} "
              f"{sum(c.Y is not None for c in single):>12} {sum(ok_p):>7} {same:>7}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--stacks", type=int, nargs="+", default=[1, 10, 100])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--before", help="checkout whose per-plant loop is the before figure")
    ap.add_argument("--check", action="store_true", help="check_lemma pass counts")
    ap.add_argument("--per-plant-json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.check:
        check_counts(args.sizes, max(args.stacks))
        return 0
    if args.per_plant_json:
        print(json.dumps(run(args.sizes, args.stacks, args.reps, per_plant=True)))
        return 0
    def before_run() -> dict[str, Any] | None:
        if not args.before:
            return None
        env = dict(os.environ, PYTHONPATH=args.before)
        cmd = [sys.executable, __file__, "--per-plant-json", "--reps", str(args.reps),
               "--sizes", *map(str, args.sizes), "--stacks", str(max(args.stacks))]
        out: dict[str, Any] = json.loads(subprocess.run(
            cmd, env=env, check=True, capture_output=True, text=True).stdout)
        return out

    # the before figure and this checkout's loop twice, interleaved, the smaller ratio kept
    # (the machine is shared: load changes between the runs)
    before = before_run()
    now = run(args.sizes, args.stacks, args.reps, per_plant=False)
    here = run(args.sizes, args.stacks, args.reps, per_plant=True)
    again = before_run()
    here2 = run(args.sizes, args.stacks, args.reps, per_plant=True)
    for n in map(str, args.sizes):
        for key in ("cold", "warm"):
            here[n][key] = min(here[n][key], here2[n][key])
            if before and again:
                before[n][key] = min(before[n][key], again[n][key])
        if before and again:
            before[n]["eig_us"] = min(before[n]["eig_us"], again[n]["eig_us"])
    print("prepare_many + modal_candidates_many, time per member / one eig(A) (median of "
          "best of 7); cold: scaling and eig inside, warm: precomputed")
    cols: list[tuple[str, dict[str, Any], str]] = [
        (f"{kind}{k}", now, f"{kind}{k}") for k in args.stacks for kind in ("cold", "warm")]
    cols += [("loop cold", here, "cold"), ("loop warm", here, "warm")]
    if before:
        cols += [("before cold", before, "cold"), ("before warm", before, "warm"),
                 ("before eig", before, "eig_us")]
    print(f"{'n':>4} {'eig us':>8}" + "".join(f" {c[0]:>11}" for c in cols))
    for n in map(str, args.sizes):
        print(f"{n:>4} {now[n]['eig_us']:8.1f}"
              + "".join(f" {src[n][key]:11.2f}" for _, src, key in cols))
    print("loop: the per-plant candidates(prepare(p), routes=('modal',)) of this checkout; "
          "before: the same loop of --before (its own eig baseline, in a subprocess; "
          "'before eig' is that baseline in us)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
