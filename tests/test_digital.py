"""The sampled-data loop: exact propagation, W_k non-increasing [derived], the MEMS example."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

import nicert
from nicert import (
    DimensionError,
    DiscreteHIGS,
    FeedthroughError,
    NotSquareError,
    ParameterError,
    Plant,
    simulate_sampled,
)
from nicert.digital import digital_storage
from nicert.families import random_ni_plant

MEMS_X0 = [0.003, 0.024]
MEMS_KH = 0.4939
MEMS_WH = 1.1705e4


@pytest.mark.parametrize("rule", ["bimodal", "trimodal"])
@pytest.mark.parametrize("k_h", [MEMS_KH, 0.9])
def test_mems_100khz_converges_with_w_nonincreasing(mems: Plant,
                                                    mems_cert: nicert.NICertificate,
                                                    rule: str, k_h: float) -> None:
    tr = simulate_sampled(mems, DiscreteHIGS(k_h, MEMS_WH, 1e-5, rule=rule), MEMS_X0, 0.03,
                          certificate=mems_cert)
    assert tr.t.size == 3001 and tr.t[-1] == pytest.approx(0.03)
    chk = tr.storage_check
    assert chk is not None and tr.certified and chk.positive_definite
    assert chk.nonincreasing, chk
    assert chk.W_final < 1e-12 * chk.W0
    assert np.abs(tr.x[-1]).max() < 1e-9 * np.abs(tr.x[0]).max()
    assert tr.n_switches > 10


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("rule", ["bimodal", "trimodal"])
def test_w_nonincreasing_on_random_ni_plants(seed: int, rule: str) -> None:
    """[derived] W_k never increases beyond its rounding bound (SISO and banks)."""
    rng = np.random.default_rng(500 + seed)
    n = int(rng.integers(2, 9))
    m = 1 if seed < 6 else 2
    p = random_ni_plant(n, m, rng=rng, badly_scaled=seed % 4 == 1)
    cert = nicert.certify(p)
    assert cert.is_ni
    p = cert.plant
    assert cert.Y is not None
    g0 = p.C @ cert.Y @ p.C.T  # = G(0) (NI lemma); plant.dc_gain() is absolute-scaled
    # gains inside the admissible region, scaled by a random fraction
    k = rng.uniform(0.2, 1.0, m)
    lam = float(np.max(np.linalg.eigvalsh(np.sqrt(k)[:, None] * g0 * np.sqrt(k)[None, :])))
    k = k * rng.uniform(0.3, 0.95) / max(lam, 1e-300)
    wmax = float(np.max(np.abs(p.poles())))
    ts = float(rng.uniform(0.05, 2.0)) / wmax
    omega = k / ts * rng.uniform(0.01, 1.0, m)
    higs = DiscreteHIGS(k.tolist(), omega.tolist(), ts, rule=rule)
    x0 = rng.standard_normal(n) * np.sqrt(np.diag(cert.Y))  # natural scale of each state
    tr = simulate_sampled(p, higs, x0, 2000 * ts, certificate=cert, substeps=2)
    chk = tr.storage_check
    assert chk is not None and chk.positive_definite
    assert chk.nonincreasing, chk
    assert chk.W_final <= chk.W0


def test_w_nonincreasing_even_when_not_positive_definite(mems: Plant,
                                                          mems_cert: nicert.NICertificate
                                                          ) -> None:
    """k_h G(0) >= 1: W is not positive definite, yet the derived decrease still holds."""
    k = 1.2 / float(mems.dc_gain()[0, 0])
    tr = simulate_sampled(mems, DiscreteHIGS(k, MEMS_WH, 1e-5), MEMS_X0, 0.01,
                          certificate=mems_cert)
    assert tr.storage_check is not None
    assert not tr.certified and not tr.storage_check.positive_definite
    assert tr.storage_check.nonincreasing


@pytest.mark.parametrize("factor", [1.0, 1.0 + 1e-9, 1.5, 3.0],
                         ids=["kG0=1", "kG0=1+1e-9", "kG0=1.5", "kG0=3"])
def test_kh_g0_at_least_one_gives_p_not_pd(mems: Plant, mems_cert: nicert.NICertificate,
                                           factor: float) -> None:
    """[derived] W > 0 iff k_h G(0) < 1: at and above the bound P has an eigenvalue <= 0."""
    assert mems_cert.Y is not None
    k = factor / float(mems.dc_gain()[0, 0])
    Pw, pd, smin = digital_storage(mems_cert.Y, mems, DiscreteHIGS(k, 1.0, 1e-5))
    assert not pd and smin <= 1e-12
    ev = np.linalg.eigvalsh(Pw)
    # the Schur complement is the sign that matters; eigenvalues of P agree up to rounding
    assert ev[0] <= 1e-12 * ev[-1]
    # and just below the bound P is positive definite
    Pw2, pd2, _ = digital_storage(mems_cert.Y, mems, DiscreteHIGS(0.999 / factor * k, 1.0,
                                                                  1e-5))
    assert pd2 and np.linalg.eigvalsh(Pw2)[0] > 0


def test_bank_gain_outside_region_not_pd() -> None:
    p = random_ni_plant(4, 2, rng=np.random.default_rng(9))
    cert = nicert.certify(p)
    assert cert.is_ni and cert.Y is not None
    g0 = cert.plant.dc_gain()
    lam = float(np.max(np.linalg.eigvalsh(g0)))
    _, pd, _ = digital_storage(cert.Y, cert.plant, DiscreteHIGS([1.01 / lam] * 2, 1.0, 1e-5))
    assert not pd


def test_exact_propagation_and_intersample_state(mems: Plant) -> None:
    tr = simulate_sampled(mems, DiscreteHIGS(MEMS_KH, MEMS_WH, 1e-5), MEMS_X0, 1e-3,
                          substeps=4)
    assert tr.W is None and not tr.certified
    np.testing.assert_array_equal(tr.x_fine[::4], tr.x)
    # x(t_k + T/4) from an independent exponential of the augmented matrix
    k = 37
    E = sla.expm(np.block([[mems.A, mems.B], [np.zeros((1, 3))]]) * 2.5e-6)
    want = E[:2, :2] @ tr.x[k] + E[:2, 2:] @ tr.xh[k]
    np.testing.assert_allclose(tr.x_fine[4 * k + 1], want, rtol=1e-10,
                               atol=1e-13 * np.abs(want).max())
    np.testing.assert_array_equal(tr.u_fine[4 * k + 1], tr.xh[k])
    # e is the sampled output, u is held: the HIGS saw e_k = C x_k
    np.testing.assert_allclose(tr.e[:, 0], tr.x @ mems.C[0], rtol=0, atol=0)
    # switches are the samples where the mode changed
    changes = np.nonzero(np.diff(tr.mode[:, 0]))[0] + 1
    np.testing.assert_array_equal(tr.switch_times, tr.t[changes])


def test_rejects_bad_arguments(mems: Plant, mems_cert: nicert.NICertificate) -> None:
    h = DiscreteHIGS(MEMS_KH, MEMS_WH, 1e-5)
    with pytest.raises(DimensionError):
        simulate_sampled(mems, h, [1.0], 1e-3)
    with pytest.raises(ParameterError):
        simulate_sampled(mems, h, MEMS_X0, 1e-6)  # shorter than a sample
    with pytest.raises(ParameterError):
        simulate_sampled(mems, nicert.HIGS(MEMS_KH, MEMS_WH), MEMS_X0, 1e-3)  # type: ignore
    with pytest.raises(NotSquareError):
        simulate_sampled(mems, DiscreteHIGS([0.2, 0.2], MEMS_WH, 1e-5), MEMS_X0, 1e-3)
    with pytest.raises(FeedthroughError):
        simulate_sampled(Plant([[-1.0]], [[1.0]], [[1.0]], [[1.0]]), h, [1.0], 1e-3)
    other = nicert.certify(nicert.examples.mems_nanopositioner_tf())
    with pytest.raises(ParameterError, match="realization"):
        simulate_sampled(mems, h, MEMS_X0, 1e-3, certificate=other)
