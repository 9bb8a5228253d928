"""The change bounds of the repair: the grid bound, the residue form, the skew correction.

Each bound is checked against an independent evaluation in 40-digit mpmath of the function
it bounds, on a grid much finer than the one the bound used, and for tightness.
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

from nicert import Plant
from nicert.ni.modalform import ModalTerms, modal_terms, residue_form, theory_bound
from nicert.ni.skewfix import skew_candidates
from nicert.ni.supbound import sup_bound


def _mp_norm(dD: np.ndarray, p: np.ndarray, R: np.ndarray, w: float) -> float:
    """``||dD + sum R_k / (jw - p_k)||_2`` in 40 digits (the 2-norm of the rounded result)."""
    with mpmath.workdps(40):
        s = mpmath.mpc(0, w)
        m = dD.shape[0]
        G = [[mpmath.mpc(dD[i, j]) + sum(mpmath.mpc(R[k, i, j]) / (s - mpmath.mpc(p[k]))
                                         for k in range(p.size))
              for j in range(m)] for i in range(m)]
        M = np.array([[complex(G[i][j]) for j in range(m)] for i in range(m)])
    return float(np.linalg.norm(M, 2))


def _random_terms(rng: np.random.Generator, m: int, k: int, zeta: float) -> tuple[np.ndarray, ...]:
    wn = np.geomspace(1.0, 50.0, k)
    p = -zeta * wn + 1j * wn * np.sqrt(1 - zeta**2)
    R = rng.standard_normal((k, m, m)) + 1j * rng.standard_normal((k, m, m))
    poles = np.concatenate([p, np.conj(p), [-0.3]])
    res = np.concatenate([R, np.conj(R), rng.standard_normal((1, m, m))])
    return rng.standard_normal((m, m)) * 0.1, poles, res


@pytest.mark.parametrize("m, zeta", [(1, 1e-3), (2, 1e-2), (3, 1e-4)])
def test_sup_bound_is_above_the_exact_maximum_and_tight(m: int, zeta: float) -> None:
    rng = np.random.default_rng(m)
    dD, p, R = _random_terms(rng, m, 4, zeta)
    sb = sup_bound(dD, p, R)
    # the exact maximum is near a resonance: a fine grid around each, and a log grid
    w = [*np.geomspace(1e-3, 1e4, 200)]
    for q in p[p.imag > 0]:
        w += list(q.imag + abs(q.real) * np.linspace(-3, 3, 31))
    exact = max(_mp_norm(dD, p, R, float(x)) for x in w if x > 0)
    assert sb.bound >= exact
    assert sb.bound <= 1.03 * exact  # refined to 1 % of the sampled maximum (plus rounding)
    assert sb.sampled <= sb.bound


def test_sup_bound_over_a_band_and_with_few_points() -> None:
    rng = np.random.default_rng(5)
    dD, p, R = _random_terms(rng, 2, 3, 1e-3)
    band = (0.5, 3.0)
    sb = sup_bound(dD, p, R, band=band)
    exact = max(_mp_norm(dD, p, R, float(x)) for x in np.geomspace(*band, 300))
    assert sb.band == band and sb.bound >= exact
    # a grid cap leaves the bound rigorous, only looser
    coarse = sup_bound(dD, p, R, max_points=50)
    assert coarse.bound >= sup_bound(dD, p, R).sampled


def test_sup_bound_refuses_an_unstable_pole() -> None:
    with pytest.raises(ValueError, match="'poles'"):
        sup_bound(np.zeros((1, 1)), np.array([0.1 + 1j]), np.ones((1, 1, 1)))


def test_residue_form_and_theory_bound_match_the_modal_difference() -> None:
    rng = np.random.default_rng(11)
    m = 2
    A = np.zeros((6, 6))
    for i, (wn, z) in enumerate([(1.0, 0.01), (3.0, 0.02)]):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-wn * wn, -2 * z * wn]]
    A[4:, 4:] = np.diag([-0.5, -2.0])
    p = Plant(A, rng.standard_normal((6, m)), rng.standard_normal((m, 6)))
    old = modal_terms(p)
    new = ModalTerms(D=old.D + 0.01 * rng.standard_normal((m, m)),
                     pairs=[(q, N1 + 0.01 * rng.standard_normal((m, m)), N0)
                            for q, N1, N0 in old.pairs],
                     reals=[(a, Q * 0.9) for a, Q in old.reals])
    dD, poles, res = residue_form(old, new)
    w = np.geomspace(0.01, 100, 300)
    direct = new.response(w) - old.response(w)
    via = dD[None] + np.einsum("nk,kij->nij", 1.0 / (1j * w[:, None] - poles[None]), res)
    np.testing.assert_allclose(via, direct, rtol=1e-10, atol=1e-12)
    exact = max(_mp_norm(dD, poles, res, float(x)) for x in w[::5])
    assert theory_bound(old, new) >= exact
    assert sup_bound(dD, poles, res).bound >= exact


def _asym(eps: float, m: int) -> Plant:
    rng = np.random.default_rng(m)
    k = m + 1
    bs = rng.standard_normal((k, m))
    A = np.zeros((2 * k, 2 * k))
    B = np.zeros((2 * k, m))
    C = np.zeros((m, 2 * k))
    for i, (wn, z) in enumerate(zip(np.geomspace(1, 8, k), np.full(k, 0.01), strict=True)):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-wn * wn, -2 * z * wn]]
        B[2 * i + 1] = bs[i]
        C[:, 2 * i] = bs[i] * (1 + eps * np.linspace(-1, 1, m))
    return Plant(A, B, C)


@pytest.mark.parametrize("m", [2, 3])
def test_skew_correction_bound_is_above_the_exact_change(m: int) -> None:
    p = _asym(1e-6, m)
    fixes = skew_candidates(p)
    assert fixes and all(f.bound >= f.floor * (1 - 1e-12) for f in fixes)
    best = fixes[0]
    assert best.K is not None
    G0 = best.plant.dc_gain()
    assert float(np.linalg.norm(G0 - G0.T)) <= 1e-6 * best.floor  # G'(0) symmetric
    K = best.K
    np.testing.assert_array_equal(K.A[:m, m:], np.eye(m))  # the companion pattern
    pk = np.linalg.eigvals(K.A)
    w = np.concatenate([[0.0], np.geomspace(1e-3, 1e4, 200), np.abs(pk)])
    # G' - G = dD - (X1 s + X0) / (s^2 + beta s + gamma), the stored floats, in 40 digits
    gamma, beta = -K.A[m, 0], -K.A[m, m]
    X0, X1 = K.C[:, :m], K.C[:, m:]
    for x in w:
        with mpmath.workdps(40):
            s = mpmath.mpc(0, float(x))
            d = s * s + mpmath.mpf(beta) * s + mpmath.mpf(gamma)
            M = np.array([[complex(mpmath.mpf(best.d_feed[i, j])
                                   - (mpmath.mpf(X1[i, j]) * s + mpmath.mpf(X0[i, j])) / d)
                           for j in range(m)] for i in range(m)])
        assert best.bound >= float(np.linalg.norm(M, 2))
    assert best.bound <= 1.3 * best.floor  # near the smallest possible change
    # the closed form the repair samples is the realized plant's change
    wf = np.geomspace(1e-2, 1e3, 50)
    direct = best.plant.freqresp(wf) - p.freqresp(wf)
    np.testing.assert_allclose(best.change(wf), direct, rtol=0,
                               atol=1e-12 * float(np.max(np.abs(p.freqresp(wf)))))


def test_skew_d_only_symmetrises_d() -> None:
    A = np.diag([-1.0, -10.0])
    L = np.array([[1.0, 0.2], [0.5, 1.0]])
    p = Plant(A, L, L.T, np.array([[0.3, 0.1], [0.1 + 1e-7, 0.2]]))
    fixes = skew_candidates(p)
    # the residues are symmetric but G(0) - D is only so up to rounding: a K may be added;
    # its bound counts it, and the D part alone is at least the floor
    assert fixes and fixes[0].bound >= 0.5e-7 * (1 - 1e-9)
    exact_d = Plant(A, L, L.T, np.array([[0.3, 0.1], [0.1 + 1e-7, 0.2]]))
    exact_d = Plant(np.diag([-1.0]), np.ones((1, 2)), np.zeros((2, 1)), exact_d.D)
    only = skew_candidates(exact_d)
    assert len(only) == 1 and only[0].K is None and only[0].detail == "D symmetrised"
    np.testing.assert_array_equal(only[0].plant.D, only[0].plant.D.T)
    assert only[0].bound >= 0.5e-7 * (1 - 1e-9)
