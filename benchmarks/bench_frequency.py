"""Benchmark: the Definition-1 test :func:`nicert.ni.definition.definition_test` against one
``numpy.linalg.eig(A)`` of the same plant, measured in the same run.

For each ``n`` it times, as medians over ``--reps`` random NI plants (``m`` inputs, lightly
damped modes in random coordinates, so the whole frequency sweep runs and no early exit
shortens it):

* ``eig``: ``numpy.linalg.eig(A)`` (eigenvalues and eigenvectors), the baseline;
* ``test``: :func:`definition_test` on a damped plant of :func:`nicert.families.random_ni_plant`
  (one QZ of size ``2n + m``);
* ``lossless``: the same with one undamped mode (the pencil of ``G(s) - G(-s)^T`` is then
  singular for ``m = 1``, and three shifted pencils are solved as well).

The undamped mode is built so that its poles are on the imaginary axis *in the stored
floats*, on every BLAS: a damped random NI plant of ``n - 2`` states (random coordinates) in
parallel with ``psi psi^T / (s^2 + w^2)`` realized as ``A = [[0, 1], [-w^2, 0]]`` (trace 0,
determinant ``w^2 > 0``: the eigenvalues ``+-j sqrt(w^2)`` are exactly imaginary), kept in
its own coordinates. Moving that mode through a random ``T`` instead (the earlier recipe)
leaves its poles ``~1e-12`` off the axis, to either side as the BLAS rounds: on one machine
the stored plant then had a proved pole at ``Re s = 3.3e-12`` and this benchmark crashed.

The benchmark does not assert what its generator meant. A timed case whose verdict is not
``ni`` is judged by the exact oracle of ``tests/oracle_exact.py`` on the float data (poles
at 80 digits, ``j(G - G^*)`` in rational arithmetic near every pole), for ``n <= --oracle-max``:
a case the oracle shows not NI (the generator missed) and an inconclusive verdict are
skipped with the reason and left out of the medians; a ``not NI`` the oracle does not confirm,
or a case too large to judge, is printed as ``UNCONFIRMED`` and makes the exit code 1 after
the table. Run with
``/work/venv/bin/python benchmarks/bench_frequency.py [--reps N] [--m M] [--sizes ...]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from nicert.models.families import random_ni_plant
from nicert.models.plant import Plant
from nicert.ni.definition import definition_test
from nicert.ni.frequency import DefinitionResult

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    res = fn()
    return time.perf_counter() - t0, res


def lossless_plant(n: int, m: int, seed: list[int]) -> Plant:
    """A damped random NI plant of ``n - 2`` states plus one exactly undamped mode."""
    damped = random_ni_plant(n - 2, m, rng=seed)
    gen = np.random.default_rng([*seed, 1])
    w = float(10.0 ** gen.uniform(0.0, 2.0))  # the generator's default band, 1 .. 100 rad/s
    psi = gen.standard_normal(m) * w * math.sqrt(gen.uniform(0.1, 1.0)) / math.sqrt(m * n / 2)
    A = np.zeros((n, n))
    A[:n - 2, :n - 2] = damped.A
    A[n - 2:, n - 2:] = [[0.0, 1.0], [-w * w, 0.0]]
    B = np.vstack([damped.B, np.zeros((1, m)), psi[None, :]])
    C = np.hstack([damped.C, psi[:, None], np.zeros((m, 1))])
    return Plant(A, B, C, damped.D, name=f"lossless(n={n},m={m})")


def oracle_reason(p: Plant, res: DefinitionResult, oracle_max: int) -> str | None:
    """Why the stored data are not NI, by the exact oracle; None if it does not show it."""
    if p.n_states > oracle_max:
        return None
    import oracle_exact

    poles = oracle_exact.exact_poles(p.A)
    worst = float(np.max(poles.real))
    if worst > 0:
        return f"the stored data have an exact pole at Re s = {worst:.3g} > 0"
    hints = np.array([res.omega_min, *np.atleast_1d(res.crossings)], dtype=float)
    val, where, _ = oracle_exact.worst_violation(p.A, p.B, p.C, p.D, hints)
    if val < 0:
        return f"the stored data violate Definition 1 at w = {where:.6g} (exact, {val:.3g})"
    return None


def run_case(p: Plant, label: str, oracle_max: int, notes: list[str]
             ) -> tuple[float | None, int, bool]:
    """Time ``definition_test(p)``: (seconds or None if skipped, evaluations, confirmed)."""
    t, res = timed(lambda: definition_test(p))
    if res.is_ni is True:
        return t, int(res.n_evaluations), True
    if res.is_ni is None:
        notes.append(f"  skipped {label}: inconclusive ({res.message})")
        return None, 0, True
    why = oracle_reason(p, res, oracle_max)
    if why is not None:
        notes.append(f"  skipped {label}: the generator missed: {why} ({res.message})")
        return None, 0, True
    size = "" if p.n_states <= oracle_max else f" (n > --oracle-max = {oracle_max})"
    notes.append(f"  UNCONFIRMED {label}: {res.message}; the exact oracle does not show it"
                 f"{size}")
    return None, 0, False


def _fmt(times: list[float], base: float) -> tuple[str, str]:
    if not times:
        return f"{'n/a':>10}", f"{'n/a':>7}"
    a = statistics.median(times)
    return f"{1e3 * a:>10.2f}", f"{a / base:>7.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--m", type=int, default=2)
    ap.add_argument("--sizes", type=int, nargs="*", default=[10, 40, 100, 200])
    ap.add_argument("--oracle-max", type=int, default=40,
                    help="largest n judged by the exact oracle (about 20 s at n = 40)")
    args = ap.parse_args()
    print(f"{'n':>5} {'eig [ms]':>10} {'test [ms]':>10} {'ratio':>7} {'lossless [ms]':>14} "
          f"{'ratio':>7} {'evals':>6} {'kept':>6}")
    notes: list[str] = []
    ok = True
    for n in args.sizes:
        t_eig: list[float] = []
        t_test: list[float] = []
        t_loss: list[float] = []
        evals: list[int] = []
        for rep in range(args.reps):
            p = random_ni_plant(n, args.m, rng=[n, rep])
            q = lossless_plant(n, args.m, [n, rep])
            t_eig.append(timed(partial(np.linalg.eig, p.A))[0])
            t, ev, good = run_case(p, f"n={n} rep={rep} damped", args.oracle_max, notes)
            ok &= good
            if t is not None:
                t_test.append(t)
                evals.append(ev)
            t, _, good = run_case(q, f"n={n} rep={rep} lossless", args.oracle_max, notes)
            ok &= good
            if t is not None:
                t_loss.append(t)
        e = statistics.median(t_eig)
        a, ra = _fmt(t_test, e)
        b, rb = _fmt(t_loss, e)
        ev_s = f"{int(statistics.median(evals)):>6}" if evals else f"{'n/a':>6}"
        kept = f"{len(t_test)}+{len(t_loss)}"
        print(f"{n:>5} {1e3 * e:>10.2f} {a} {ra} {b:>14} {rb} {ev_s} {kept:>6}")
    print(f"kept: damped + lossless cases of {args.reps} each timed (medians over those)")
    for line in notes:
        print(line)
    if not ok:
        print("some not-NI verdicts are not confirmed by the exact oracle (see above)")
        sys.exit(1)


if __name__ == "__main__":
    main()
