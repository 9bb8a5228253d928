"""Tests of nicert.ni.frequency: the Definition-1 test and its witnesses.

Every not-NI answer is re-checked with :func:`nicert.check_witness` (independently of the
search that found it); every NI answer of a random family is a plant whose NI-lemma matrix is
known by construction.
"""

from __future__ import annotations

import dataclasses
import inspect
import math

import numpy as np
import pytest
import stored  # tests/stored.py
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from nicert import Plant, Tolerances, Witness, check_witness
from nicert.errors import ParameterError
from nicert.models import examples
from nicert.models.families import NON_NI_REASONS, random_ni_plant, random_non_ni_plant
from nicert.ni.definition import definition_test
from nicert.ni.frequency import DefinitionResult
from nicert.ni.poles import pole_witness


# ------------------------------------------------------------------------- helpers
def phi_min(plant: Plant, omega: np.ndarray) -> np.ndarray:
    """``lambda_min(j(G(jw) - G(jw)^*))`` on a grid, with plain numpy."""
    G = plant.freqresp(omega)
    Phi = 1j * (G - np.conj(np.swapaxes(G, 1, 2)))
    Phi = 0.5 * (Phi + np.conj(np.swapaxes(Phi, 1, 2)))
    return np.linalg.eigvalsh(Phi)[:, 0]


def ss(A, B, C, D=None) -> Plant:
    return Plant(np.asarray(A, float), np.asarray(B, float), np.asarray(C, float),
                 None if D is None else np.asarray(D, float))


def tf_sum(*terms: tuple[list[float], list[float]], d: float = 0.0) -> Plant:
    """Parallel sum of SISO transfer functions ``(num, den)`` plus a feedthrough ``d``."""
    parts = [Plant.from_tf(n, d) for n, d in terms]
    A = np.zeros((sum(p.n_states for p in parts),) * 2)
    B = np.zeros((A.shape[0], 1))
    C = np.zeros((1, A.shape[0]))
    D = np.full((1, 1), d)
    i = 0
    for p in parts:
        k = p.n_states
        A[i:i + k, i:i + k] = p.A
        B[i:i + k] = p.B
        C[:, i:i + k] = p.C
        D += p.D
        i += k
    return Plant(A, B, C, D)


def mimo_modes(omegas, zetas, residues) -> Plant:
    """``sum_i R_i / (s^2 + 2 zeta_i w_i s + w_i^2)`` with symmetric ``R_i`` (any inertia).

    Each eigenpair ``(mu, u)`` of ``R_i`` becomes one 2-state block with ``B = [0; sign(mu)
    sqrt|mu| u^T]`` and ``C = [sqrt|mu| u, 0]``, so its residue is ``mu u u^T``.
    """
    blocks = []
    for w, z, R in zip(omegas, zetas, residues, strict=True):
        mu, U = np.linalg.eigh(np.asarray(R, float))
        for lam, u in zip(mu, U.T, strict=True):
            if abs(lam) > 1e-14:
                blocks.append((w, z, lam, u))
    n = 2 * len(blocks)
    m = len(blocks[0][3])
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((m, n))
    for i, (w, z, lam, u) in enumerate(blocks):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-w * w, -2.0 * z * w]]
        B[2 * i + 1] = math.copysign(math.sqrt(abs(lam)), lam) * u
        C[:, 2 * i] = math.sqrt(abs(lam)) * u
    return Plant(A, B, C)


def assert_ni(res: DefinitionResult) -> None:
    assert res.is_ni is True, res.message
    assert res.witness is None
    assert res.min_eig >= -Tolerances().witness
    # the sweep ran, unless an exact sign symmetry makes j(G - G^*) vanish identically
    assert res.n_evaluations > 0 or "sign symmetry" in res.message


def assert_not_ni(plant: Plant, res: DefinitionResult, kind: str) -> Witness:
    assert res.is_ni is False, res.message
    assert res.witness is not None
    assert res.witness.kind == kind, res.witness
    report = check_witness(plant, res.witness)
    assert report.passed, report.checks
    return res.witness


