"""Free-body NI (issue 24 part 2): ``certify(plant, free_body=True)`` against an exact oracle.

The plants are stored with their float bits (tests/stored.py, ``free_body``); the oracle
(tests/oracle_exact.py) judges the stored data independently of nicert: the principal part at
the origin by Faddeev-LeVerrier and power series in exact rationals, its eigenvalues at 60
digits, the poles at 80 digits, and ``lambda_min(j(G - G^*))`` from the exact ``G(j w)`` on a
grid. A grid finds violations, it proves none absent: so the oracle's "ni" is a cross-check of
the exact proofs, and an ``ni`` it contradicts is a soundness failure.
"""

from __future__ import annotations

import contextlib
import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import flint
import numpy as np
import pytest

import nicert
from nicert import Plant
from nicert.errors import CertificateFormatError, ParameterError
from nicert.ni.certificate import NICertificate, Status
from nicert.ni.check import Witness
from nicert.ni.origin import SplitProof, is_pd, is_psd, origin_part

sys.path.insert(0, str(Path(__file__).resolve().parent))
import oracle_exact as oe
import stored

#: What each stored case must give, and why (the oracle must agree wherever it is ni/not_ni).
EXPECTED = {
    "chain3": "ni",                    # free-free chain, undamped, double pole at 0
    "chain5_pow2_damped": "ni",        # masses powers of two, damping 2^-10 K: exact data
    "chain6_random": "ni",             # random masses: A nonsingular by rounding, K~ > 0
    "chain4_random_damped": "not_ni",  # rounding put a pole at +4.7e-19 + 1.1e-8j
    "modal_rigid": "ni",               # 1/s^2 + two damped modes, modal pairs
    "modal_damped_rigid": "ni",        # 2/(s (s + 3)) + a damped mode
    "double_negative": "not_ni",       # -1/s^2: lim s^2 G = -1
    "integrator_negative": "not_ni",   # -1/(s (s + 5)): R1 < 0
    "modal_rigid_bad_mode": "not_ni",  # 1/s^2 - 1/(s^2 + 0.3 s + 9): not NI at w > 0
    "mimo_sym": "ni",                  # R / s^2 with R symmetric PD
    "mimo_asym": "not_ni",             # R / s^2 with R not symmetric
    "mimo_edge_psd": "ni",             # R = [[1, 1], [1, 1 + 2^-40]]: PD by 2^-40
    "mimo_edge_indef": "not_ni",       # R = [[1, 1], [1, 1 - 2^-40]]: indefinite by 2^-40
    "triple": "not_ni",                # 1/s^3
    "rigid_plus_lag": "not_ni",        # 1/s^2 - 1/(s + 1): not NI at w > 0
    "rigid_plus_ni_lag": "ni",         # split: 1/s^2 + 1/(s + 1)
    "integrator_plus_ni_lag": "ni",    # split: 1/s + 1/(s + 1)
    "mimo_rigid_plus_ni": "ni",        # split: R/s^2 + a random NI plant (6 states)
    "r1_hides_remainder": "inconclusive",  # 2/s - 1/(s + 1): NI, remainder not (not covered)
    "velocity_integrated": "ni",       # 1/(s + 1) integrated by an appended state, [v; q]
    "chain_scaled_pow2": "ni",         # masses 2^-10 .. 2^10, springs 2^26, damped
    "mimo_chain_random": "inconclusive",  # two actuators; rounding broke the collocation
}
#: The oracle's verdict on the cases nicert leaves inconclusive (what is not covered; "ni"
#: from the oracle means that its grid found no violation).
NOT_COVERED = {"r1_hides_remainder": "ni", "mimo_chain_random": "ni"}


