"""definition_test_many on stacks: each member's result is the one it gets alone.

The stacked Definition-1 test shares one stage between the members (the modal response of
every sample of every sweep) and must not let members reach each other: no shared scale,
no early exit of the stack, a failure in one member confined to it. Expected verdicts of
the hand-built attacks come from the oracle (50-digit arithmetic on the float data), never
from what a generator meant to build.
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import nicert.ni.frequency as freq
from nicert import Plant
from nicert.models.families import NON_NI_REASONS, random_ni_plant, random_non_ni_plant
from nicert.ni.certificate import definition_check, definition_check_many
from nicert.ni.check import Tolerances, check_witness
from nicert.ni.definition import definition_test, definition_test_many
from nicert.ni.frequency import DefinitionResult

sys.path.insert(0, str(Path(__file__).resolve().parent))
import oracle
import stored


def _fresh(p: Plant) -> Plant:
    """The same data without any cache (scaling, eig, pole screen, memo)."""
    return Plant(p.A, p.B, p.C, p.D, name=p.name)


def _same(a: DefinitionResult, b: DefinitionResult) -> bool:
    """Bit-for-bit equality of two results (NaN equal to NaN)."""
    def eqf(x: float, y: float) -> bool:
        return (math.isnan(x) and math.isnan(y)) or x == y

    return (a.is_ni == b.is_ni and a.witness == b.witness and a.message == b.message
            and eqf(a.min_eig, b.min_eig) and eqf(a.omega_min, b.omega_min)
            and a.n_evaluations == b.n_evaluations
            and np.array_equal(a.crossings, b.crossings))


def _modal(modes: list[tuple[float, float, float]], D: float = 0.0) -> Plant:
    """``sum_i k_i / (s^2 + 2 zeta_i w_i s + w_i^2)`` in modal coordinates (exact floats)."""
    n = 2 * len(modes)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    C = np.zeros((1, n))
    for i, (w, zeta, k) in enumerate(modes):
        A[2 * i, 2 * i + 1] = 1.0
        A[2 * i + 1, 2 * i] = -w * w
        A[2 * i + 1, 2 * i + 1] = -2.0 * zeta * w
        B[2 * i + 1, 0] = 1.0
        C[0, 2 * i] = k
    return Plant(A, B, C, np.array([[D]]))


def _hidden_negative_mode() -> Plant:
    """A large positive mode at 1 rad/s and a small negative one (zeta 1e-3) at 1.3 rad/s."""
    return _modal([(1.0, 0.05, 100.0), (1.3, 1e-3, -0.5)])


def _asymmetric_dc(delta: float) -> Plant:
    """``G(s) = R / (s + 1)``, ``R = [[1, delta], [0, 1]]``: ``G(0) = R`` exactly."""
    return Plant(-np.eye(2), np.eye(2), np.array([[1.0, delta], [0.0, 1.0]]), np.zeros((2, 2)))


def _overflowing() -> Plant:
    """Entries at the accepted limit 1e150: ``|B| |C| ~ 1e300``, a scaled ``A`` near 1e-75."""
    A = np.array([[-1.0, 1e150], [0.0, -2.0]])
    return Plant(A, np.array([[1e150], [1.0]]), np.array([[1e150, 1.0]]), np.zeros((1, 1)))


def _singular() -> Plant:
    """A pole at the origin next to a damped mode."""
    A = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -4.0, -0.1]])
    return Plant(A, np.array([[1.0], [0.0], [1.0]]), np.array([[1.0, 1.0, 0.0]]),
                 np.zeros((1, 1)))


def _near_defective() -> Plant:
    """Two poles 1e-9 apart coupled by 1e6: eigenvectors too dependent for the modal response."""
    A = np.array([[-1.0, 1e6, 0.0, 0.0], [0.0, -1.0 - 1e-9, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, -9.0, -0.3]])
    return Plant(A, np.array([[0.0], [1.0], [0.0], [1.0]]), np.array([[1.0, 0.0, 1.0, 0.0]]),
                 np.zeros((1, 1)))


def _pool() -> list[Plant]:
    """NI, not-NI, badly scaled, lightly damped and failing members of two sizes."""
    out: list[Plant] = []
    for n in (4, 10):
        for s in range(3):
            out.append(random_ni_plant(n, 1, rng=1000 + s, condition=1e2))
            out.append(random_ni_plant(n, 2, rng=2000 + s, condition=1e3, feedthrough=True))
            out.append(random_ni_plant(n, 1, rng=3000 + s, badly_scaled=True))
            out.append(random_ni_plant(n, 1, rng=4000 + s, damping=(1e-3, 1e-3)))
        for reason in NON_NI_REASONS:
            for m in (1, 2) if reason != "asymmetric_D" else (2,):
                out.append(random_non_ni_plant(n, m, rng=5000 + n, reason=reason)[0])
    out += [_hidden_negative_mode(), _asymmetric_dc(1e-6), _overflowing(), _singular(),
            _near_defective(), random_ni_plant(10, 3, rng=7000, condition=1e2),
            random_ni_plant(10, 3, rng=7001, feedthrough=True, badly_scaled=True)]
    # undecided ones: a pole at the origin the proof cannot confirm, a numerically singular A
    out += [stored.plant("free_body", "chain6_random"),
            stored.plant("repair_cases", "integrated-23")]
    return out


@pytest.fixture(scope="module")
def alone() -> list[tuple[Plant, DefinitionResult]]:
    return [(p, definition_test(_fresh(p))) for p in _pool()]


@pytest.mark.parametrize("size", [1, 2, 7, 64])
@pytest.mark.parametrize("seed", [0, 1])
def test_members_are_independent(alone: list[tuple[Plant, DefinitionResult]], size: int,
                                 seed: int) -> None:
    rng = np.random.default_rng(seed * 100 + size)
    picks = rng.choice(len(alone), size=size, replace=size > len(alone))
    stack = [_fresh(alone[i][0]) for i in picks]
    got = definition_test_many(stack)
    assert len(got) == size
    for i, r in zip(picks, got, strict=True):
        assert _same(r, alone[i][1]), (alone[i][0], r.message, alone[i][1].message)


def test_pool_has_every_kind(alone: list[tuple[Plant, DefinitionResult]]) -> None:
    verdicts = {r.is_ni for _, r in alone}
    assert verdicts == {True, False, None}, verdicts
    # and a member whose modal response is not usable (the sweep evaluates it itself)
    ps = _fresh(_near_defective()).scaled()[0]
    assert not freq._Modal(ps).ok


def test_check_many_is_check_of_each() -> None:
    tol = Tolerances()
    plants = _pool()[::3]
    many = definition_check_many([_fresh(p) for p in plants], tol)
    for p, (chk, w) in zip(plants, many, strict=True):
        c1, w1 = definition_check(_fresh(p), tol)
        assert (chk, w) == (c1, w1)


def _ni_neighbours(k: int) -> list[Plant]:
    return [random_ni_plant(10, 1, rng=1000 + i, condition=1e2) for i in range(k)]


def _assert_caught_in_stack(bad: Plant) -> None:
    """``bad`` between NI members: refuted with a proved witness, as alone; NI ones stay NI."""
    good = _ni_neighbours(6)
    stack = [*good[:3], bad, *good[3:]]
    res = definition_test_many([_fresh(p) for p in stack])
    assert res[3].is_ni is False, res[3].message
    assert res[3].witness is not None
    assert check_witness(bad, res[3].witness, Tolerances()).passed
    assert _same(res[3], definition_test(_fresh(bad)))
    for p, r in zip(good, res[:3] + res[4:], strict=True):
        assert r.is_ni is True, r.message
        assert _same(r, definition_test(_fresh(p)))


def test_negative_residue_next_to_ni_members() -> None:
    bad, _ = random_non_ni_plant(10, 1, rng=7, reason="negative_residue")
    _assert_caught_in_stack(bad)


def test_hidden_lightly_damped_negative_mode() -> None:
    bad = _hidden_negative_mode()
    # the oracle: Im G(j 1.3) > 0, far above the witness floor
    lam, gn = oracle.phi_min(bad.A, bad.B, bad.C, bad.D, 1.3)
    if not lam < -1e-3 * gn:
        pytest.skip(f"the built plant has no clear violation at 1.3 rad/s ({lam:.3g})")
    _assert_caught_in_stack(bad)
    res = definition_test_many([_fresh(bad)])[0]
    w = res.witness
    assert w is not None and w.kind == "frequency"
    lam_w, _ = oracle.phi_min(bad.A, bad.B, bad.C, bad.D, float(w.omega))
    assert lam_w < 0


def test_mimo_asymmetric_dc_gain_just_above_the_floor() -> None:
    tol = Tolerances()
    delta = 4.0 * tol.witness  # ||G(0) - G(0)^T|| = delta (exact), ||G(0)|| ~ 1
    bad = _asymmetric_dc(delta)
    g0 = np.linalg.norm(bad.C, 2)  # G(0) = C exactly (A = -I, B = I)
    if not delta > tol.witness * g0:
        pytest.skip("the asymmetry is not above the floor for this data")
    _assert_caught_in_stack_mimo(bad)


def _assert_caught_in_stack_mimo(bad: Plant) -> None:
    good = [random_ni_plant(2, 2, rng=10 + i, condition=1e2) for i in range(4)]
    stack = [*good[:2], bad, *good[2:]]
    res = definition_test_many([_fresh(p) for p in stack])
    assert res[2].is_ni is False, res[2].message
    assert res[2].witness is not None and check_witness(bad, res[2].witness, Tolerances()).passed
    assert _same(res[2], definition_test(_fresh(bad)))
    for p, r in zip(good, res[:2] + res[3:], strict=True):
        assert _same(r, definition_test(_fresh(p)))


def test_failing_qz_stays_in_its_member(monkeypatch: pytest.MonkeyPatch) -> None:
    plants = _ni_neighbours(5)
    expect = [definition_test(_fresh(p)) for p in plants]
    victim = plants[2].A.tobytes()
    real = freq._pencil_eigs

    def pencil(p: Plant, shift: float = 0.0):  # type: ignore[no-untyped-def]
        # the scaled plant of the victim: its A is A / alpha up to the state scaling
        if p.A.shape == plants[2].A.shape and np.array_equal(
                p.A, _fresh(plants[2]).scaled()[0].A):
            raise np.linalg.LinAlgError("QZ did not converge (test)")
        return real(p, shift)

    monkeypatch.setattr(freq, "_pencil_eigs", pencil)
    res = definition_test_many([_fresh(p) for p in plants])
    assert plants[2].A.tobytes() == victim
    assert res[2].is_ni is None and "could not be computed" in res[2].message
    for k in (0, 1, 3, 4):
        assert _same(res[k], expect[k])


def test_failing_modal_stage_stays_in_its_member(monkeypatch: pytest.MonkeyPatch) -> None:
    plants = _ni_neighbours(5)
    expect = [definition_test(_fresh(p)) for p in plants]
    victim_lam = np.sort_complex(np.linalg.eigvals(_fresh(plants[3]).scaled()[0].A))
    def is_victim(f: freq._Modal) -> bool:
        return f.lam.shape == victim_lam.shape and np.allclose(np.sort_complex(f.lam),
                                                                victim_lam)

    real_table = freq._modal_table

    def table(fasts, omegas):  # type: ignore[no-untyped-def]
        if any(is_victim(f) for f in fasts):
            raise np.linalg.LinAlgError("Eigenvalues did not converge (test)")
        return real_table(fasts, omegas)

    monkeypatch.setattr(freq, "_modal_table", table)
    res = definition_test_many([_fresh(p) for p in plants])
    assert res[3].is_ni is None and "failed numerically" in res[3].message
    for k in (0, 1, 2, 4):
        assert _same(res[k], expect[k])


def test_argument_errors() -> None:
    with pytest.raises(TypeError, match="item 1"):
        definition_test_many([random_ni_plant(4, 1, rng=1), "not a plant"])  # type: ignore[list-item]
    with pytest.raises(ValueError):
        definition_test_many([random_ni_plant(4, 1, rng=1)], axis_rtol=2.0)
    assert definition_test_many([]) == []


def test_modal_setup_of_a_stack_is_that_of_each() -> None:
    plants = [_fresh(p).scaled()[0] for p in _pool() if p.n_states in (4, 10)]
    stack = freq._modal_setups(plants)
    for p, f in zip(plants, stack, strict=True):
        one = freq._Modal(_fresh(p))
        assert f.ok == one.ok
        if not f.ok:
            continue
        for name in ("lam", "Ch", "Bh", "W", "c_col", "b_row", "cw", "r_col", "rb"):
            assert np.array_equal(getattr(f, name), getattr(one, name)), name
        for name in ("e_c", "e_r", "e_b", "g", "d_norm"):
            assert getattr(f, name) == getattr(one, name), name


def test_resonance_samples_array_path_is_the_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    import nicert.ni.poles as poles

    real = poles._plain_samples
    used = 0
    for i in range(60):
        p = random_ni_plant(4 + (i % 4) * 6, 1 + i % 2, rng=6000 + i,
                            damping=(1e-4, 1e-1), condition=[1e2, 1e4, 1e6][i % 3],
                            badly_scaled=i % 4 == 0)
        sc = poles.pole_screen(p)
        for alpha in (1.0, p.scaling().alpha):
            ex = np.zeros(sc.poles.size, dtype=bool)
            got = poles.resonance_samples(sc, alpha, ex)
            used += real(sc.poles / alpha, sc.err / alpha,
                         np.flatnonzero(sc.poles.imag > 0)) is not None
            monkeypatch.setattr(poles, "_plain_samples", lambda *a: None)
            loop = poles.resonance_samples(sc, alpha, ex)
            monkeypatch.setattr(poles, "_plain_samples", real)
            assert np.array_equal(got[0], loop[0]) and got[1] == loop[1]
    assert used > 0


@pytest.mark.parametrize("shift", [0.0, 1e-5])
def test_ggev_is_scipy_eig(shift: float) -> None:
    import scipy.linalg as sla

    for i in range(20):
        rng = np.random.default_rng(8000 + i)
        k = 3 + i
        M = rng.standard_normal((k, k)) + (1j * shift * rng.standard_normal((k, k)) if shift
                                           else 0.0)
        N = np.diag((np.arange(k) < k - 1 - i % 3).astype(float))
        want = sla.eig(M, N, right=False, homogeneous_eigvals=True, check_finite=False)
        alpha, beta = freq._ggev(M, N)
        assert np.array_equal(want[0], alpha, equal_nan=True)
        assert np.array_equal(want[1], beta, equal_nan=True)


# ------------------------------------------------------------ the array path (frequency_stack)
def _array_corpus() -> list[Plant]:
    """Members for the array path and its exits: random NI plants (SISO and MIMO m = 2, 3,
    lightly damped zeta = 1e-3, badly scaled, with feedthrough), near-axis poles (zeta down to
    1e-10), near-defective ones, and not-NI ones with a negative-gain mode, a phase violation
    or D != D^T."""
    out: list[Plant] = []
    for i in range(6):
        for n in (6, 10, 20):
            out.append(random_ni_plant(n, 1 + i % 3, rng=11000 + 10 * n + i, condition=1e2,
                                       feedthrough=i % 2 == 1))
        out.append(random_ni_plant(10, 1 + i % 2, rng=12000 + i, damping=(1e-3, 1e-3)))
        out.append(random_ni_plant(10, 1 + i % 3, rng=12100 + i, badly_scaled=True))
        out.append(random_ni_plant(8, 1, rng=12200 + i, damping=(1e-10, 1e-9)))
        for reason in ("negative_residue", "phase"):
            out.append(random_non_ni_plant(10, 1 + i % 3, rng=12300 + i, reason=reason)[0])
        out.append(random_non_ni_plant(10, 2 + i % 2, rng=12400 + i, reason="asymmetric_D")[0])
    out += [_hidden_negative_mode(), _near_defective(), _asymmetric_dc(1e-6),
            _modal([(1.0, 1e-3, 1.0), (1.0 + 1e-7, 1e-3, 1.0)]),  # two modes 1e-7 apart
            _modal([(2.0, 0.3, 1.0), (1e4, 1e-3, 1e-6)], D=0.5)]  # badly scaled modes
    return out


@pytest.fixture(scope="module")
def array_corpus() -> list[tuple[Plant, DefinitionResult]]:
    """Each member with the result of its steps (the array path switched off)."""
    import nicert.ni.frequency_stack as fs

    plants = _array_corpus()
    fs.ENABLED = False
    try:
        steps = definition_test_many([_fresh(p) for p in plants])
    finally:
        fs.ENABLED = True
    return list(zip(plants, steps, strict=True))


def test_array_path_is_the_steps(array_corpus: list[tuple[Plant, DefinitionResult]],
                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """With the array path on, every member's result is its steps' (bit for bit), and the
    path decides members itself every way (modal samples alone, with LU samples, a modal
    violation offered to the checker) and leaves some to the steps' sweep."""
    import nicert.ni.frequency_stack as fs

    seen = {"modal": 0, "lu": 0, "tail": 0, "offered": 0}
    real_decide, real_tail, real_lu = fs._decide, fs._tail, fs._lu_upper
    real_offered = fs._offered

    def offered(*a):  # type: ignore[no-untyped-def]
        got = real_offered(*a)
        seen["offered"] += got is not None
        return got

    def decide(*a):  # type: ignore[no-untyped-def]
        got = real_decide(*a)
        seen["modal"] += sum(r is not None for r in got)
        return got

    def lu(*a):  # type: ignore[no-untyped-def]
        hi, fine = real_lu(*a)
        seen["lu"] += int(np.count_nonzero(fine))
        return hi, fine

    def tail(*a):  # type: ignore[no-untyped-def]
        seen["tail"] += 1
        return real_tail(*a)

    monkeypatch.setattr(fs, "_decide", decide)
    monkeypatch.setattr(fs, "_lu_upper", lu)
    monkeypatch.setattr(fs, "_tail", tail)
    monkeypatch.setattr(fs, "_offered", offered)
    got = definition_test_many([_fresh(p) for p, _ in array_corpus])
    for (p, want), r in zip(array_corpus, got, strict=True):
        assert _same(r, want), (p.n_states, p.n_io, r.message, want.message)
    assert seen["modal"] > 10 and seen["lu"] > 0 and seen["offered"] > 5, seen
    assert seen["tail"] > 0, seen
    verdicts = {r.is_ni for r in got}
    assert {True, False} <= verdicts, verdicts


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_array_path_members_are_independent(
        array_corpus: list[tuple[Plant, DefinitionResult]], seed: int) -> None:
    """Mixed sizes, repeated members, any order: each member's result is its own."""
    from nicert.ni.enclosures import _cached_block_pole_bounds

    rng = np.random.default_rng(seed)
    picks = rng.choice(len(array_corpus), size=40, replace=True)
    _cached_block_pole_bounds.cache_clear()
    got = definition_test_many([_fresh(array_corpus[i][0]) for i in picks])
    for i, r in zip(picks, got, strict=True):
        assert _same(r, array_corpus[i][1]), array_corpus[i][1].message
    # in groups of two or three members
    with pytest.MonkeyPatch.context() as mp:
        import nicert.ni.frequency_stack as fs

        mp.setattr(fs, "_GROUP_STATES", 24)
        small = definition_test_many([_fresh(array_corpus[i][0]) for i in picks[:12]])
    for i, r in zip(picks[:12], small, strict=True):
        assert _same(r, array_corpus[i][1]), array_corpus[i][1].message
    # and alone, with nothing cached by the stack
    for i in picks[:6]:
        _cached_block_pole_bounds.cache_clear()
        assert _same(definition_test(_fresh(array_corpus[i][0])), array_corpus[i][1])


