"""``certify`` on named reference problems with known answers, and property tests.

Every ``ni`` certificate is re-checked with ``verify()`` and independently (``check_ni``
from ``conftest.py``); every ``not_ni`` certificate must carry a witness that ``verify()``s.
"""

from __future__ import annotations

from collections.abc import Callable

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import nicert
from nicert import NICertificate, NotMinimalError, Plant, Status, certify
from nicert.models import examples
from nicert.models.families import NON_NI_REASONS, random_ni_plant, random_non_ni_plant
from nicert.ni.lemma.routes import ROUTES
from nicert.ni.pipeline import NotMinimalWarning, pole_witness

CheckNI = Callable[[NICertificate], None]


# ------------------------------------------------------------------ reference problems
def _mimo_modes(psis: list[list[float]], omegas: list[float], zetas: list[float]) -> Plant:
    """``sum_k psi_k psi_k^T / (s^2 + 2 zeta_k w_k s + w_k^2)`` (2x2, PSD rank-one residues)."""
    n = 2 * len(psis)
    A = np.zeros((n, n))
    B = np.zeros((n, 2))
    C = np.zeros((2, n))
    for k, (psi, w, z) in enumerate(zip(psis, omegas, zetas, strict=True)):
        i = 2 * k
        A[i:i + 2, i:i + 2] = [[0.0, 1.0], [-w * w, -2.0 * z * w]]
        B[i + 1] = psi
        C[:, i] = psi
    return Plant(A, B, C, name="mimo-modes")


NI_REFERENCE = {
    "mode-zeta-0.1": examples.single_mode(1.0, 0.1),
    "mode-zeta-1e-3": examples.single_mode(10.0, 1e-3, 5.0),
    "mode-lossless": examples.single_mode(2.0, 0.0),
    "mode-tf-lossless": Plant.from_tf([1.0], [1.0, 0.0, 4.0]),
    "mode-sum": examples.mode_sum([1.0, 30.0, 900.0], [0.05, 1e-3, 0.02], [1.0, 2.0, 0.5]),
    "mode-sum-with-lossless": examples.mode_sum([1.0, 7.0], [0.0, 0.01], [1.0, 3.0]),
    "lag": examples.first_order_lag(2.0, 3.0),
    "lag-sum": Plant(np.diag([-1.0, -50.0]), [[1.0], [2.0]], [[1.0, 2.0]]),
    "lag-D-positive": Plant([[-1.0]], [[1.0]], [[1.0]], [[0.5]]),
    "lag-D-negative": Plant([[-1.0]], [[1.0]], [[1.0]], [[-0.5]]),
    "mode-D-negative": Plant.from_tf([-0.2, -0.04, 0.8], [1.0, 0.2, 1.0]),  # 1/(..) - 0.2
    "mimo-2x2-modes": _mimo_modes([[1.0, 0.5], [-0.3, 1.0]], [1.0, 20.0], [0.02, 0.05]),
    "mimo-2x2-rank2-residue": _mimo_modes([[1.0, 0.0], [0.0, 2.0]], [3.0, 3.0], [0.01, 0.01]),
    # diag(1, 4) / (s^2 + 9): j3 is a *simple* pole of G (a semisimple double eigenvalue of A)
    # with the PSD residue diag(1, 4) / 6, so Definition 1 holds (and Lemma 1 with
    # Y = blkdiag(1/9, 1, 1/9, 1))
    "mimo-2x2-lossless-rank2-residue": _mimo_modes([[1.0, 0.0], [0.0, 2.0]], [3.0, 3.0],
                                                   [0.0, 0.0]),
    "mimo-2x2-lags-D": Plant(-np.diag([1.0, 3.0]), [[1.0, 1.0], [0.0, 1.0]],
                             [[1.0, 0.0], [1.0, 1.0]], [[0.3, -1.0], [-1.0, -2.0]]),
    "mems": examples.mems_nanopositioner(),
    "mems-tf": examples.mems_nanopositioner_tf(),
}


@pytest.mark.parametrize("plant", list(NI_REFERENCE.values()), ids=list(NI_REFERENCE))
def test_reference_ni(plant: Plant, check_ni: CheckNI) -> None:
    cert = certify(plant, definition="always")
    check_ni(cert)
    assert cert.witness is None
    assert cert.reduced_from is None
    assert cert.plant is plant  # a minimal realization keeps the caller's coordinates


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lossless_mode_with_rank2_residue(seed: int, check_ni: CheckNI) -> None:
    # a lossless mode psi psi^T + phi phi^T over s^2 + w^2 (2x2): the double eigenvalue +-jw
    # of A is semisimple, so jw is a simple pole of G (Definition 1, condition 3). The
    # family's own Y proves NI; a not-NI "witness" would contradict a valid certificate.
    plant, Y = random_ni_plant(6, 2, rng=seed, lossless=1, residue_rank=2, return_Y=True,
                               condition=None)
    assert nicert.check_lemma(plant, Y).report.passed
    check_ni(certify(plant))