# ------------------------------------------------------------------ known answers: NI
NI_CASES = {
    "mems-ss": examples.mems_nanopositioner(),
    "mems-tf": examples.mems_nanopositioner_tf(),
    "mode-zeta-0.1": examples.single_mode(3.0, 0.1, 2.0),
    "mode-zeta-1e-3": examples.single_mode(3.0, 1e-3, 2.0),
    "mode-sum": examples.mode_sum([1.0, 7.0, 40.0], [0.02, 1e-3, 0.1], [1.0, 30.0, 500.0]),
    "mode-sum-lossless": examples.mode_sum([1.0, 7.0], [0.0, 1e-3], [1.0, 30.0]),
    "lag": examples.first_order_lag(2.0, 3.0),
    "lag-sum": tf_sum(([1.0], [1.0, 1.0]), ([5.0], [1.0, 100.0])),
    "lag-with-D": ss([[-2.0]], [[3.0]], [[1.0]], [[-5.0]]),
    "lag-and-mode-with-D": tf_sum(([2.0], [1.0, 0.5]), ([1.0], [1.0, 0.02, 4.0]), d=7.0),
    "mimo-psd-rank1": mimo_modes([1.0, 3.0], [0.02, 1e-3],
                                 [np.outer([1, 2], [1, 2]), np.outer([1, -0.5], [1, -0.5])]),
    "mimo-lossless-psd": mimo_modes([1.0, 3.0], [0.0, 1e-3],
                                    [np.outer([1, 2], [1, 2]), np.eye(2)]),
    "mimo-lossless-channel": mimo_modes([1.0, 2.0], [0.0, 0.05],
                                        [np.diag([1.0, 0.0]), np.diag([0.0, 1.0])]),
}


@pytest.mark.parametrize("plant", list(NI_CASES.values()), ids=list(NI_CASES))
def test_known_ni(plant: Plant) -> None:
    res = definition_test(plant)
    assert_ni(res)
    # the verdict agrees with a dense grid (a grid can only miss violations, not invent them)
    w = np.logspace(-3, 6, 400) * max(float(np.max(np.abs(plant.poles()))), 1.0) / 1e3
    G = plant.freqresp(w)
    lam = phi_min(plant, w)
    assert np.all(lam >= -1e-9 * np.linalg.norm(G, 2, axis=(1, 2)))


def test_lossless_mode_has_axis_poles_and_psd_residue() -> None:
    plant = examples.single_mode(2.0, 0.0, 3.0)
    assert np.allclose(np.abs(plant.poles().real), 0.0)
    res = definition_test(plant)
    assert_ni(res)
    assert "imaginary-axis pole" in res.message


@pytest.mark.parametrize("zeta", [1e-3, 1e-2, 1e-1])
def test_lightly_damped_poles_are_not_on_the_axis(zeta: float) -> None:
    # a residue test of a damped mode would be meaningless: -1/(s^2 + 2 zeta s + 1) must be
    # rejected by the frequency condition (a narrow negative peak at w = 1), not a residue
    plant = Plant.from_tf([-1.0], [1.0, 2.0 * zeta, 1.0])
    w = assert_not_ni(plant, definition_test(plant), "frequency")
    assert w.omega == pytest.approx(1.0, rel=5 * zeta)


# -------------------------------------------------------------- known answers: not NI
def test_rhp_pole() -> None:
    plant = Plant.from_tf([1.0], [1.0, -0.2, 1.0])
    w = assert_not_ni(plant, definition_test(plant), "pole")
    assert w.pole is not None and w.pole.real > 0


def test_pole_at_origin() -> None:
    plant = Plant.from_tf([1.0], [1.0, 1.0, 0.0])
    w = assert_not_ni(plant, definition_test(plant), "pole")
    assert w.pole is not None and abs(w.pole) < 1e-9


def test_repeated_axis_pole() -> None:
    plant = Plant.from_tf([1.0], [1.0, 0.0, 2.0, 0.0, 1.0])  # 1 / (s^2 + 1)^2
    assert_not_ni(plant, definition_test(plant), "pole")


