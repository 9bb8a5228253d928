"""The stacked NI-lemma checker: every member judged as if it were alone.

``check_lemma_many`` judges plants of one size together (one stacked core). A member's
report must not depend on its neighbours: no shared scale, no early exit, no stacked LAPACK
call whose failure for one member (a non-PD or NaN ``Y``) aborts or changes the others. The
expected report of each member is its report on a stack of one (and ``check_lemma``), compared
bit for bit; the verdicts of the NI members come from the checker itself on the stored floats,
never from what a generator meant to build.
"""

from __future__ import annotations

import math
import struct
import warnings
from functools import cache

import numpy as np
import pytest
import scipy.linalg as sla

import nicert
from nicert.models.families import random_ni_plant
from nicert.ni.check import LemmaCheck, check_lemma, check_lemma_many
from nicert.ni.enclosures import (
    _cached_block_pole_bounds,
    block_pole_bounds,
    block_pole_bounds_many,
    eig_stack,
    eigvalsh_stack,
    rump_stack,
)


def _bits(x: float) -> object:
    return struct.pack("<d", x) if isinstance(x, float) else x


def _key(lc: LemmaCheck) -> tuple[object, ...]:
    """The report, its margins and residuals with every float as its bits (NaN == NaN)."""
    checks = tuple((c.name, _bits(float(c.value)), _bits(float(c.limit)), c.passed, c.meaning)
                   for c in lc.report.checks)
    return (lc.report.passed, checks,
            tuple((k, _bits(float(v))) for k, v in sorted(lc.margins.items())),
            tuple((k, _bits(float(v))) for k, v in sorted(lc.residuals.items())))


def _certified(p: nicert.Plant) -> tuple[nicert.Plant, np.ndarray] | None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = nicert.certify(p)
    if c.Y is None:
        return None
    return c.plant, np.asarray(c.Y, dtype=float)


