"""Tests of the reduced SDP (:mod:`nicert.ni.lemma.sdp`) on plants that are NI by construction.

The plants are sums of modes ``phi_i phi_i^T / (s^2 + 2 zeta_i omega_i s + omega_i^2)`` in
physical coordinates ``x = [q_1, dq_1/dt, q_2, ...]`` (``B`` drives ``dq_i/dt`` with
``phi_i^T``, ``C`` reads ``q_i`` with ``phi_i``), optionally in random coordinates
``x' = T x``, and sums of first-order lags. Their lemma matrices are known:

* a mode: ``Y C^T = -A^{-1} B`` gives ``Y_qq = 1 / omega^2``; ``CB = 0`` forces
  ``L(Y) C^T = 0``, i.e. ``Y A^T C^T = B``, which gives ``Y_vv = 1``; so
  ``Y = blkdiag(diag(1 / omega_i^2, 1))`` (the inverse of the mode's energy matrix) and
  ``L(Y) = blkdiag(diag(0, -4 zeta_i omega_i))``; in coordinates ``T``: ``T Y T^T``;
* a lag ``b_i / (s + a_i)`` read with ``c_i``: ``Y = diag(b_i / (a_i c_i))``.

Each test builds a :class:`ReducedProblem` by hand: the linear constraints
(``Y C^T = -A^{-1} B``, plus ``Y A^T C^T = B`` when ``CB = 0``) are eliminated with an
orthonormal basis ``[V, U]`` where ``V`` spans their directions, ``Y0`` is the symmetric
particular solution with ``U^T Y0 U = 0``, and ``W`` spans the complement of ``range(C^T)``
when ``CB = 0`` (``L(Y)`` vanishes there for every feasible ``Y``), else ``W = I``.
Every ``Y`` that comes back is re-checked with :func:`nicert.check_lemma`.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nicert import DimensionError, Plant, check_lemma
from nicert.ni.lemma.sdp import ReducedProblem, SDPCache, solve_reduced


# ----------------------------------------------------------------------------- plants
def mode_sum(omegas: list[float], zetas: list[float], Phi: np.ndarray,
             T: np.ndarray | None = None) -> tuple[Plant, np.ndarray]:
    """A sum of modes with input/output directions ``Phi[:, i]``, and its known ``Y``."""
    k = len(omegas)
    m = Phi.shape[0]
    n = 2 * k
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((m, n))
    Y = np.zeros((n, n))
    for i, (w, z) in enumerate(zip(omegas, zetas, strict=True)):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-w * w, -2.0 * z * w]]
        B[2 * i + 1] = Phi[:, i]
        C[:, 2 * i] = Phi[:, i]
        Y[2 * i, 2 * i] = 1.0 / w**2
        Y[2 * i + 1, 2 * i + 1] = 1.0
    if T is not None:
        Ti = np.linalg.inv(T)
        A, B, C, Y = T @ A @ Ti, T @ B, C @ Ti, T @ Y @ T.T
    return Plant(A, B, C, name="modes"), 0.5 * (Y + Y.T)


def lag_sum(a: list[float], b: list[float], c: list[float]) -> tuple[Plant, np.ndarray]:
    """``sum b_i c_i / (s + a_i)`` as ``A = -diag(a)``, and its known ``Y``."""
    av, bv, cv = (np.asarray(x, dtype=float) for x in (a, b, c))
    return Plant(np.diag(-av), bv[:, None], cv[None, :], name="lags"), np.diag(bv / (av * cv))


def reduce_by_hand(plant: Plant) -> ReducedProblem:
    """Eliminate the linear constraints of the lemma as described in the module docstring."""
    A, B, C = plant.A, plant.B, plant.C
    n, m = plant.n_states, plant.n_io
    b = -np.linalg.solve(A, B)
    rel_deg_two = np.linalg.norm(C @ B) <= 1e-12 * np.linalg.norm(C) * np.linalg.norm(B)
    G, R = (np.hstack([C.T, A.T @ C.T]), np.hstack([b, B])) if rel_deg_two else (C.T, b)
    Qf, Rf = np.linalg.qr(G, mode="complete")
    r = G.shape[1]
    V, U = Qf[:, :r], Qf[:, r:]
    F = R @ np.linalg.inv(Rf[:r])  # Y V = F
    S = V.T @ F
    S = 0.5 * (S + S.T)
    Y0 = V @ S @ V.T + U @ (U.T @ F) @ V.T + V @ (F.T @ U) @ U.T
    if rel_deg_two:
        Qc, _ = np.linalg.qr(C.T, mode="complete")
        W = Qc[:, m:]
    else:
        W = np.eye(n)
    return ReducedProblem(A, 0.5 * (Y0 + Y0.T), U, W)


def random_T(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random change of coordinates ``Q1 diag(d) Q2`` with ``cond <= e^2``."""
    Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return np.asarray(Q1 @ np.diag(np.exp(rng.uniform(-1.0, 1.0, n))) @ Q2)


