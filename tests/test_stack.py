"""certify_many on stacks: the same verdicts as certify; the stacked stage's proofs hold.

The stacked not-NI stage (:mod:`nicert.ni.stack`) decides members of a stack as arrays; every
verdict of ``certify_many`` must be the verdict ``certify`` gives the plant alone, every
``ni`` must verify, every ``not_ni`` must carry a witness that ``check_witness`` proves.
The float-only enclosure the stage proves with is judged against exact rational arithmetic.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import flint
import numpy as np
import pytest

import nicert
from nicert.models.families import random_ni_plant, random_non_ni_plant
from nicert.ni.check import Tolerances, Witness, check_witness, frequency_checks
from nicert.ni.enclosures import response_enclosures
from nicert.ni.stack import not_ni_stacked

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oracle_exact import exact_response

DATA = Path(__file__).resolve().parent / "data"


def _stored_plants() -> list[nicert.Plant]:
    """Every plant stored in tests/data (A, B, C and D, or A_x, B_x, C_x with D = 0)."""
    out = []
    for path in sorted(DATA.glob("*.npz")):
        with np.load(path) as d:
            keys = set(d.keys())
            for k in sorted(keys):
                if k.endswith("A") and (k[:-1] + "B") in keys:
                    pre = k[:-1]
                    D = d[pre + "D"] if pre + "D" in keys else None
                    out.append(nicert.Plant(d[k], d[pre + "B"], d[pre + "C"], D,
                                            name=f"{path.stem}:{pre or 'plant'}"))
                elif k.startswith("A_"):
                    sfx = k[1:]
                    out.append(nicert.Plant(d[k], d["B" + sfx], d["C" + sfx],
                                            name=f"{path.stem}:{sfx}"))
    return out


def _draws(seed: int) -> list[nicert.Plant]:
    """NI and not-NI draws, SISO and MIMO, n = 2 .. 40, mixed sizes."""
    rng = np.random.default_rng(seed)
    plants: list[nicert.Plant] = []
    reasons = ("negative_residue", "phase", "rhp_pole", "origin_pole")
    for i in range(24):
        n = int(rng.choice([2, 4, 6, 10, 20, 40]))
        m = int(rng.choice([1, 2])) if n >= 4 else 1
        plants.append(random_ni_plant(n, m, rng=seed * 100 + i, condition=1e2))
        r = reasons[i % 4]
        plants.append(random_non_ni_plant(n, m, rng=seed * 100 + i, reason=r,
                                          condition=None if r == "origin_pole" else 1e2)[0])
    return plants


def _fresh(p: nicert.Plant) -> nicert.Plant:
    return nicert.Plant(p.A, p.B, p.C, p.D, name=p.name)


def _agree(plants: list[nicert.Plant]) -> list[nicert.NICertificate]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        many = nicert.certify_many([_fresh(p) for p in plants])
        one = [nicert.certify(_fresh(p)) for p in plants]
    assert [c.status for c in many] == [c.status for c in one], [
        (p.name, a.status.value, b.status.value)
        for p, a, b in zip(plants, many, one, strict=True) if a.status is not b.status]
    for c in many:
        if c.status is nicert.Status.NI:
            assert c.verify().passed
        if c.status is nicert.Status.NOT_NI:
            assert c.witness is not None
            assert check_witness(c.plant, c.witness, c.tolerances).passed
            assert c.verify().passed
    return many


def test_certify_many_matches_certify_on_every_stored_plant() -> None:
    plants = _stored_plants()
    assert len(plants) >= 15
    _agree(plants)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_certify_many_matches_certify_on_random_draws(seed: int) -> None:
    plants = _draws(seed)
    many = _agree(plants)
    stacked = not_ni_stacked([_fresh(p) for p in plants], Tolerances())
    # the stage decides only not-NI members, each with the status certify gives
    for c, s in zip(many, stacked, strict=True):
        if s is not None:
            assert s.status is nicert.Status.NOT_NI is c.status
    # it decides the negative-residue draws (clear violations, stable, minimal)
    neg = [i for i in range(1, len(plants), 8)]
    assert sum(stacked[i] is not None for i in neg) >= len(neg) // 2


def test_stacked_stage_decides_no_ni_plant() -> None:
    plants = [random_ni_plant(n, m, rng=50 + n + m, condition=c)
              for n in (2, 6, 10, 20) for m in (1, 2) for c in (None, 1e2, 1e4)]
    assert all(s is None for s in not_ni_stacked(plants, Tolerances()))


def test_certify_many_rejects_a_non_plant_in_a_stack() -> None:
    plants: list[object] = [random_ni_plant(4, 1, rng=i) for i in range(3)]
    plants.insert(2, np.eye(4))
    with pytest.raises(TypeError, match="item 2"):
        nicert.certify_many(plants)  # type: ignore[arg-type]


def test_definition_never_takes_no_stacked_verdict() -> None:
    plants = [random_non_ni_plant(6, 1, rng=i, reason="negative_residue", condition=1e2)[0]
              for i in range(3)]
    many = nicert.certify_many(plants, definition="never")
    one = [nicert.certify(p, definition="never") for p in plants]
    assert [c.status for c in many] == [c.status for c in one]


def _exact_within(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, w: float,
                  G: np.ndarray, rad: np.ndarray) -> bool:
    ex = exact_response(A, B, C, D, w)
    assert ex is not None
    re, im = ex
    m = G.shape[0]
    for i in range(m):
        for j in range(m):
            dr = re[i][j] - flint.fmpq(*float(G[i, j].real).as_integer_ratio())
            di = im[i][j] - flint.fmpq(*float(G[i, j].imag).as_integer_ratio())
            r = flint.fmpq(*float(rad[i, j]).as_integer_ratio())
            if dr * dr + di * di > r * r:
                return False
    return True


@pytest.mark.parametrize("cond", [None, 1e4, 1e8])
def test_response_enclosures_hold_for_the_exact_data(cond: float | None) -> None:
    plants = [random_ni_plant(6, 2, rng=300 + i, condition=cond, damping=(1e-4, 1e-2))
              for i in range(4)]
    A, B, C, D = (np.stack([getattr(p, k) for p in plants]) for k in "ABCD")
    # at each plant's lightest resonance (cond(jwI - A) largest) and at 0
    omega = np.array([float(np.abs(np.linalg.eigvals(p.A)[
        np.argmin(np.abs(np.linalg.eigvals(p.A).real))].imag)) for p in plants])
    for w in (omega, np.zeros(len(plants))):
        G, rad, ok = response_enclosures(A, B, C, D, w)
        for k in np.where(ok)[0]:
            assert _exact_within(A[k], B[k], C[k], D[k], float(w[k]), G[k], rad[k])
        if cond is None:
            assert ok.all()


def test_float_frequency_check_refuses_forged_witnesses() -> None:
    """An NI plant: no frequency, at its resonances or between, proves a witness."""
    tol = Tolerances()
    for i in range(6):
        p = random_ni_plant(8, 1 + i % 2, rng=700 + i, condition=1e2, damping=(1e-3, 1e-2))
        lam = np.linalg.eigvals(p.A)
        ws = np.concatenate([np.abs(lam.imag), np.abs(lam), np.geomspace(1e-3, 1e3, 7)])
        ws = ws[ws > 0]
        passed, _, _ = frequency_checks([p] * ws.size, ws, tol.witness)
        assert not passed.any()
        for w in ws[:4]:
            assert not check_witness(p, Witness("frequency", "forged", omega=float(w))).passed


def test_frequency_check_singular_and_hostile_frequencies() -> None:
    """A pole exactly on the axis, a huge frequency: no proof, no exception."""
    A = np.array([[0.0, 1.0], [-4.0, 0.0]])  # poles +- 2j
    p = nicert.Plant(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    passed, _, _ = frequency_checks([p, p], np.array([2.0, 1e300]), 1e-9)
    assert not passed.any()
    assert not check_witness(p, Witness("frequency", "at the pole", omega=2.0)).passed


def test_response_enclosure_holds_through_underflow() -> None:
    """G(jw) of order 1e-320 (subnormal): the absolute underflow term keeps it enclosed."""
    p = random_ni_plant(4, 1, rng=5, condition=1e2)
    A, B, C, D = p.A[None], (p.B * 1e-160)[None], (p.C * 1e-160)[None], p.D[None]
    for w in (1.0, 1e3):
        G, rad, ok = response_enclosures(A, B, C, D, np.array([w]))
        assert ok[0]
        assert _exact_within(A[0], B[0], C[0], D[0], w, G[0], rad[0])


def _with_negative_mode(p: nicert.Plant, eps: float, w0: float, zeta: float) -> nicert.Plant:
    """``p`` plus ``-eps / (s^2 + 2 zeta w0 s + w0^2)`` on the first channel (not NI by
    ``j(G - G^*) ~ -eps / (zeta w0^2)`` at ``w0``)."""
    n, m = p.n_states, p.n_io
    A = np.zeros((n + 2, n + 2))
    A[:n, :n] = p.A
    A[n:, n:] = [[0.0, 1.0], [-w0 * w0, -2 * zeta * w0]]
    B = np.vstack([p.B, np.zeros((2, m))])
    B[n + 1, 0] = 1.0
    C = np.hstack([p.C, np.zeros((m, 2))])
    C[0, n] = -eps
    return nicert.Plant(A, B, C, p.D, name=f"negative-mode(eps={eps:g})")


@pytest.mark.parametrize("m", [1, 2])
def test_violations_at_the_edge_of_the_stacked_proof_get_certifys_verdict(m: int) -> None:
    """The gain of a negative mode bisected to where the stage's proof starts to hold: on
    both sides, and where certify is inconclusive, the stack and certify agree."""
    base = random_ni_plant(6, m, rng=31 + m, condition=None, damping=(1e-2, 1e-1))
    zeta, w0 = 1e-2, 1.3
    tol = Tolerances()

    def proved(eps: float) -> bool:
        return not_ni_stacked([_with_negative_mode(base, eps, w0, zeta)], tol)[0] is not None

    lo, hi = 1e-9, 1.0
    assert not proved(lo) and proved(hi)
    for _ in range(40):
        mid = float(np.sqrt(lo * hi))
        lo, hi = (mid, hi) if not proved(mid) else (lo, mid)
    plants = [_with_negative_mode(base, e, w0, zeta)
              for e in (lo * 0.9, lo, hi, hi * 1.1, hi * 3.0)]
    many = _agree(plants)
    assert many[2].status is nicert.Status.NOT_NI


@pytest.mark.parametrize("cond", [1e4, 1e6])
def test_ill_conditioned_and_badly_scaled_members_agree(cond: float) -> None:
    plants = [random_non_ni_plant(n, 1 + i % 2, rng=900 + i, reason="negative_residue",
                                  condition=cond, decades=3.0)[0]
              for i, n in enumerate((6, 10, 20, 6, 10, 20))]
    plants += [random_ni_plant(n, 1, rng=950 + n, condition=cond, badly_scaled=True)
               for n in (6, 10)]
    _agree(plants)


def test_hostile_members_of_one_size_leave_the_stack() -> None:
    """A defective A, a pole at the origin, D != D^T, an unobservable copy of a mode, an
    unstable mode, among clear not-NI members of the same size: each gets certify's verdict
    (the batched eig and solve fall back member by member)."""
    bad = random_non_ni_plant(6, 1, rng=3, reason="negative_residue", condition=1e2)[0]
    jordan = np.array([[-1.0, 1.0], [0.0, -1.0]])
    A = np.zeros((6, 6))
    A[:2, :2] = A[2:4, 2:4] = jordan
    A[4:, 4:] = [[0.0, 1.0], [-4.0, -0.1]]
    B = np.ones((6, 1))
    C = np.ones((1, 6))
    defective = nicert.Plant(A, B, C, name="defective")
    A0 = bad.A.copy()
    A0[:, 0] = 0.0
    origin = nicert.Plant(A0, bad.B, bad.C, name="origin")
    asym = nicert.Plant(bad.A, np.hstack([bad.B, bad.B]), np.vstack([bad.C, -bad.C]),
                        np.array([[0.0, 1e-3], [0.0, 0.0]]), name="asymmetric D")
    A2 = bad.A.copy()
    A2[0, 0] += 5.0 * float(np.max(np.abs(bad.A)))  # a mode in Re s > 0
    unstable = nicert.Plant(A2, bad.B, bad.C, name="unstable")
    Au = np.zeros((6, 6))
    Au[:4, :4] = random_ni_plant(4, 1, rng=9, condition=None).A
    Au[4:, 4:] = [[0.0, 1.0], [-9.0, -0.3]]
    small = random_ni_plant(4, 1, rng=9, condition=None)
    hidden = nicert.Plant(Au, np.vstack([small.B, [[0.0], [1.0]]]),
                          np.hstack([small.C, [[0.0, 0.0]]]), name="unobservable mode")
    plants = [bad, defective, origin, unstable, hidden, bad]
    stacked = not_ni_stacked([_fresh(p) for p in plants], Tolerances())
    assert [s is None for s in stacked] == [False, True, True, True, True, False]
    _agree(plants)
    _agree([asym, asym])


def test_ni_stage_member_alone_equals_member_in_stack() -> None:
    """The stacked NI stage: each member's certificate is the one it gets in a stack of one,
    whatever its neighbours (NI, not NI, MIMO, other sizes), and every ``ni`` verifies;
    ``verify_many`` gives each certificate the report of its own ``verify()``."""
    rng = np.random.default_rng(7)
    plants = [random_ni_plant(int(n), 1, rng=int(s), condition=1e2)
              for n, s in zip(rng.choice([4, 6, 10], 12), rng.integers(0, 10**6, 12),
                              strict=True)]
    plants += [random_non_ni_plant(6, 1, rng=int(s), condition=1e2,
                                   reason="negative_residue")[0]
               for s in rng.integers(0, 10**6, 4)]
    plants += [random_ni_plant(6, 2, rng=int(s), condition=1e2)
               for s in rng.integers(0, 10**6, 3)]
    order = rng.permutation(len(plants))
    together = nicert.certify_many([_fresh(plants[i]) for i in order])
    for k, i in enumerate(order):
        alone = nicert.certify_many([_fresh(plants[i])])[0]
        got = together[k]
        assert got.status is alone.status
        assert got.route == alone.route
        if got.Y is not None:
            assert alone.Y is not None and np.array_equal(got.Y, alone.Y)
    reports = nicert.verify_many(together)
    for c, r in zip(together, reports, strict=True):
        assert r == c.verify()
        if c.status.value != "inconclusive":
            assert r.passed


def test_ni_stage_certificate_is_certifys() -> None:
    """An ``ni`` of the stacked NI stage is the certificate ``certify`` gives the same plant
    (route, Y, margins, residuals, attempts, message: equal dictionaries), on random NI plants
    of several sizes and on the stored plants."""
    plants = [random_ni_plant(n, m, rng=500 + 7 * n + s, condition=1e2)
              for n, m in ((2, 1), (6, 1), (10, 1), (12, 2), (20, 1)) for s in range(4)]
    plants += _stored_plants()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        many = nicert.certify_many([_fresh(p) for p in plants])
        ones = [nicert.certify(_fresh(p)) for p in plants]
    for c, one in zip(many, ones, strict=True):
        assert c.status is one.status
        if c.status.value == "ni":
            assert c.to_dict() == one.to_dict()
    # not vacuous: most of the random NI draws are ni (10 of 20 is far below today's 20)
    assert sum(c.status.value == "ni" for c in many[:20]) >= 10
