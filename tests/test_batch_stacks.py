"""Workers get stacks and certify each with :func:`nicert.certify_many` (issue 25).

The ``processes`` back end hands a worker a chunk in the wire format of
:mod:`nicert.batch.wire` (one pickle of stacked arrays) and the worker certifies the whole
chunk with one call of the chunk-level certifier; the chunks are stacks of many members, and
the tail is not cut into stacks of one or two. Checked by recording, in the workers, every
call of a chunk-level certifier that is :func:`nicert.certify_many` itself.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import pytest

import nicert
import nicert.batch.pool as pool_mod
from nicert.batch import certify_family
from nicert.batch.member import DEFAULT_STACKED
from nicert.batch.modelsets import Member
from nicert.batch.plan import MIN_TAIL, Planner
from nicert.models.families import ni_family, non_ni_family
from nicert.models.plant import Plant


def family(count: int, n: int = 6) -> list[Member]:
    """``count`` members, every third not NI."""
    bad = count // 3
    good = iter(ni_family(count - bad, n, seed=11))
    worse = iter(non_ni_family(bad, n, seed=12))
    return [Member(*next(worse if i % 3 == 2 else good)[:2]) for i in range(count)]


def recording_many(log: str, plants: list[Plant]) -> list[nicert.NICertificate]:
    """:func:`nicert.certify_many`, logging the calling process and the stack's size."""
    with open(log, "a", encoding="utf-8") as fh:
        fh.write(f"{os.getpid()} {len(plants)}\n")
    return nicert.certify_many(plants)


def test_default_chunk_certifier_is_certify_many() -> None:
    assert DEFAULT_STACKED == "nicert:certify_many"
    res = certify_family(family(20), backend="serial")
    assert all(r.status in ("ni", "not_ni") and r.verified for r in res.rows)


def test_workers_certify_wire_stacks_with_certify_many(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    fam = family(240)
    log = tmp_path / "calls.log"
    encoded: list[int] = []
    encode = pool_mod.encode

    def spy(chunk: list[Member]) -> bytes:
        encoded.append(len(chunk))
        return encode(chunk)

    monkeypatch.setattr(pool_mod, "encode", spy)
    res = certify_family(fam, backend="processes", jobs=2, time_limit=60,
                         stacked=functools.partial(recording_many, str(log)))
    calls = [tuple(map(int, line.split())) for line in log.read_text().splitlines()]
    pids = {pid for pid, _ in calls}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2  # in the workers only
    assert sorted(size for _, size in calls) == sorted(encoded)  # one call per wire stack
    assert sum(encoded) == len(fam)
    assert all(size >= MIN_TAIL for size in encoded[:-1]), encoded  # in the order handed out
    assert all(r.limit == "hard" for r in res.rows)
    ref = certify_family(fam, backend="serial")
    assert [(r.id, r.status, r.error) for r in res.rows] == \
        [(r.id, r.status, r.error) for r in ref.rows]


def test_tail_is_not_cut_below_min_tail() -> None:
    fam = family(40, n=4)
    planner = Planner(fam, chunk_size=None, workers=2)
    planner.spent, planner.measured = 1e-3 * 10, 10  # 1 ms a member: chunks of 500
    sizes = []
    while (chunk := planner.next_chunk()) is not None:
        sizes.append(len(chunk))
    assert sum(sizes) == len(fam)
    assert sizes[:-1] and all(s >= MIN_TAIL for s in sizes[:-1]), sizes
    assert sizes[-1] == len(fam) - sum(sizes[:-1])
