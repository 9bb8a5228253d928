"""``nicert.enforce_ni`` / ``nicert repair``: nearest NI model, certified, change bounded."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import oracle  # tests/oracle.py
import pytest

import nicert
from nicert import NICertificate, Plant, Status
from nicert.cli import main
from nicert.ni.repair import enforce_ni


def modes(ws: list[float], zs: list[float], bs: np.ndarray, cs: np.ndarray) -> Plant:
    """``sum c_k b_k^T / (s^2 + 2 z_k w_k s + w_k^2)`` in pairs ``(q_k, v_k)``."""
    k, m = bs.shape
    A = np.zeros((2 * k, 2 * k))
    B = np.zeros((2 * k, m))
    C = np.zeros((m, 2 * k))
    for i, (w, z) in enumerate(zip(ws, zs, strict=True)):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-w * w, -2 * z * w]]
        B[2 * i + 1] = bs[i]
        C[:, 2 * i] = cs[i]
    return Plant(A, B, C)


def asymmetric(eps: float) -> Plant:
    """A 2x2 modal NI plant whose sensors read (1 + eps, 1 - eps): G(0) asymmetric by ~eps."""
    vs = np.random.default_rng(0).standard_normal((3, 2))
    return modes([1.0, 3.0, 7.0], [0.01, 0.02, 0.05], vs, vs * (1 + eps * np.array([1.0, -1.0])))


def asymmetric3(eps: float) -> Plant:
    """3x3, 4 modes, sensors read (1 + eps, 1 - eps, 1 + eps / 2): skew parts in 3 directions."""
    vs = np.random.default_rng(3).standard_normal((4, 3))
    return modes([1.0, 2.0, 4.5, 9.0], [0.01, 0.02, 0.01, 0.05], vs,
                 vs * (1 + eps * np.array([1.0, -1.0, 0.5])))


def negative_residue(eta: float) -> Plant:
    """SISO: ``1 / (s^2 + 0.02 s + 1) - eta / (s^2 + 0.01 s + 25)``, in pairs ``(q, v)``."""
    return modes([1.0, 5.0], [0.01, 0.001], np.ones((2, 1)), np.array([[1.0], [-eta]]))


def _g0(p: Plant) -> np.ndarray:
    G = oracle.freqresp(p.A, p.B, p.C, p.D, 0.0, 50)
    return np.array([[float(G[i, j].real) for j in range(p.n_io)] for i in range(p.n_io)])


def _check_repaired(rep: nicert.Repair, check_ni: Callable[[NICertificate], None]) -> None:
    assert rep.status == "repaired", rep.reason
    assert rep.plant is not None and rep.certificate is not None and rep.change is not None
    check_ni(rep.certificate)
    assert rep.certificate.plant is rep.plant or rep.certificate.reduced_from is not None
    # the bound (edit bound + sampled modal error) is never below the sampled change
    assert rep.change.bound + rep.change.modal_error >= rep.change.sampled * (1 - 1e-9)


@pytest.mark.parametrize("eps", [1e-9, 1e-8, 1e-7, 1e-6])
def test_dc_gain_asymmetry(eps: float, check_ni: Callable[[NICertificate], None]) -> None:
    p = asymmetric(eps)
    G0 = _g0(p)
    skew = float(np.linalg.norm(G0 - G0.T, 2)) / 2
    assert skew > 0  # the oracle: G(0) is not symmetric, so the exact plant is not NI
    rep = enforce_ni(p)
    if rep.status == "unchanged":  # within the checker's stated tolerances already
        check_ni(rep.certificate)
        return
    _check_repaired(rep, check_ni)
    # any NI model has a symmetric G(0): it differs from G(0) by at least ||skew G(0)||
    grid = nicert.ni.violation.sample_grid(p)
    gscale = float(np.max(np.linalg.norm(p.freqresp(grid), 2, axis=(1, 2))))
    assert rep.change.value * gscale >= 0.999 * skew
    assert rep.change.value < 10 * eps


def test_negative_residue(check_ni: Callable[[NICertificate], None]) -> None:
    p = modes([1.0, 5.0], [0.01, 0.001], np.ones((2, 1)), np.array([[1.0], [-1e-4]]))
    g = complex(oracle.freqresp(p.A, p.B, p.C, p.D, 5.0, 50)[0, 0])
    assert g.imag > 0  # the oracle: Im G(5j) > 0, not NI
    cert = nicert.certify(p)
    assert cert.status is Status.NOT_NI and cert.violation is not None
    rep = enforce_ni(p)
    _check_repaired(rep, check_ni)
    assert rep.change.value <= 2 * cert.violation.relative  # near the smallest possible


def integrated_modal(eta: float, k: int = 10) -> Plant:
    """3x3 velocity-output modal structure integrated to position (appended integrators).

    Mode 5's velocity sensor reads ``-eta`` times its actuator: a negative residue.
    """
    rng = np.random.default_rng(7)
    m = 3
    ws = np.linspace(1.0, 10.0, k)
    zs = np.full(k, 0.01)
    zs[4] = 0.005
    bs = rng.standard_normal((k, m))
    cs = bs.copy()
    cs[4] *= -eta
    n = 2 * k
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    Cv = np.zeros((m, n))
    for i in range(k):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-ws[i] ** 2, -2 * zs[i] * ws[i]]]
        B[2 * i + 1] = bs[i]
        Cv[:, 2 * i + 1] = cs[i]  # velocity output
    Af = np.block([[A, np.zeros((n, m))], [Cv, np.zeros((m, m))]])
    Bf = np.vstack([B, np.zeros((m, m))])
    Cf = np.hstack([np.zeros((m, n)), np.eye(m)])
    return Plant(Af, Bf, Cf)


def test_integrated_velocity_structure(check_ni: Callable[[NICertificate], None]) -> None:
    p = integrated_modal(0.01)
    cert = nicert.certify(p)
    assert cert.status is Status.NOT_NI, cert.message
    w = cert.witness
    if w.kind == "frequency":  # the oracle at the witness frequency, 50 digits
        lam, _ = oracle.phi_min(p.A, p.B, p.C, p.D, float(w.omega), 50)
        assert lam < 0
    v = cert.violation
    assert v is not None and 1e-4 < v.relative < 1e-2  # about 0.1 % of the peak gain
    rep = enforce_ni(p)
    _check_repaired(rep, check_ni)
    assert rep.plant.n_states < p.n_states  # integrators and the bad mode are gone
    assert rep.change.value <= 2 * v.relative


def test_far_from_ni_is_refused() -> None:
    p = modes([1.0, 5.0], [0.01, 0.001], np.ones((2, 1)), np.array([[1.0], [-0.5]]))
    rep = enforce_ni(p)
    assert rep.status == "refused" and rep.plant is None and not rep.ok
    assert "far from NI" in rep.reason and rep.change is not None and rep.change.value > 0.1


def test_unstable_plant_is_refused_with_the_reason() -> None:
    p = Plant([[0.5]], [[1.0]], [[1.0]])
    rep = enforce_ni(p)
    assert rep.status == "refused" and "Re p >= 0" in rep.reason


def test_ni_plant_is_unchanged(mems: Plant) -> None:
    rep = enforce_ni(mems)
    assert rep.status == "unchanged" and rep.plant is mems and rep.change.value == 0.0


def test_bad_arguments() -> None:
    p = asymmetric(1e-6)
    with pytest.raises(nicert.ParameterError, match="'band'"):
        enforce_ni(p, band=(2.0, 1.0))
    with pytest.raises(nicert.ParameterError, match="'max_change'"):
        enforce_ni(p, max_change=0.0)
    with pytest.raises(TypeError, match="'plant'"):
        enforce_ni("plant.json")  # type: ignore[arg-type]


def test_cli_repair(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "p.json"
    asymmetric(1e-6).save(src)
    out = tmp_path / "fixed.json"
    assert main(["repair", str(src), "--out", str(out)]) == 0
    assert "repaired" in capsys.readouterr().out
    fixed = nicert.certify(Plant.from_file(out))
    assert fixed.status is Status.NI and fixed.verify().passed
    far = tmp_path / "far.json"
    modes([1.0, 5.0], [0.01, 0.001], np.ones((2, 1)), np.array([[1.0], [-0.5]])).save(far)
    assert main(["repair", str(far), "--out", str(tmp_path / "no.json")]) == 1
    assert not (tmp_path / "no.json").exists()
    assert main(["repair", str(tmp_path / "missing.json")]) == 2


def test_feedthrough_asymmetry_and_lags(check_ni: Callable[[NICertificate], None]) -> None:
    # 2x2: two first-order lags with PSD residues, a symmetric D, then D made asymmetric
    L1, L2 = np.array([[1.0], [0.5]]), np.array([[0.2], [1.0]])
    A = np.diag([-1.0, -10.0])
    B = np.hstack([L1, L2]).T
    C = np.hstack([L1, L2])
    D = np.array([[0.3, 0.1], [0.1 + 1e-7, 0.2]])
    p = Plant(A, B, C, D)
    cert = nicert.certify(p)
    assert cert.status is Status.NOT_NI and cert.witness.kind == "feedthrough"
    rep = enforce_ni(p)
    _check_repaired(rep, check_ni)
    np.testing.assert_array_equal(rep.plant.D, rep.plant.D.T)
    assert rep.change.value <= 2 * cert.violation.size / (
        float(np.max(np.linalg.norm(p.freqresp(nicert.ni.violation.sample_grid(p)), 2,
                                    axis=(1, 2)))))


def test_cli_repair_band_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    src = tmp_path / "p.json"
    negative_residue(1e-4).save(src)
    out = tmp_path / "fixed.json"
    assert main(["repair", str(src), "--out", str(out), "--band", "0.01", "0.5", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    ch = res["change"]
    assert res["status"] == "repaired" and ch["band"] == [0.01, 0.5]
    assert 0 < ch["in_band"] <= ch["value"] and ch["ratio"] <= 2.0
    assert nicert.certify(Plant.from_file(out)).status is Status.NI
    assert main(["repair", str(src), "--band", "0.5", "0.01"]) == 2


def test_no_certified_candidate_fails_with_the_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    import nicert.ni.repair as repair_mod

    p = negative_residue(1e-4)
    real = repair_mod.certify
    calls: list[int] = []

    def given_only(plant: Plant) -> NICertificate:
        calls.append(plant.n_states)
        cert = real(plant)
        if len(calls) == 1:
            return cert  # the given plant's own verdict
        # every candidate: the checker's verdict on a plant it cannot prove (the given one)
        return real(p)

    monkeypatch.setattr(repair_mod, "certify", given_only)
    rep = enforce_ni(p)
    assert rep.status == "failed" and not rep.ok and rep.plant is None
    assert "no candidate was certified" in rep.reason and len(calls) >= 2
