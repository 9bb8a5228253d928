"""NI certificates: what was proved, with the data to re-check it without any solver.

A :class:`NICertificate` with status ``ni`` carries the matrix ``Y`` of the NI lemma
(Lemma 1 of the paper): ``Y = Y^T > 0``, ``A Y + Y A^T <= 0`` and ``B + A Y C^T = 0``, with
``det A != 0`` and ``D = D^T``. A ``not_ni`` certificate carries a :class:`Witness` (a
frequency where ``j(G(jw) - G(jw)^*)`` has a negative eigenvalue, or an offending pole) that
is re-checked the same way. :meth:`NICertificate.verify` recomputes every condition from the
plant and ``Y`` (or the witness) alone, with tolerances relative to the data's scale.
"""

from __future__ import annotations

import enum
import json
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.errors import CertificateFormatError
from nicert.plant import Plant

__all__ = [
    "Check",
    "LemmaCheck",
    "NICertificate",
    "Status",
    "Tolerances",
    "VerificationReport",
    "Witness",
    "axis_pole_is_multiple",
    "check_lemma",
    "check_witness",
    "strictest",
]

Array = NDArray[Any]
FORMAT = "nicert-certificate"
VERSION = 1


class Status(enum.StrEnum):
    """Verdict of a certificate."""

    NI = "ni"
    NOT_NI = "not_ni"
    INCONCLUSIVE = "inconclusive"


@dataclass(frozen=True)
class Tolerances:
    """Relative tolerances of the independent check.

    Attributes
    ----------
    equality : float
        ``||S(B + A Y C^T)||`` may be at most ``equality * ||S B||`` plus the rounding bound
        ``8 (n + m) eps || |An| |Yn| |Cn|^T ||`` of the product, in the coordinates
        ``S = diag(Y)^{-1/2}`` that give ``Y`` a unit diagonal (``An = S A S^-1`` etc.).
    psd : float
        ``A Y + Y A^T`` may have eigenvalues up to ``psd * ||An|| ||Yn||`` above zero (forced
        faces make some exactly zero), in the same coordinates; ``||An||`` here is the bound
        ``sqrt(||An||_1 ||An||_inf)`` of the 2-norm.
    pd : float
        ``Y`` needs ``lambda_min(Yn) > max(pd, 20 n eps) * ||Yn||`` (``eps`` the machine
        epsilon: below that the sign of the smallest eigenvalue is not resolved).
    symmetry : float
        ``||D - D^T|| <= symmetry * max(||D||, ||G(0)||, tiny)``.
    witness : float
        A frequency witness needs ``lambda_min(j(G - G^*)) < -witness * max(||G(jw)||,
        ||G(0)||, ||D||)`` and a violation larger than the rounding bound
        ``8 (n + m) eps r(w)`` of ``G(jw)``, with ``r(w)`` the sensitivity of ``G(jw)`` to
        relative perturbations of the data.
    """

    equality: float = 1e-9
    psd: float = 1e-12
    pd: float = 1e-13
    symmetry: float = 1e-12
    witness: float = 1e-9


@dataclass(frozen=True)
class Witness:
    """Why a plant is not NI, in a form anyone can re-check.

    Attributes
    ----------
    kind : str
        ``"frequency"`` (``j(G(jw) - G(jw)^*)`` has a negative eigenvalue at ``omega``),
        ``"pole"`` (a pole in the open right half plane, at the origin, or a repeated or
        non-semisimple pole on the imaginary axis), ``"residue"`` (the residue of a
        ``jw``-axis pole is not Hermitian PSD), ``"feedthrough"`` (``D != D^T``) or
        ``"dc_gain"`` (``G(0)`` not symmetric).
    detail : str
        A sentence for people.
    omega : float or None
        Frequency in rad/s (``frequency`` and ``residue`` witnesses).
    eigenvalue : float or None
        The negative eigenvalue (``frequency``, ``residue``) or the asymmetry.
    pole_real, pole_imag : float or None
        The offending pole (``pole`` witnesses).
    """

    kind: str
    detail: str
    omega: float | None = None
    eigenvalue: float | None = None
    pole_real: float | None = None
    pole_imag: float | None = None

    @property
    def pole(self) -> complex | None:
        """The offending pole as a complex number, if any."""
        if self.pole_real is None:
            return None
        return complex(self.pole_real, self.pole_imag or 0.0)


@dataclass(frozen=True)
class Check:
    """One recomputed condition: its value, the limit, and whether it holds."""

    name: str
    value: float
    limit: float
    passed: bool
    meaning: str = ""


