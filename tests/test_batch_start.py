"""How batch workers start (issue 25): forked from the calling process only while it runs a
single thread, from the fork server otherwise -- also every worker pebble replaces from its
pool-manager thread -- and a pool that starts without holding up its caller.

The scenarios run in subprocesses (``python -c``, a bounded wait), so the thread count
of the process under test is known; every comparison of rows is against a serial run on
the same members.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

import nicert.batch.worker as worker

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1",
       "OMP_NUM_THREADS": "1"}

START = r"""
import json, os, sys, threading
import psutil
from nicert.batch import WorkerPool, certify_family
from nicert.batch.worker import fork_safe
from nicert.models.families import ni_family

stop = threading.Event()
if sys.argv[1] == "thread":  # another thread runs: this process is not safe to fork
    threading.Thread(target=stop.wait, daemon=True).start()
safe = fork_safe()
members = list(ni_family(12, 4, seed=3))
ref = certify_family(members, backend="serial")
with WorkerPool(jobs=2) as pool:
    parents = sorted({psutil.Process(pid).ppid() for pid in pool.pids()})
    res = certify_family(members, backend="processes", pool=pool, chunk_size=3)
stop.set()
print(json.dumps({"safe": safe, "me": os.getpid(), "parents": parents,
                  "same": [(r.status, r.route) for r in res.rows]
                          == [(r.status, r.route) for r in ref.rows]}))
"""

REPLACE = r"""
import json, os
import psutil
from nicert.batch.pool import new_pool
from nicert.batch.worker import fork_safe

safe = fork_safe()
pool = new_pool(1)
first = pool.schedule(os.getppid).result(timeout=60)  # forked from here: one thread so far
try:
    pool.schedule(os._exit, args=(3,)).result(timeout=60)
    died = False
except Exception as exc:
    died = type(exc).__name__
second = pool.schedule(os.getppid).result(timeout=60)  # replaced from pebble's manager thread
pool.stop(); pool.join(timeout=10)
print(json.dumps({"safe": safe, "me": os.getpid(), "first": first, "died": died, "second": second}))
"""


def _run(code: str, *args: str) -> dict:
    done = subprocess.run([sys.executable, "-c", code, *args], env=ENV, cwd=ROOT,
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_single_threaded_caller_forks_its_workers() -> None:
    out = _run(START, "alone")
    if not out["safe"]:
        pytest.skip("this interpreter runs more than one thread at start-up (a BLAS pool?)")
    assert out["parents"] == [out["me"]]
    assert out["same"]


def test_caller_with_a_thread_starts_workers_from_the_fork_server() -> None:
    """The rule that keeps issue 26 away: a thread here (as Clarabel's ``rayon`` pool after
    an SDP) and no worker is forked from this process."""
    out = _run(START, "thread")
    assert not out["safe"]
    assert out["parents"] and out["me"] not in out["parents"]
    assert out["same"]


def test_replaced_worker_comes_from_the_fork_server() -> None:
    """pebble replaces a dead worker from its pool-manager thread: never a fork of this
    (then multi-threaded) process."""
    out = _run(REPLACE)
    assert out["died"] == "ProcessExpired"
    assert (out["first"] == out["me"]) is out["safe"]
    assert out["second"] != out["me"]


def test_fork_safe_counts_threads() -> None:
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)
    t.start()
    try:
        assert not worker.fork_safe()
    finally:
        stop.set()
        t.join()


@pytest.mark.parametrize("safe, kind", [(True, "ForkProcess"), (False, "ForkServerProcess")],
                         ids=["one-thread", "threads"])
def test_start_context_chooses_per_worker(monkeypatch: pytest.MonkeyPatch, safe: bool,
                                          kind: str) -> None:
    servers: list[int] = []
    monkeypatch.setattr(worker, "fork_safe", lambda: safe)
    monkeypatch.setattr(worker, "_ensure_server", lambda: servers.append(1))
    ctx = worker.mp_context()
    proc = ctx.Process(target=print)
    assert type(proc).__name__ == kind
    assert bool(servers) is (not safe)  # the server is started only when it is needed


AFTER_SDP = r"""
import json, os
import numpy as np
import cvxpy as cp
import psutil
from nicert.batch import WorkerPool, certify_family
from nicert.batch.worker import fork_safe
from nicert.models.families import ni_family

before = len(os.listdir("/proc/self/task"))
n = 40  # large enough for Clarabel's parallel factorization: its rayon pool starts
X = cp.Variable((n, n), symmetric=True)
M = np.random.default_rng(0).standard_normal((n, n))
cp.Problem(cp.Minimize(cp.trace(M @ M.T @ X)), [X >> np.eye(n)]).solve(solver="CLARABEL")
after = len(os.listdir("/proc/self/task"))
safe = fork_safe()
members = list(ni_family(8, 4, seed=1))
ref = certify_family(members, backend="serial")
with WorkerPool(jobs=2) as pool:
    parents = sorted({psutil.Process(pid).ppid() for pid in pool.pids()})
    res = certify_family(members, backend="processes", pool=pool)
print(json.dumps({"before": before, "after": after, "safe": safe, "me": os.getpid(),
                  "parents": parents,
                  "same": [(r.status, r.route) for r in res.rows]
                          == [(r.status, r.route) for r in ref.rows]}))
"""


def test_after_an_sdp_here_workers_come_from_the_fork_server() -> None:
    """Issue 26's trigger itself: an SDP solved here starts Clarabel's ``rayon`` threads;
    from then on no worker is forked from this process, and the workers certify."""
    env = {k: v for k, v in ENV.items() if k != "RAYON_NUM_THREADS"}
    done = subprocess.run([sys.executable, "-c", AFTER_SDP], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if out["after"] <= out["before"]:
        pytest.skip("Clarabel started no thread for this SDP here (no rayon pool to avoid)")
    assert not out["safe"]
    assert out["parents"] and out["me"] not in out["parents"]
    assert out["same"]