def _oracle(a: dict[str, np.ndarray]) -> str:
    """``not_ni`` when the exact data violate a condition (found), else ``ni``."""
    A, B, C, D = a["A"], a["B"], a["C"], a["D"]
    L = oe.laurent_at_origin(A, B, C)
    nz = [r + 1 for r, R in enumerate(L) if any(x != 0 for row in R for x in row)]
    order = max(nz, default=0)
    if order > 2 or not np.array_equal(D, D.T):
        return "not_ni"
    if order:
        R2 = L[1] if len(L) > 1 else [[flint.fmpq(0)] * len(L[0]) for _ in L[0]]
        m = len(R2)
        if any(R2[i][k] != R2[k][i] for i in range(m) for k in range(m)):
            return "not_ni"
        if oe.min_eig_exact(R2) < 0:
            return "not_ni"
        if oe.min_eig_exact(L[0]) < 0:  # symmetric part of R1
            return "not_ni"
    poles = oe.exact_poles(A)
    mult = len(L)
    rest = sorted(poles, key=abs)[mult:]
    # 80 digits place a pole exactly on the axis at |Re p| ~ 1e-80: beyond 1e-60 |p| it is real
    if any(p.real > 1e-60 * abs(p) for p in rest):
        return "not_ni"
    ws = list(np.logspace(-3, 3, 61)) + [abs(p.imag) * f for p in rest if p.imag > 0
                                         for f in (0.999, 1.001)]
    for w in ws:
        v = oe.relative_phi_min(A, B, C, D, float(w))
        if math.isfinite(v) and v < -1e-12:
            return "not_ni"
    return "ni"


def _certify(p: Plant) -> NICertificate:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return nicert.certify(p, free_body=True)


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_verdict_against_oracle(case: str) -> None:
    a = stored.arrays("free_body")[case]
    p = stored.plant("free_body", case)
    cert = _certify(p)
    truth = _oracle(a)
    # soundness first: a verdict the oracle contradicts is the worst defect
    if cert.status is Status.NI:
        assert truth == "ni", cert.message
    if cert.status is Status.NOT_NI:
        assert truth == "not_ni", cert.message
    if EXPECTED[case] in ("ni", "not_ni"):
        assert truth == EXPECTED[case], f"the stored data are {truth}, expected {EXPECTED[case]}"
    else:  # what is not covered, and the true answer there
        assert truth == NOT_COVERED[case]
    assert cert.status.value == EXPECTED[case], (cert.message, cert.attempts)
    if cert.status is not Status.INCONCLUSIVE:
        rep = NICertificate.from_json(cert.to_json()).verify()
        assert rep.passed, str(rep)


def test_nilpotent_part_matches_oracle() -> None:
    """nicert's spectral-projector coefficients equal the oracle's power-series ones."""
    for case, a in stored.arrays("free_body").items():
        part = origin_part(stored.plant("free_body", case))
        assert part is not None
        L = oe.laurent_at_origin(a["A"], a["B"], a["C"])
        m = a["B"].shape[1]
        for r in range(1, len(L) + 1):
            R = part.coefficient(r)
            assert all(R[i, k] == L[r - 1][i][k] for i in range(m) for k in range(m)), case


def test_default_is_definition_1() -> None:
    p = stored.plant("free_body", "chain3")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cert = nicert.certify(p)
    assert cert.status is Status.NOT_NI and cert.witness is not None
    assert cert.witness.kind == "pole"


def test_appended_integrator_under_free_body() -> None:
    """A velocity output integrated by an appended state (no pole of G at 0) stays ni."""
    A = np.array([[0.0, 1.0, 0.0], [-4.0, -0.4, 0.0], [0.0, 1.0, 0.0]])
    p = Plant(A, np.array([[0.0], [1.0], [0.0]]), np.array([[0.0, 0.0, 1.0]]))
    part = origin_part(p)
    assert part is not None and part.order == 0
    cert = _certify(p)
    assert cert.status is Status.NI, cert.message
    assert cert.verify().passed


def test_asymmetric_feedthrough_is_never_ni() -> None:
    """D != D^T with a pole at 0: the feedthrough witness's floor is relative to ||G(0)||,
    unbounded here, so the checker does not confirm it: inconclusive, naming D."""
    a = stored.arrays("free_body")["mimo_sym"]
    D = np.array([[0.0, 1.0], [0.0, 0.0]])
    cert = _certify(Plant(a["A"], a["B"], a["C"], D))
    assert cert.status is Status.INCONCLUSIVE
    assert "D = D^T" in cert.message and "not exactly symmetric" in cert.message


def test_exact_psd() -> None:
    q = flint.fmpq
    eps = q(1, 2 ** 60)
    assert is_psd(flint.fmpq_mat([[1, 1], [1, 1]]))
    assert not is_pd(flint.fmpq_mat([[1, 1], [1, 1]]))
    assert not is_psd(flint.fmpq_mat([[1, 1], [1, 1 - eps]]))
    assert is_pd(flint.fmpq_mat([[1, 1], [1, 1 + eps]]))
    assert not is_psd(flint.fmpq_mat([[0, eps], [eps, 0]]))
    assert not is_psd(flint.fmpq_mat([[1, 0], [1, 1]]))  # not symmetric
    assert is_psd(flint.fmpq_mat(3, 3))