@dataclass(frozen=True)
class VerificationReport:
    """Result of :meth:`NICertificate.verify`.

    Attributes
    ----------
    passed : bool
        Whether every check holds.
    checks : tuple of Check
        The recomputed conditions.
    """

    passed: bool
    checks: tuple[Check, ...]

    def __bool__(self) -> bool:
        return self.passed

    def failures(self) -> list[Check]:
        """Checks that did not hold."""
        return [c for c in self.checks if not c.passed]


@dataclass(frozen=True)
class LemmaCheck:
    """Margins and residuals of a candidate ``Y`` (see :func:`check_lemma`)."""

    report: VerificationReport
    margins: dict[str, float]
    residuals: dict[str, float]


def _sym(M: Array) -> Array:
    return np.asarray(0.5 * (M + M.T))


def _rcond(M: Array) -> float:
    """Reciprocal 1-norm condition number estimate of ``M`` (LAPACK getrf + gecon)."""
    from scipy.linalg import lapack

    lu, _piv, info = lapack.dgetrf(M)
    if info > 0:
        return 0.0
    rc, _ = lapack.dgecon(lu, float(np.abs(M).sum(axis=0).max()), norm="1")
    return float(rc)


def check_lemma(plant: Plant, Y: Array, tol: Tolerances | None = None) -> LemmaCheck:
    """Recompute the NI-lemma conditions for ``plant`` and ``Y`` with plain numpy.

    Conditions are evaluated after the congruence ``S = diag(Y)^{-1/2}``, which leaves the
    signs of eigenvalues unchanged (Sylvester's law of inertia) and makes the tolerances
    relative to the scale of each state, so models with entries from 1e-3 to 1e8 are judged
    fairly.

    Parameters
    ----------
    plant : Plant
    Y : ndarray, shape (n, n)
    tol : Tolerances, optional

    Returns
    -------
    LemmaCheck
        The report, the margins (``y_min_eig``: smallest eigenvalue of ``Yn``;
        ``lyapunov_max_eig``: largest eigenvalue of ``Ln = S (A Y + Y A^T) S`` relative to
        ``||An|| ||Yn||``; ``a_rcond``: estimated reciprocal condition number of ``An``)
        and residuals (``equality``, ``symmetry_Y``, ``symmetry_D``).

    References
    ----------
    Lemma 1 (NI lemma) of the paper. Sufficiency holds without minimality: any such ``Y``
    proves that ``G`` is NI.
    """
    tol = tol or Tolerances()
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    Y = np.asarray(Y, dtype=float)
    checks: list[Check] = []
    n = A.shape[0]
    if Y.shape != (n, n) or not np.all(np.isfinite(Y)):
        chk = Check("shape", float("nan"), 0.0, False, f"Y must be a finite {n}x{n} matrix")
        return LemmaCheck(VerificationReport(False, (chk,)), {}, {})
    asym = float(np.linalg.norm(Y - Y.T)) / max(float(np.linalg.norm(Y)), 1e-300)
    checks.append(Check("Y symmetric", asym, 1e-12, asym <= 1e-12, "||Y - Y^T|| / ||Y||"))
    Ys = _sym(Y)
    d = np.diag(Ys)
    if np.any(d <= 0):
        chk = Check("Y > 0", float(np.min(d)), 0.0, False, "Y has a non-positive diagonal entry")
        return LemmaCheck(VerificationReport(False, (*checks, chk)), {}, {})
    s = 1.0 / np.sqrt(d)
    Yn = _sym(s[:, None] * Ys * s[None, :])
    An = s[:, None] * A / s[None, :]
    Bn = s[:, None] * B
    Cn = C / s[None, :]
    # 2-norm of Yn from its eigenvalues; for An the bound sqrt(||An||_1 ||An||_inf) >= ||An||_2
    absA = np.abs(An)
    nA = float(np.sqrt(absA.sum(axis=0).max() * absA.sum(axis=1).max()))
    ev_y = np.linalg.eigvalsh(Yn)
    nY = max(float(np.max(np.abs(ev_y))), 1e-300)
    # Y > 0
    ymin = float(ev_y[0]) / nY
    pd_tol = max(tol.pd, 20 * n * float(np.finfo(float).eps))
    checks.append(Check("Y > 0", ymin, pd_tol, ymin > pd_tol, "lambda_min(Yn) / ||Yn||"))
    # A Y + Y A^T <= 0
    Ln = _sym(An @ Yn + Yn @ An.T)
    lmax = float(np.linalg.eigvalsh(Ln)[-1]) / max(nA * nY, 1e-300)
    checks.append(Check("AY + YA^T <= 0", lmax, tol.psd, lmax <= tol.psd,
                        "lambda_max(Ln) / (||An|| ||Yn||)"))
    # B + A Y C^T = 0
    R = Bn + An @ Yn @ Cn.T
    # relative to ||SB||, plus what rounding of the product A Y C^T explains
    m = B.shape[1]
    rounding = 8 * (n + m) * float(np.finfo(float).eps) * float(
        np.linalg.norm(np.abs(An) @ np.abs(Yn) @ np.abs(Cn).T))
    denom = float(np.linalg.norm(Bn)) + rounding / tol.equality or 1e-300
    eq = float(np.linalg.norm(R)) / denom
    checks.append(Check("B + AYC^T = 0", eq, tol.equality, eq <= tol.equality,
                        "||S(B + AYC^T)|| / (||SB|| + 8 (n+m) eps || |An| |Yn| |Cn|^T || / tol)"))
    # det A != 0 (follows from Y > 0 and the equality only if G has no pole at 0)
    amin = _rcond(An)
    rc_tol = 10 * n * float(np.finfo(float).eps)
    checks.append(Check("det A != 0", amin, rc_tol, amin > rc_tol,
                        "LAPACK estimate of 1 / cond_1(An), above 10 n eps"))
    # D = D^T
    dscale = max(float(np.linalg.norm(D)), float(np.linalg.norm(Cn @ Yn @ Cn.T)), 1e-300)
    dasym = float(np.linalg.norm(D - D.T)) / dscale
    checks.append(Check("D = D^T", dasym, tol.symmetry, dasym <= tol.symmetry,
                        "||D - D^T|| / max(||D||, ||C Y C^T||)"))
    report = VerificationReport(all(c.passed for c in checks), tuple(checks))
    margins = {"y_min_eig": ymin, "lyapunov_max_eig": lmax, "a_rcond": amin}
    residuals = {"equality": eq, "symmetry_Y": asym, "symmetry_D": dasym}
    return LemmaCheck(report, margins, residuals)