def test_negative_residue_lossless() -> None:
    plant = examples.single_mode(1.0, 0.0, -1.0)  # -1 / (s^2 + 1)
    w = assert_not_ni(plant, definition_test(plant), "residue")
    assert w.omega == pytest.approx(1.0, rel=1e-12)
    assert w.eigenvalue == pytest.approx(-0.5, rel=1e-9)  # K0 = -1 / (2 w0)


def test_non_hermitian_residue() -> None:
    plant = Plant.from_tf([1.0, 0.0], [1.0, 0.0, 4.0])  # s / (s^2 + 4): K0 = j / 2
    w = assert_not_ni(plant, definition_test(plant), "residue")
    assert w.omega == pytest.approx(2.0, rel=1e-12)


def test_negative_residue_damped_gives_frequency_witness() -> None:
    plant = Plant.from_tf([-1.0], [1.0, 0.01, 1.0])  # -1 / (s^2 + 0.01 s + 1)
    w = assert_not_ni(plant, definition_test(plant), "frequency")
    assert w.omega == pytest.approx(1.0, rel=1e-2)


def test_non_minimum_phase_zero() -> None:
    # (1 - s/z) / (s^2 + 2 zeta s + 1): Im G = -w (2 zeta + (1 - w^2) / z) / |d|^2 changes
    # sign exactly at w = sqrt(1 + 2 zeta z), which must be found as a crossing
    zeta, z = 0.1, 5.0
    plant = Plant.from_tf([-1.0 / z, 1.0], [1.0, 2.0 * zeta, 1.0])
    res = definition_test(plant)
    w = assert_not_ni(plant, res, "frequency")
    wc = math.sqrt(1.0 + 2.0 * zeta * z)
    assert np.min(np.abs(res.crossings - wc)) <= 1e-8 * wc
    assert w.omega is not None and w.omega > wc
    assert plant.freqresp([w.omega])[0, 0, 0].imag > 0  # SISO: Im G(jw) > 0


def test_mode_plus_lead_term() -> None:
    # 1 / (s^2 + 0.2 s + 1) + 0.5 (s + 1) / (s + 10): the lead term's phase is positive
    plant = tf_sum(([1.0], [1.0, 0.2, 1.0]), ([0.5, 0.5], [1.0, 10.0]))
    w = assert_not_ni(plant, definition_test(plant), "frequency")
    assert plant.freqresp([w.omega])[0, 0, 0].imag > 0


def test_negative_lag() -> None:
    plant = ss([[-2.0]], [[-3.0]], [[1.0]])
    assert_not_ni(plant, definition_test(plant), "frequency")


def test_asymmetric_feedthrough() -> None:
    plant = ss(-np.eye(2), np.eye(2), np.eye(2), [[0.0, 1.0], [0.0, 0.0]])
    assert_not_ni(plant, definition_test(plant), "feedthrough")


def test_asymmetric_dc_gain() -> None:
    plant = ss(-np.eye(2), np.eye(2), [[1.0, 1.0], [0.0, 1.0]])
    w = assert_not_ni(plant, definition_test(plant), "dc_gain")
    assert w.eigenvalue == pytest.approx(1.0, rel=1e-12)  # ||G(0) - G(0)^T||_2


def test_mimo_indefinite_residue_damped() -> None:
    plant = mimo_modes([1.0, 3.0], [0.02, 1e-3], [np.outer([1, 2], [1, 2]), [[1, 2], [2, 1]]])
    res = definition_test(plant)
    w = assert_not_ni(plant, res, "frequency")
    assert w.omega == pytest.approx(3.0, rel=1e-2)
    assert w.eigenvalue is not None and w.eigenvalue < 0


def test_mimo_negative_residue_lossless() -> None:
    plant = mimo_modes([1.0, 3.0], [0.0, 1e-3],
                       [-np.outer([1, 2], [1, 2]), np.outer([1, -0.5], [1, -0.5])])
    w = assert_not_ni(plant, definition_test(plant), "residue")
    assert w.omega == pytest.approx(1.0, rel=1e-12)


