"""Stress test of resuming: kill ``nicert batch`` with SIGKILL at random moments, resume,
repeat until a run finishes; then compare the results file with an uninterrupted run.

Run ``python benchmarks/stress_resume.py [--count 3000] [--kills 25] [--seed 0]``. Prints
one line per kill (rows on disk, bytes of a torn last line) and the final comparison; exits
non-zero if the file holds a duplicate, a corrupt row, lost its identity line, or differs
from the reference. The runs use ``--backend processes --jobs 2 --chunk-size 5`` (the pebble
pool: every kill also orphans its workers, which must exit).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nicert.batch import certify_family, read_results
from nicert.modelsets import members_from_spec


def _lines(path: Path) -> int:
    """Complete rows on disk (the first line is the run's identity, not a row)."""
    try:
        return max(0, path.read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=3000)
    ap.add_argument("--kills", type=int, default=25, help="at most this many kills")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rnd = random.Random(args.seed)
    spec = f"random:n=10,count={args.count},seed=9"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.jsonl"
        cmd = [sys.executable, "-c", "import sys; from nicert.cli import main; sys.exit(main())",
               "batch", spec, "--out", str(out), "--backend", "processes", "--jobs", "2",
               "--chunk-size", "5",
               "--resume", "--progress", "never"]
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        kills = 0
        torn_seen = 0
        while True:
            proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
            if kills < args.kills:  # kill at a random row count ahead, plus a random delay
                have = _lines(out)
                target = rnd.randint(have + 1, have + max(2, (args.count - have) // 4))
                while _lines(out) < target and proc.poll() is None:
                    time.sleep(0.001)
                time.sleep(rnd.uniform(0.0, 0.01))
            code = proc.poll()
            if code is not None or kills >= args.kills:
                code = proc.wait()
                break
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            kills += 1
            data = out.read_bytes() if out.exists() else b""
            torn = len(data) - (data.rfind(b"\n") + 1)
            torn_seen += torn > 0
            rows = read_results(out) if data else []  # raises on a corrupt or duplicate row
            print(f"kill {kills:2d}: {len(rows):5d} rows on disk, torn tail {torn} bytes",
                  flush=True)
        rows = read_results(out)
        reference = certify_family(members_from_spec(spec), backend="serial")
        ref = {r.id: (r.status, r.error, r.kh_sup) for r in reference.rows}
        got = {r.id: (r.status, r.error, r.kh_sup) for r in rows}
        lines = out.read_bytes().split(b"\n")
        header_ok = lines[0].startswith(b'{"') and b"nicert_results" in lines[0]
        ok = (code in (0, 1) and lines[-1] == b"" and len(lines) - 2 == args.count
              and header_ok and len(got) == args.count and got == ref)
        print(f"{kills} kills ({torn_seen} left a torn last line); final run exit {code}; "
              f"identity line {'kept' if header_ok else 'MISSING'}, {len(lines) - 2} rows, "
              f"{len(got)} unique ids; equal to an uninterrupted run: {got == ref} -> "
              f"{'OK' if ok else 'FAIL'}")
        return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