def check_witness(plant: Plant, witness: Witness, tol: Tolerances | None = None
                  ) -> VerificationReport:
    """Re-check a not-NI witness against the plant with plain numpy.

    Parameters
    ----------
    plant : Plant
        The (minimal) realization the witness refers to.
    witness : Witness
    tol : Tolerances, optional

    Returns
    -------
    VerificationReport
    """
    tol = tol or Tolerances()
    kind = witness.kind
    if kind == "frequency":
        if witness.omega is None or not np.isfinite(witness.omega) or witness.omega <= 0:
            chk = Check("frequency witness", float("nan"), 0.0, False, "omega must be > 0")
            return VerificationReport(False, (chk,))
        G, sens = _response_sensitivity(plant, float(witness.omega))
        Phi = 1j * (G - G.conj().T)
        Phi = 0.5 * (Phi + Phi.conj().T)
        lam = float(np.linalg.eigvalsh(Phi)[0])
        gnorm = float(np.linalg.norm(G, 2))
        # the violation must exceed the relative tolerance and the rounding of G(jw):
        # 8 (n + m) eps r(w), with r the sensitivity of G(jw) to the data
        n_m = plant.n_states + plant.n_io
        rounding = 8 * n_m * float(np.finfo(float).eps) * sens
        from nicert.frequency import static_gain_scale

        scale = max(gnorm, rounding / tol.witness, static_gain_scale(plant), 1e-300)
        rel = lam / scale
        chk = Check("j(G - G*) has a negative eigenvalue", rel, -tol.witness,
                    rel < -tol.witness,
                    "lambda_min(j(G(jw) - G(jw)^*)) / max(||G(jw)||, ||G(0)||, ||D||, "
                    "rounding / tol)")
        return VerificationReport(chk.passed, (chk,))
    if kind == "pole":
        p = witness.pole
        if p is None:
            return VerificationReport(False, (Check("pole witness", float("nan"), 0.0, False),))
        ev = plant.poles()
        scale = max(float(np.max(np.abs(ev))), 1e-300)
        dist = float(np.min(np.abs(ev - p))) / scale
        present = Check("pole is an eigenvalue of A", dist, 1e-6, dist <= 1e-6,
                        "min |eig(A) - p| / max |eig(A)|")
        # the pole must be unacceptable: Re > 0, at the origin, or repeated on the axis
        bad_rhp = p.real > 1e-9 * scale
        at_origin = abs(p) <= 1e-9 * scale
        on_axis = abs(p.real) <= 1e-9 * scale and not at_origin
        multiple = on_axis and axis_pole_is_multiple(plant.A, p, ev)
        bad = bad_rhp or at_origin or multiple
        why = Check("pole is not allowed by Definition 1", float(p.real / scale), 0.0, bad,
                    "Re p > 0, p = 0, or a j-axis pole of order > 1 (a Jordan block)")
        return VerificationReport(present.passed and why.passed, (present, why))
    if kind == "feedthrough":
        D = plant.D
        val = float(np.linalg.norm(D - D.T)) / max(float(np.linalg.norm(D)), 1e-300)
        chk = Check("D != D^T", val, tol.symmetry, val > tol.symmetry, "||D - D^T|| / ||D||")
        return VerificationReport(chk.passed, (chk,))
    if kind in ("residue", "dc_gain"):
        # re-checked by the frequency-domain module, which owns residue computations
        from nicert.frequency import recheck_witness

        return recheck_witness(plant, witness, tol)
    chk = Check("witness kind", float("nan"), 0.0, False, f"unknown witness kind {kind!r}")
    return VerificationReport(False, (chk,))