def test_bad_argument() -> None:
    with pytest.raises(ParameterError, match="free_body"):
        nicert.certify(stored.plant("free_body", "chain3"), free_body="yes")  # type: ignore[arg-type]


# ----------------------------------------------------------------- forged certificates
def _good(case: str = "chain3") -> dict:
    cert = _certify(stored.plant("free_body", case))
    assert cert.status is Status.NI and cert.free_body is not None
    return json.loads(cert.to_json())


def _verdict(d: dict) -> bool:
    return NICertificate.from_dict(d).verify().passed


def _rejected(d: dict) -> bool:
    """A forged file is rejected by the reader (a named format error) or by verify()."""
    try:
        return not _verdict(d)
    except CertificateFormatError:
        return True


def test_forged_plant_edits_rejected() -> None:
    d = _good()
    assert _verdict(d)
    A = np.array(d["plant"]["A"])
    edits = []
    for i, j, v in ((3, 0, 1.0),       # a stiffness entry: K~ no longer symmetric PSD
                    (3, 3, 1e-3),       # anti-damping: D~ + D~^T indefinite
                    (0, 3, 1.0 + 1e-15)):  # the position/velocity form broken
        e = json.loads(json.dumps(d))
        A2 = A.copy()
        A2[i, j] = v
        e["plant"]["A"] = A2.tolist()
        edits.append(e)
    e = json.loads(json.dumps(d))
    e["plant"]["B"][3][0] = -e["plant"]["B"][3][0]  # input sign: M~ B_v != C_0^T
    edits.append(e)
    e = json.loads(json.dumps(d))
    e["plant"]["C"][0][0] = 1.0 + 2.0 ** -52  # collocation off by one ulp
    edits.append(e)
    e = json.loads(json.dumps(d))
    e["plant"]["D"] = [[1e-300]]  # D = D^T still (1x1): must still pass -- control case
    assert _verdict(e)
    for k, e in enumerate(edits):
        assert not _verdict(e), k


def test_forged_proof_edits_rejected() -> None:
    d = _good()
    bad = []
    e = json.loads(json.dumps(d))
    e["free_body"]["M"][0][0] = "-1"  # not positive definite
    bad.append(e)
    e = json.loads(json.dumps(d))
    e["free_body"]["M"][0][1] = "1/1000"  # not symmetric
    e["free_body"]["M"][1][0] = "1/1000"  # symmetric again, but M~ B_v != C_0^T
    bad.append(e)
    e = json.loads(json.dumps(d))
    e["free_body"]["M"] = [["2" if i == j else "0" for j in range(3)] for i in range(3)]
    bad.append(e)
    e = json.loads(json.dumps(d))
    e["free_body"]["positions"], e["free_body"]["velocities"] = (
        e["free_body"]["velocities"], e["free_body"]["positions"])
    bad.append(e)
    e = json.loads(json.dumps(d))
    e["free_body"] = None  # the Definition-1 path then needs a Y
    bad.append(e)
    for k, e in enumerate(bad):
        assert not _verdict(e), k


def test_proof_on_a_not_ni_plant_rejected() -> None:
    """The chain's proof pasted onto -1/s^2, and the best M~ for -1/s^2 itself."""
    d = _good("mimo_sym")
    neg = stored.arrays("free_body")["mimo_asym"]
    e = json.loads(json.dumps(d))
    e["plant"].update(A=neg["A"].tolist(), B=neg["B"].tolist(), C=neg["C"].tolist())
    assert not _verdict(e)
    dn = stored.arrays("free_body")["double_negative"]
    for Mt in ("1", "-1"):
        e = json.loads(json.dumps(_good("modal_damped_rigid")))
        e["plant"].update(A=dn["A"].tolist(), B=dn["B"].tolist(), C=dn["C"].tolist())
        e["free_body"].update(positions=[0], velocities=[1], M=[[Mt]])
        assert not _verdict(e)