@cache
def _members(n: int) -> tuple[tuple[str, nicert.Plant, np.ndarray], ...]:
    """Plants of order ``n`` (m = 1) and candidates of every kind: certified ``Y`` of NI
    plants (plain, lightly damped, badly scaled, slow and fast), the same ``Y`` forged
    (perturbed, indefinite, NaN, singular, zero diagonal), a ``Y`` of another plant, and a
    plant of two exactly decoupled blocks."""
    out: list[tuple[str, nicert.Plant, np.ndarray]] = []
    kinds = [("plain", {}), ("light", {"damping": (1e-3, 1e-3)}),
             ("badly", {"badly_scaled": True}), ("slow", {"omega0": 1e-3}),
             ("fast", {"omega0": 1e8}), ("wide", {"decades": 8.0})]
    rng = np.random.default_rng(n)
    for j, (kind, kw) in enumerate(kinds):
        got = _certified(random_ni_plant(n, 1, rng=4000 + 31 * n + j, condition=1e2,
                                         **kw))  # type: ignore[arg-type]
        if got is None:
            continue
        p, Y = got
        out.append((kind, p, Y))
        E = rng.standard_normal((n, n))
        out.append((kind + "-pert", p, Y + 1e-6 * np.abs(Y).max() * (E + E.T)))
        w, V = np.linalg.eigh(Y)
        out.append((kind + "-indef", p, Y - 1.5 * w[-1] * np.outer(V[:, 0], V[:, 0])))
    p0, Y0 = out[0][1], out[0][2]
    bad = Y0.copy()
    bad[0, 1] = np.nan
    out.append(("nan", p0, bad))
    out.append(("zero", p0, np.zeros((n, n))))
    out.append(("ones", p0, np.ones((n, n))))
    Z = Y0.copy()
    Z[1, 1] = 0.0
    out.append(("zero-diag", p0, Z))
    out.append(("huge", p0, Y0 * 1e300))
    out.append(("other", out[3][1], Y0))  # another plant's Y
    if n % 2 == 0:  # two exactly decoupled blocks (each certified on its own)
        a = _certified(random_ni_plant(n // 2, 1, rng=n + 7, condition=1e2))
        b = _certified(random_ni_plant(n // 2, 1, rng=n + 8, condition=1e2))
        if a is not None and b is not None:
            (pa, Ya), (pb, Yb) = a, b
            p2 = nicert.Plant(sla.block_diag(pa.A, pb.A), np.vstack([pa.B, pb.B]),
                              np.hstack([pa.C, pb.C]), pa.D + pb.D)
            out.append(("two-blocks", p2, sla.block_diag(Ya, Yb)))
    return tuple(out)


@pytest.mark.parametrize("n", [4, 5, 10, 40])
def test_members_are_independent(n: int) -> None:
    ms = _members(n)
    alone = [_key(check_lemma_many([p], [Y])[0]) for _, p, Y in ms]
    single = [_key(check_lemma(p, Y)) for _, p, Y in ms]
    assert alone == single
    rng = np.random.default_rng(99 + n)
    for size in (1, 2, 7, 64):
        for _ in range(2):
            pick = rng.integers(0, len(ms), size)
            got = check_lemma_many([ms[i][1] for i in pick], [ms[i][2] for i in pick])
            for i, lc in zip(pick, got, strict=True):
                assert _key(lc) == alone[i], (ms[i][0], size)


def test_verdicts_cover_every_kind() -> None:
    """The stack holds passing and failing members (else the test above proves little)."""
    ms = _members(10)
    verdict = {name: check_lemma(p, Y).report.passed for name, p, Y in ms}
    assert any(verdict.values())
    for name in ("nan", "zero", "ones", "zero-diag", "plain-indef"):
        assert verdict[name] is False, name


def test_forged_member_fails_in_a_stack_and_a_good_one_passes() -> None:
    ms = {name: (p, Y) for name, p, Y in _members(10)}
    p, Y = ms["plain"]
    fp, fY = ms["plain-pert"]
    if not check_lemma(p, Y).report.passed:
        pytest.skip("the certified Y does not pass alone on this kernel")
    assert not check_lemma(fp, fY).report.passed
    stack = [ms[k] for k in ("plain-pert", "plain", "nan", "plain-pert", "plain")]
    got = check_lemma_many([s[0] for s in stack], [s[1] for s in stack])
    assert [g.report.passed for g in got] == [False, True, False, False, True]


def test_mixed_sizes_and_bad_input() -> None:
    a, b = _members(4)[0], _members(10)[0]
    got = check_lemma_many([a[1], b[1], a[1]], [a[2], b[2], np.eye(3)])
    assert _key(got[0]) == _key(check_lemma(a[1], a[2]))
    assert _key(got[1]) == _key(check_lemma(b[1], b[2]))
    assert got[2].report.checks[0].name == "shape" and not got[2].report.passed
    with pytest.raises(ValueError, match="plants"):
        check_lemma_many([a[1]], [])


def test_stacked_lapack_failures_stay_with_their_member() -> None:
    rng = np.random.default_rng(1)
    good = rng.standard_normal((5, 6, 6))
    good = good @ np.swapaxes(good, 1, 2) + 6 * np.eye(6)
    M = good.copy()
    M[1] = -np.eye(6)  # not PD: the stacked Cholesky raises for the stack
    M[3, 0, 0] = np.nan  # non-finite
    ok = rump_stack(M)
    assert ok.tolist() == [True, False, True, False, True]
    assert ok.tolist() == [bool(rump_stack(M[i:i + 1])[0]) for i in range(5)]
    ev, fine = eigvalsh_stack(M)
    assert fine.tolist() == [True, True, True, False, True]
    for i in (0, 2, 4):
        assert np.array_equal(ev[i], np.linalg.eigvalsh(M[i]))


def test_eig_stack_is_scipy_eig_bit_for_bit() -> None:
    rng = np.random.default_rng(2)
    As = rng.standard_normal((6, 9, 9))
    As[2] = np.diag(np.arange(9.0))  # real spectrum
    w, vl, vr, ok = eig_stack(As, left=True, right=True)
    assert np.all(ok)
    for i in range(6):
        w0, vl0, vr0 = sla.eig(As[i], left=True, right=True, check_finite=False)
        assert np.array_equal(w[i], w0) and np.array_equal(vl[i], vl0)
        assert np.array_equal(vr[i], vr0)


def test_block_pole_bounds_many_is_the_single_one() -> None:
    ms = _members(10)
    As = np.stack([p.A for _, p, _ in ms if p.n_states == 10][:8])
    _cached_block_pole_bounds.cache_clear()
    many = block_pole_bounds_many(As)
    for i in range(As.shape[0]):
        _cached_block_pole_bounds.cache_clear()
        one = block_pole_bounds(As[i])
        assert many[i] is not None
        assert all(np.array_equal(x, y) for x, y in zip(many[i], one, strict=True))
    bad = As[:2].copy()
    bad[0, 0, 0] = math.nan
    got = block_pole_bounds_many(bad)
    assert got[0] is None and got[1] is not None


def test_the_stacked_core_decides_the_plain_members() -> None:
    """The certified one-block members are decided by the stacked core (the fast path), the
    forged and decoupled ones by the general code, with the same report either way."""
    from nicert.ni.check import Tolerances, _check_lemma_blocks, _lemma_core

    ms = [m for m in _members(10) if m[0] in ("plain", "light", "plain-pert", "two-blocks")]
    core = _lemma_core([p for _, p, _ in ms], np.stack([Y for *_, Y in ms]), Tolerances())
    names = [name for (name, p, Y), r in zip(ms, core, strict=True) if r is not None]
    assert "plain" in names and "two-blocks" not in names
    for (_, p, Y), r in zip(ms, core, strict=True):
        if r is not None:
            assert _key(r) == _key(_check_lemma_blocks(p, Y, Tolerances()))


def test_first_order_pole_bounds_are_scipy_eig_bounds_bit_for_bit() -> None:
    """The stacked pole bounds are those of the per-block code they replace: scipy's
    balancing and ``eig`` with both eigenvectors, ``kappa n u ||A_b||_F 2`` (a reference
    written out here, on matrices whose poles are far from the axis and the origin)."""
    rng = np.random.default_rng(7)
    As = []
    for n in (3, 8, 13):
        for _ in range(3):
            X = rng.standard_normal((n, n))
            As.append(X @ np.diag(-rng.uniform(1, 3, n) + 0j).real @ np.linalg.inv(X)
                      + 0.3 * rng.standard_normal((n, n)))
    for A in As:
        n = A.shape[0]
        Ab, _ = sla.matrix_balance(A, permute=False, separate=True)
        w, vl, vr = sla.eig(Ab, left=True, right=True, check_finite=False)
        kappa = (np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0)
                 / np.abs(np.sum(vl.conj() * vr, axis=0)))
        err = kappa * n * 2.0 ** -53 * float(np.linalg.norm(Ab)) * 2.0
        if np.any(np.abs(w.real) <= 64 * err) or np.any(np.abs(w) <= 64 * err):
            continue  # the rigorous inclusions take over: not this reference
        _cached_block_pole_bounds.cache_clear()
        got = block_pole_bounds(A)
        assert np.array_equal(got[0], w) and np.array_equal(got[1], err)
        assert not np.any(got[2])
