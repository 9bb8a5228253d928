"""Red-team pass on the merged round-2 defences (issue 21): classes the round-2 suite lacks.

Every expected verdict comes from an oracle on the stored data (mpmath at 40 digits), never
from what the generator meant to build.

* Stored sampled matrices of a ZOH file edited while ``ts``, the plant and ``P`` stay: the
  check "sampled plant = ZOH(plant, ts)" used ``64 (n+m) eps (1 + ||An T||_1)``, inflated
  5e7-fold by a 1e8 rad/s lag at ``ts = 0.5`` (the same inflation as defect 4, in the
  sampling check), and accepted a slow block off by 1e-6 -- decoupled or in coordinates that
  couple the lag to the slow mode.
* Nearly defective modes beside a fast lag: the per-mode equality rows of ``check_lemma`` are
  nearly parallel for two modes 1e-6 apart, so a residual along the direction that tells
  them apart was seen by no row, while the lag diluted the whole-``B`` test: ``Y`` accepted
  with a hidden relative violation of 1.6e-5 (exact rational oracle) at ``equality = 1e-9``.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path

import mpmath
import numpy as np
import pytest

import nicert
from nicert import Plant, Status, ZOHCertificate, certify_zoh
from nicert.cli import main


def _lag_plant(coupled: bool) -> Plant:
    """A slow mode (2 rad/s, damping 0.05) beside a 1e8 rad/s lag, decoupled or mixed."""
    w, z = 2.0, 0.05
    A = np.array([[0.0, 1.0, 0.0], [-w * w, -2 * z * w, 0.0], [0.0, 0.0, -1e8]])
    B = np.array([[0.0], [1.0], [1e4]])
    C = np.array([[1.0, 0.0, 1e4]])
    if not coupled:
        return Plant(A, B, C)
    T = np.array([[1.0, 0.3, 0.0], [0.0, 1.0, 0.2], [0.1, 0.0, 1.0]])
    Ti = np.linalg.inv(T)
    return Plant(T @ A @ Ti, T @ B, C @ Ti)


def _exact_sampling(plant: Plant, ts: float) -> np.ndarray:
    """``[A_d, B_d]`` of the stored floats, ``expm([[A, B], [0, 0]] ts)`` at 40 digits."""
    n, m = plant.n_states, plant.n_io
    with mpmath.workdps(40):
        X = mpmath.zeros(n + m, n + m)
        for i in range(n):
            for j in range(n):
                X[i, j] = mpmath.mpf(float(plant.A[i, j])) * mpmath.mpf(ts)
            for j in range(m):
                X[i, n + j] = mpmath.mpf(float(plant.B[i, j])) * mpmath.mpf(ts)
        E = mpmath.expm(X)
        return np.array([[float(E[i, j]) for j in range(n + m)] for i in range(n)])


@pytest.mark.parametrize("coupled", [False, True], ids=["decoupled-lag", "coupled-lag"])
def test_an_edited_stored_sampling_is_refused_beside_a_fast_lag(
        coupled: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ts = 0.5
    plant = _lag_plant(coupled)
    cert = nicert.certify(plant)
    if not cert.is_ni or cert.plant.n_states != 3:
        pytest.skip(f"the plant did not certify as a 3-state ni ({cert.status})")
    zc = certify_zoh(cert.plant, ts, certificate=cert)
    if not zc.is_zoh_ni:
        pytest.skip(f"no honest ZOH certificate for this draw: {zc.message}")
    assert zc.verify().passed  # the honest file passes
    d = zc.to_dict()
    Ad = np.array(d["A_d"])
    Ad[0, 0] *= 1 + 1e-6
    d["A_d"] = Ad.tolist()
    # the oracle: the edited A_d is not the ZOH sampling of the stored plant at ts
    ex = _exact_sampling(cert.plant, ts)
    stored = np.hstack([Ad, np.array(d["B_d"])])
    off = float(np.abs(stored - ex).sum(axis=0).max()) / float(np.abs(ex).sum(axis=0).max())
    if not off > 1e-8:
        pytest.skip(f"the edit is within 1e-8 of the exact sampling ({off:.2e})")
    forged = ZOHCertificate.from_dict(copy.deepcopy(d))
    rep = forged.verify()
    assert not rep.passed, f"stored A_d off by {off:.2e} of the exact sampling accepted"
    assert "sampled plant = ZOH(plant, ts)" in {c.name for c in rep.failures()}
    path = tmp_path / "forged.json"
    path.write_text(forged.to_json())
    assert main(["verify", str(path)]) == 1
    capsys.readouterr()


# ------------------------------------------------------------- nearly defective modes
def _near_defective(eps: float, r: float, mixed: bool) -> tuple[Plant, np.ndarray]:
    """``1 / ((s + 1)(s + 1 + eps))`` as an upper-triangular pair, a 1e8 rad/s lag of DC gain
    0.01, the first row of ``B`` (0 in the NI plant) set to ``r``, and the exact ``Y`` of the
    NI plant: ``[[y, y], [y, (2 + eps) y]]``, ``y = 1 / (1 + eps)``, and ``1 / p`` for the
    lag. The two left eigenvectors are nearly parallel (``1 - cos = O(eps^2)``): a residual
    along ``e_1`` is almost invisible to each, yet moves ``G`` by ``r / (s + 1)``; the lag's
    ``||S B|| = 1e7`` dilutes the whole-``B`` test. ``mixed``: the lag coupled into the
    pair by a change of coordinates (one block)."""
    p, g = 1e8, 1e6
    A = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0 - eps, 0.0], [0.0, 0.0, -p]])
    B = np.array([[r], [1.0], [np.sqrt(g)]])
    C = np.array([[1.0, 0.0, np.sqrt(g)]])
    y = 1.0 / (1.0 + eps)
    Y = np.array([[y, y, 0.0], [y, (2.0 + eps) * y, 0.0], [0.0, 0.0, 1.0 / p]])
    if not mixed:
        return Plant(A, B, C), Y
    T = np.array([[1.0, 0.0, 1e-4], [0.0, 1.0, 0.0], [1e-4, 0.0, 1.0]])
    Ti = np.linalg.inv(T)
    return Plant(T @ A @ Ti, T @ B, C @ Ti), T @ Y @ T.T


def _oracle_worst(plant: Plant) -> tuple[float, float]:
    """Most negative relative lambda_min of the stored data on a log grid (exact rationals)."""
    import oracle_exact as ox

    D = np.zeros((1, 1))
    floor = ox.exact_dc_gain_norm(plant.A, plant.B, plant.C, D)
    return min((ox.relative_phi_min(plant.A, plant.B, plant.C, D, float(w), floor), float(w))
               for w in np.logspace(0, 4, 17))


@pytest.mark.parametrize("mixed", [False, True], ids=["decoupled-lag", "mixed-lag"])
@pytest.mark.parametrize("r", [-1e-4, -1e-3])
def test_nearly_defective_modes_do_not_hide_a_residual(r: float, mixed: bool) -> None:
    from nicert.ni.check import check_lemma

    honest, Yh = _near_defective(1e-6, 0.0, mixed)
    assert check_lemma(honest, Yh).report.passed  # the exact Y of the NI plant, rounded
    plant, Y = _near_defective(1e-6, r, mixed)
    worst, where = _oracle_worst(plant)
    if not worst < -1e-7:
        pytest.skip(f"the oracle finds no violation above 1e-7 ({worst:.2e} at {where:.3g})")
    rep = check_lemma(plant, Y).report
    assert not rep.passed, (f"check_lemma accepted a Y that leaves a relative violation "
                            f"{worst:.2e} at w = {where:.3g} (equality 1e-9)")
    assert "B + AYC^T = 0" in {c.name for c in rep.failures()}


# ------------------------------------------------- ZOH margin in non-normal coordinates
def test_zoh_margin_does_not_depend_on_the_coordinates(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import round2_forgery as rf

    from nicert import check_zoh

    seed, ts = 20261533, 0.5
    r = rf.zoh_forgery(seed, ts)
    if r is None:
        pytest.skip("the oracle does not confirm the forgery in modal coordinates")
    f, P = r
    assert not check_zoh(Plant(f.A, f.B, f.C), ts, P).report.passed  # refused as given
    n = f.A.shape[0]
    i, j, k = np.random.default_rng(seed).choice(n, 3, replace=False)
    T = np.eye(n)
    T[i, j], T[j, k] = 1e3, -(10 ** 1.5)
    Ti = np.linalg.inv(T)
    q = Plant(T @ f.A @ Ti, T @ f.B, f.C @ Ti)
    Pq = Ti.T @ P @ Ti
    Pq = 0.5 * (Pq + Pq.T)
    rel, _ = rf.oracle_zoh(q.A, q.B, q.C, Pq, ts)
    if not rel > 0:
        pytest.skip("the oracle finds M of the stored data negative semidefinite")
    # M of the stored data has a positive eigenvalue (oracle), and the same storage is
    # refused at 1e9 times the margin in modal coordinates: it must be refused here too
    chk = check_zoh(q, ts, Pq)
    assert not chk.report.passed
    assert "ZOH-NI: M <= 0" in {c.name for c in chk.report.failures()}
    # and as a file: `nicert verify` refuses it
    from nicert import ZohStatus, discretize

    sp = discretize(q, ts)
    forged = ZOHCertificate(status=ZohStatus.ZOH_NI, plant=q, ts=ts, A_d=sp.A_d, B_d=sp.B_d,
                            P=Pq, route="forged")
    path = tmp_path / "forged.json"
    path.write_text(forged.to_json())
    assert main(["verify", str(path)]) == 1
    capsys.readouterr()


@pytest.mark.parametrize("ts", [1e-6, 1e-5, 1e-3])
def test_an_honest_zoh_file_in_non_normal_coordinates_still_verifies(
        mems_cert: nicert.NICertificate, ts: float) -> None:
    from nicert import check_zoh

    z = certify_zoh(mems_cert.plant, ts, certificate=mems_cert, sdp=False)
    assert z.is_zoh_ni and z.P is not None
    T = np.array([[1.0, 1e3], [0.0, 1.0]])
    Ti = np.linalg.inv(T)
    p = z.plant
    Pq = Ti.T @ z.P @ Ti
    # the storage-coordinate test judges the same storage, not the coordinates it is written in
    chk = check_zoh(Plant(T @ p.A @ Ti, T @ p.B, p.C @ Ti), ts, 0.5 * (Pq + Pq.T))
    assert chk.report.passed, chk.report.failures()


# ------------------------------------------------ a violation the crossing search does not see
def _nonnormal_miss() -> Plant:
    """``attacks_round2.nonnormal(376628987, 7.0)`` as stored on the default kernel here
    (its float bits in ``tests/data/nonnormal_miss.npz``: the generator rounds by the BLAS)."""
    d = np.load(Path(__file__).parent / "data" / "nonnormal_miss.npz")
    return Plant(d["A"], d["B"], d["C"], d["D"])


def test_a_missed_violation_band_is_never_ni() -> None:
    """The lemma check is the first confirmation: no Y passes for this plant, so the missed
    band (next test) costs a witness, not soundness."""
    p = _nonnormal_miss()
    assert nicert.check_witness(p, nicert.Witness("frequency", "probe", omega=0.7297)).passed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert nicert.certify(p).status is not Status.NI


def test_definition_test_sees_the_band_that_check_witness_proves() -> None:
    """In these non-normal coordinates (eigenvectors of condition 7e10) the crossing search
    does not find the band's crossings; the band lies 270 to 23000 half-bandwidths below a
    resonance of damping ratio 1.7e-7. The far resonance offsets
    (:data:`nicert.ni.poles.RESONANCE_FAR_OFFSETS`) sample it: a witness, not
    'NI within tolerance' (which it was while the offsets stopped at 64 half-bandwidths)."""
    from nicert.ni.definition import definition_test

    p = _nonnormal_miss()
    res = definition_test(p)
    assert res.is_ni is False
    assert res.witness is not None and res.witness.kind == "frequency"
    assert nicert.check_witness(p, res.witness).passed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cert = nicert.certify(p)
    assert cert.status is Status.NOT_NI
    omega = None if cert.witness is None else cert.witness.omega
    assert omega is not None and 0.7274 < omega < 0.7303