@pytest.mark.parametrize("field,value", [
    ("M", [[1.0, 0, 0], [0, 1, 0], [0, 0, 1]]),        # floats, not rational strings
    ("M", [["1/0", "0", "0"], ["0", "1", "0"], ["0", "0", "1"]]),
    ("M", [["1e5", "0", "0"], ["0", "1", "0"], ["0", "0", "1"]]),
    ("M", [["9" * 9000, "0", "0"], ["0", "1", "0"], ["0", "0", "1"]]),
    ("M", [["9" * 5000, "0", "0"], ["0", "1", "0"], ["0", "0", "1"]]),  # int() limit 4300
    ("M", [["1/" + "7" * 4500, "0", "0"], ["0", "1", "0"], ["0", "0", "1"]]),
    ("M", [["1", "0"], ["0", "1"]]),
    ("positions", [0, 1, 1]),
    ("positions", [0, 1, True]),
    ("velocities", [3, 4, 6]),
    ("route", "sdp"),
])
def test_malformed_proof_is_a_format_error(field: str, value: object) -> None:
    d = _good()
    d["free_body"][field] = value
    with pytest.raises(CertificateFormatError, match="free_body"):
        NICertificate.from_dict(d)


def test_forged_origin_witnesses_rejected() -> None:
    """An origin witness on a plant where its condition holds is not accepted."""
    for case in ("chain3", "mimo_sym", "modal_damped_rigid"):
        p = stored.plant("free_body", case)
        for kind in ("origin_order", "origin_residue", "origin_r1"):
            cert = NICertificate(Status.NOT_NI, p, witness=Witness(kind, "forged"))
            assert not NICertificate.from_json(cert.to_json()).verify().passed, (case, kind)
    # the right kind on the wrong plant, and an unknown kind
    p = stored.plant("free_body", "double_negative")
    for kind in ("origin_order", "origin_r1", "origin_bogus"):
        assert not NICertificate(Status.NOT_NI, p, witness=Witness(kind, "x")).verify().passed
    assert NICertificate(Status.NOT_NI, p,
                         witness=Witness("origin_residue", "x")).verify().passed


def test_definition1_y_certificate_for_free_body_plant_rejected() -> None:
    p = stored.plant("free_body", "chain3")
    cert = NICertificate(Status.NI, p, Y=np.eye(p.n_states))
    assert not cert.verify().passed


