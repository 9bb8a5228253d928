"""The batch fed as stacks (issue 25): ``auto`` chooses from a measured pilot of the family,
a resume starts from the cost its rows measured, rows' ``time_s`` add up to the work, and a
row's JSON is the same text on the fast path as on the full encoding.

Every comparison is against a serial run on the same members, never against what a
generator meant to build; no assertion depends on how fast this machine is.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

import nicert.batch.auto as auto
from nicert.batch import Progress, ResultRow, certify_family, read_results
from nicert.batch.member import Opts, run_chunk
from nicert.batch.modelsets import Member
from nicert.batch.plan import FIRST_CHUNK, MIN_TAIL
from nicert.models.families import ni_family, non_ni_family


def family(count: int, n: int = 4) -> list[Member]:
    """``count`` members, every third not NI."""
    bad = count // 3
    good = iter(ni_family(count - bad, n, seed=5))
    worse = iter(non_ni_family(bad, n, seed=6))
    out = []
    for i in range(count):
        mid, p, *_ = next(worse) if i % 3 == 2 else next(good)
        out.append(Member(mid, p))
    return out


def key(rows) -> dict[str, tuple]:
    return {r.id: (r.status, r.error, r.route, r.kh_sup) for r in rows}


@pytest.fixture(scope="module")
def fam() -> list[Member]:
    return family(300, 6)


@pytest.fixture(scope="module")
def reference(fam: list[Member]) -> dict[str, tuple]:
    return key(certify_family(fam, backend="serial").rows)


@pytest.mark.parametrize("bar, backend", [(0.0, "processes"), (math.inf, "serial")],
                         ids=["workers-kept", "workers-dropped"])
def test_auto_measures_both_pilots_and_says_so(monkeypatch: pytest.MonkeyPatch,
                                               fam: list[Member], reference: dict[str, tuple],
                                               bar: float, backend: str) -> None:
    """Both outcomes of the choice: the pilots' rows are real rows (none lost, none twice),
    the summary names what was measured, and the rows equal a serial run's."""
    monkeypatch.setattr(auto, "MIN_GAIN", bar)
    res = certify_family(fam, jobs=2, time_limit=60)
    why = res.backend_reason
    if "done before the worker pool had started" in why:
        pytest.skip(f"the pool started after the whole family was certified here: {why}")
    assert res.backend == backend, why
    assert "pilot here" in why and "while the pool started" in why, why
    assert "the workers' pilot" in why and " ms each" in why, why
    assert ("predicted" in why) if backend == "processes" else ("under the" in why), why
    assert key(res.rows) == reference
    limits = {r.limit for r in res.rows}
    assert "soft" in limits and "hard" in limits  # rows from here and from the workers
    if backend == "serial":  # the workers' pilot holds at most half of what was left
        assert 0 < sum(r.limit == "hard" for r in res.rows) <= len(fam) // 2


def test_small_family_starts_no_pool(fam: list[Member]) -> None:
    res = certify_family(fam[:auto.SMALL], jobs=2)
    assert res.backend == "serial" and f"{auto.SMALL} members" in res.backend_reason
    assert {r.limit for r in res.rows} == {"soft"}


def test_resume_starts_from_the_cost_of_its_rows(tmp_path: Path, fam: list[Member],
                                                 reference: dict[str, tuple]) -> None:
    """The rows already written seed the cost per member: the resumed run's chunks are
    sized from it (the first chunk here, which only pays one-off costs, at most the 16
    members of a run that knows nothing; the measured one after it from the rows), and with
    little work left no pool is started."""
    out = tmp_path / "r.jsonl"
    certify_family(fam, backend="serial", out=out)
    lines = out.read_text().splitlines(keepends=True)
    out.write_text("".join(lines[:1 + 200]))  # identity line + 200 rows
    old = read_results(out)
    per = sum(r.time_s for r in old) / len(old)
    sizes: list[int] = []

    def spy(p: Progress) -> None:
        sizes.append(p.done)

    res = certify_family(fam, jobs=2, out=out, resume=True, progress=spy)
    assert res.resumed == 200 and key(res.rows) == reference
    left = len(fam) - 200
    if per * left < auto.MIN_WORK_S:  # a pool would not pay off
        assert res.backend == "serial" and "resume: cost from the time_s" in res.backend_reason
        assert "not worth a pool" in res.backend_reason
        expected = min(left, math.ceil(0.5 / per))
    else:  # chunks here while the pool starts: small, sized from the rows' cost
        def sized(left: int) -> int:
            return min(math.ceil(auto.WAIT_CHUNK_S / per), math.ceil(0.5 / per),
                       max(math.ceil(left / 4), min(MIN_TAIL, left)))

        assert sizes[0] == min(sized(left), FIRST_CHUNK)  # the first: one-off costs
        # the second, measured: sized from the rows, or (forked workers) as a worker's pilot
        assert sizes[1] - sizes[0] >= sized(left - sizes[0])
        return
    assert sizes[0] == expected  # sized from the rows (a run that knows no cost: 16)