# ------------------------------------------------------- narrow violations between grid points
NARROW = {  # NI mode with zeta = 1e-3 at w = 1, and a weak negative mode with zeta = 1e-5
    "omegas": [1.0, 1.02], "zetas": [1e-3, 1e-5], "gains": [1.0, -1e-3]}


def test_narrow_violation_missed_by_grid_caught_exactly() -> None:
    plant = examples.mode_sum(**NARROW)
    grid = np.logspace(-2, 2, 1000)
    assert np.all(phi_min(plant, grid) >= 0.0)  # the grid sees an NI plant
    res = definition_test(plant)
    w = assert_not_ni(plant, res, "frequency")
    assert w.omega == pytest.approx(1.02, rel=1e-4)
    # the negative band is bracketed by two candidate crossings around the witness
    assert np.any(res.crossings < w.omega) and np.any(res.crossings > w.omega)
    assert res.n_evaluations < 200


def test_narrow_violation_behind_a_lossless_channel() -> None:
    # diag(1 / (s^2 + 4), narrow): det(G(s) - G(-s)^T) vanishes identically (singular pencil)
    narrow = examples.mode_sum(**NARROW)
    lossless = examples.single_mode(2.0, 0.0, 1.0)
    n1, n2 = lossless.n_states, narrow.n_states
    A = np.zeros((n1 + n2, n1 + n2))
    A[:n1, :n1] = lossless.A
    A[n1:, n1:] = narrow.A
    B = np.zeros((n1 + n2, 2))
    B[:n1, :1] = lossless.B
    B[n1:, 1:] = narrow.B
    C = np.zeros((2, n1 + n2))
    C[:1, :n1] = lossless.C
    C[1:, n1:] = narrow.C
    plant = Plant(A, B, C)
    w = assert_not_ni(plant, definition_test(plant), "frequency")
    assert w.omega == pytest.approx(1.02, rel=1e-4)


@pytest.mark.parametrize("c, expect", [(1.0 - 1e-3, True), (1.0, True), (1.0 + 1e-3, False)],
                         ids=["c=1-eps", "c=1", "c=1+eps"])
def test_boundary_flips_the_verdict(c: float, expect: bool) -> None:
    # (c s + 1) / (s^2 + s + 1): Im G(jw) = w (c - 1 - c w^2) / |d|^2 is <= 0 for all w iff
    # c <= 1; for c = 1 + eps it is positive on (0, sqrt(eps / (1 + eps)))
    plant = Plant.from_tf([c, 1.0], [1.0, 1.0, 1.0])
    res = definition_test(plant)
    if expect:
        assert_ni(res)
    else:
        w = assert_not_ni(plant, res, "frequency")
        wc = math.sqrt((c - 1.0) / c)
        assert w.omega is not None and w.omega < wc
        assert np.min(np.abs(res.crossings - wc)) <= 1e-6 * wc


# ----------------------------------------------------------------- scale invariance
@pytest.mark.parametrize("a, k", [(1e6, 1e-3), (1e-3, 1e8)], ids=["fast-small", "slow-large"])
def test_frequency_and_gain_scaling(a: float, k: float) -> None:
    # k G(s / a) is NI iff G is; a witness frequency scales by a
    for plant, kind in [(examples.mode_sum(**NARROW), "frequency"),
                        (examples.mems_nanopositioner(), None)]:
        scaled = Plant(plant.A * a, plant.B * a, plant.C * k, plant.D * k)
        base = definition_test(plant)
        res = definition_test(scaled)
        if kind is None:
            assert_ni(res)
        else:
            w = assert_not_ni(scaled, res, kind)
            assert base.witness is not None and base.witness.omega is not None
            assert w.omega == pytest.approx(a * base.witness.omega, rel=1e-5)


def test_badly_scaled_ni_family() -> None:
    for seed in range(3):
        # modal coordinates: in random ones the undamped mode is off the axis by rounding,
        # and the stored data can violate Definition 1 there by more than the floor
        plant = random_ni_plant(8, 2, rng=seed, badly_scaled=True, lossless=1, condition=None)
        assert_ni(definition_test(plant))