def test_not_ni_members_keep_their_witness(
        array_corpus: list[tuple[Plant, DefinitionResult]]) -> None:
    """Not-NI members of the corpus are refuted with a witness the checker accepts."""
    bad = [(p, r) for p, r in array_corpus if r.is_ni is False]
    assert len(bad) >= 12
    kinds = set()
    for p, r in bad:
        assert r.witness is not None
        kinds.add(r.witness.kind)
        assert check_witness(p, r.witness, Tolerances()).passed
    assert {"frequency", "feedthrough"} <= kinds, kinds


def test_lu_responses_stack_is_each_alone() -> None:
    """:func:`lu_responses` on many (plant, frequency) pairs gives each pair's values alone;
    an exactly singular ``jwI - A`` (a pole on the axis) is NaN for that pair only."""
    rng = np.random.default_rng(5)
    plants = [random_ni_plant(6, 1 + i % 3, rng=13000 + i) for i in range(3)]
    A0 = np.array([[0.0, 2.0], [-2.0, 0.0]])  # poles +-2j exactly
    pairs = [(p, float(w)) for p in plants for w in rng.uniform(0.01, 10.0, 4)]
    for p, w in pairs:
        G, mag = freq.lu_responses(p.A, p.B, p.C, p.D, np.array([w]), freq.norm2(p.D))
        Gs, ms = freq.lu_responses(p.A, p.B, p.C, p.D, np.array([w, 0.5, w]), freq.norm2(p.D))
        assert np.array_equal(G[0], Gs[0]) and np.array_equal(G[0], Gs[2])
        assert mag[0] == ms[0] == ms[2] and np.isfinite(mag[0])
    B0, C0, D0 = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    A = np.stack([A0, A0, A0])
    G, mag = freq.lu_responses(A, np.stack([B0] * 3), np.stack([C0] * 3), np.stack([D0] * 3),
                               np.array([1.0, 2.0, 3.0]), np.zeros(3))
    assert np.all(np.isnan(G[1])) and math.isnan(mag[1])
    for k, w in ((0, 1.0), (2, 3.0)):
        one, m1 = freq.lu_responses(A0, B0, C0, D0, np.array([w]), 0.0)
        assert np.array_equal(G[k], one[0]) and mag[k] == m1[0]
        # G(s) = 2 / (s^2 + 4), exact in floats at these w; within the stated rounding bound
        # (in units of 8 (n + m) eps)
        assert abs(G[k, 0, 0] - 2.0 / (4.0 - w * w)) <= mag[k] * 8 * 3 * freq._EPS