def test_lag_Y_closed_form(check_ni: CheckNI) -> None:
    # g / (s + a) with B = g, C = 1: B + A Y C^T = g - a Y = 0 forces Y = g / a
    cert = certify(examples.first_order_lag(2.0, 3.0))
    check_ni(cert)
    assert cert.Y is not None
    np.testing.assert_allclose(cert.Y, [[1.5]], rtol=1e-12)


NOT_NI_REFERENCE = {
    "rhp-pole": (Plant([[1.0]], [[1.0]], [[1.0]]), "pole"),
    "rhp-mode": (Plant.from_tf([1.0], [1.0, -0.2, 1.0]), "pole"),
    "origin-pole": (Plant([[0.0]], [[1.0]], [[1.0]]), "pole"),
    "origin-pole-plus-mode": (Plant.from_tf([1.0, 0.0, 2.0], [1.0, 0.1, 1.0, 0.0]), "pole"),
    "repeated-axis-pole": (Plant.from_tf([1.0], [1.0, 0.0, 2.0, 0.0, 1.0]), "pole"),
    "asymmetric-D": (Plant(-np.eye(2), np.eye(2), np.eye(2), [[0.0, 1.0], [-1.0, 0.0]]),
                     "feedthrough"),
}


@pytest.mark.parametrize(("plant", "kind"), list(NOT_NI_REFERENCE.values()),
                         ids=list(NOT_NI_REFERENCE))
def test_reference_not_ni(plant: Plant, kind: str) -> None:
    cert = certify(plant, definition="always")
    assert cert.status is Status.NOT_NI, cert.attempts
    assert cert.Y is None
    assert cert.witness is not None
    assert cert.witness.kind == kind
    assert cert.verify().passed


def test_repeated_axis_pole_witness_is_on_the_axis() -> None:
    # 1/(s^2 + 1)^2: the poles +-j are double; the witness must name a repeated j-axis pole
    # (the plant has no pole in the right half plane, whatever rounding puts in eig(A))
    cert = certify(Plant.from_tf([1.0], [1.0, 0.0, 2.0, 0.0, 1.0]))
    w = cert.witness
    assert w is not None and w.pole is not None
    assert abs(abs(w.pole.imag) - 1.0) < 1e-6
    assert abs(w.pole.real) < 1e-6
    assert "repeated" in w.detail, w.detail


def test_pole_witness_none_for_allowed_poles() -> None:
    assert pole_witness(examples.mode_sum([1.0, 2.0], [0.0, 0.1], [1.0, 1.0])) is None


NEGATIVE_MODES = {
    "negative-lossless-mode": Plant.from_tf([-1.0], [1.0, 0.0, 1.0]),
    "negative-damped-mode": Plant.from_tf([-1.0], [1.0, 0.1, 1.0]),
}


@pytest.mark.parametrize("plant", list(NEGATIVE_MODES.values()), ids=list(NEGATIVE_MODES))
def test_negative_mode_is_not_ni(plant: Plant) -> None:
    # -1/(s^2 + 1) has residue -1 at the lossless pair; -1/(s^2 + 0.1 s + 1) has
    # j(G - G*) < 0 for every w > 0. Neither may ever be certified; the frequency-domain
    # test of Definition 1 (nicert.ni.frequency) must give a witness that re-checks.
    cert = certify(plant, definition="always")
    assert cert.status is not Status.NI
    assert cert.Y is None
    assert cert.status is Status.NOT_NI, f"{cert.status}: {cert.message}; {cert.attempts}"
    assert cert.witness is not None
    assert cert.verify().passed


# --------------------------------------------------------------------- minimality
NON_MINIMAL = {
    # lag 1/(s+1) plus an uncontrollable state
    "uncontrollable": Plant(np.diag([-1.0, -2.0]), [[1.0], [0.0]], [[1.0, 1.0]]),
    # lag 1/(s+1) plus an unobservable state
    "unobservable": Plant(np.diag([-1.0, -2.0]), [[1.0], [1.0]], [[1.0, 0.0]]),
    # a mode realized twice in parallel with half the gain each: G = 1/(s^2 + 0.2 s + 1)
    "duplicated-mode": examples.mode_sum([1.0, 1.0], [0.1, 0.1], [0.5, 0.5]),
}