# ----------------------------------------------------------------- random families
NI_CONFIGS = {
    "modal": {},
    "lags": {"lag_fraction": 0.4},
    "feedthrough": {"feedthrough": True},
    "lossless": {"lossless": 1},
    "rank2": {"residue_rank": 2},
    "ill-conditioned": {"condition": 1e3},
    "badly-scaled": {"badly_scaled": True},
    "mechanical": {"structure": "mechanical"},
    "wide-spread": {"decades": 5.0, "damping": (1e-4, 0.5)},
}


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 14), m=st.integers(1, 3), seed=st.integers(0, 2**31 - 1),
       config=st.sampled_from(sorted(NI_CONFIGS)))
def test_random_ni_plants_are_ni(n: int, m: int, seed: int, config: str) -> None:
    kwargs = NI_CONFIGS[config]
    plant, Y = random_ni_plant(n, m, rng=seed, return_Y=True, **kwargs)
    del Y  # NI by construction in exact arithmetic (the families tests check Y)
    res = definition_test(plant)
    if res.is_ni is False and res.witness is not None and check_witness(plant, res.witness).passed:
        # the stored (rounded) data are not NI: e.g. a lossless pair whose rounding on this
        # BLAS put a pole at +2e-13 + 10.6j, proved; the verdict is right, the draw is not
        # of this property
        assume(False)
    assert_ni(res)
    # O(n) frequency responses: <= 2n + m eigenvalues from each of at most 4 pencils, 2n pole
    # frequencies of the float poles and 2n of the enclosed ones, 29 points around each of the
    # <= n/2 damped resonances (placed from its enclosure; no uniform window: these poles are
    # enclosed to a quarter of their half-bandwidth) and 2 probes as candidates, one midpoint
    # per interval, no refinement
    assert res.n_evaluations <= 2 * (4 * (2 * n + m) + 4 * n + 29 * (n // 2) + 2) - 1


WITNESS_KIND = {"negative_residue": "frequency", "phase": "frequency", "rhp_pole": "pole",
                "origin_pole": "pole", "asymmetric_D": "feedthrough"}


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 12), m=st.integers(1, 3), seed=st.integers(0, 2**31 - 1),
       reason=st.sampled_from(sorted(NON_NI_REASONS)))
def test_random_non_ni_plants_have_checked_witnesses(n: int, m: int, seed: int,
                                                     reason: str) -> None:
    if reason == "asymmetric_D" and m < 2:
        m = 2
    # random coordinates for every reason: the family keeps an integrator exactly at the
    # origin (a zero column of A), whatever the rounding
    plant, why = random_non_ni_plant(n, m, rng=seed, reason=reason, condition=1e2)
    res = definition_test(plant)
    assert res.is_ni is False, f"{why}: {res.message}"
    assert_not_ni(plant, res, WITNESS_KIND[reason])


def test_witness_kinds_cover_every_reason() -> None:
    assert set(WITNESS_KIND) == set(NON_NI_REASONS)


# -------------------------------------------------------------- re-checking witnesses
def test_recheck_rejects_forged_residue_witnesses() -> None:
    ni = examples.single_mode(1.0, 0.0, 1.0)  # PSD residue at j1
    forged = Witness("residue", "forged", omega=1.0, eigenvalue=-1.0)
    assert not check_witness(ni, forged).passed
    assert not check_witness(ni, forged).passed
    bad = examples.single_mode(1.0, 0.0, -1.0)
    assert check_witness(bad, forged).passed
    for omega in (1.1, 0.0, -1.0, float("nan"), None):  # not a pole, or not a frequency
        assert not check_witness(bad, dataclasses.replace(forged, omega=omega)).passed
    damped = Plant.from_tf([-1.0], [1.0, 1e-3, 1.0])  # a pole, but not on the axis
    assert not check_witness(damped, forged).passed


def test_recheck_rejects_forged_dc_gain_witness() -> None:
    forged = Witness("dc_gain", "forged", eigenvalue=1.0)
    assert not check_witness(examples.mems_nanopositioner(), forged).passed
    assert not check_witness(random_ni_plant(6, 3, rng=1), forged).passed


