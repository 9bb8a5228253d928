"""The cheap not-NI path of the Definition-1 test (issue 25) decides as the full test does.

A clear violation in the modal response is offered to the checker before the Schur sweep and
the minimizer, and the witness floors' ``||G(0)||`` bound comes from a verified solve. Both
are shortcuts only: every verdict must be the one the test gives without them, every witness
must pass :func:`nicert.check_witness`, and the bound must hold for the exact data (judged by
the rational oracle of ``tests/oracle_exact.py`` on the stored floats).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize
from oracle_exact import exact_dc_gain_norm

import nicert.ni.frequency as frequency
from nicert import Plant, check_witness
from nicert.models.families import random_ni_plant, random_non_ni_plant
from nicert.ni.check import _GAIN_VERIFIED_MIN, _gain_scale
from nicert.ni.definition import definition_test

EPS = float(np.finfo(float).eps)


def _fresh(p: Plant) -> Plant:
    return Plant(p.A, p.B, p.C, p.D)


def _plain(p: Plant, monkeypatch: pytest.MonkeyPatch) -> frequency.DefinitionResult:
    """The test without the shortcuts."""
    return definition_test(_fresh(p), sample_first=False)


@pytest.mark.parametrize("n, m, reason", [(10, 1, "negative_residue"), (30, 1, "negative_residue"),
                                          (12, 2, "negative_residue"), (10, 1, "phase"),
                                          (30, 2, "phase")])
@pytest.mark.parametrize("seed", [1, 2])
def test_shortcut_gives_the_full_tests_verdict(n: int, m: int, reason: str, seed: int,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    p, _ = random_non_ni_plant(n, m, rng=seed, condition=1e2, reason=reason)
    fast = definition_test(_fresh(p))
    full = _plain(p, monkeypatch)
    assert fast.is_ni is full.is_ni
    if fast.is_ni is False:
        assert fast.witness is not None
        assert check_witness(_fresh(p), fast.witness).passed


@pytest.mark.parametrize("n, m", [(10, 1), (30, 2)])
def test_ni_plants_are_judged_on_the_same_samples(n: int, m: int,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    # the modal pass is reused by the sweep: an NI plant sees the very same evaluations
    p = random_ni_plant(n, m, rng=7, condition=1e2)
    fast = definition_test(_fresh(p))
    full = _plain(p, monkeypatch)
    assert fast.is_ni is full.is_ni
    assert fast.n_evaluations == full.n_evaluations
    # (the modal response of a frequency may be summed in another order in another batch)
    assert fast.min_eig == pytest.approx(full.min_eig, rel=1e-9, abs=1e-15)
    assert fast.omega_min == pytest.approx(full.omega_min, rel=1e-12)


def test_a_clear_violation_needs_no_minimizer(monkeypatch: pytest.MonkeyPatch) -> None:
    p, _ = random_non_ni_plant(20, 1, rng=3, condition=1e2, reason="negative_residue")

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the minimizer ran")

    monkeypatch.setattr(scipy.optimize, "minimize_scalar", refuse)
    res = definition_test(_fresh(p))
    assert res.is_ni is False and res.witness is not None
    assert check_witness(_fresh(p), res.witness).passed


@pytest.mark.parametrize("m", [1, 2])
@pytest.mark.parametrize("cond", [1e2, 1e6])
def test_verified_gain_bound_holds_for_the_exact_data(m: int, cond: float) -> None:
    n = max(_GAIN_VERIFIED_MIN, 30)
    p = random_ni_plant(n, m, rng=11, condition=cond)
    exact = exact_dc_gain_norm(p.A, p.B, p.C, p.D)  # Frobenius norm >= 2-norm
    if exact == 0.0:
        pytest.skip("the stored A is singular: no G(0) to bound")
    g = _gain_scale(_fresh(p))
    assert g >= exact * (1 - 8 * EPS)  # exact_dc_gain_norm rounds its sqrt in floats
    # and tight, so the witness floors are not raised by it
    assert g <= max(exact, float(np.linalg.norm(p.D, 2))) * (1 + 1e-6)


def test_a_reduced_witness_the_given_data_do_not_share_is_refined() -> None:
    # non-normal coordinates (tests/attacks_round2.py): the first violation the checker proves
    # for the numerically reduced realization sits at its pole's frequency, where the given
    # data's j(G - G^*) is positive; the minimizer's deepest point is a violation for both
    import attacks_round2 as ar
    import oracle_exact as ox

    from nicert import Status, certify

    p, hints = ar.nonnormal(376628987, 7.0)
    best, _w, absc = ox.worst_violation(p.A, p.B, p.C, p.D, hints)
    # the oracle's own samples, and the point below its mode (where nicert's witness was
    # found when this case was built)
    deep = ox.relative_phi_min(p.A, p.B, p.C, p.D, 0.729683207)
    if not (best < -1e-8 or absc > 0 or deep < -1e-8):
        pytest.skip("the stored data show no violation to the exact oracle")
    cert = certify(p)
    assert cert.status is not Status.NI
    if cert.status is Status.INCONCLUSIVE and "reduced realization" not in cert.message:
        pytest.skip(f"not the case this test is about here: {cert.message}")
    assert cert.status is Status.NOT_NI and cert.witness is not None
    assert check_witness(_fresh(p), cert.witness).passed
