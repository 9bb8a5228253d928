"""Batches that never hang (issue 26): workers started safely after an in-process SDP, no
process outliving its CLI (SIGKILL in the pilot, SIGTERM and SIGINT among the workers),
a hard timeout retried once on a fresh process, cooperative limits, timeouts that cluster.

Every run is a subprocess with a bounded wait; every comparison is against an uninterrupted
serial run on the same members, never against what a generator meant to build.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import nicert
from nicert.batch import ResultRow, certify_family, read_results, summarize
from nicert.batch.member import Opts, run_chunk
from nicert.batch.modelsets import Member, members_from_spec
from nicert.models.families import random_ni_plant, random_non_ni_plant
from nicert.models.plant import Plant

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
#: The CLI with ``auto``'s bar for the workers at 0, so ``auto`` runs its pilots (here,
#: then on the workers) and keeps the workers whatever the machine's load: the path on
#: which workers used to hang (an in-process pilot, possibly with SDPs, before the workers).
CLI_AUTO_PROCESSES = ("import sys, nicert.batch.auto as a; a.MIN_GAIN = 0.0; "
                      "from nicert.cli import main; sys.exit(main())")
CLI = "import sys; from nicert.cli import main; sys.exit(main())"


def key(rows) -> dict[str, tuple]:
    return {r.id: (r.status, r.error, r.route, r.kh_sup) for r in rows}


def _scenario(directory: Path, count: int) -> Path:
    spec = importlib.util.spec_from_file_location("make_scenario",
                                                  ROOT / "benchmarks" / "make_scenario.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.write_scenario(directory, count)
    return directory


def _rows_on_disk(path: Path) -> int:
    try:
        return max(0, path.read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


def _descendants(pid: int) -> list:
    import psutil

    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _wait_rows(proc: subprocess.Popen, out: Path, rows: int, limit_s: float = 120) -> None:
    deadline = time.monotonic() + limit_s
    while _rows_on_disk(out) < rows and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before the kill point"
    assert _rows_on_disk(out) >= rows, f"no {rows} rows within {limit_s} s"


def _assert_gone(procs: list, timeout: float = 15.0) -> None:
    import psutil

    _, alive = psutil.wait_procs(procs, timeout=timeout)
    alive = [p for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    assert not alive, f"processes outlived their CLI: {[p.pid for p in alive]}"


# ------------------------------------------------------------ fork safety
SDP_AFTER_FORK = r"""
import json, os, sys, time
import numpy as np
import nicert
import nicert.ni.lemma.sdp as sdp
from nicert.batch import certify_family
from nicert.models.families import random_non_ni_plant

calls = []
_orig = sdp._solve_once
def counting(*a, **k):
    calls.append(1)
    return _orig(*a, **k)
sdp._solve_once = counting
plants = [random_non_ni_plant(6, rng=np.random.default_rng([26, i]),
                              reason="negative_residue")[0] for i in range(4)]
ref = certify_family(plants, backend="serial", time_limit=None)  # SDPs in this process
threads = len(os.listdir("/proc/self/task"))
t = time.perf_counter()
res = certify_family(plants, backend="processes", jobs=2, chunk_size=1, time_limit=30)
print(json.dumps({"sdp_calls": len(calls), "threads": threads,
                  "seconds": time.perf_counter() - t,
                  "ref": [[r.status, r.error, r.route] for r in ref.rows],
                  "got": [[r.status, r.error, r.route, r.limit] for r in res.rows]}))