def test_recheck_refuses_other_kinds() -> None:
    w = Witness("frequency", "handled by check_witness", omega=1.0, eigenvalue=-1.0)
    assert not check_witness(examples.single_mode(), w).passed


def residue_on_the_axis() -> Plant:
    """An undamped mode with residue ``-psi psi^T`` at w = 1 and a damped one at w = 3."""
    return mimo_modes([1.0, 3.0], [0.0, 1e-3],
                      [-np.outer([1, 2], [1, 2]), np.outer([1, -0.5], [1, -0.5])])


def test_residue_witness_needs_the_pole_proved_on_the_axis() -> None:
    plant = residue_on_the_axis()
    # moved to T = N(0, 1) + 3 I: stored (tests/stored.py), as its rounding depends on the BLAS
    # (for some draws of T the rounded pole is left undecided, an honest inconclusive)
    moved = stored.plant("frequency_cases", "residue-moved")
    # in the structured coordinates the pole is proved on the axis: a residue witness
    w = assert_not_ni(plant, definition_test(plant), "residue")
    # in general coordinates no inclusion places the pole exactly on the axis, so a residue
    # witness is not accepted there (condition 3 says nothing about a damped pole); the
    # rounded data violate condition 2 next to it instead, and that witness is proved
    assert not check_witness(moved, w).passed
    res = definition_test(moved)
    assert res.is_ni is False and res.witness is not None
    assert check_witness(moved, res.witness).passed


# ------------------------------------------------------------------ API contract
def test_result_is_frozen_and_read_only() -> None:
    res = definition_test(examples.mode_sum(**NARROW))
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.is_ni = True  # type: ignore[misc]
    with pytest.raises(ValueError):
        res.crossings[...] = 0.0


def test_argument_errors() -> None:
    with pytest.raises(TypeError):
        definition_test("not a plant")  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        definition_test(examples.single_mode(), axis_rtol=0.0)
    with pytest.raises(ValueError):  # ParameterError is a ValueError
        definition_test(examples.single_mode(), crossing_rtol=2.0)


@pytest.mark.parametrize("fn", [definition_test])
def test_docstrings_document_every_parameter(fn) -> None:
    doc = inspect.getdoc(fn) or ""
    for name in inspect.signature(fn).parameters:
        assert f"{name} :" in doc, name
    assert "References" in doc and "Definition 1" in doc


# ---------------------------------------------- repeated axis poles, badly scaled plants
@pytest.mark.parametrize("seed", [0, 1])
def test_semisimple_repeated_axis_pole_is_ni(seed: int) -> None:
    # a lossless mode with a rank-2 residue repeats the eigenvalue j w0 but is a simple pole
    # of G (Definition 1 allows it); its residue is the spectral projector of the cluster
    plant = random_ni_plant(4 + 2 * seed, 2, rng=seed, lossless=1, residue_rank=2,
                            condition=None)
    if pole_witness(plant) is not None:
        pytest.xfail("this pole_witness reports every repeated j-axis eigenvalue as a pole "
                     "of order > 1")
    res = definition_test(plant)
    assert_ni(res)
    assert "imaginary-axis pole" in res.message


def test_semisimple_repeated_axis_pole_with_indefinite_residue() -> None:
    # diag(1, -1) / (s^2 + 1): simple pole at j with the residue diag(1, -1) / 2
    A = np.kron(np.eye(2), [[0.0, 1.0], [-1.0, 0.0]])
    B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, -1.0]])
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    plant = Plant(A, B, C)
    res = definition_test(plant)
    assert res.is_ni is False, res.message
    assert res.witness is not None and check_witness(plant, res.witness).passed
    if res.witness.kind == "residue":
        assert res.witness.eigenvalue == pytest.approx(-0.5, rel=1e-9)
    else:  # a pole_witness that reports repeated axis eigenvalues
        assert res.witness.kind == "pole"