def axis_pole_is_multiple(A: Array, p: complex, ev: NDArray[np.complex128] | None = None
                          ) -> bool:
    """Whether the imaginary-axis eigenvalue ``p`` of ``A`` is not semisimple.

    A pole of ``G`` on the imaginary axis is simple (Definition 1, condition 3) when every
    Jordan block of ``A`` for it is 1x1; a MIMO plant may repeat the eigenvalue (a residue of
    rank > 1) and still have a simple pole. Decided by comparing the number of eigenvalues
    within ``1e-6 max|eig|`` of ``p`` with the number of singular values of ``A - p I``
    below that radius.
    """
    eigs = np.asarray(np.linalg.eigvals(A) if ev is None else ev, dtype=complex)
    scale = max(float(np.max(np.abs(eigs))), 1e-300)
    k = int(np.count_nonzero(np.abs(eigs - p) <= 1e-6 * scale))
    if k < 2:
        return False
    sv = np.linalg.svd(A - p * np.eye(A.shape[0]), compute_uv=False)
    return int(np.count_nonzero(sv <= 1e-6 * max(float(sv[0]), 1e-300))) < k


def strictest(a: Tolerances, b: Tolerances) -> Tolerances:
    """The stricter of two tolerance sets, field by field.

    Smaller is stricter for ``equality``, ``psd`` and ``symmetry``; larger is stricter for
    ``pd`` (``Y`` must clear it) and ``witness`` (a violation must exceed it).
    """
    return Tolerances(equality=min(a.equality, b.equality), psd=min(a.psd, b.psd),
                      pd=max(a.pd, b.pd), symmetry=min(a.symmetry, b.symmetry),
                      witness=max(a.witness, b.witness))


def _response_sensitivity(plant: Plant, omega: float) -> tuple[NDArray[Any], float]:
    """``G(j omega)`` on the balanced realization and its sensitivity ``r``.

    ``r = ||Yr|| ||A|| ||X|| + ||C|| ||X|| + ||Yr|| ||B|| + ||D||`` with
    ``X = (jwI - A)^{-1} B`` and ``Yr = C (jwI - A)^{-1}`` bounds, to first order, the change
    of ``G(j omega)`` under relative perturbations of size one of ``A``, ``B``, ``C``, ``D``
    (so ``eps r`` bounds the rounding of the computation).
    """
    t = plant.scaling().t
    A = plant.A / t[:, None] * t[None, :]
    B = plant.B / t[:, None]
    C = plant.C * t[None, :]
    n = A.shape[0]
    M = 1j * omega * np.eye(n) - A
    X = np.linalg.solve(M, B)
    Yr = np.linalg.solve(M.T, C.T).T
    G = C @ X + plant.D
    nrm = np.linalg.norm
    r = (float(nrm(Yr, 2) * nrm(A, 2) * nrm(X, 2)) + float(nrm(C, 2) * nrm(X, 2))
         + float(nrm(Yr, 2) * nrm(B, 2)) + float(nrm(plant.D, 2)))
    return G, r


def _array_or_none(v: Any) -> Array | None:
    return None if v is None else np.asarray(v, dtype=float)