def test_eigen_residuals_stack_is_each_alone() -> None:
    from nicert.ni.enclosures import eigen_residuals, eigen_residuals_stack

    plants = [random_ni_plant(10, 1, rng=14000 + i, condition=1e3) for i in range(5)]
    A = np.stack([p.A for p in plants])
    lam, V = np.linalg.eig(A)
    many = eigen_residuals_stack(A, V, lam)
    for k in range(len(plants)):
        one = eigen_residuals(A[k], V[k], lam[k])
        assert one is not None and np.array_equal(one, many[k])
        # a bound of the float residual (the exact one is within rounding of it)
        R = A[k] @ V[k] - V[k] * lam[k][None, :]
        assert np.all(np.linalg.norm(R, axis=0) <= 2.0 * many[k] + 1e-300)
    # a member whose grid leaves the normal range: NaN for it alone
    A[1, 0, 0] = 1e300
    lam2, V2 = np.linalg.eig(A[1])
    lam[1], V[1] = lam2, V2
    out = eigen_residuals_stack(A, V, lam)
    assert np.all(np.isnan(out[1])) and np.array_equal(out[0], many[0])


def test_array_path_with_repeated_samples(monkeypatch: pytest.MonkeyPatch) -> None:
    """A sample repeated (a midpoint that rounds to a candidate): the array path looks each
    one up in its table as the steps' sweep does, and counts it twice as they do."""
    import nicert.ni.frequency_stack as fs

    real = freq._sweep_points

    def repeated(raw):  # type: ignore[no-untyped-def]
        pts, count = real(raw)
        return np.sort(np.concatenate([pts, pts[:, 2:3]], axis=1), axis=1), count + 1

    monkeypatch.setattr(freq, "_sweep_points", repeated)
    plants = [random_ni_plant(10, 1 + i % 2, rng=15000 + i, condition=1e2) for i in range(6)]
    plants += [random_non_ni_plant(10, 1, rng=15100, reason="negative_residue")[0]]
    monkeypatch.setattr(fs, "ENABLED", False)
    steps = definition_test_many([_fresh(p) for p in plants])
    monkeypatch.setattr(fs, "ENABLED", True)
    got = definition_test_many([_fresh(p) for p in plants])
    for a, b in zip(got, steps, strict=True):
        assert _same(a, b), (a.message, b.message)
    assert sum(r.is_ni is True for r in got) >= 4