def test_badly_scaled_non_ni_plant() -> None:
    plant, _ = random_non_ni_plant(6, 1, rng=4, reason="negative_residue")
    s = np.random.default_rng(4).permutation(np.logspace(-3, 8, 6))
    moved = Plant(plant.A * s[:, None] / s[None, :], plant.B * s[:, None],
                  plant.C / s[None, :], plant.D)
    res = definition_test(moved)
    assert res.is_ni is not True, res.message  # never NI; never an unconfirmed witness
    if res.is_ni is None:
        pytest.xfail("Plant.freqresp does not balance, so check_witness cannot confirm the "
                     "frequency witness of this badly scaled plant")
    w = assert_not_ni(moved, res, "frequency")
    base = definition_test(plant)
    assert base.witness is not None and base.witness.omega is not None
    assert w.omega == pytest.approx(base.witness.omega, rel=1e-3)


# ------------------------------------- crossings from the Moebius-transformed eigenproblem
def _near_axis(s: np.ndarray) -> np.ndarray:
    from nicert.ni.frequency import _merge, _split_candidates

    return _merge(_split_candidates(s, 1e-2)[0])


def _transform(search: str):  # type: ignore[no-untyped-def]
    from nicert.ni.frequency import _mobius_zeros, _square_zeros

    return {"mobius": _mobius_zeros, "square": _square_zeros}[search]


_LAGS = {"n": 31, "m": 1, "rng": 2, "lag_fraction": 0.3}
_MECH = {"n": 30, "m": 1, "rng": 1, "structure": "mechanical", "condition": None}


@pytest.mark.parametrize("search,kw", [
    ("mobius", {"n": 40, "m": 1, "rng": 0, "damping": (1e-4, 1e-1), "decades": 4.0,
                "condition": 1e3}),
    ("mobius", _LAGS),
    ("mobius", _MECH),
    ("mobius", {"n": 20, "m": 2, "rng": 3, "feedthrough": True}),
    ("square", {"n": 40, "m": 1, "rng": 5, "damping": (1e-4, 1e-1), "decades": 2.0,
                "condition": 1e3}),
    ("square", _LAGS),
    ("square", _MECH),
    ("square", {"n": 24, "m": 1, "rng": 7, "feedthrough": True, "condition": 1e2}),
], ids=["mobius-4-decades", "mobius-lags", "mobius-mechanical", "mobius-mimo",
        "square-2-decades", "square-lags", "square-mechanical", "square-feedthrough"])
def test_transform_zeros_give_the_crossings_of_the_pencil(search: str, kw: dict) -> None:
    from nicert.ni.frequency import _pencil_eigs

    ps, _ = random_ni_plant(**kw).scaled()
    s = _transform(search)(ps, np.linalg.eigvals(ps.A))
    assert s is not None
    s_qz, singular = _pencil_eigs(ps)
    assert not singular
    a, b = _near_axis(s_qz), _near_axis(s)
    assert a.size or search == "mobius"  # (the MIMO case has no crossing)
    # the same crossings, up to QZ's own accuracy: QZ is backward stable, so at the slow end
    # (crossings near 1e-9 of the scaled plant) its error is absolute, about k eps ||pencil||
    # for a pencil of order k = 2n + m (30 .. 70 eps measured on three OpenBLAS kernels,
    # which 1e-5 x alone had covered on one of them only); the squared system (order n) may
    # propose a few more sample points, which are harmless
    k = 2 * ps.n_states + ps.n_io
    tol = k * np.finfo(float).eps * max(np.linalg.norm(M, 2) for M in (ps.A, ps.B, ps.C))
    for x in a:
        assert np.min(np.abs(b - x)) <= 1e-5 * x + tol
    if search == "mobius":
        for x in b:
            assert np.min(np.abs(a - x)) <= 1e-5 * x + tol


