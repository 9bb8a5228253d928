"""``enforce_ni`` on the stored cases of issue 24, judged by the oracle on the stored bits.

Each case's verdict (not NI) comes from the 50-digit oracle on the stored matrices
(``tests/data/repair_cases.npz``, recipe ``repair_cases`` in ``tests/stored.py``); a stored
case the oracle finds NI is skipped with the reason. The repaired plant must be ``ni`` by
``certify`` with ``verify()`` passing; its change bound must be at least ``||dG(jw)||_2``
evaluated by the oracle (``G_new - G`` of the stored floats, 40 digits) on a grid of the
frequencies where the float change is largest and around every pole; and it must be within
2x of the violation size measured by the oracle.
"""

from __future__ import annotations

from collections.abc import Callable

import mpmath
import numpy as np
import oracle  # tests/oracle.py
import pytest
import stored  # tests/stored.py

from nicert import NICertificate, Plant, Repair, Status, certify
from nicert.ni.repair import enforce_ni
from nicert.ni.violation import sample_grid

DPS = 40


def _case(name: str) -> Plant:
    return stored.plant("repair_cases", name)


def _oracle_G(p: Plant, w: float) -> np.ndarray:
    G = oracle.freqresp(p.A, p.B, p.C, p.D, w, DPS)
    return np.array([[complex(G[i, j]) for j in range(G.cols)] for i in range(G.rows)])


def _oracle_dG(new: Plant, old: Plant, w: float) -> float:
    """``||G_new(jw) - G(jw)||_2`` with both responses in 40 digits (rounded once at the end)."""
    with mpmath.workdps(DPS):
        Gn = oracle.freqresp(new.A, new.B, new.C, new.D, w, DPS)
        Go = oracle.freqresp(old.A, old.B, old.C, old.D, w, DPS)
        d = np.array([[complex(Gn[i, j] - Go[i, j]) for j in range(Gn.cols)]
                      for i in range(Gn.rows)])
    return float(np.linalg.norm(d, 2))


def _skew_block_dG(new: Plant, old: Plant, w: float) -> float:
    """The same for a skew-corrected plant, from its correction block alone (exact algebra).

    ``new`` is ``blkdiag(old, K)`` with ``old``'s ``A, B, C`` unchanged (asserted), so
    ``G_new - G = (D_new - D) + C_K (jw - A_K)^-1 B_K``, which the oracle evaluates.
    """
    n = old.n_states
    np.testing.assert_array_equal(new.A[:n, :n], old.A)
    np.testing.assert_array_equal(new.A[:n, n:], 0.0)
    np.testing.assert_array_equal(new.A[n:, :n], 0.0)
    np.testing.assert_array_equal(new.B[:n], old.B)
    np.testing.assert_array_equal(new.C[:, :n], old.C)
    K = Plant(new.A[n:, n:], new.B[n:], new.C[:, n:], new.D - old.D)
    return float(np.linalg.norm(_oracle_G(K, w), 2))


def _check_bound(rep: Repair, p: Plant, dG: Callable[[float], float], k: int = 8,
                 at_zero: bool = True) -> float:
    """The bound is >= the oracle's ||dG|| at the k worst float frequencies (and at 0)."""
    assert rep.plant is not None and rep.change is not None
    # dense at the poles of both (a dropped mode's change peaks at its pole)
    w = np.union1d(sample_grid(rep.plant, points=200, per_pole=5),
                   sample_grid(p, points=200, per_pole=5))
    d = np.linalg.norm(rep.plant.freqresp(w) - p.freqresp(w), 2, axis=(1, 2))
    pts = set(w[np.argsort(d)[-k:]].tolist()) | ({0.0} if at_zero else {float(w[0])})
    worst = max(dG(float(x)) for x in sorted(pts))
    assert rep.change.bound * rep.change.scale + rep.change.modal_error * rep.change.scale \
        >= worst * (1 - 1e-12)
    return worst


def _repaired(rep: Repair, check_ni: Callable[[NICertificate], None]) -> None:
    assert rep.status == "repaired", (rep.reason, rep.report)
    assert rep.plant is not None and rep.certificate is not None and rep.change is not None
    check_ni(rep.certificate)  # status ni, verify() passes, independent residuals
    again = certify(rep.plant)  # the repaired plant as a user would load it
    assert again.status is Status.NI and again.verify().passed


