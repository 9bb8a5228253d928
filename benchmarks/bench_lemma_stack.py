"""Cost of the stacked NI-lemma checker ``check_lemma_many`` against one ``eig(A)``.

Run: ``python benchmarks/bench_lemma_stack.py [--sizes 10,20,40] [--count 100]
[--before /work/main]``.

For random NI plants ``random_ni_plant(n, 1, rng=1000 + i, condition=1e2)`` with the ``Y``
of ``certify``: the per-member time of ``check_lemma_many`` on stacks of 1, 10 and 100
plants, and of ``check_lemma`` in a loop, each as a ratio to one ``numpy.linalg.eig(A)``
of the same plants (best of 7, measured in the same run). Times are the process's CPU time
(``time.process_time``, one BLAS thread): on a machine shared with other jobs, wall time
varies by 2x from run to run, CPU time by a few per cent. The pole bounds' cache is
cleared before every timed call (``nicert verify`` runs from cold). ``--before PATH`` runs
the per-plant loop again in a subprocess with ``nicert`` from ``PATH`` (e.g. the main
checkout), with its own ``eig`` baseline: the figure before the stacked core.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np


def _best(f: Callable[[], object], repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t = time.process_time()
        f()
        out.append(time.process_time() - t)
    return min(out)


def _cases(n: int, count: int) -> tuple[list, list]:
    import nicert
    from nicert.models.families import random_ni_plant

    plants, Ys = [], []
    for i in range(count):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c = nicert.certify(random_ni_plant(n, 1, rng=1000 + i, condition=1e2))
        if c.Y is not None:
            plants.append(c.plant)
            Ys.append(np.asarray(c.Y))
    return plants, Ys


def _eig(plants: list) -> float:
    return _best(lambda: [np.linalg.eig(p.A) for p in plants], 7) / len(plants)


def _clear() -> None:
    from nicert.ni.enclosures import _cached_block_pole_bounds

    _cached_block_pole_bounds.cache_clear()


def _loop(plants: list, Ys: list) -> float:
    from nicert.ni.check import check_lemma

    def run() -> None:
        for p, Y in zip(plants, Ys, strict=True):
            _clear()
            check_lemma(p, Y)

    return _best(run, 3) / len(plants)


def single(sizes: list[int], count: int) -> None:
    """The per-plant loop only (for ``--before``)."""
    for n in sizes:
        plants, Ys = _cases(n, count)
        e = _eig(plants)
        t = _loop(plants, Ys)
        print(f"n={n:3d}  eig {e * 1e6:8.1f} us   check_lemma loop {t * 1e6:8.1f} us "
              f"= {t / e:6.1f}x eig")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="10,20,40")
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--before", default="")
    ap.add_argument("--single", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    sizes = [int(x) for x in a.sizes.split(",")]
    if a.single:
        single(sizes, a.count)
        return
    from nicert.ni.check import check_lemma_many

    print("per member, as a multiple of one eig(A) of the same plants (best of 7 / 3)")
    print(f"{'n':>4} {'eig us':>8} {'loop':>7} {'stack 1':>8} {'stack 10':>9} {'stack 100':>10}")
    for n in sizes:
        plants, Ys = _cases(n, a.count)
        e = _eig(plants)
        t_loop = _loop(plants, Ys)
        row = []
        for size in (1, 10, 100):
            size = min(size, len(plants))

            def run(size: int = size, plants: list = plants, Ys: list = Ys) -> None:
                for j in range(0, len(plants), size):
                    _clear()
                    check_lemma_many(plants[j:j + size], Ys[j:j + size])

            row.append(_best(run, 3) / len(plants))
        print(f"{n:4d} {e * 1e6:8.1f} {t_loop / e:6.1f}x " + " ".join(
            f"{t / e:8.1f}x" for t in row))
    if a.before:
        print(f"before (check_lemma in a loop, nicert from {a.before}):")
        env = dict(os.environ, PYTHONPATH=a.before)
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--single",
                        "--sizes", a.sizes, "--count", str(a.count)], env=env, check=True)


if __name__ == "__main__":
    main()
