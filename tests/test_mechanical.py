"""The second-order (mechanical) route: ``Y = blkdiag(K^-1, M^-1)`` from the realization alone."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import nicert
from nicert import check_lemma
from nicert.models import examples
from nicert.ni.lemma.mechanical import MechanicalFailure, mechanical_Y
from nicert.ni.lemma.routes import ROUTES, candidates, prepare

sys.path.insert(0, str(Path(__file__).resolve().parent))
from chains import chain


def _Y(p: nicert.Plant) -> np.ndarray:
    return mechanical_Y(p.A, p.B, p.C)


@pytest.mark.parametrize("N", [10, 20, 50, 120])
@pytest.mark.parametrize("ends", ["grounded", "free"])
@pytest.mark.parametrize("damping", ["none", "proportional", "non-proportional"])
def test_chains_in_physical_coordinates(N: int, ends: str, damping: str) -> None:
    p = chain(N, ends=ends, damping=damping, seed=N, inputs=1 + N % 3)
    chk = check_lemma(p, _Y(p))
    assert chk.report.passed, chk.report.failures()


def test_matches_the_physical_matrices() -> None:
    rng = np.random.default_rng(3)
    N = 6
    G = rng.standard_normal((N, N))
    M = G @ G.T + N * np.eye(N)
    H = rng.standard_normal((N, N))
    K = H @ H.T + np.eye(N)
    L = rng.standard_normal((N, 2))
    D = L @ L.T  # rank two: semidefinite, non-proportional
    F = rng.standard_normal((N, 2))
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Mi @ K, -Mi @ D]])
    p = nicert.Plant(A, np.vstack([np.zeros((N, 2)), Mi @ F]), np.hstack([F.T, np.zeros((2, N))]))
    Y = _Y(p)
    np.testing.assert_allclose(Y[:N, :N], np.linalg.inv(K), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(Y[N:, N:], Mi, rtol=1e-8, atol=1e-10)
    assert np.all(Y[:N, N:] == 0)
    assert check_lemma(p, Y).report.passed


def test_block_diagonal_change_of_coordinates_and_orderings() -> None:
    p = chain(30, damping="non-proportional", seed=1, inputs=2)
    n, N = p.n_states, 30
    rng = np.random.default_rng(0)
    T = np.zeros((n, n))
    T[:N, :N] = rng.standard_normal((N, N)) + 3 * np.eye(N)
    T[N:, N:] = rng.standard_normal((N, N)) + 3 * np.eye(N)
    Ti = np.linalg.inv(T)
    q = nicert.Plant(Ti @ p.A @ T, Ti @ p.B, p.C @ T)
    assert check_lemma(q, _Y(q)).report.passed
    # velocities first, and pairs (q_i, v_i)
    for perm in (np.r_[np.arange(N, n), np.arange(N)],
                 np.ravel(np.column_stack([np.arange(N), np.arange(N, n)]))):
        r = nicert.Plant(p.A[np.ix_(perm, perm)], p.B[perm], p.C[:, perm])
        assert check_lemma(r, _Y(r)).report.passed
    m = examples.mode_sum([1.0, 5.0, 9.0], [0.05, 0.0, 0.01], [1.0, 2.0, 0.5])
    assert check_lemma(m, _Y(m)).report.passed


def test_other_realizations_are_declined() -> None:
    p = nicert.families.random_ni_plant(10, 1, rng=0)
    with pytest.raises(MechanicalFailure, match="pattern"):
        _Y(p)
    with pytest.raises(MechanicalFailure, match="odd"):
        _Y(examples.first_order_lag())


def test_rigid_body_mode_is_declined() -> None:
    with pytest.raises(MechanicalFailure, match="positive definite"):
        _Y(chain(8, ends="free-free"))


@pytest.mark.parametrize("case", ["negative damping", "not collocated"])
def test_non_ni_plants_do_not_pass(case: str) -> None:
    p = (chain(12, damping="negative", seed=2) if case == "negative damping"
         else chain(12, damping="non-proportional", seed=2, sensor_shift=3))
    try:
        Y = _Y(p)
    except MechanicalFailure:
        return
    assert not check_lemma(p, Y).report.passed


def test_mechanical_is_the_first_route() -> None:
    assert ROUTES[0] == "mechanical"
    p = chain(40, damping="non-proportional", seed=4)
    first = next(candidates(prepare(p)))
    assert first.route == "mechanical" and first.Y is not None
    assert check_lemma(p, first.Y).report.passed


@pytest.mark.parametrize("N", [20, 30, 60])
def test_certify_chains(N: int) -> None:
    """N >= 20 chains came out inconclusive before the mechanical route (issue 9)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cert = nicert.certify(chain(N, damping="non-proportional", seed=N))
    assert cert.status is nicert.Status.NI
    assert cert.verify().passed


