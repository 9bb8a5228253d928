"""Benchmark: :func:`nicert.ni.definition.definition_test_many` per member, against one
``numpy.linalg.eig(A)`` of the same plants, measured in the same run.

For each ``n`` and stack size ``k`` the members are ``random_ni_plant(n, 1, rng=1000 + i,
condition=1e2)``, ``i < k`` (``--kind ni``), or ``random_non_ni_plant(n, 1, rng=5000 + i,
reason="negative_residue")`` (``--kind notni``: a negative-gain mode each). Times are CPU
times (``time.process_time``). Every repetition gets fresh copies of the plants (no cached
scaling, eigendecomposition, pole screen or memo; the pole screen's small LRU cache is
cleared), and the best of ``--reps`` is kept. Printed per member, as ratios to the best of
``--reps`` ``eig(A)`` of the same plants:

* ``cold``: the stacked test on fresh plants (it computes everything itself);
* ``warm``: the same after each plant's scaling, scaled plant, eigendecomposition of the
  scaled plant and pole screen are computed outside the timing -- what the test costs inside
  :func:`nicert.certify`, where earlier stages have computed them;
* ``loop``: :func:`definition_test` of each plant in a loop (cold), the per-plant figure;
* ``base``: with ``--baseline DIR`` (a checkout, e.g. ``/work/main``), that checkout's
  ``cold``, ``warm`` and ``loop`` (``b-cold``, ``b-warm``, ``b-loop``), run in a subprocess
  with its own ``eig`` baseline.

Every member's verdict is checked to be ``NI`` (``--kind ni``; the generator's plants at
these sizes are) or not NI with a witness (``--kind notni``); a member that is not is
reported and left in the timing. Run with
``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_definition_stack.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

from nicert.models.families import random_ni_plant, random_non_ni_plant
from nicert.models.plant import Plant

_CHILD = r"""
import json, sys, time
import numpy as np
from nicert.models.families import random_ni_plant, random_non_ni_plant
from nicert.models.plant import Plant
from nicert.ni.definition import definition_test, definition_test_many
from nicert.ni.poles import pole_screen
try:
    from nicert.ni.enclosures import _cached_block_pole_bounds as cache
except ImportError:
    cache = None
n, k, reps = (int(a) for a in sys.argv[1:4])
if sys.argv[4] == "ni":
    base = [random_ni_plant(n, 1, rng=1000 + i, condition=1e2) for i in range(k)]
else:
    base = [random_non_ni_plant(n, 1, rng=5000 + i, reason="negative_residue")[0]
            for i in range(k)]
def best(fn, warm=False):
    out = []
    for _ in range(reps):
        fresh = [Plant(p.A, p.B, p.C, p.D) for p in base]
        if cache is not None:
            cache.cache_clear()
        if warm:
            for p in fresh:
                p.scaled()[0].eigen()
                pole_screen(p)
        t0 = time.process_time()
        fn(fresh)
        out.append(time.process_time() - t0)
    return min(out)
eig = best(lambda ps: [np.linalg.eig(p.A) for p in ps]) / k
loop = best(lambda ps: [definition_test(p) for p in ps]) / k
cold = best(definition_test_many) / k
warm = best(definition_test_many, True) / k
print(json.dumps({"eig": eig, "loop": loop, "cold": cold, "warm": warm}))
"""


def _clear_cache() -> None:
    try:
        from nicert.ni.enclosures import _cached_block_pole_bounds
    except ImportError:  # pragma: no cover - another layout
        return
    _cached_block_pole_bounds.cache_clear()


def _best(base: Sequence[Plant], kinds: dict[str, tuple[Callable[[list[Plant]], object], bool]],
          reps: int) -> dict[str, float]:
    """Best of ``reps`` of each kind ``name: (fn, warm)``, the kinds interleaved in every
    repetition (so a change of the machine's load reaches all of them alike)."""
    from nicert.ni.poles import pole_screen

    best = dict.fromkeys(kinds, float("inf"))
    for _ in range(reps):
        for name, (fn, warm) in kinds.items():
            fresh = [Plant(p.A, p.B, p.C, p.D) for p in base]
            _clear_cache()
            if warm:
                for p in fresh:
                    p.scaled()[0].eigen()
                    pole_screen(p)
            t0 = time.process_time()
            fn(fresh)
            best[name] = min(best[name], time.process_time() - t0)
    return best


def _members(n: int, k: int, kind: str) -> list[Plant]:
    if kind == "ni":
        return [random_ni_plant(n, 1, rng=1000 + i, condition=1e2) for i in range(k)]
    return [random_non_ni_plant(n, 1, rng=5000 + i, reason="negative_residue")[0]
            for i in range(k)]


def main(argv: Sequence[str] | None = None) -> int:
    from nicert.ni.definition import definition_test, definition_test_many

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--stacks", type=int, nargs="+", default=[1, 10, 100])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--kind", choices=["ni", "notni"], default="ni")
    ap.add_argument("--baseline", default=None,
                    help="a checkout whose definition_test is timed in a loop (subprocess)")
    args = ap.parse_args(argv)
    print(f"{'n':>4} {'k':>5} {'eig us':>8} {'cold':>7} {'warm':>7} {'loop':>7}"
          + (f" {'b-cold':>7} {'b-warm':>7} {'b-loop':>7}" if args.baseline else ""))
    bad = 0
    for n in args.sizes:
        for k in args.stacks:
            base = _members(n, k, args.kind)
            res = definition_test_many([Plant(p.A, p.B, p.C, p.D) for p in base])
            want = args.kind == "ni"
            not_ni = [i for i, r in enumerate(res) if r.is_ni is not want]
            bad += len(not_ni)
            t = _best(base, {
                "eig": (lambda ps: [np.linalg.eig(p.A) for p in ps], False),
                "cold": (definition_test_many, False),
                "warm": (definition_test_many, True),
                "loop": (lambda ps: [definition_test(p) for p in ps], False)}, args.reps)
            eig, cold, warm, loop = (t[key] / k for key in ("eig", "cold", "warm", "loop"))
            line = (f"{n:>4} {k:>5} {eig * 1e6:>8.1f} {cold / eig:>6.1f}x {warm / eig:>6.1f}x "
                    f"{loop / eig:>6.1f}x")
            if args.baseline:
                env = dict(os.environ, PYTHONPATH=args.baseline)
                out = subprocess.run([sys.executable, "-c", _CHILD, str(n), str(k),
                                      str(args.reps), args.kind], env=env, capture_output=True,
                                     text=True, check=True, cwd=args.baseline)
                b = json.loads(out.stdout)
                line += "".join(f" {b[key] / b['eig']:>6.1f}x" for key in ("cold", "warm", "loop"))
            if not_ni:
                line += f"  (members not {'NI' if want else 'refuted'}: {not_ni})"
            print(line, flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
