"""Stacked ``prepare`` and ``modal`` candidates: members are independent of their stack.

:func:`nicert.ni.lemma.routes.prepare_many` and :func:`modal_candidates_many` vectorize the
eig-based modal form and the closed-form modal ``Y`` over the members of one size. A member's
answer must not depend on the stack it is in: stacked LAPACK raises for the whole stack when
one member fails, and any max/min/norm over the stack would leak between members. The attack:
random stacks mixing NI, not-NI, badly scaled, lightly damped and failing members (singular,
defective, uncontrollable, rigid-body, lossless), shuffled, in stacks of 1, 2, 7 and 64; every
member's result must equal its stack-of-one result bit for bit.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nicert.models.families import random_ni_plant, random_non_ni_plant
from nicert.models.plant import Plant
from nicert.ni.lemma import routes
from nicert.ni.lemma.routes import (
    Candidate,
    Prepared,
    candidates,
    modal_candidates_many,
    prepare,
    prepare_many,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
import stored


def _fresh(p: Plant) -> Plant:
    """The same matrices as a new plant (empty caches and memo)."""
    return Plant(p.A, p.B, p.C, p.D, name=p.name)


def _eq(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is b
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.shape(a) == np.shape(b) and np.array_equal(a, b, equal_nan=True))
    return bool(a == b)


def same_prepared(a: Prepared, b: Prepared) -> bool:
    """Field by field, bit for bit (the wall-clock ``eig_seconds`` aside)."""
    if not (_eq(a.b, b.b) and _eq(a.poles, b.poles) and a.modal_reason == b.modal_reason
            and _eq(a.sc.t, b.sc.t) and (a.sc.alpha, a.sc.beta, a.sc.gamma)
            == (b.sc.alpha, b.sc.beta, b.sc.gamma)):
        return False
    if (a.modal is None) != (b.modal is None):
        return False
    if a.modal is None or b.modal is None:
        return True
    return all(_eq(getattr(a.modal, f), getattr(b.modal, f)) for f in (
        "T", "Am", "Bm", "Cm", "blocks", "n_lossless", "cond", "eigenvalues", "minimal"))


def same_candidate(a: Candidate, b: Candidate) -> bool:
    return a.route == b.route and a.reason == b.reason and _eq(a.Y, b.Y)


def _jordan(n: int) -> Plant:
    A = -np.eye(n) + np.diag(np.ones(n - 1), 1)
    B = np.zeros((n, 1))
    B[-1] = 1.0
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return Plant(A, B, C)


def _pool(n: int) -> list[Plant]:
    """Members of ``n`` states, SISO: every kind the attack mixes."""
    out: list[Plant] = []
    for s in range(4):
        out.append(random_ni_plant(n, 1, rng=100 * n + s))
        out.append(random_ni_plant(n, 1, rng=200 * n + s, badly_scaled=True, decades=6.0))
        out.append(random_ni_plant(n, 1, rng=300 * n + s, damping=(1e-3, 1e-3),
                                   condition=1e4))
        out.append(random_ni_plant(n, 1, rng=400 * n + s, lag_fraction=0.5))
    out.append(random_ni_plant(n, 1, rng=500 * n, lossless=1))
    for reason in ("negative_residue", "phase", "rhp_pole", "origin_pole"):
        out.append(random_non_ni_plant(n, 1, rng=600 * n, reason=reason)[0])
    A = random_ni_plant(n, 1, rng=700 * n).A.copy()
    A[:, 0] = 0.0  # singular
    base = random_ni_plant(n, 1, rng=800 * n)
    out.append(Plant(A, base.B, base.C, base.D))
    out.append(Plant(base.A, np.zeros_like(base.B), base.C, base.D))  # uncontrollable
    out.append(Plant(-np.eye(n), base.B, base.C, base.D))  # repeated poles
    out.append(_jordan(n))  # defective
    return out + _pbh_edge(n)


def _pbh_edge(n: int) -> list[Plant]:
    """One mode's input weakened by ``eps`` across the PBH threshold (``1e-10`` of the
    block's scale): a leak of another member's norm into the threshold flips a decision."""
    base = random_ni_plant(n, 1, rng=900 * n, condition=None)  # modal coordinates
    out = []
    for eps in np.logspace(-10.5, -8.5, 25):
        B = base.B.copy()
        B[0:2] *= eps
        out.append(Plant(base.A, B, base.C, base.D, name=f"edge{eps:.3g}"))
    return out


def _mimo_pool(n: int, m: int) -> list[Plant]:
    """MIMO members of ``n`` states: rank-two residues, lossless modes, lags, bad scaling,
    light damping, a not-NI member, an uncontrollable one."""
    out: list[Plant] = [random_ni_plant(n, m, rng=1000 * n + s, residue_rank=1 + s % 2)
                        for s in range(4)]
    out.append(random_ni_plant(n, m, rng=1100 * n, lossless=2))
    out.append(random_ni_plant(n, m, rng=1200 * n, lag_fraction=0.5, feedthrough=True))
    out.append(random_ni_plant(n, m, rng=1300 * n, badly_scaled=True, decades=6.0))
    out.append(random_ni_plant(n, m, rng=1400 * n, damping=(1e-3, 1e-3), condition=1e4))
    out.append(random_non_ni_plant(n, m, rng=1500 * n, reason="negative_residue")[0])
    base = out[0]
    B = base.B.copy()
    B[:, -1] = 0.0  # the last input reaches nothing
    out.append(Plant(base.A, B, base.C, base.D))
    return out


def _stored_pool() -> list[Plant]:
    out = []
    for case, arr in stored.arrays("free_body").items():
        out.append(Plant(arr["A"], arr["B"], arr["C"], arr["D"], name=case))
    return out


def _alone(p: Plant) -> tuple[Prepared, Candidate]:
    q = _fresh(p)
    return prepare_many([q])[0], modal_candidates_many([q])[0]


@pytest.mark.parametrize("size", [1, 2, 7, 64])
def test_member_independent_of_stack(size: int) -> None:
    pool = _pool(6) + _pool(8) + _stored_pool() + _mimo_pool(8, 2) + _mimo_pool(12, 3)
    ref = [_alone(p) for p in pool]
    rng = np.random.default_rng(size)
    for _trial in range(3):
        idx = rng.choice(len(pool), size=size, replace=size > len(pool))
        members = [_fresh(pool[i]) for i in idx]
        preps = prepare_many(members)
        cands = modal_candidates_many(members)
        for i, q, pr, c in zip(idx, members, preps, cands, strict=True):
            assert same_prepared(pr, ref[i][0]), (i, pool[i].name)
            assert same_candidate(c, ref[i][1]), (i, pool[i].name, c.reason, ref[i][1].reason)
            assert q.memo["prepared"] is pr


def test_pbh_edge_straddled() -> None:
    """The edge members decide minimality both ways (else the attack tests nothing there)."""
    decided = {pr.modal.minimal for pr in prepare_many(_pbh_edge(6) + _pbh_edge(8))
               if pr.modal is not None}
    if decided != {True, False}:
        pytest.skip(f"the edge family decided only {decided} with this BLAS")


def test_repeated_plant_in_one_stack() -> None:
    p = random_ni_plant(6, 1, rng=3)
    preps = prepare_many([p, p, p])
    assert preps[0] is preps[1] is preps[2] is p.memo["prepared"]
    cands = modal_candidates_many([p, p])
    assert same_candidate(cands[0], cands[1])


@pytest.mark.parametrize(("n", "m"), [(2, 1), (5, 1), (10, 1), (20, 1), (4, 2), (10, 2),
                                      (20, 2), (12, 3)])
def test_stacked_equals_per_plant_route(n: int, m: int) -> None:
    """``prepare`` and the modal route of one plant are the stack of one."""
    plants = [random_ni_plant(n, m, rng=17 * n + s, condition=10.0 ** (1 + s % 4))
              for s in range(8)]
    stacked = modal_candidates_many([_fresh(p) for p in plants])
    for p, c in zip(plants, stacked, strict=True):
        (one,) = candidates(prepare(p), routes=("modal",))
        assert same_candidate(one, c)


def test_memo_reused_by_prepare() -> None:
    plants = [random_ni_plant(10, 1, rng=s) for s in range(5)]
    preps = prepare_many(plants)
    for p, pr in zip(plants, preps, strict=True):
        assert prepare(p) is pr


def test_stacked_lapack_failure_isolated() -> None:
    """A member that makes the stacked solve or inverse raise gets the per-plant answer."""
    chains = _stored_pool()  # rigid bodies: their LU meets an exactly zero pivot
    good = [random_ni_plant(p.n_states, p.n_io, rng=s) for s, p in enumerate(chains)
            if p.n_states >= 2 * p.n_io]
    mixed = [_fresh(p) for p in chains] + good
    preps = prepare_many(mixed)
    for q, pr in zip(mixed, preps, strict=True):
        assert same_prepared(pr, _alone(q)[0])
    assert routes.prepare_many([]) == []
    assert routes.modal_candidates_many([]) == []


def test_singular_eigenvectors_isolated() -> None:
    """A defective member whose eigenvector matrix is exactly singular (a Jordan block of 24
    states: the stacked inverse raises) fails alone; its neighbours are unchanged."""
    jordan = _jordan(24)
    _lam, V = jordan.scaled()[0].eigen()
    try:
        np.linalg.inv(np.asarray(V))
    except np.linalg.LinAlgError:
        pass
    else:
        pytest.skip("eig of the stored Jordan block gave invertible eigenvectors here")
    others = [random_ni_plant(24, 1, rng=s) for s in range(5)]
    mixed = [_fresh(p) for p in others[:2]] + [_fresh(jordan)] + [_fresh(p) for p in others[2:]]
    preps = prepare_many(mixed)
    cands = modal_candidates_many(mixed)
    assert preps[2].modal is None
    assert "singular" in preps[2].modal_reason
    for q, pr, c in zip(mixed, preps, cands, strict=True):
        ref_p, ref_c = _alone(q)
        assert same_prepared(pr, ref_p)
        assert same_candidate(c, ref_c)


def test_svd_failure_isolated(monkeypatch: pytest.MonkeyPatch) -> None:
    """When the stacked SVD of the mode blocks raises for one member's data, that member gets
    the error as its reason and every other member its stack-of-one candidate."""
    plants = [random_ni_plant(8, 2, rng=40 + s) for s in range(6)]
    ref = [_alone(p)[1] for p in plants]
    bad = prepare(_fresh(plants[3])).modal
    assert bad is not None
    marker = bad.Am[bad.blocks[-1][0], bad.blocks[-1][0]]
    real = routes.mode_blocks

    def flaky(Ak: Any, *args: Any, **kwargs: Any) -> Any:
        if np.any(Ak == marker):
            raise np.linalg.LinAlgError("SVD did not converge")
        return real(Ak, *args, **kwargs)

    monkeypatch.setattr(routes, "mode_blocks", flaky)
    cands = modal_candidates_many([_fresh(p) for p in plants])
    for j, (c, r) in enumerate(zip(cands, ref, strict=True)):
        if j == 3:
            assert c.Y is None and c.reason == "LinAlgError: SVD did not converge"
        else:
            assert same_candidate(c, r)


def test_eig_failure_isolated(monkeypatch: pytest.MonkeyPatch) -> None:
    """A member whose ``eig`` fails makes ``prepare_many`` raise as ``prepare`` of it would,
    but only after every other member's result is stored (and equal to its stack of one)."""
    plants = [random_ni_plant(6, 1, rng=60 + s) for s in range(5)]
    ref = [_alone(p)[0] for p in plants]
    members = [_fresh(p) for p in plants]
    bad = members[2].scaled()[0]
    real = Plant.eigen

    def eigen(self: Plant) -> Any:
        if self is bad:
            raise np.linalg.LinAlgError("Eigenvalues did not converge")
        return real(self)

    monkeypatch.setattr(Plant, "eigen", eigen)
    with pytest.raises(np.linalg.LinAlgError, match="did not converge"):
        prepare_many(members)
    for j, q in enumerate(members):
        if j == 2:
            assert "prepared" not in q.memo
        else:
            assert same_prepared(q.memo["prepared"], ref[j])


def test_chunked_group_equals_whole(monkeypatch: pytest.MonkeyPatch) -> None:
    """Large groups are computed in chunks; the chunking changes no member's answer."""
    plants = [random_ni_plant(6, 1, rng=80 + s) for s in range(9)]
    whole = modal_candidates_many([_fresh(p) for p in plants])
    monkeypatch.setattr(routes, "_STACK_ENTRIES", 2 * 36)  # chunks of two members
    chunked = modal_candidates_many([_fresh(p) for p in plants])
    assert all(same_candidate(a, b) for a, b in zip(whole, chunked, strict=True))