def test_failures_in_the_array_path_stay_in_their_member(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A pole screen that raises, and LU responses that raise for one member inside the
    stacked LU call: that member's result names the failure, every other one is its own."""
    import nicert.ni.frequency_stack as fs
    import nicert.ni.poles as poles_mod

    plants = [random_ni_plant(10, 1, rng=1000 + i, condition=1e2) for i in range(8)]
    expect = [definition_test(_fresh(p)) for p in plants]
    bad_screen = plants[2].A.tobytes()
    real_screen = poles_mod.pole_screen

    def screen(p: Plant):  # type: ignore[no-untyped-def]
        if p.A.tobytes() == bad_screen:
            raise np.linalg.LinAlgError("eig did not converge (test)")
        return real_screen(p)

    real_lu = freq.lu_responses
    victim = _fresh(plants[3]).scaled()[0].A

    def lu(A, *a):  # type: ignore[no-untyped-def]
        A3 = np.broadcast_to(A, (1, *A.shape[-2:])) if A.ndim == 2 else A
        if any(np.array_equal(x, victim) for x in A3):
            raise ValueError("LU failed (test)")
        return real_lu(A, *a)

    for mod in (freq, fs):
        monkeypatch.setattr(mod, "pole_screen", screen)
    monkeypatch.setattr(freq, "lu_responses", lu)
    res = definition_test_many([_fresh(p) for p in plants])
    assert res[2].is_ni is None and "failed numerically" in res[2].message
    # member 3's sweep needs LU responses (as members 1, 4 and 6 do, in the same stacked
    # call: they finish with their own sweeps)
    assert res[3].is_ni is None and "LU failed (test)" in res[3].message
    for k in (0, 1, 4, 5, 6, 7):
        assert _same(res[k], expect[k]), (k, res[k].message)


def test_sweep_points_are_the_merge_and_sort_of_each_row() -> None:
    """:func:`_sweep_points` (padded rows, probes and midpoints placed where they are in
    order) gives each row the floats of the plain merge, probes, midpoints and sort,
    including zeros, NaN, inf, subnormal and overflowing points and adjacent floats."""
    def plain(r: np.ndarray) -> np.ndarray:
        base = freq._merge(r)
        base = np.ones(1) if base.size == 0 else base
        with np.errstate(over="ignore"):
            cands = freq._merge(np.concatenate([base, [base[0] / freq._PROBE,
                                                       base[-1] * freq._PROBE]]))
            mids = np.sqrt(cands[:-1] * cands[1:])
        return np.sort(np.concatenate([cands, mids]))

    rng = np.random.default_rng(21)
    odd = [np.nan, 0.0, -1.0, np.inf, 1e-320, 5e-324, 1e300, 1.7e308, 1.0, 2.0]
    for trial in range(1500):
        shape = (int(rng.integers(1, 5)), int(rng.integers(1, 12)))
        raw = (rng.choice(odd, size=shape) if trial % 3 == 0
               else np.exp(rng.uniform(-30.0, 30.0, shape)))
        if trial % 5 == 0:
            raw[:, 1:] = raw[:, :1] * (1 + 2.2e-16)  # the next float up
        with np.errstate(over="ignore", invalid="ignore"):
            pts, count = freq._sweep_points(raw.copy())
        for i in range(shape[0]):
            assert np.array_equal(pts[i, :count[i]], plain(raw[i])), raw[i]


@pytest.mark.parametrize("limit", [1, 300])
def test_modal_runs_are_the_whole_group(array_corpus: list[tuple[Plant, DefinitionResult]],
                                        limit: int) -> None:
    """_modal_many in runs of members (one member a run, or a few): each member's modal
    response and bound equal the whole group's, bit for bit, and so does every result."""
    plants = [_fresh(p).scaled()[0] for p, _ in array_corpus]
    fasts = [f for f in freq._modal_setups(plants) if f.ok]
    rng = np.random.default_rng(7)
    omegas = [np.sort(rng.uniform(0.1, 10.0, size=int(rng.integers(1, 40)))) for _ in fasts]
    whole = freq._modal_many(fasts, omegas)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(freq, "_MODAL_GROUP_ENTRIES", limit)
        runs = freq._modal_many(fasts, omegas)
        got = definition_test_many([_fresh(p) for p, _ in array_corpus])
    assert len(fasts) > 20
    for (g1, b1), (g2, b2) in zip(whole, runs, strict=True):
        assert np.array_equal(g1, g2) and np.array_equal(b1, b2)
    for (_p, want), r in zip(array_corpus, got, strict=True):
        assert _same(r, want), want.message


@pytest.mark.parametrize("serial", [1, 64, 4095])
def test_modal_products_are_the_whole_chunk(array_corpus: list[tuple[Plant, DefinitionResult]],
                                            serial: int) -> None:
    """_modal_run's SISO products cut to at most ``_MODAL_SERIAL`` entries (and never one row
    cut from a longer chunk), at sample counts with every remainder: each member's modal
    response lies within the bounds of one product per chunk and of the cut products (both
    bound the same exact response), the bounds agree to rounding, and every verdict is the
    same. Not bit for bit: that depends on the BLAS kernel (it held on this machine's
    default kernel and not under ``OPENBLAS_CORETYPE=Nehalem``)."""
    plants = [_fresh(p).scaled()[0] for p, _ in array_corpus]
    fasts = [f for f in freq._modal_setups(plants) if f.ok]
    rng = np.random.default_rng(8)
    omegas = [np.sort(rng.uniform(0.1, 10.0, size=int(rng.integers(1, 700)))) for _ in fasts]
    omegas[:4] = [np.sort(rng.uniform(0.1, 10.0, size=s)) for s in (1, 2, 3, 4)]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(freq, "_MODAL_SERIAL", 1 << 40)  # one product per chunk
        whole = freq._modal_many(fasts, omegas)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(freq, "_MODAL_SERIAL", serial)
        cut = freq._modal_many(fasts, omegas)
        got = definition_test_many([_fresh(p) for p, _ in array_corpus])
    for (g1, b1), (g2, b2) in zip(whole, cut, strict=True):
        fin = np.isfinite(b1) & np.isfinite(b2)
        assert np.array_equal(np.isfinite(b1), np.isfinite(b2))
        gap = np.abs(g1 - g2).reshape(fin.shape[0], -1).max(axis=1)
        assert np.all(gap[fin] <= (b1 + b2)[fin])
        assert np.allclose(b1[fin], b2[fin], rtol=1e-12, atol=0.0)
    for (_p, want), r in zip(array_corpus, got, strict=True):
        assert r.is_ni == want.is_ni, want.message
        assert (r.witness is None) == (want.witness is None), want.message


def test_modal_products_cover_each_chunk() -> None:
    """The products of a member's rows: consecutive, covering its chunks, none crossing a
    chunk, at most ``_MODAL_SERIAL // n`` rows (at least 3) for ``m = 1``, one row only as a
    whole chunk; for ``m > 1`` the chunks themselves."""
    for start, end, step, n in [(0, 1, 8, 20), (5, 6, 8, 20), (0, 641, 6553, 20),
                                (3, 3 + 205, 6553, 20), (0, 409 * 2 + 1, 8192, 10),
                                (7, 1000, 9, 3000), (0, 17, 8, 1), (0, 12000, 163, 800)]:
        whole = [*range(start, end, step), end]
        assert [(sl.start, sl.stop) for sl in freq._modal_products(start, end, step, n, 2)] \
            == list(itertools.pairwise(whole))
        got = freq._modal_products(start, end, step, n, 1)
        rows = max(3, freq._MODAL_SERIAL // n)
        assert got[0].start == start and got[-1].stop == end
        assert all(a.stop == b.start for a, b in itertools.pairwise(got))
        for sl in got:
            chunk = (sl.start - start) // step
            assert sl.stop <= min(start + (chunk + 1) * step, end)
            assert 1 <= sl.stop - sl.start <= max(rows, 2)
            if sl.stop - sl.start == 1:
                assert (sl.start - start) % step == 0 and sl.stop == min(sl.start + step, end)