def test_undamped_chain_above_the_witness_ball_size_certifies() -> None:
    # 155 masses, no damping: 310 states, above WITNESS_BALL_MAX (300). Its poles are on the
    # imaginary axis, which only the refined inclusion of a mirror-symmetric block can prove;
    # the check failed on "poles" before AXIS_PROOF_MAX
    from nicert.ni.enclosures import AXIS_PROOF_MAX, WITNESS_BALL_MAX

    p = chain(155, damping="none", seed=155)
    assert WITNESS_BALL_MAX < p.n_states <= AXIS_PROOF_MAX
    cert = nicert.certify(p)
    assert cert.status is nicert.Status.NI, cert.attempts
    assert cert.route == "mechanical"
    assert cert.verify().passed


# ------------------------------------------- G(-s) = G(s) by an exact sign symmetry
def _velocity_output(p: nicert.Plant) -> nicert.Plant:
    """The same chain measured by velocity: ``B`` and ``C`` on the same colour class."""
    N = p.n_states // 2
    C = np.hstack([np.zeros((1, N)), p.C[:, :N]])
    return nicert.Plant(p.A, p.B, C)


def test_sign_symmetry_decides_the_undamped_siso_chain_without_a_sweep() -> None:
    from nicert.ni.definition import definition_test
    from nicert.ni.frequency import even_by_signs

    p = chain(30, seed=4)
    assert even_by_signs(p)
    res = definition_test(p)
    assert res.is_ni is True and "sign symmetry" in res.message and res.min_eig == 0.0
    # the same plant with the state order scrambled (a permutation keeps the structure)
    perm = np.random.default_rng(0).permutation(p.n_states)
    q = nicert.Plant(p.A[np.ix_(perm, perm)], p.B[perm], p.C[:, perm])
    assert even_by_signs(q)
    cert = nicert.certify(q)
    assert cert.is_ni and cert.verify().passed


@pytest.mark.parametrize("case", ["velocity", "mixed-input", "damped-1e-300", "mimo",
                                  "free-chain-velocity"])
def test_sign_symmetry_is_not_claimed_where_it_does_not_hold(case: str) -> None:
    from nicert.ni.definition import definition_test
    from nicert.ni.frequency import even_by_signs

    p = chain(12, seed=5)
    N = 12
    if case == "velocity":  # G(-s) = -G(s): G(jw) imaginary, Im G > 0 below resonance
        q = _velocity_output(p)
    elif case == "mixed-input":  # a force that also enters a position equation
        B = p.B.copy()
        B[3, 0] = 1e-3
        q = nicert.Plant(p.A, B, p.C)
    elif case == "damped-1e-300":  # one nonzero diagonal entry breaks S A S = -A
        A = p.A.copy()
        A[N + 2, N + 2] = -1e-300
        q = nicert.Plant(A, p.B, p.C)
    elif case == "mimo":
        q = chain(12, seed=5, inputs=2)
    else:
        q = _velocity_output(chain(12, ends="free", seed=6))
    assert not even_by_signs(q)
    res = definition_test(q)
    assert "sign symmetry" not in res.message
    cert = nicert.certify(q)
    if case in ("velocity", "free-chain-velocity", "mixed-input"):
        # not NI (velocity: Im G(jw) = w Re G(jw) > 0 below the first resonance; mixed: a
        # term s F^T (s^2 + P)^{-1} e_3 of relative size 1e-3): never certified
        assert not cert.is_ni
    elif case == "mimo":
        assert cert.is_ni
    else:  # damped by 1e-300: NI, but its poles are not decided at working precision
        assert cert.status is not nicert.Status.NOT_NI