RNG = np.random.default_rng(20240601)
NI_CASES = {
    "siso-2-modes": mode_sum([1.0, 2.5], [0.05, 0.1], np.array([[1.0, 0.7]])),
    "siso-2-modes-T": mode_sum([1.0, 2.5], [0.05, 0.1], np.array([[1.0, 0.7]]),
                               random_T(RNG, 4)),
    "mimo-3-modes-T": mode_sum([0.8, 1.3, 3.0], [0.02, 0.1, 0.3], RNG.standard_normal((2, 3)),
                               random_T(RNG, 6)),
    "mimo-5-modes-T": mode_sum([0.5, 0.9, 1.4, 2.0, 3.1], [0.05] * 5,
                               RNG.standard_normal((2, 5)), random_T(RNG, 10)),
    "lags": lag_sum([1.0, 2.0, 5.0], [1.0, 0.5, 2.0], [1.0, 1.0, 1.0]),
}


# ----------------------------------------------------------------------------- tests
@pytest.mark.parametrize("name", list(NI_CASES))
def test_known_Y_is_a_certificate(name: str) -> None:
    plant, Y = NI_CASES[name]
    assert check_lemma(plant, Y).report.passed


@pytest.mark.parametrize("name", list(NI_CASES))
def test_solve_reduced_gives_a_verified_Y(name: str) -> None:
    plant, _ = NI_CASES[name]
    prob = reduce_by_hand(plant)
    res = solve_reduced(prob)
    assert res.status == "optimal", res.message
    assert res.ok and res.margin > 0 and res.Y is not None
    assert np.array_equal(res.Y, res.Y.T)
    chk = check_lemma(plant, res.Y)
    assert chk.report.passed, chk.report.failures()
    # the eliminated equality holds to machine precision, whatever the solver's accuracy
    assert chk.residuals["equality"] < 1e-13
    assert res.margin == pytest.approx(prob.margin(res.Y))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 4), m=st.integers(1, 2))