@pytest.mark.parametrize("name", ["asym-1e-8", "asym-1e-7", "asym-1e-6", "asym3-1e-7"])
def test_dc_gain_asymmetry_within_2x(name: str, check_ni: Callable[[NICertificate], None]
                                     ) -> None:
    p = _case(name)
    G0 = _oracle_G(p, 0.0).real
    skew = float(np.linalg.norm(0.5 * (G0 - G0.T), 2))
    if not skew > 0:
        pytest.skip(f"{name}: the oracle finds G(0) symmetric on this data")
    rep = enforce_ni(p)
    if rep.status == "unchanged":
        pytest.skip(f"{name}: certified ni as given (within the checker's tolerances)")
    _repaired(rep, check_ni)
    assert rep.plant is not None and rep.change is not None
    assert rep.change.method == "skew correction"
    _check_bound(rep, p, lambda x: _skew_block_dG(rep.plant, p, x))  # type: ignore[arg-type]
    # any NI model differs from G(0) by >= ||skew G(0)|| (the oracle's): within 2x of it
    assert rep.change.value * rep.change.scale <= 2.0 * skew
    assert rep.change.ratio <= 2.0


def test_dc_gain_asymmetry_at_the_tolerance_level(check_ni: Callable[[NICertificate], None]
                                                  ) -> None:
    p = _case("asym-1e-9")
    G0 = _oracle_G(p, 0.0).real
    assert float(np.linalg.norm(G0 - G0.T, 2)) > 0  # the exact data are not NI
    rep = enforce_ni(p)
    assert rep.ok
    assert rep.certificate is not None
    check_ni(rep.certificate)


def _oracle_floor(p: Plant) -> float:
    """``max -lambda_min(j(G - G^*)) / 2`` by the oracle at the float worst frequencies."""
    w = sample_grid(p, points=400, per_pole=41)
    G = p.freqresp(w)
    H = 1j * (G - np.conj(np.transpose(G, (0, 2, 1))))
    lam = np.linalg.eigvalsh(0.5 * (H + np.conj(np.transpose(H, (0, 2, 1)))))[:, 0]
    best = 0.0
    for x in w[np.argsort(lam)[:3]]:
        lo, _ = oracle.phi_min(p.A, p.B, p.C, p.D, float(x), DPS)
        best = max(best, -lo / 2)
    return best


@pytest.mark.parametrize("name", ["negres-1e-4", "integrated-23"])
def test_frequency_violations_within_2x(name: str, check_ni: Callable[[NICertificate], None]
                                        ) -> None:
    p = _case(name)
    rep0 = certify(p)
    floor = _oracle_floor(p)
    if not floor > 0:
        pytest.skip(f"{name}: the oracle finds no violation at the float worst frequencies")
    assert rep0.status is not Status.NI
    rep = enforce_ni(p)
    _repaired(rep, check_ni)
    assert rep.plant is not None and rep.change is not None
    worst = _check_bound(rep, p, lambda x: _oracle_dG(rep.plant, p, x),  # type: ignore[arg-type]
                         k=5, at_zero=False)  # the integrated realization is singular at 0
    # any NI model changes G by >= the violation (the oracle's, a lower bound of the true one)
    assert worst >= floor * (1 - 1e-6)
    assert rep.change.value * rep.change.scale <= 2.0 * floor


