"""Stress test of resuming (issue 26): kill ``nicert batch`` with SIGKILL at random moments,
resume, repeat; then compare the results file with an uninterrupted run.

``python benchmarks/stress_resume.py [--count 2440] [--kills 20] [--seed 0]`` writes the
scenario of issue 26 (``benchmarks/make_scenario.py``: ``count`` small model files,
n = 4..16, a third not NI), times one uninterrupted ``nicert batch DIR --out fresh.jsonl``
(the default back end, ``auto``: a pilot in the CLI process while the worker pool starts,
then the workers' pilot, then worker processes; ``auto``'s bar for the workers
(``nicert.batch.auto.MIN_GAIN``) is pinned to 0 so that a loaded machine does not keep the
run serial, ``--no-pin`` lets the pilots decide), then runs the same command with
``--resume`` into another file and kills it with SIGKILL ``kills`` times at random row
counts: every third kill inside the run's own pilot (after 1..48 new rows: the pilot writes
16 rows at a time), the others among the workers, a random number of rows past the pilot (at
most half an even share of what is left), each plus a random delay of up to 50 ms. After
every kill it checks that the file reads back (no corrupt or duplicate row) and that every
process the CLI had started (fork server, workers) is gone within 15 s. The last run goes to
the end. Printed: one line per kill, the fresh and the last run's rates, and the verdict:
exit non-zero if a process outlived its CLI, a row timed out, or the rows differ from the
uninterrupted run's (status, error, route, ``sup k_h``).

``--spec random:n=10,count=3000,seed=9 --cli-args "--backend processes --jobs 2
--chunk-size 5"`` runs the same loop on a generated family instead.
"""

from __future__ import annotations

import argparse
import random
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from make_scenario import write_scenario

from nicert.batch import read_results

CLI = "import sys; from nicert.cli import main; sys.exit(main())"
#: The CLI with ``auto``'s bar for the workers at 0, so that ``auto`` keeps the workers
#: after its pilots whatever the load of a shared machine (the path that used to hang).
CLI_PINNED = ("import sys, nicert.batch.auto as a; a.MIN_GAIN = 0.0; "
              "from nicert.cli import main; sys.exit(main())")


def _rows(path: Path) -> int:
    """Complete rows on disk (the first line is the run's identity, not a row)."""
    try:
        return max(0, path.read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


def _key(rows: list) -> dict[str, tuple]:
    return {r.id: (r.status, r.error, r.route, r.kh_sup) for r in rows}


def _orphans(children: list) -> list[int]:
    import psutil

    _, alive = psutil.wait_procs(children, timeout=15)
    return [p.pid for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]


def main(argv: list[str] | None = None) -> int:
    import os

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=2440)
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--spec", default=None, help="a family spec instead of the scenario")
    ap.add_argument("--cli-args", default="", help="extra nicert batch options")
    ap.add_argument("--no-pin", action="store_true",
                    help="let auto's pilots decide (default: the workers are kept after "
                         "the pilots, whatever they measured)")
    args = ap.parse_args(argv)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    running: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory() as tmp:
        try:
            return _run(args, random.Random(args.seed), env, Path(tmp), running)
        finally:  # a harness stopped early takes its CLI with it
            for proc in running:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()


def _run(args: argparse.Namespace, rnd: random.Random, env: dict[str, str], tmp: Path,
         running: list[subprocess.Popen]) -> int:
    import psutil

    spec = args.spec
    if spec is None:
        spec = str(Path(tmp) / "models")
        write_scenario(Path(spec), args.count)
    base = [sys.executable, "-c", CLI if args.no_pin else CLI_PINNED, "batch", spec,
            "--progress", "never", *shlex.split(args.cli_args)]
    fresh = Path(tmp) / "fresh.jsonl"
    t = time.perf_counter()
    ref_run = subprocess.run([*base, "--out", str(fresh)], env=env, capture_output=True,
                             text=True)
    fresh_s = time.perf_counter() - t
    total = _rows(fresh)
    chosen = [x for x in ref_run.stdout.splitlines() if x.startswith("back end")]
    print(f"uninterrupted run: {total} rows in {fresh_s:.1f} s ({total / fresh_s:.1f}/s), "
          f"exit {ref_run.returncode}; {chosen[0] if chosen else ''}", flush=True)
    out = Path(tmp) / "r.jsonl"
    cmd = [*base, "--out", str(out), "--resume"]
    kills = 0
    orphans: list[int] = []
    spent = 0.0
    while True:
        before = _rows(out)
        t = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL, text=True)
        running.append(proc)
        if kills < args.kills:
            left = total - before
            if kills % 3 == 0 and left > 64:
                target, phase = before + rnd.randint(1, 48), "pilot"  # <= 3 of 4 chunks
            else:
                span = max(2, left // (2 * (args.kills - kills + 1)))
                target, phase = before + min(left, 64) + rnd.randint(1, span), "workers"
            children: list = []
            while _rows(out) < target and proc.poll() is None:
                try:
                    children = psutil.Process(proc.pid).children(recursive=True) or \
                        children
                except psutil.NoSuchProcess:
                    break
                time.sleep(0.005)
            time.sleep(rnd.uniform(0.0, 0.05))
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
                proc.wait()
                spent += time.perf_counter() - t
                kills += 1
                lost = _orphans(children)
                orphans += lost
                rows = read_results(out) if out.exists() else []
                added = len(rows) - before
                where = "pilot" if phase == "pilot" and added < 64 else "workers"
                print(f"kill {kills:2d} ({where:7s}) after {time.perf_counter() - t:5.1f} s: "
                      f"+{added:4d} rows (now {len(rows)}), {len(children)} child "
                      f"process(es), {len(lost)} outlived the CLI", flush=True)
                continue
        stdout, _ = proc.communicate()
        last_s = time.perf_counter() - t
        spent += last_s
        code = proc.returncode
        break
    added = total - before
    rows = read_results(out)
    reference = read_results(fresh)
    timeouts = [r.id for r in rows if r.error == "timeout"]
    same = _key(rows) == _key(reference) and len(rows) == total
    chosen = [x for x in stdout.splitlines() if x.startswith("back end")]
    print(f"last run: +{added} rows in {last_s:.1f} s ({added / last_s:.1f}/s), exit {code}; "
          f"{chosen[0] if chosen else ''}")
    print(f"{kills} kills; all runs together {spent:.1f} s against {fresh_s:.1f} s "
          f"uninterrupted (ratio {spent / fresh_s:.2f}); timeout rows {len(timeouts)}; "
          f"processes that outlived their CLI {len(orphans)}; rows equal to the "
          f"uninterrupted run: {same}")
    ok = same and not timeouts and not orphans and code in (0, 1)
    print("-> OK" if ok else "-> FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