def test_random_mode_sums_are_certified(seed: int, k: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    m = min(m, k)  # keep the realization minimal
    omegas = list(10 ** rng.uniform(-0.5, 0.5, k))
    zetas = list(rng.uniform(0.02, 0.5, k))
    plant, _ = mode_sum(omegas, zetas, rng.standard_normal((m, k)), random_T(rng, 2 * k))
    res = solve_reduced(reduce_by_hand(plant))
    assert res.ok, res.message
    assert res.Y is not None and check_lemma(plant, res.Y).report.passed


def test_compiled_once_and_reused() -> None:
    cache = SDPCache()
    p1, _ = NI_CASES["siso-2-modes"]
    p2, _ = NI_CASES["siso-2-modes-T"]
    r1 = solve_reduced(reduce_by_hand(p1), cache=cache)
    assert cache.compilations == 1
    r2 = solve_reduced(reduce_by_hand(p2), cache=cache)  # same (n, p, q), new data
    assert cache.compilations == 1 and len(cache) == 1
    assert r1.ok and r2.ok
    assert check_lemma(p2, r2.Y).report.passed
    solve_reduced(reduce_by_hand(NI_CASES["lags"][0]), cache=cache)  # another size
    assert cache.compilations == 2 and len(cache) == 2


@pytest.mark.parametrize("kind", ["congruence", "dense"])
def test_cached_problem_is_dpp(kind: str) -> None:
    cache = SDPCache()
    prob = reduce_by_hand(NI_CASES["mimo-3-modes-T"][0])
    form, _lock = cache.get(prob.n, prob.p, prob.q, kind)
    assert form.problem.is_dpp()


@pytest.mark.parametrize("name", list(NI_CASES))
def test_dense_form_agrees(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The fallback formulation (dense map of ``Z``) finds the same optimal margin."""
    from nicert.ni.lemma import sdp

    plant, _ = NI_CASES[name]
    prob = reduce_by_hand(plant)
    congruence = solve_reduced(prob, cache=SDPCache())
    monkeypatch.setattr(sdp, "CONGRUENCE_MAX_COND", 0.0)  # every N counts as ill-conditioned
    cache = SDPCache()
    dense = solve_reduced(prob, cache=cache)
    assert [key[3] for key in cache._entries] == ["dense"]
    assert dense.ok and check_lemma(plant, dense.Y).report.passed
    assert dense.margin == pytest.approx(congruence.margin, rel=1e-5)


def test_cache_evicts_least_recently_used() -> None:
    cache = SDPCache(maxsize=1)
    solve_reduced(reduce_by_hand(NI_CASES["siso-2-modes"][0]), cache=cache)
    solve_reduced(reduce_by_hand(NI_CASES["lags"][0]), cache=cache)
    assert len(cache) == 1 and cache.compilations == 2


def test_constant_build_agrees_with_cached() -> None:
    prob = reduce_by_hand(NI_CASES["mimo-3-modes-T"][0])
    cached = solve_reduced(prob, cache=SDPCache())
    fresh = solve_reduced(prob, compiled=False)
    assert fresh.status == cached.status == "optimal"
    assert fresh.margin == pytest.approx(cached.margin, rel=1e-5)


def test_p_zero_reports_the_margin_of_Y0() -> None:
    plant, Y = mode_sum([2.0], [0.1], np.array([[1.0]]))  # Y is fully determined
    prob = reduce_by_hand(plant)
    assert prob.p == 0
    cache = SDPCache()
    res = solve_reduced(prob, cache=cache)
    assert cache.compilations == 0
    assert res.status == "optimal" and res.Y is not None
    np.testing.assert_allclose(res.Y, Y, rtol=1e-14, atol=1e-15)
    # L(Y) on W = the velocity direction: -4 zeta omega = -0.8; lambda_min(Y) = 1/4
    assert res.margin == pytest.approx(0.25)
    assert check_lemma(plant, res.Y).report.passed


def test_q_zero_only_asks_Y_positive() -> None:
    plant, _ = NI_CASES["lags"]
    full = reduce_by_hand(plant)
    prob = ReducedProblem(full.A, full.Y0, full.U, np.zeros((full.n, 0)))
    res = solve_reduced(prob, cache=SDPCache())
    assert res.ok and res.Y is not None
    assert res.margin == pytest.approx(float(np.linalg.eigvalsh(res.Y)[0]))
    assert np.linalg.norm(res.Y @ plant.C.T + np.linalg.solve(plant.A, plant.B)) < 1e-13


def negative_last_mode(k: int, T: np.ndarray | None = None) -> Plant:
    """``k`` SISO modes whose last one has gain ``-1`` (its input negated): not NI."""
    plant, _ = mode_sum([1.0, 2.5, 4.0][:k], [0.05, 0.1, 0.2][:k], np.ones((1, k)))
    A, B, C = plant.A, np.array(plant.B), plant.C
    B[-1] = -B[-1]
    if T is not None:
        Ti = np.linalg.inv(T)
        A, B, C = T @ A @ Ti, T @ B, C @ Ti
    return Plant(A, B, C, name="not-ni")


NOT_NI_CASES = {
    "negative-mode": negative_last_mode(1),
    "mixed-sign-modes": negative_last_mode(2),
    "mixed-sign-modes-T": negative_last_mode(3, random_T(np.random.default_rng(7), 6)),
    "lags-negative-dc": lag_sum([1.0, 2.0], [1.0, -3.0], [1.0, 1.0])[0],  # G(0) < 0
}


@pytest.mark.parametrize("name", list(NOT_NI_CASES))
def test_not_ni_gives_no_certificate(name: str) -> None:
    res = solve_reduced(reduce_by_hand(NOT_NI_CASES[name]), cache=SDPCache())
    assert res.status == "infeasible", res.message
    assert res.Y is None and res.margin < 0


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
def test_iteration_limit_is_reported() -> None:
    plant = NI_CASES["mimo-5-modes-T"][0]
    prob = reduce_by_hand(plant)
    res = solve_reduced(prob, max_iter=1, cache=SDPCache())
    assert res.status == "max_iterations" and res.solver_status == "user_limit"
    assert res.Y is None and not res.ok  # one step is far from a positive margin
    # an iterate with a positive margin is still a valid Y (recomputed, not trusted)
    res = solve_reduced(prob, max_iter=8, cache=SDPCache())
    if res.Y is not None and res.margin > 0:
        assert check_lemma(plant, res.Y).report.passed


@pytest.mark.parametrize(("field", "value", "error"), [
    ("Y0", np.zeros((3, 3)), DimensionError),
    ("U", np.ones((2, 1)), ValueError),       # not orthonormal
    ("W", np.zeros((3, 1)), DimensionError),  # wrong number of rows
    ("Y0", np.array([[1.0, 2.0], [0.0, 1.0]]), ValueError),  # not symmetric
])
def test_reduced_problem_validates(field: str, value: np.ndarray, error: type) -> None:
    args = {"A": -np.eye(2), "Y0": np.eye(2), "U": np.zeros((2, 0)), "W": np.eye(2)}
    args[field] = value
    with pytest.raises(error):
        ReducedProblem(**args)


def test_max_iter_must_be_positive() -> None:
    prob = reduce_by_hand(NI_CASES["lags"][0])
    with pytest.raises(ValueError, match="max_iter"):
        solve_reduced(prob, max_iter=0)


@pytest.mark.parametrize(("q", "p"), [(1, 1), (4, 3), (2, 5), (5, 5)])
def test_half_vectorised_lyapunov_map(q: int, p: int) -> None:
    from nicert.ni.lemma.sdp import _lyapunov_map, _tril

    rng = np.random.default_rng(q * 10 + p)
    M, N = rng.standard_normal((q, p)), rng.standard_normal((q, p))
    Z = rng.standard_normal((p, p))
    Z = Z + Z.T
    L = M @ Z @ N.T + N @ Z @ M.T
    np.testing.assert_allclose(_lyapunov_map(M, N) @ Z[_tril(p)], L[_tril(q)], atol=1e-13)


@pytest.mark.parametrize("name", list(NI_CASES))
def test_with_the_structure_reduction(name: str) -> None:
    """The contract with :func:`nicert.ni.lemma.structure.reduce_problem` on scaled plants."""
    from nicert.ni.lemma.structure import reduce_problem

    plant, _ = NI_CASES[name]
    scaled, _sc = plant.scaled()
    red = reduce_problem(scaled.A, scaled.C, -np.linalg.solve(scaled.A, scaled.B))
    res = solve_reduced(ReducedProblem(A=red.A, Y0=red.Y0, U=red.U, W=red.W))
    assert res.ok, res.message
    assert check_lemma(scaled, res.Y).report.passed


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_congruence_with_non_orthonormal_N(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """``N = W^T U`` with singular values != 1: both formulations give the same optimum.

    The data are synthetic (not from a plant): ``A = -I + 0.3 G``, ``Y0 = I`` and random
    orthonormal ``U`` (6 x 3) and ``W`` (6 x 4); the SDP is well defined either way.
    """
    from nicert.ni.lemma import sdp

    rng = np.random.default_rng(seed)
    n = 6
    A = -np.eye(n) + 0.3 * rng.standard_normal((n, n))
    U, _ = np.linalg.qr(rng.standard_normal((n, 3)))
    W, _ = np.linalg.qr(rng.standard_normal((n, 4)))
    sv = np.linalg.svd(W.T @ U, compute_uv=False)
    assert sv[0] - sv[-1] > 0.05  # genuinely not orthonormal
    prob = ReducedProblem(A, np.eye(n), U, W)
    congruence = solve_reduced(prob, cache=SDPCache())
    monkeypatch.setattr(sdp, "CONGRUENCE_MAX_COND", 0.0)
    dense = solve_reduced(prob, cache=SDPCache())
    assert congruence.status == dense.status == "optimal"
    assert congruence.margin == pytest.approx(dense.margin, rel=1e-6)
    assert congruence.margin == pytest.approx(prob.margin(congruence.Y))


def test_sdp_route_normalises_modal_coordinates() -> None:
    """The ``sdp`` route hands :func:`solve_reduced` an ``O(1)`` state matrix.

    Modal coordinates of a balanced, normalised plant in coordinates of condition ``1e2``
    have ``||Am||_2`` (the spectral radius) of order ``1e-4``; with the LMI that small,
    Clarabel stopped with ``NumericalError`` on this plant (``solver_error``). The LMI is
    homogeneous in ``A``, so the route solves with ``A / ||A||_2``; its ``Y`` is re-checked.
    """
    from nicert.models.families import random_ni_plant
    from nicert.ni.lemma.routes import candidates, prepare

    plant = random_ni_plant(10, 1, rng=6, condition=1e2)
    prep = prepare(plant)
    assert prep.modal is not None and np.linalg.norm(prep.modal.Am, 2) < 1e-3
    (cand,) = candidates(prep, routes=("sdp",))
    assert cand.Y is not None, cand.reason
    assert check_lemma(plant, cand.Y).report.passed


def test_weak_mode_plant_sdp_route() -> None:
    """A plant with a numerically uncontrollable and unobservable mode (``psi = -8.2e-10``
    at 31 rad/s, residue ``1e-20`` of the others): rounding leaves that mode not NI on its
    own, so the plant needs a coupled ``Y``; the reduced SDP in modal coordinates (normalised,
    see above) finds one the checker accepts (it was ``solver_error``).
    """
    from nicert.models.families import random_ni_plant
    from nicert.ni.lemma.routes import candidates, prepare

    plant = random_ni_plant(20, 1, rng=1056, condition=1e2)
    (cand,) = candidates(prepare(plant), routes=("sdp",))
    assert cand.Y is not None, cand.reason
    assert check_lemma(plant, cand.Y).report.passed
