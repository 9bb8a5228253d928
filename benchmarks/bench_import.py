"""Benchmark: the time of ``import nicert`` against ``import numpy, scipy.linalg``.

``import nicert`` loads only the error classes (the rest of the API is loaded on first use);
``from nicert import certify`` is also timed: it is what a certification script pays, NumPy
and SciPy included.

Each import runs in a fresh interpreter (``subprocess``), timed inside it with
``time.perf_counter`` around the import statement (interpreter start-up excluded); the two
are interleaved, several runs each, and the medians are printed with their difference (what
nicert itself adds) and the ratio. The child also reports which heavy optional modules the
import pulled in: none of scipy.optimize, scipy.integrate, matplotlib, dask, distributed and
cvxpy should be loaded by ``import nicert``.

Run ``python benchmarks/bench_import.py [--runs 15]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

HEAVY = ("scipy.optimize", "scipy.integrate", "matplotlib", "dask", "distributed", "cvxpy")

_CHILD = """
import json, sys, time
t = time.perf_counter()
{stmt}
dt = time.perf_counter() - t
heavy = [m for m in {heavy!r} if m in sys.modules]
print(json.dumps({{"seconds": dt, "heavy": heavy}}))
"""


def _once(stmt: str) -> tuple[float, list[str]]:
    code = _CHILD.format(stmt=stmt, heavy=HEAVY)
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout
    data = json.loads(out.strip().splitlines()[-1])
    return float(data["seconds"]), list(data["heavy"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=15, help="runs of each import (interleaved)")
    args = ap.parse_args()
    stmts = {"numpy, scipy.linalg": "import numpy, scipy.linalg", "nicert": "import nicert",
             "certify (from nicert)": "from nicert import certify"}
    times: dict[str, list[float]] = {k: [] for k in stmts}
    heavy: dict[str, set[str]] = {k: set() for k in stmts}
    _once("import nicert")  # warm the file-system cache and the bytecode
    for _ in range(args.runs):
        for label, stmt in stmts.items():
            dt, hv = _once(stmt)
            times[label].append(dt)
            heavy[label].update(hv)
    base = statistics.median(times["numpy, scipy.linalg"])
    nic = statistics.median(times["nicert"])
    print(f"== import time, median of {args.runs} fresh interpreters (seconds)")
    for label in stmts:
        v = sorted(times[label])
        print(f"  {stmts[label]:<28} median {statistics.median(v):.3f}  "
              f"min {v[0]:.3f}  max {v[-1]:.3f}")
    cer = statistics.median(times["certify (from nicert)"])
    print(f"  import nicert: {nic:.3f} s (ratio {nic / base:.2f} to numpy + scipy.linalg)")
    print(f"  from nicert import certify adds {cer - base:+.3f} s to numpy + scipy.linalg "
          f"(ratio {cer / base:.2f})")
    for label in ("nicert", "certify (from nicert)"):
        print(f"  heavy modules loaded by {stmts[label]}: {sorted(heavy[label]) or 'none'}")


if __name__ == "__main__":
    main()