@dataclass(frozen=True, eq=False)
class NICertificate:
    """The answer of :func:`nicert.certify`.

    Attributes
    ----------
    status : Status
        ``ni``, ``not_ni`` or ``inconclusive``.
    plant : Plant
        The realization the certificate refers to (minimal; see ``reduced_from``).
    Y : ndarray of shape (n, n), or None
        The NI-lemma matrix (only for ``ni``).
    witness : Witness or None
        Why the plant is not NI (only for ``not_ni``).
    margins : dict
        Slack of each condition (see :func:`check_lemma`).
    residuals : dict
        Violation of each equality (see :func:`check_lemma`).
    route : str
        How ``Y`` or the witness was found (e.g. ``"structured"``, ``"riccati"``, ``"sdp"``,
        ``"frequency"``).
    message : str
        A sentence for people (for ``inconclusive``: the reason).
    tolerances : Tolerances
        The tolerances ``verify()`` uses.
    reduced_from : int or None
        Order of the given realization when it was not minimal and was reduced.
    attempts : tuple of str
        Routes tried, in order, with their outcome.
    """

    status: Status
    plant: Plant
    Y: Array | None = None
    witness: Witness | None = None
    margins: dict[str, float] = field(default_factory=dict)
    residuals: dict[str, float] = field(default_factory=dict)
    route: str = ""
    message: str = ""
    tolerances: Tolerances = field(default_factory=Tolerances)
    reduced_from: int | None = None
    attempts: tuple[str, ...] = ()

    @property
    def is_ni(self) -> bool:
        """Whether the certificate proves the NI property."""
        return self.status is Status.NI

    def verify(self, *, tolerances: Tolerances | None = None) -> VerificationReport:
        """Recompute every condition from the plant and ``Y`` (or the witness) alone.

        Parameters
        ----------
        tolerances : Tolerances, optional
            Tolerances to judge by. By default the certificate's own tolerances, but never
            looser than :class:`Tolerances` ``()``: a (possibly edited) file cannot make a
            bad certificate pass by carrying loose tolerances.

        Returns
        -------
        VerificationReport
            For ``ni``: the NI-lemma conditions of :func:`check_lemma`. For ``not_ni``: the
            witness re-check of :func:`check_witness`. For ``inconclusive``: a failed report
            (nothing was proved).
        """
        tol = tolerances if tolerances is not None else strictest(self.tolerances, Tolerances())
        if self.status is Status.NI:
            if self.Y is None:
                return VerificationReport(False, (Check("Y present", 0.0, 1.0, False),))
            return check_lemma(self.plant, self.Y, tol).report
        if self.status is Status.NOT_NI:
            if self.witness is None:
                return VerificationReport(False, (Check("witness present", 0.0, 1.0, False),))
            return check_witness(self.plant, self.witness, tol)
        return VerificationReport(False, (Check("conclusive", 0.0, 1.0, False, self.message),))

    # ---------------------------------------------------------------- JSON
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (floats keep full precision)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "status": self.status.value,
            "plant": self.plant.to_dict(),
            "Y": None if self.Y is None else np.asarray(self.Y).tolist(),
            "witness": None if self.witness is None else asdict(self.witness),
            "margins": dict(self.margins),
            "residuals": dict(self.residuals),
            "route": self.route,
            "message": self.message,
            "tolerances": asdict(self.tolerances),
            "reduced_from": self.reduced_from,
            "attempts": list(self.attempts),
        }

    def to_json(self, *, indent: int | None = None) -> str:
        """Serialize to JSON; :meth:`from_json` restores an equal certificate.

        Parameters
        ----------
        indent : int, optional
            Indentation passed to :func:`json.dumps`.
        """
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NICertificate:
        """Rebuild a certificate from :meth:`to_dict` output.

        Parameters
        ----------
        data : dict
            The dictionary.

        Raises
        ------
        CertificateFormatError
            If the data is not a nicert certificate of a known version.
        """
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise CertificateFormatError("not a nicert certificate (missing 'format' field)")
        if data.get("version") != VERSION:
            raise CertificateFormatError(f"unknown certificate version {data.get('version')!r}")
        try:
            status = Status(data["status"])
            plant = Plant.from_dict(data["plant"])
            w = data.get("witness")
            witness = Witness(**w) if w else None
            return cls(
                status=status, plant=plant, Y=_array_or_none(data.get("Y")), witness=witness,
                margins={k: float(v) for k, v in data.get("margins", {}).items()},
                residuals={k: float(v) for k, v in data.get("residuals", {}).items()},
                route=str(data.get("route", "")), message=str(data.get("message", "")),
                tolerances=Tolerances(**data.get("tolerances", {})),
                reduced_from=data.get("reduced_from"),
                attempts=tuple(data.get("attempts", ())),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CertificateFormatError(f"malformed certificate: {exc}") from None

    @classmethod
    def from_json(cls, text: str) -> NICertificate:
        """Parse :meth:`to_json` output.

        Parameters
        ----------
        text : str
            The JSON text.

        Raises
        ------
        CertificateFormatError
            If the text is not valid JSON or not a nicert certificate.
        """
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise CertificateFormatError(f"certificate is not valid JSON: {exc}") from None
        return cls.from_dict(data)