@pytest.mark.parametrize("plant", list(NON_MINIMAL.values()), ids=list(NON_MINIMAL))
def test_non_minimal_is_reduced_with_warning(plant: Plant, check_ni: CheckNI) -> None:
    with pytest.warns(NotMinimalWarning, match="not minimal"):
        cert = certify(plant)
    check_ni(cert)
    assert cert.reduced_from == plant.n_states
    assert cert.plant.n_states < plant.n_states
    # the reduced realization has the same transfer function
    w = np.array([0.3, 1.0, 3.0])
    np.testing.assert_allclose(cert.plant.freqresp(w), plant.freqresp(w), rtol=1e-9)


@pytest.mark.parametrize("plant", list(NON_MINIMAL.values()), ids=list(NON_MINIMAL))
def test_non_minimal_without_reduce_raises(plant: Plant) -> None:
    with pytest.raises(NotMinimalError, match="reduce"):
        certify(plant, reduce=False)


# ------------------------------------------------------------ solver trouble, options
def test_no_routes_is_inconclusive_never_a_certificate() -> None:
    cert = certify(examples.mems_nanopositioner(), routes=(), definition="never")
    assert cert.status is Status.INCONCLUSIVE
    assert cert.Y is None and cert.witness is None
    assert cert.message
    assert not cert.verify().passed
    assert not cert.is_ni


def test_inconclusive_lists_attempts() -> None:
    cert = certify(Plant.from_tf([-1.0], [1.0, 0.1, 1.0]), routes=("modal",),
                   definition="never")
    assert cert.status is Status.INCONCLUSIVE
    assert any(a.startswith("modal:") for a in cert.attempts)
    assert not cert.verify().passed


@pytest.mark.parametrize("definition", ["on_failure", "always", "never"])
def test_definition_options_agree_on_ni(definition: str, check_ni: CheckNI) -> None:
    check_ni(certify(examples.mems_nanopositioner(), definition=definition))  # type: ignore[arg-type]


def test_bad_definition_option() -> None:
    with pytest.raises(ValueError, match="definition"):
        certify(examples.first_order_lag(), definition="sometimes")  # type: ignore[arg-type]


def test_unknown_route() -> None:
    with pytest.raises(ValueError, match="route"):
        certify(examples.first_order_lag(), routes=("magic",))


@pytest.mark.parametrize("route", list(ROUTES))
def test_each_route_alone_certifies_a_mode(route: str, check_ni: CheckNI) -> None:
    plant = examples.mode_sum([1.0, 5.0], [0.05, 0.01], [1.0, 2.0])
    cert = certify(plant, routes=(route,), definition="never")
    check_ni(cert)
    assert cert.route == route


@pytest.mark.parametrize(
    "sys",
    [control.tf([1.0], [1.0, 0.2, 1.0]), control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])],
    ids=["TransferFunction", "StateSpace"])
def test_accepts_python_control(sys: object, check_ni: CheckNI) -> None:
    check_ni(certify(sys))


def test_rejects_other_objects() -> None:
    with pytest.raises(TypeError, match="plant"):
        certify("not a plant")


# ----------------------------------------------------------------- property tests
PROPERTY = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 12), m=st.integers(1, 2),
       decades=st.integers(1, 3), zeta_lo=st.floats(1e-3, 1e-1),
       structure=st.sampled_from(["modal", "mechanical"]), badly_scaled=st.booleans(),
       lossless=st.integers(0, 1))
def test_ni_by_construction_is_certified(seed: int, n: int, m: int, decades: int,
                                         zeta_lo: float, structure: str, badly_scaled: bool,
                                         lossless: int, check_ni: CheckNI) -> None:
    # undamped modes only in exact (modal or physical) coordinates: in random coordinates
    # they sit on the axis only to rounding, which the checker rightly does not decide
    plant, Y_known = random_ni_plant(n, m, rng=seed, decades=decades, damping=(zeta_lo, 1e-1),
                                     structure=structure, badly_scaled=badly_scaled,
                                     lossless=lossless, return_Y=True,
                                     condition=None if lossless else 1e2)
    known = nicert.check_lemma(plant, Y_known).report
    cert = certify(plant, definition="always")
    if lossless and structure == "mechanical":
        # an undamped mode coupled to damped ones in physical coordinates: the abscissa
        # bound of a float Y is at the rounding level of the whole block, which can exceed
        # what the slow undamped pole resolves; never not_ni, and a refusal names the poles
        assert cert.status is not Status.NOT_NI
        if cert.status is Status.INCONCLUSIVE:
            assert "poles" in " ".join(cert.attempts)
            assert [c.name for c in known.failures()] == ["poles"]
            return
    # the family's own Y is a valid certificate (sanity of the generator)
    assert known.passed
    if cert.reduced_from is not None:  # a non-generic draw; the reduced plant must be NI too
        assert cert.plant.n_states < n
    check_ni(cert)


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8), m=st.integers(1, 2),
       reason=st.sampled_from(["rhp_pole", "origin_pole"]))