@pytest.mark.parametrize("search", ["mobius", "square"])
def test_transform_zeros_of_a_real_near_miss_band(search: str) -> None:
    import attacks  # tests/attacks.py

    plant, w, _ = attacks.near_miss(2, 1e-5, 1e3)
    ps, sc = plant.scaled()
    s = _transform(search)(ps, np.linalg.eigvals(ps.A))
    assert s is not None
    cross = _near_axis(s) * sc.alpha
    lo, hi = cross[cross < w], cross[cross > w]
    # the violation band around w is bracketed by two crossings close to it
    assert lo.size and hi.size
    assert (hi[0] - lo[-1]) < 1e-2 * w


def test_mobius_zeros_decline_a_singular_pencil() -> None:
    from nicert.ni.frequency import _mobius_zeros

    # lossless: G(s) - G(-s) vanishes identically, Psi(s0) = 0
    p = Plant([[0.0, 1.0], [-4.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]])
    assert _mobius_zeros(p, np.linalg.eigvals(p.A)) is None


def test_square_zeros_decline_mimo_lossless_and_wide_spreads() -> None:
    from nicert.ni.frequency import _square_zeros

    mimo, _ = random_ni_plant(12, 2, rng=3).scaled()
    assert _square_zeros(mimo, np.linalg.eigvals(mimo.A)) is None
    # lossless: H(lam) = C (lam I - A^2)^{-1} B vanishes identically
    p = Plant([[0.0, 1.0], [-4.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]])
    assert _square_zeros(p, np.linalg.eigvals(p.A)) is None
    # four decades of poles: the sum C X B cancels beyond the accepted condition; the
    # order-2n transform is used instead
    wide, _ = random_ni_plant(40, 1, rng=0, damping=(1e-4, 1e-1), decades=4.0,
                              condition=1e3).scaled()
    assert _square_zeros(wide, np.linalg.eigvals(wide.A)) is None


# ---------------------------------- G(jw) by one LU per frequency, before any Schur form
@pytest.mark.parametrize("seed,cond", [(0, 1.0), (1, 1e3), (2, 1e5)])
def test_lu_response_bound_covers_the_exact_response(seed: int, cond: float) -> None:
    import oracle  # tests/oracle.py

    from nicert.ni.frequency import _EPS, _NOISE, _Response

    p = random_ni_plant(16, 1, rng=seed, damping=(1e-3, 1e-2), condition=cond)
    ps, _ = p.scaled()
    poles = np.linalg.eigvals(ps.A)
    res = poles[poles.imag > 0]
    # next to resonances (half a bandwidth off), far below and far above
    w = np.concatenate([res.imag[:3] + 0.5 * np.abs(res.real[:3]),
                        [1e-3 * np.min(np.abs(poles)), 1e3 * np.max(np.abs(poles))]])
    resp = _Response(ps)
    G, mag = resp(w)
    assert not resp._schur  # fewer than _BATCH_MIN frequencies: no Schur form
    noise = _NOISE * (ps.n_states + 1) * _EPS
    resp.schur()
    G2, mag2 = resp(w)  # now through the Schur form
    for k, wk in enumerate(w):
        exact = complex(oracle.freqresp(ps.A, ps.B, ps.C, ps.D, float(wk))[0, 0])
        assert abs(complex(G[k, 0, 0]) - exact) <= noise * mag[k]
        assert abs(complex(G2[k, 0, 0]) - exact) <= noise * mag2[k]


def test_frequency_witness_in_ill_conditioned_coordinates_uses_the_enclosure() -> None:
    # cond(T) = 1e6: the float G(jw) is far off (its lambda_min -0.024 against -0.0003 for
    # the data), so its eigenvector misses the violation; the checker takes the direction
    # from the midpoint of the enclosure of G and proves the witness (any direction gives
    # an upper bound of lambda_min), and the 50-digit oracle confirms it
    import oracle  # tests/oracle.py

    p = stored.plant("frequency_cases", "ill-conditioned")  # random_ni_plant(4, 2, ...)
    res = definition_test(p)
    assert res.is_ni is False and res.witness is not None
    assert res.witness.kind == "frequency"
    assert check_witness(p, res.witness).passed
    lam, gn = oracle.phi_min(p.A, p.B, p.C, p.D, float(res.witness.omega))
    assert lam < -1e-9 * gn