"""


def test_workers_started_after_an_sdp_in_this_process_do_not_hang() -> None:
    """The reproduction of issue 26: an SDP here (Clarabel's thread pool started), then
    workers. Forked from this process they waited forever inside their first solve."""
    env = {k: v for k, v in ENV.items() if k not in ("OMP_NUM_THREADS", "RAYON_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", SDP_AFTER_FORK], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if out["sdp_calls"] == 0:
        pytest.skip("no member reached the SDP route on this machine's rounding")
    assert [g[:3] for g in out["got"]] == out["ref"]
    assert all(g[1] != "timeout" and g[3] == "hard" for g in out["got"])
    assert out["seconds"] < 30  # a hung worker would reach the 30 s limit


# --------------------------------------------------------- no orphans
def test_kill_9_in_the_pilot_sigterm_and_sigint_among_the_workers_then_resume(
        tmp_path: Path) -> None:
    """Members that reach the SDP (a third are not NI), under ``auto``: SIGKILL inside the
    in-process pilot, then SIGTERM and SIGINT while the workers run (``processes``; exit 143
    and 130, the rows read back); after each, every process the CLI had started is gone. The
    last run (``auto``: its pilot, then workers) finishes within its bound with no timeout
    row and no raw warning, and the rows equal an uninterrupted serial run."""
    models = _scenario(tmp_path / "models", 150)
    out = tmp_path / "r.jsonl"
    cmd = [sys.executable, "-c", CLI_AUTO_PROCESSES, "batch", str(models), "--out", str(out),
           "--resume", "--progress", "never", "--time-limit", "60"]
    # SIGKILL inside the pilots (the one here writes 16 rows at a time while the pool
    # starts; the workers' pilot follows)
    proc = subprocess.Popen(cmd, env=ENV, cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    _wait_rows(proc, out, 16)
    at = _rows_on_disk(out)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert at < 64, f"the pilot was over ({at} rows) before the kill"
    # SIGTERM, then SIGINT, once the resumed run's workers have written rows
    for sig, code in ((signal.SIGTERM, 143), (signal.SIGINT, 130)):
        before = _rows_on_disk(out)
        proc = subprocess.Popen([*cmd, "--backend", "processes", "--jobs", "2",
                                 "--chunk-size", "4"], env=ENV, cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_rows(proc, out, before + 8)
        children = _descendants(proc.pid)
        assert len(children) >= 2, "no worker processes ran"  # the fork server, workers
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == code, err
        assert "re-run with --resume" in err and "Traceback" not in err
        _assert_gone(children)
        read_results(out)  # no corrupt or duplicate row
    t = time.perf_counter()
    done = subprocess.run(cmd, env=ENV, cwd=tmp_path, capture_output=True, text=True,
                          timeout=240)
    assert done.returncode in (0, 1), done.stderr
    assert "Warning" not in done.stderr  # no raw scipy warning reaches the output
    rows = read_results(out)
    assert len(rows) == 150 == len({r.id for r in rows})
    assert not [r.id for r in rows if r.error == "timeout"]
    reference = certify_family(members_from_spec(str(models)), backend="serial")
    assert key(rows) == key(reference.rows)
    print(f"\nSIGKILL at {at} rows (pilot), SIGTERM, SIGINT; last run "
          f"{time.perf_counter() - t:.1f} s")


# ------------------------------------------------------- honest timeouts
def hang_once(plant: Plant):
    """Stuck in 'compiled code' (SIGALRM blocked) the first time a member named
    ``once:<marker>`` is seen, fine afterwards; ``stuck`` is stuck every time."""
    if plant.name.startswith("once:"):
        marker = Path(plant.name[5:])
        if not marker.exists():
            marker.write_text("seen")
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
            time.sleep(600)
    if plant.name == "stuck":
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
        time.sleep(600)
    return nicert.certify(plant)


def test_a_hard_timeout_is_retried_once_on_a_fresh_worker(tmp_path: Path) -> None:
    base = random_ni_plant(4, 1, rng=3)
    names = ["ok", f"once:{tmp_path / 'marker'}", "stuck"]
    fam = [Member(f"m{i}", Plant(base.A, base.B, base.C, base.D, name=n))
           for i, n in enumerate(names)]
    res = certify_family(fam, backend="processes", jobs=2, chunk_size=1, stacked=None,
                         time_limit=0.3, func=hang_once)
    ok, once, stuck = res.rows
    assert (tmp_path / "marker").exists()  # the first attempt did hang
    assert once.status == ok.status == "ni" and not once.error and once.limit == "hard"
    assert stuck.error == "timeout" and "fresh worker" in stuck.reason
    assert stuck.limit == "hard" and res.summary.timeouts == 1
    assert res.summary.timeout_runs == ()  # one timeout is not a cluster


def test_timeouts_that_cluster_are_reported() -> None:
    from nicert.batch import BatchResult
    from nicert.cli.batch_cmd import format_summary

    rows = [ResultRow(id=f"m{i}", status="inconclusive",
                      error="timeout" if 3 <= i < 8 or i == 10 else "", limit="hard")
            for i in range(12)]
    s = summarize(rows)
    assert s.timeouts == 6 and s.timeout_runs == (("m3", "m7", 5),)
    assert s.limits == {"hard": 12}
    text = format_summary(BatchResult(rows=tuple(rows), summary=s, backend="processes",
                                      backend_reason="chosen by the caller"))
    assert "timeouts: 6, 5 of them in runs of consecutive members (m3..m7 (5))" in text
    assert "stuck workers" in text and "back end: processes (chosen by the caller)" in text
    assert "hard (worker process killed past it) for 12 row(s)" in text


def test_cooperative_limit_stops_certify_between_stages() -> None:
    """As in a plain Dask worker: a thread (no SIGALRM there), no processes."""
    from concurrent.futures import ThreadPoolExecutor

    p = random_ni_plant(8, 1, rng=1)
    fam = [Member("a", p), Member("b", p)]
    with ThreadPoolExecutor(1) as ex:
        slow = ex.submit(run_chunk, fam, Opts(time_limit=1e-9, limit="cooperative",
                                              stacked="x:y")).result()
    for row, _ in slow:
        assert row.error == "timeout" and row.limit == "cooperative", row
        assert "cooperative limit" in row.reason
    fast = run_chunk(fam, Opts(time_limit=60.0, limit="cooperative"))
    assert [r.status for r, _ in fast] == ["ni", "ni"]
    assert {r.limit for r, _ in fast} == {"cooperative"}


def test_auto_says_which_back_end_it_chose_and_why() -> None:
    res = certify_family([random_ni_plant(4, rng=i) for i in range(3)], jobs=2)
    assert res.backend == "serial" and "3 members" in res.backend_reason
    assert {r.limit for r in res.rows} == {"soft"}


@pytest.mark.filterwarnings("error")
def test_no_raw_warning_leaves_a_batch() -> None:
    """An origin pole makes scipy warn inside certify (LinAlgWarning on a singular ``A``,
    RuntimeWarning from a Sylvester solve); the batch keeps it off the output."""
    import warnings

    fam = [Member(f"o{n}-{i}", random_non_ni_plant(n, rng=np.random.default_rng([26, i]),
                                                   reason="origin_pole")[0])
           for n, i in ((5, 0), (5, 1), (4, 2))]
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        for m in fam:
            nicert.certify(m.plant)
    if not seen:
        pytest.skip("certify raised no warning on these members with this BLAS")
    res = certify_family(fam, backend="serial")  # a warning here would be an error
    assert not [r.id for r in res.rows if r.error == "exception"]


# ------------------------------------------------------- plain Dask workers
def test_plain_dask_workers_with_one_killed_give_the_serial_verdicts(tmp_path: Path) -> None:
    """``dask scheduler`` and two plain ``dask worker`` processes (daemonic: they cannot
    start processes) on 127.0.0.1; one worker is SIGKILLed after the first chunk. The
    limit runs cooperatively, the rows say so, and the verdicts equal a serial run."""
    from distributed import Client

    dask = str(Path(sys.executable).with_name("dask"))
    if not Path(dask).exists():
        pytest.skip("the dask command is not installed")
    sched_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard"]
    started = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                 "--scheduler-file", str(sched_file), *common],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                cwd=tmp_path, env=ENV)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        for _ in range(2):
            started.append(subprocess.Popen(
                [dask, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                 "--host", "127.0.0.1", *common], stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL, cwd=tmp_path, env=ENV))
        models = _scenario(tmp_path / "models", 60)
        members = members_from_spec(str(models))
        with Client(scheduler_file=str(sched_file), timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
            killed: list[int] = []

            def kill_one(p) -> None:
                if not killed:  # the worker process under the first nanny
                    victim = _descendants(started[1].pid)[0]
                    victim.send_signal(signal.SIGKILL)
                    killed.append(victim.pid)

            res = certify_family(members, backend="dask", client=client, chunk_size=5,
                                 time_limit=60.0, progress=kill_one)
        assert killed
        assert {r.limit for r in res.rows} == {"cooperative"}
        assert not [r.id for r in res.rows if r.error]
        assert key(res.rows) == key(certify_family(members, backend="serial").rows)
    finally:
        for p in reversed(started):
            p.send_signal(signal.SIGTERM)
        for p in reversed(started):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