def test_pole_violations_are_not_ni(seed: int, n: int, m: int, reason: str) -> None:
    # random coordinates for both: the family keeps an integrator exactly at the origin
    plant, why = random_non_ni_plant(n, m, rng=seed, reason=reason, condition=1e2)
    cert = certify(plant, definition="never")
    assert cert.status is Status.NOT_NI, (why, cert.attempts)
    assert cert.witness is not None and cert.witness.kind == "pole"
    assert cert.verify().passed


def _reason_sizes(reason: str) -> tuple[int, int]:
    return (2, 2) if reason == "asymmetric_D" else (2, 1)


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), extra=st.integers(0, 6), m_extra=st.integers(0, 1),
       reason=st.sampled_from(sorted(NON_NI_REASONS)))
def test_non_ni_is_never_certified(seed: int, extra: int, m_extra: int, reason: str) -> None:
    n0, m0 = _reason_sizes(reason)
    plant, why = random_non_ni_plant(n0 + extra, m0 + m_extra, rng=seed, reason=reason)
    cert = certify(plant, definition="never")
    assert cert.status is not Status.NI, why
    assert cert.Y is None
    if cert.status is Status.NOT_NI:
        assert cert.verify().passed, why


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), extra=st.integers(0, 6), m_extra=st.integers(0, 1),
       reason=st.sampled_from(sorted(NON_NI_REASONS)))
def test_non_ni_gets_a_verified_witness(seed: int, extra: int, m_extra: int,
                                        reason: str) -> None:
    # with the frequency-domain test of Definition 1, no reason may end "inconclusive"
    n0, m0 = _reason_sizes(reason)
    # random coordinates for every reason: the family keeps an integrator exactly at the
    # origin (a zero column of A), where the exact-arithmetic proof applies
    plant, why = random_non_ni_plant(n0 + extra, m0 + m_extra, rng=seed, reason=reason,
                                     condition=1e2)
    cert = certify(plant)
    assert cert.status is Status.NOT_NI, (why, cert.message, cert.attempts)
    assert cert.witness is not None
    assert cert.verify().passed, why


def test_constant_transfer_function_gets_a_named_error() -> None:
    plant = nicert.Plant([[-1.0, 0.0], [0.0, -2.0]], [[0.0], [0.0]], [[1.0, 1.0]])
    with pytest.raises(nicert.NotMinimalError, match="G\\(s\\) = D is constant"):
        nicert.certify(plant)


def test_time_limit_gives_inconclusive_with_the_reason() -> None:
    plant = random_ni_plant(40, 2, rng=3, condition=1e2)
    cert = certify(plant, time_limit=1e-9)
    assert cert.status is Status.INCONCLUSIVE
    assert "time limit" in cert.message
    assert certify(plant, time_limit=600).status is Status.NI


@pytest.mark.parametrize("bad", [0, -1.0, float("inf"), float("nan"), "1", True])
def test_bad_time_limit_is_a_named_error(bad: object) -> None:
    with pytest.raises(nicert.ParameterError, match="time_limit"):
        certify(examples.mems_nanopositioner(), time_limit=bad)  # type: ignore[arg-type]


def test_negligible_mode_is_moved_onto_its_face_by_the_modal_route() -> None:
    """One drawn residue ``psi^2 = 7e-19`` among ``O(1)`` ones (a numerically uncontrollable
    and unobservable mode at 31 rad/s): in coordinates of condition 1e2 its modal data are
    5.7e-2 ``|phi|`` off the face ``M = 0``, beyond the default reach 1e-2, and every route
    failed (``inconclusive``). A negligible mode may be moved up to ``|phi|``; the modal ``Y``
    passes the check.
    """
    plant = random_ni_plant(20, 1, rng=1056, condition=1e2)
    cert = certify(plant)
    assert cert.status is Status.NI and cert.route == "modal", cert.attempts
    assert nicert.check_lemma(plant, cert.Y).report.passed