def _slow_verify_many(certs):
    from nicert.ni.certificate import NICertificate

    time.sleep(0.3)
    return [NICertificate.verify(c) for c in certs]


def test_time_s_of_a_stack_includes_its_re_check(monkeypatch: pytest.MonkeyPatch) -> None:
    """The stacked re-check's time is shared among the members: the rows' ``time_s`` add up
    to the work done (they used to leave the re-check out)."""
    import nicert.ni.pipeline as pipeline

    monkeypatch.setattr(pipeline, "verify_many", _slow_verify_many)
    members = family(6)
    res = run_chunk(members, Opts(stacked="nicert:certify_many", verify=True))
    assert all(r.verified is not None for r, _ in res)
    assert sum(r.time_s for r, _ in res) >= 0.3


@pytest.mark.parametrize("row", [
    ResultRow(id="x", status="ni", kh_sup=math.inf, g0_max_eig=-0.0),
    ResultRow(id="y", status="inconclusive", margins={"a": math.nan, "b": -math.inf}),
    ResultRow(id="z", status="ni", n_states=np.int64(3), g0=[[np.float32(1.5)]]),  # type: ignore[arg-type]
    ResultRow(id="w", status="not_ni", verified=np.bool_(True),  # type: ignore[arg-type]
              witness={"kind": "pole", "omega": np.float64(2.0), "pole_real": None}),
    ResultRow(id="\u00e9\ud800", status="ni", params={"k": 1e-310}, time_s=5e-324),
], ids=["inf", "nan", "numpy-int-float32", "numpy-bool", "odd-id-subnormal"])
def test_row_json_fast_path_is_the_full_encoding(row: ResultRow) -> None:
    full = json.dumps(row.to_dict(), allow_nan=False, separators=(",", ":"))
    assert row.to_json() == full
    assert ResultRow.from_dict(json.loads(row.to_json())).to_json() == \
        ResultRow.from_dict(json.loads(full)).to_json()


def test_row_json_fast_path_on_real_rows(fam: list[Member]) -> None:
    for row, _ in run_chunk(fam[:30], Opts(stacked="nicert:certify_many", verify=True)):
        assert row.to_json() == json.dumps(row.to_dict(), allow_nan=False,
                                           separators=(",", ":"))


def test_cli_knows_a_family_size_before_reading_it(tmp_path: Path) -> None:
    """What decides whether ``nicert batch`` starts the workers' fork server before it
    reads the family (only when more than ``SMALL`` members may be left)."""
    import argparse

    from nicert.batch.modelsets import parse_spec, write_models
    from nicert.cli.batch_cmd import _family_size, _rows_written

    spec = "random:n=4,count=100,seed=1"
    assert _family_size(spec, parse_spec(spec)[1]) == 100
    models = tmp_path / "m.jsonl"
    write_models(models, family(7))
    assert _family_size(str(models), {}) == 7
    d = tmp_path / "dir"
    d.mkdir()
    for i in range(3):
        (d / f"p{i}.json").write_text("{}")
    assert _family_size(str(d), {}) == 3
    assert _family_size(str(tmp_path / "x.npz"), {}) == 0  # unknown before reading
    out = tmp_path / "r.jsonl"
    out.write_text("h\nr1\nr2\n")
    assert _rows_written(argparse.Namespace(out=out, resume=True)) == 3
    assert _rows_written(argparse.Namespace(out=out, resume=False)) == 0
    assert _rows_written(argparse.Namespace(out=tmp_path / "none.jsonl", resume=True)) == 0