# ----------------------------------------------------------------- CLI and HIGS
def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "nicert", *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_free_body(tmp_path: Path) -> None:
    plant = tmp_path / "chain.json"
    stored.plant("free_body", "chain3").save(plant)
    out = tmp_path / "cert.json"
    r = _cli("certify", str(plant), "--free-body", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "HIGS           not covered" in r.stdout
    assert _cli("verify", str(out)).returncode == 0
    d = json.loads(out.read_text())
    d["free_body"]["M"][0][0] = "one"
    out.write_text(json.dumps(d))
    r = _cli("verify", str(out))
    assert r.returncode == 2 and "CertificateFormatError" in r.stderr
    r = _cli("certify", str(plant), "--free-body", "--ts", "0.1")
    assert r.returncode == 2 and "ParameterError" in r.stderr and "--free-body" in r.stderr
    neg = tmp_path / "neg.json"
    stored.plant("free_body", "double_negative").save(neg)
    r = _cli("certify", str(neg), "--free-body")
    assert r.returncode == 1 and "origin_residue" in r.stdout


def test_higs_says_what_is_not_covered() -> None:
    from nicert import admissible_kh, storage_matrix
    from nicert.errors import OriginPoleError

    cert = _certify(stored.plant("free_body", "chain3"))
    with pytest.raises(OriginPoleError, match="Not covered"):
        admissible_kh(cert.plant)
    with pytest.raises(ParameterError, match="free-body"):
        storage_matrix(cert, 0.5)


def test_forged_free_body_frequency_witnesses_rejected() -> None:
    """The frequency witness of a plant with a pole at 0: edited omegas, wrong plants."""
    bad = _certify(stored.plant("free_body", "modal_rigid_bad_mode"))
    assert bad.witness is not None and bad.witness.kind == "free_body_frequency"
    d = json.loads(bad.to_json())
    assert _verdict(d)
    # -1/(s^2 + 0.3 s + 9) violates at every w > 0; at 1e-3 rad/s by 7e-12 of ||G(jw)||
    # (the 1/s^2 term dominates the gain), below the witness floor
    for omega in (0.0, -1.0, 1e-3, float("inf"), float("nan")):
        e = json.loads(json.dumps(d))
        e["witness"]["omega"] = omega
        with contextlib.suppress(CertificateFormatError):  # non-finite: refused by the reader
            assert not _verdict(e), omega
    e = json.loads(json.dumps(d))
    e["witness"]["omega"] = 3.0  # the mode's pole: G(j3) is not defined
    e["plant"]["A"][3][3] = 0.0
    assert not _verdict(e)
    # the same witness on NI free-body plants and on a plant without a pole at the origin
    for case in ("chain3", "modal_rigid", "mimo_sym", "chain6_random"):
        p = stored.plant("free_body", case)
        for omega in (0.1, 1.0, 2.0, 10.0, 300.0):
            w = Witness("free_body_frequency", "forged", omega=omega)
            assert not NICertificate(Status.NOT_NI, p, witness=w).verify().passed, (case, omega)


def _good_split() -> dict:
    cert = _certify(stored.plant("free_body", "rigid_plus_ni_lag"))
    assert cert.status is Status.NI and cert.route == "split"
    return json.loads(cert.to_json())


def test_forged_split_certificates_rejected() -> None:
    d = _good_split()
    assert _verdict(d) and d["free_body"]["origin_states"] == [0, 1]
    bad = []
    for (i, j), v in (((0, 2), 1e-300),   # the rest coupled into the rigid block
                      ((2, 1), 1e-300),   # the rigid block driving the rest
                      ((1, 1), 1e-300),   # the rigid block not nilpotent (a tiny pole)
                      ((2, 2), 1.0)):     # the remainder unstable: Y no longer fits
        e = json.loads(json.dumps(d))
        e["plant"]["A"][i][j] = v
        bad.append(e)
    for i, v in ((0, -1.0), (2, -1.0)):  # R2 < 0; the remainder -1/(s + 1)
        e = json.loads(json.dumps(d))
        e["plant"]["C"][0][i] = v
        bad.append(e)
    e = json.loads(json.dumps(d))
    e["free_body"]["Y"] = [[-1.0]]
    bad.append(e)
    e = json.loads(json.dumps(d))
    e["free_body"]["Y"] = None  # a remainder without a Y
    bad.append(e)
    e = json.loads(json.dumps(d))
    e["free_body"]["origin_states"] = [0]  # a block split in two: not decoupled
    bad.append(e)
    e = json.loads(json.dumps(d))
    e["free_body"].update(origin_states=[0, 1, 2], Y=None)  # the lag called a rigid block
    bad.append(e)
    for k, e in enumerate(bad):
        assert _rejected(e), k


@pytest.mark.parametrize("value", [[], [0, 0], [0, True], [0, 9], "0,1", [0.0, 1.0]])
def test_malformed_split_is_a_format_error(value: object) -> None:
    d = _good_split()
    d["free_body"]["origin_states"] = value
    with pytest.raises(CertificateFormatError, match="free_body"):
        NICertificate.from_dict(d)
    d = _good_split()
    d["free_body"]["Y"] = [[1.0, 0.0], [0.0, 1.0]]
    with pytest.raises(CertificateFormatError, match=r"free_body\.Y"):
        NICertificate.from_dict(d)


def test_split_without_remainder_needs_symmetric_d() -> None:
    """All states rigid (no remainder, no Y): D must still be symmetric (it is G's limit at
    high frequency); a forged split file for R/s^2 + D with D != D^T is rejected."""
    a = stored.arrays("free_body")["mimo_sym"]
    for D, ok in ((np.array([[0.0, 1.0], [0.0, 0.0]]), False),
                  (np.array([[1.0, 0.5], [0.5, 1.0]]), True)):
        p = Plant(a["A"], a["B"], a["C"], D)
        cert = NICertificate(Status.NI, p, free_body=SplitProof((0, 1, 2, 3), None))
        assert NICertificate.from_json(cert.to_json()).verify().passed is ok


def test_certify_many_free_body_gives_certifys_verdicts() -> None:
    """``certify_many(..., free_body=True)`` gives each stored free-body plant the verdict of
    ``certify(p, free_body=True)``, and a non-bool ``free_body`` is a named error."""
    cases = sorted(EXPECTED)
    plants = [stored.plant("free_body", c) for c in cases]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        many = nicert.certify_many(plants, free_body=True)
    assert [c.status for c in many] == [_certify(p).status for p in plants]
    with pytest.raises(nicert.ParameterError, match="free_body"):
        nicert.certify_many(plants[:1], free_body=1)  # type: ignore[arg-type]
