"""certify_many and the stacked modal route agree with the one-plant path."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import nicert
from nicert.certificate import check_lemma
from nicert.families import random_ni_plant, random_non_ni_plant
from nicert.lemma.stacked import check_lemma_stack, modal_candidates


def _stack(plants: list[nicert.Plant]) -> tuple[np.ndarray, ...]:
    return tuple(np.stack([getattr(p, k) for p in plants]) for k in "ABCD")


@pytest.mark.parametrize(("n", "m"), [(2, 1), (4, 1), (6, 2), (10, 1), (12, 3)],
                         ids=lambda v: str(v))
def test_stacked_candidates_pass_the_scalar_check(n: int, m: int) -> None:
    plants = [random_ni_plant(n, m, rng=100 * n + i, decades=1.0 + i % 3) for i in range(40)]
    A, B, C, D = _stack(plants)
    Y, ok, poles, _ric = modal_candidates(A, B, C)
    passed, margins, residuals = check_lemma_stack(A, B, C, D, Y)
    good = ok & passed
    assert good.sum() >= 38  # sums of modes in random coordinates: the closed form applies
    for i in np.nonzero(good)[0]:
        chk = check_lemma(plants[i], Y[i])
        assert chk.report.passed
        assert chk.margins["y_min_eig"] == pytest.approx(margins["y_min_eig"][i], rel=1e-6)
        assert residuals["equality"][i] <= 1e-9
    np.testing.assert_allclose(np.sort_complex(poles[0]), np.sort_complex(plants[0].poles()),
                               rtol=1e-8)


def test_stacked_check_rejects_tampered_Y() -> None:
    plants = [random_ni_plant(6, 1, rng=i) for i in range(10)]
    A, B, C, D = _stack(plants)
    Y, ok, _, _ric = modal_candidates(A, B, C)
    assert ok.all()
    bad = Y.copy()
    bad[0] = -bad[0]
    bad[1] = bad[1] * 1.01  # breaks B + AYC^T = 0
    bad[2] = bad[2] + 10 * np.linalg.norm(bad[2]) * np.eye(6)  # breaks the equality too
    passed, _, _ = check_lemma_stack(A, B, C, D, bad)
    assert not passed[:3].any()
    assert passed[3:].all()
    for i in range(3):
        assert not check_lemma(plants[i], bad[i]).report.passed


def test_certify_many_matches_certify_on_a_mixed_family() -> None:
    rng = np.random.default_rng(7)
    plants: list[nicert.Plant] = []
    for i in range(30):
        n = int(rng.choice([2, 4, 8]))
        m = int(rng.choice([1, 2]))
        plants.append(random_ni_plant(n, m, rng=i, structure=str(rng.choice(
            ["modal", "mechanical"])), lossless=int(i % 7 == 0),
            badly_scaled=bool(i % 3 == 0)))
    reasons = ("negative_residue", "phase", "rhp_pole", "origin_pole")
    plants += [random_non_ni_plant(6, 1, rng=i, reason=r)[0] for i, r in enumerate(reasons)]
    plants.append(nicert.examples.mems_nanopositioner())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        many = nicert.certify_many(plants)
        one = [nicert.certify(p) for p in plants]
    assert [c.status for c in many] == [c.status for c in one]
    for c in many:
        if c.status is nicert.Status.NI:
            assert c.verify().passed
        else:
            assert c.status is not nicert.Status.NI
    assert all(c.status is nicert.Status.NI for c in many[:30])
    assert all(c.status is nicert.Status.NOT_NI for c in many[30:34])


def test_certify_many_rejects_non_plants() -> None:
    with pytest.raises(TypeError, match="item 1"):
        nicert.certify_many([nicert.examples.mems_nanopositioner(), "plant"])  # type: ignore[list-item]


@pytest.mark.parametrize(("n", "m"), [(4, 1), (8, 2), (12, 2)], ids=lambda v: str(v))
def test_stacked_coupled_route_on_non_proportional_damping(n: int, m: int) -> None:
    plants = [random_ni_plant(n, m, rng=300 + i, structure="mechanical") for i in range(20)]
    A, B, C, D = _stack(plants)
    Y, ok, _poles, riccati = modal_candidates(A, B, C)
    passed, _, _ = check_lemma_stack(A, B, C, D, Y)
    good = ok & passed
    assert good.sum() >= 19
    assert riccati[good].all()  # coupled modes: no block-diagonal Y, the Riccati route
    for i in np.nonzero(good)[0]:
        assert check_lemma(plants[i], Y[i]).report.passed
    certs = nicert.certify_many(plants)
    assert all(c.status is nicert.Status.NI and c.verify().passed for c in certs)
    assert {c.route for c in certs} == {"modal-riccati"}


def test_coupled_route_refuses_a_non_ni_stack() -> None:
    plants = [random_non_ni_plant(8, 1, rng=i, reason="phase")[0] for i in range(6)]
    A, B, C, D = _stack(plants)
    Y, ok, _poles, _ric = modal_candidates(A, B, C)
    passed, _, _ = check_lemma_stack(A, B, C, D, Y)
    assert not (ok & passed).any()


def test_verify_many_agrees_with_verify_and_rejects_tampering() -> None:
    plants = [random_ni_plant(6, 1, rng=900 + i) for i in range(8)]
    plants.append(random_non_ni_plant(6, 1, rng=1, reason="rhp_pole")[0])
    certs = nicert.certify_many(plants)
    reports = nicert.verify_many(certs)
    assert [r.passed for r in reports] == [c.verify().passed for c in certs]
    assert all(r.passed for r in reports)
    bad = nicert.NICertificate(status=nicert.Status.NI, plant=certs[0].plant,
                               Y=-np.asarray(certs[0].Y))
    loose = nicert.NICertificate(status=nicert.Status.NI, plant=certs[1].plant,
                                 Y=1.001 * np.asarray(certs[1].Y),
                                 tolerances=nicert.Tolerances(equality=10.0, psd=10.0))
    out = nicert.verify_many([bad, loose, certs[2]])
    assert [r.passed for r in out] == [False, False, True]


@pytest.mark.parametrize("seed", [40055, 40090], ids=["bench-40-1-45", "bench-40-1-80"])
def test_ill_conditioned_benchmark_plants_are_certified(seed: int) -> None:
    # two members of the benchmark family (n = 40, 3 decades of modes in random coordinates)
    # that an earlier version left inconclusive: the midpoint of the extremal Riccati
    # solutions gave a Y too ill-conditioned to verify
    rng = np.random.default_rng(seed)
    decades = float(rng.uniform(1.0, 3.0))
    plant = random_ni_plant(40, 1, rng=rng, damping=(1e-3, 1e-1), decades=decades,
                            condition=1e2)
    cert = nicert.certify(plant)
    assert cert.status is nicert.Status.NI, cert.attempts
    assert cert.verify().passed
    assert nicert.certify_many([plant])[0].status is nicert.Status.NI