def _integrated_G(p: Plant, w: float) -> np.ndarray:
    """``G(jw)`` of an integrated structure ``[[A, 0], [Cv, 0]]``, ``[B; 0]``, ``[0, I]`` with
    ``A`` block diagonal in 2 x 2 blocks (asserted), in 40 digits: ``G = Cv (jw - A)^-1 B / jw``
    block by block (exact algebra on the stored floats)."""
    m = p.n_io
    n = p.n_states - m
    A, B, C = p.A, p.B, p.C
    np.testing.assert_array_equal(A[:, n:], 0.0)
    np.testing.assert_array_equal(B[n:], 0.0)
    np.testing.assert_array_equal(C, np.hstack([np.zeros((m, n)), np.eye(m)]))
    np.testing.assert_array_equal(p.D, 0.0)
    blocks = np.kron(np.eye(n // 2), np.ones((2, 2)))
    np.testing.assert_array_equal(A[:n, :n] * (1 - blocks), 0.0)
    Cv = A[n:, :n]
    with mpmath.workdps(DPS):
        s = mpmath.mpc(0, w)
        G = [[mpmath.mpc(0)] * m for _ in range(m)]
        for k in range(0, n, 2):
            a, b, c, d = (mpmath.mpf(float(x)) for x in A[k:k + 2, k:k + 2].ravel())
            det = (s - a) * (s - d) - b * c
            inv = [[(s - d) / det, b / det], [c / det, (s - a) / det]]
            for i in range(m):
                for j in range(m):
                    G[i][j] += sum(mpmath.mpf(float(Cv[i, k + r])) * inv[r][q]
                                   * mpmath.mpf(float(B[k + q, j]))
                                   for r in range(2) for q in range(2))
        return np.array([[complex(G[i][j] / s) for j in range(m)] for i in range(m)])


def test_integrated_269_states(check_ni: Callable[[NICertificate], None]) -> None:
    p = _case("integrated-269")
    cert = certify(p)
    assert cert.status is Status.NOT_NI and cert.witness is not None
    # the oracle: j(G - G^*) has a negative eigenvalue at the witness frequency
    G = _integrated_G(p, float(cert.witness.omega))
    assert float(np.linalg.eigvalsh(1j * (G - G.conj().T))[0]) < 0
    rep = enforce_ni(p)
    _repaired(rep, check_ni)
    assert rep.change is not None and rep.change.value <= 0.1
    assert rep.change.floor > 0 and rep.change.ratio >= 1.0
    assert rep.plant is not None
    # the bound against the oracle at the frequencies where the float change is largest
    wq = np.linspace(1.2, 1.35, 301)
    d = np.linalg.norm(rep.plant.freqresp(wq) - p.freqresp(wq), 2, axis=(1, 2))
    for x in wq[np.argsort(d)[-3:]]:
        dG = rep.plant.freqresp(np.array([x]))[0] - _integrated_G(p, float(x))
        assert rep.change.value * rep.change.scale >= float(np.linalg.norm(dG, 2)) * (1 - 1e-9)


def test_masked_violation_is_said_to_be_maybe_ni(check_ni: Callable[[NICertificate], None]
                                                 ) -> None:
    # neighbours mask the negative residue: no violation on a fine grid, certify inconclusive
    p = _case("integrated-269-masked")
    rep = enforce_ni(p)
    if rep.status == "unchanged":
        pytest.skip("certified ni as given on this machine")
    _repaired(rep, check_ni)
    assert any("may well be NI" in line for line in rep.report), rep.report


def test_far_from_ni_is_refused_with_the_reason() -> None:
    p = _case("far-0.5")
    lam, _ = oracle.phi_min(p.A, p.B, p.C, p.D, 5.0, DPS)
    assert lam < 0  # the oracle: not NI at the second resonance
    rep = enforce_ni(p)
    assert rep.status == "refused" and rep.plant is None and not rep.ok
    assert "far from NI" in rep.reason and rep.change is not None and rep.change.value > 0.1


@pytest.mark.parametrize("name, band", [("negres-1e-4", (0.01, 0.5)),
                                        ("integrated-23", (0.5, 3.0))])
def test_band_keeps_the_model_closest_there(name: str, band: tuple[float, float],
                                            check_ni: Callable[[NICertificate], None]) -> None:
    p = _case(name)
    free = enforce_ni(p)
    inb = enforce_ni(p, band=band)
    _repaired(free, check_ni)
    _repaired(inb, check_ni)
    assert inb.change is not None and inb.change.in_band is not None
    assert inb.change.band == band and inb.change.value <= 0.1
    wb = np.geomspace(band[0], band[1], 4)
    assert free.plant is not None and inb.plant is not None
    d_free = max(_oracle_dG(free.plant, p, float(x)) for x in wb)
    d_band = max(_oracle_dG(inb.plant, p, float(x)) for x in wb)
    assert d_band < d_free  # closer in the band than the repair without one
    assert inb.change.in_band * inb.change.scale >= d_band * (1 - 1e-12)
