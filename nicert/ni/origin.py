"""Free-body NI: poles at the origin decided in exact rational arithmetic.

The extended definition of Mabrok, Kallapur, Petersen and Lanzon (IEEE TAC 59(10), 2014)
admits poles of ``G`` at ``s = 0`` of order at most two with ``lim s^2 G(s)`` Hermitian PSD
(docs/soundness.md, "Free-body NI"). Everything here takes the float data as the exact
binary rationals they are (python-flint ``fmpq``) and uses no tolerance at all:

- :func:`origin_part`: the principal part of ``G`` at ``s = 0``,
  ``sum_k R_{k+1} / s^{k+1}`` with ``R_{k+1} = C A^k P_0 B``, ``P_0`` the spectral projector
  of ``A`` onto its generalized null space along ``range(A^nu)`` (``nu`` the index).
- :func:`is_psd` / :func:`is_pd`: exact symmetric elimination with diagonal pivoting.
- :func:`check_origin_witness`: the exact not-NI witnesses at the origin (pole order above
  two, ``R2`` not symmetric PSD, ``R1 + R1^T`` not PSD), and the frequency witness of a plant
  with a pole at the origin (``free_body_frequency``: ``lambda_min(j(G - G^*)) < 0`` at a
  ``w > 0``, proved by the verified enclosure of ``G(jw)``, with the floor relative to
  ``max(||G(jw)||, ||D||)`` since ``G(0)`` is undefined).
- :func:`check_second_order`: the exact NI proof for a realization in position/velocity
  form, ``q'' = X q + Y q' + B_v u``, ``y = C_0 q + D u``, from a symmetric ``M~ > 0`` with
  ``M~ B_v = C_0^T``, ``K~ = -M~ X`` symmetric PSD and ``D~ + D~^T >= 0`` for
  ``D~ = -M~ Y``. Then ``G(s) - D = C_0 (M~ s^2 + D~ s + K~)^{-1} C_0^T``, whose
  ``F(s) = s (G(s) - D)`` is positive real, so ``G`` is NI in the extended sense [derived,
  docs/soundness.md].
- :func:`check_split`: the exact half of the split proof: exactly decoupled blocks of ``A``
  that are exactly nilpotent carry ``G_0 = R1/s + R2/s^2`` with ``R2`` symmetric PSD and
  ``R1 + R1^T`` PSD; the remainder ``G_r`` must then be NI by Definition 1, which
  :meth:`nicert.NICertificate.verify` checks with the Definition-1 rules (``Y`` and the
  frequency test).

This module is part of the trusted checker: it imports no solver and no search.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import flint
import numpy as np
from numpy.typing import NDArray

from nicert.errors import CertificateFormatError
from nicert.models.plant import Plant
from nicert.ni.check import Check, Tolerances, VerificationReport, Witness
from nicert.ni.enclosures import EXACT_MAX, components, exact, norm2, phi_bounds

__all__ = [
    "ORIGIN_KINDS",
    "ORIGIN_MAX",
    "SECOND_ORDER_MAX",
    "OriginPart",
    "SecondOrderProof",
    "SplitProof",
    "check_origin_witness",
    "check_second_order",
    "check_split",
    "frequency_witness",
    "is_pd",
    "is_psd",
    "origin_part",
    "proof_from_dict",
    "second_order_form",
    "split_states",
]

Array = NDArray[Any]

#: Largest number of states for the exact analysis at the origin.
ORIGIN_MAX = EXACT_MAX
#: Largest number of positions of the exact second-order proof (its linear system for
#: ``M~`` has ``p (p + 1) / 2`` unknowns).
SECOND_ORDER_MAX = 24
#: Witness kinds proved exactly at the origin.
ORIGIN_KINDS = ("origin_order", "origin_residue", "origin_r1", "free_body_frequency")
#: Longest numerator or denominator accepted in a certificate file (decimal digits).
_DIGITS_MAX = 4000
_RATIONAL = re.compile(r"-?[0-9]+(/[0-9]+)?")


# ------------------------------------------------------------------ exact linear algebra
def _zero(M: flint.fmpq_mat) -> bool:
    return all(x == 0 for x in M.entries())


def _pivots(R: flint.fmpq_mat, rank: int) -> list[int]:
    piv = []
    for i in range(rank):
        for j in range(R.ncols()):
            if R[i, j] != 0:
                piv.append(j)
                break
    return piv


def _nullspace(M: flint.fmpq_mat) -> flint.fmpq_mat:
    """A basis of the null space of ``M`` (columns), from its reduced row echelon form."""
    R, rank = M.rref()
    n = M.ncols()
    piv = _pivots(R, rank)
    free = [j for j in range(n) if j not in piv]
    N = flint.fmpq_mat(n, len(free))
    for c, f in enumerate(free):
        N[f, c] = 1
        for i, p in enumerate(piv):
            N[p, c] = -R[i, f]
    return N


def _columns(M: flint.fmpq_mat, cols: list[int]) -> flint.fmpq_mat:
    out = flint.fmpq_mat(M.nrows(), len(cols))
    for c, j in enumerate(cols):
        for i in range(M.nrows()):
            out[i, c] = M[i, j]
    return out


def _hstack(X: flint.fmpq_mat, Y: flint.fmpq_mat) -> flint.fmpq_mat:
    out = flint.fmpq_mat(X.nrows(), X.ncols() + Y.ncols())
    for i in range(X.nrows()):
        for j in range(X.ncols()):
            out[i, j] = X[i, j]
        for j in range(Y.ncols()):
            out[i, X.ncols() + j] = Y[i, j]
    return out


def _rows(M: flint.fmpq_mat, rows: list[int]) -> flint.fmpq_mat:
    out = flint.fmpq_mat(len(rows), M.ncols())
    for r, i in enumerate(rows):
        for j in range(M.ncols()):
            out[r, j] = M[i, j]
    return out


def is_symmetric(M: flint.fmpq_mat) -> bool:
    """Whether ``M == M^T`` exactly.

    Parameters
    ----------
    M : flint.fmpq_mat
    """
    n = M.nrows()
    return M.ncols() == n and all(M[i, j] == M[j, i] for i in range(n) for j in range(i))


def _elimination(M: flint.fmpq_mat) -> tuple[bool, int]:
    """Exact symmetric elimination: (``M`` is PSD, its rank). ``M`` must be symmetric.

    A positive diagonal entry is the pivot (a congruence, so inertia is kept); when none is
    left, a negative diagonal entry, or a nonzero entry in a row whose diagonal is zero,
    shows an indefinite matrix (``[[0, b], [b, 0]]`` has eigenvalues ``+-b``); all zero
    means PSD.
    """
    n = M.nrows()
    a = [[M[i, j] for j in range(n)] for i in range(n)]
    live = list(range(n))
    rank = 0
    while live:
        k = next((i for i in live if a[i][i] > 0), None)
        if k is None:
            ok = all(a[i][j] == 0 for i in live for j in live)
            return ok, rank
        live.remove(k)
        rank += 1
        piv = a[k][k]
        for i in live:
            f = a[i][k] / piv
            if f == 0:
                continue
            for j in live:
                a[i][j] -= f * a[k][j]
    return True, rank


def is_psd(M: flint.fmpq_mat) -> bool:
    """Whether the rational matrix ``M`` is symmetric positive semidefinite (exact).

    Parameters
    ----------
    M : flint.fmpq_mat
    """
    return is_symmetric(M) and _elimination(M)[0]


def is_pd(M: flint.fmpq_mat) -> bool:
    """Whether the rational matrix ``M`` is symmetric positive definite (exact).

    Parameters
    ----------
    M : flint.fmpq_mat
    """
    if not is_symmetric(M):
        return False
    ok, rank = _elimination(M)
    return ok and rank == M.nrows()


# ------------------------------------------------------------------ the origin
@dataclass(frozen=True)
class OriginPart:
    """The principal part of ``G`` at ``s = 0``, exactly.

    Attributes
    ----------
    multiplicity : int
        Algebraic multiplicity of the eigenvalue 0 of ``A``.
    index : int
        Its index ``nu`` (size of the largest Jordan block; 0 when ``A`` is nonsingular).
    coefficients : tuple of flint.fmpq_mat
        ``R_1, ..., R_nu`` (each ``m x m``): ``G(s) = sum_k R_k / s^k + (analytic at 0)``.
    """

    multiplicity: int
    index: int
    coefficients: tuple[flint.fmpq_mat, ...]

    @property
    def order(self) -> int:
        """The order of the pole of ``G`` at 0 (0: no pole)."""
        nz = [k + 1 for k, R in enumerate(self.coefficients) if not _zero(R)]
        return max(nz, default=0)

    def coefficient(self, k: int) -> flint.fmpq_mat:
        """``R_k = lim s^k (G(s) - sum_{j > k} R_j / s^j)`` (zero beyond the index).

        Parameters
        ----------
        k : int
            ``k >= 1``.
        """
        if k <= len(self.coefficients):
            return self.coefficients[k - 1]
        m = self.coefficients[0].nrows() if self.coefficients else 0
        return flint.fmpq_mat(m, m)


def origin_part(plant: Plant) -> OriginPart | None:
    """The exact principal part of ``G`` at the origin (module docstring).

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    OriginPart or None
        None when the plant has more than :data:`ORIGIN_MAX` states.
    """
    n = plant.n_states
    if n > ORIGIN_MAX:
        return None
    A, B, C = exact(plant.A), exact(plant.B), exact(plant.C)
    # the index nu: the first power whose rank no longer drops
    power = A
    rank = A.rank()
    nu, prev = (0, n) if rank == n else (1, rank)
    while 0 < nu < n:
        nxt = power * A
        r = nxt.rank()
        if r == prev:
            break
        power, prev, nu = nxt, r, nu + 1
    if nu == 0:
        return OriginPart(0, 0, ())
    VN = _nullspace(power)  # generalized null space of A
    k = VN.ncols()
    R, r = power.rref()
    VR = _columns(power, _pivots(R, r))  # range(A^nu), invariant, complementary
    T = _hstack(VN, VR)
    P0 = VN * _rows(T.inv(), list(range(k)))
    coeffs = []
    X = P0 * B
    for _ in range(nu):
        coeffs.append(C * X)
        X = A * X
    return OriginPart(k, nu, tuple(coeffs))


def _to_float(M: flint.fmpq_mat) -> Array:
    return np.array([[float(M[i, j]) for j in range(M.ncols())] for i in range(M.nrows())])


def origin_witness_kind(part: OriginPart) -> tuple[str, str] | None:
    """The first exact not-NI condition at the origin that fails, as (kind, detail).

    Parameters
    ----------
    part : OriginPart

    Returns
    -------
    (str, str) or None
        ``origin_order`` (pole order above two), ``origin_residue`` (``R2`` not symmetric
        PSD) or ``origin_r1`` (``R1 + R1^T`` not PSD); None when all hold.
    """
    order = part.order
    if order == 0:
        return None
    if order > 2:
        return ("origin_order", f"G has a pole of order {order} at s = 0 (exact): the "
                "extended definition allows at most a double pole (lim s^3 G(s) != 0)")
    R2 = part.coefficient(2)
    if not is_symmetric(R2):
        return ("origin_residue", "lim s^2 G(s) is not symmetric (exact), so "
                "j(G(jw) - G(jw)^*) is indefinite for small w > 0")
    if not is_psd(R2):
        return ("origin_residue", "lim s^2 G(s) is symmetric but not positive semidefinite "
                f"(exact; eigenvalues {np.round(np.linalg.eigvalsh(_to_float(R2)), 6)})")
    R1 = part.coefficient(1)
    S = R1 + R1.transpose()
    if not is_psd(S):
        return ("origin_r1", "R1 + R1^T is not positive semidefinite (exact; R1 the 1/s "
                "coefficient of G at 0), so w j(G(jw) - G(jw)^*) -> R1 + R1^T has a negative "
                "eigenvalue as w -> 0+")
    return None


def _frequency_witness_check(plant: Plant, part: OriginPart, omega: float | None,
                             tol: Tolerances) -> VerificationReport:
    """``lambda_min(j(G(jw) - G(jw)^*)) < -witness max(||G(jw)||, ||D||)``, proved."""
    name = "j(G - G*) has a negative eigenvalue (pole at 0)"
    if part.order == 0:
        return VerificationReport(False, (Check(name, math.nan, 0.0, False, "G has no pole "
                                                "at the origin: use the 'frequency' kind"),))
    if omega is None or not (math.isfinite(omega) and omega > 0):
        return VerificationReport(False, (Check(name, math.nan, 0.0, False,
                                                "omega must be a finite number > 0"),))
    b = phi_bounds(plant, float(omega))
    if b is None:
        return VerificationReport(False, (Check(name, math.nan, 0.0, False, "G(j omega) "
                                                "could not be enclosed (a pole, or n too "
                                                "large)"),))
    _, high, gain = b
    scale = max(gain, norm2(plant.D), 1e-300)
    ok = high < -tol.witness * scale
    return VerificationReport(ok, (Check(
        name, high / scale, -tol.witness, ok, "upper bound of lambda_min(j(G - G^*)) with "
        "G(j omega) enclosed for the exact data (verified solve), relative to max(||G(jw)||, "
        "||D||) (G(0) is undefined)"),))


def check_origin_witness(plant: Plant, witness: Witness,
                         tol: Tolerances | None = None) -> VerificationReport:
    """Re-check a not-NI witness of :data:`ORIGIN_KINDS` from the plant alone.

    Parameters
    ----------
    plant : Plant
    witness : Witness
        Its ``kind`` one of :data:`ORIGIN_KINDS` (``omega`` for ``free_body_frequency``).
    tol : Tolerances, optional
        ``witness``: the floor of a frequency violation.

    Returns
    -------
    VerificationReport
        Passed when the condition ``kind`` names fails for the exact data.
    """
    kind = witness.kind
    if kind not in ORIGIN_KINDS:
        return VerificationReport(False, (Check("witness kind", math.nan, 0.0, False,
                                                f"unknown origin witness {kind!r}"),))
    part = origin_part(plant)
    if part is None:
        return VerificationReport(False, (Check(
            kind, math.nan, 0.0, False, f"exact analysis limited to n <= {ORIGIN_MAX}"),))
    if kind == "free_body_frequency":
        return _frequency_witness_check(plant, part, witness.omega, tol or Tolerances())
    found = origin_witness_kind(part)
    ok = found is not None and found[0] == kind
    meaning = found[1] if found is not None else "every condition at the origin holds"
    return VerificationReport(ok, (Check(kind, float(part.order), 2.0, ok,
                                         f"exact principal part at s = 0: {meaning}"),))


#: Frequencies per decade of the search for a ``free_body_frequency`` witness.
_PER_DECADE = 40
#: Candidates offered to the checker (most negative first).
_CANDIDATES = 6


def frequency_witness(plant: Plant, tol: Tolerances) -> Witness | None:
    """Search ``w > 0`` for a violation of condition 2 by a plant with a pole at 0.

    A float search (log grid over the pole magnitudes, and around each lightly damped pole);
    only a candidate that :func:`check_origin_witness` proves is returned.

    Parameters
    ----------
    plant : Plant
    tol : Tolerances

    Returns
    -------
    Witness or None
    """
    try:
        poles = np.linalg.eigvals(plant.A)
    except np.linalg.LinAlgError:
        return None
    mags = np.abs(poles)
    big = float(np.max(mags, initial=0.0))
    nz = mags[mags > 1e-6 * big] if big > 0 else mags[:0]
    lo = float(np.min(nz)) / 100 if nz.size else 1e-3
    hi = big * 100 if big > 0 else 1e3
    ws = list(np.logspace(math.log10(lo), math.log10(hi),
                          max(int(_PER_DECADE * math.log10(hi / lo)), 2)))
    for p in poles:
        if p.imag > 0:
            sig = max(abs(p.real), 1e-12 * abs(p))
            ws.extend(float(x) for x in p.imag + sig * np.array([-2, -1, -0.5, 0.5, 1, 2]))
    w = np.array(sorted({x for x in ws if x > 0 and math.isfinite(x)}))
    with np.errstate(all="ignore"):
        try:
            G = plant.freqresp(w)
        except (np.linalg.LinAlgError, ValueError):
            return None
    Phi = 1j * (G - np.conj(np.transpose(G, (0, 2, 1))))
    Phi = 0.5 * (Phi + np.conj(np.transpose(Phi, (0, 2, 1))))
    if not np.all(np.isfinite(Phi)):
        keep = np.all(np.isfinite(Phi), axis=(1, 2))
        w, G, Phi = w[keep], G[keep], Phi[keep]
    if w.size == 0:
        return None
    lam = np.linalg.eigvalsh(Phi)[:, 0] / np.maximum(np.linalg.norm(G, 2, axis=(1, 2)), 1e-300)
    for i in np.argsort(lam)[:_CANDIDATES]:
        if lam[i] >= -tol.witness:
            break
        wit = Witness("free_body_frequency", f"j(G(jw) - G(jw)^*) has a negative eigenvalue "
                      f"at w = {w[i]:.6g} rad/s (relative {lam[i]:.3g}; G has a pole at 0)",
                      omega=float(w[i]), eigenvalue=float(lam[i]))
        if check_origin_witness(plant, wit, tol).passed:
            return wit
    return None


# ------------------------------------------------------------------ second-order form
def second_order_form(plant: Plant) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
    """Position and velocity states of a realization ``q' = v``, ``v' = X q + Y v + B_v u``.

    A position is a state whose row of ``A`` is exactly a unit vector ``e_j`` (``j`` its
    velocity) and whose row of ``B`` is zero; the positions' velocities must be the other
    states, one each, and the output must read no velocity (checked by :func:`_is_form`,
    exactly). Any ordering: ``[q; v]`` as :meth:`nicert.Plant.from_second_order` builds it,
    modal pairs ``[q1, v1, q2, v2, ...]``, or an integrator appended to a velocity state.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    (positions, velocities) or None
    """
    n = plant.n_states
    if n % 2 or n == 0:
        return None
    A, B = plant.A, plant.B
    vel: dict[int, int] = {}
    for i in range(n):
        nz = np.flatnonzero(A[i])
        if nz.size == 1 and A[i, nz[0]] == 1.0 and nz[0] != i and not np.any(B[i]):
            vel[i] = int(nz[0])
    # a velocity can itself look like a position (v' = q of another pair): keep the states
    # whose target is not a candidate, then check the partition
    P = tuple(sorted(i for i, j in vel.items() if j not in vel))
    V = tuple(vel[i] for i in P)
    if 2 * len(P) != n or len(set(V)) != len(V) or not _is_form(plant, P, V):
        return None
    return P, V


def _is_form(plant: Plant, P: tuple[int, ...], V: tuple[int, ...]) -> bool:
    A, B, C = plant.A, plant.B, plant.C
    Pi, Vi = list(P), list(V)
    return bool(np.array_equal(A[np.ix_(Pi, Pi)], np.zeros((len(P), len(P))))
                and np.array_equal(A[np.ix_(Pi, Vi)], np.eye(len(P)))
                and not np.any(B[Pi]) and not np.any(C[:, Vi]))


@dataclass(frozen=True)
class SecondOrderProof:
    """The exact free-body NI proof of :func:`check_second_order`.

    Attributes
    ----------
    positions, velocities : tuple of int
        The state indices of ``q`` and ``q'``.
    M : flint.fmpq_mat
        The symmetric ``M~ > 0`` (``p x p``, exact rationals).
    """

    positions: tuple[int, ...]
    velocities: tuple[int, ...]
    M: flint.fmpq_mat

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (``M`` as rows of ``"p/q"`` strings)."""
        p = self.M.nrows()
        return {"route": "second_order", "positions": list(self.positions),
                "velocities": list(self.velocities),
                "M": [[str(self.M[i, j]) for j in range(p)] for i in range(p)]}

    @classmethod
    def from_dict(cls, data: Any, n_states: int) -> SecondOrderProof:
        """Validate a ``free_body`` field of a certificate file.

        Parameters
        ----------
        data : object
        n_states : int
            States of the certificate's plant.

        Raises
        ------
        CertificateFormatError
            Naming the field, for any type, size or value out of place.
        """
        if not isinstance(data, dict) or data.get("route") != "second_order":
            raise CertificateFormatError("field 'free_body': expected an object with route "
                                         "'second_order'")
        idx = []
        for name in ("positions", "velocities"):
            v = data.get(name)
            if (not isinstance(v, list) or len(v) != n_states // 2 or n_states % 2
                    or not all(isinstance(x, int) and not isinstance(x, bool)
                               and 0 <= x < n_states for x in v)):
                raise CertificateFormatError(
                    f"field 'free_body.{name}': expected {n_states // 2} state indices")
            idx.append(tuple(v))
        if len(set(idx[0]) | set(idx[1])) != n_states:
            raise CertificateFormatError("field 'free_body': positions and velocities must "
                                         "partition the states")
        rows = data.get("M")
        p = n_states // 2
        if not isinstance(rows, list) or len(rows) != p or not all(
                isinstance(r, list) and len(r) == p for r in rows):
            raise CertificateFormatError(f"field 'free_body.M': expected {p} rows of {p}")
        M = flint.fmpq_mat(p, p)
        for i, r in enumerate(rows):
            for j, x in enumerate(r):
                if (not isinstance(x, str) or len(x) > 2 * _DIGITS_MAX + 2
                        or not _RATIONAL.fullmatch(x)):
                    raise CertificateFormatError("field 'free_body.M': entries must be "
                                                 "rationals 'p/q' as strings")
                num, _, den = x.partition("/")
                if len(num.lstrip("-")) > _DIGITS_MAX or len(den) > _DIGITS_MAX:
                    raise CertificateFormatError(f"field 'free_body.M': more than "
                                                 f"{_DIGITS_MAX} digits")
                if den and int(den) == 0:
                    raise CertificateFormatError("field 'free_body.M': zero denominator")
                M[i, j] = flint.fmpq(int(num), int(den) if den else 1)
        return cls(idx[0], idx[1], M)


def check_second_order(plant: Plant, proof: SecondOrderProof) -> VerificationReport:
    """Decide, exactly, whether ``proof`` shows that ``plant`` is NI (extended definition).

    Parameters
    ----------
    plant : Plant
    proof : SecondOrderProof

    Returns
    -------
    VerificationReport
        The checks: the position/velocity form, ``D = D^T``, ``M~ = M~^T > 0``,
        ``M~ B_v = C_0^T``, ``K~ = -M~ X`` symmetric PSD, ``D~ + D~^T >= 0`` (``D~ = -M~ Y``),
        every one in exact rational arithmetic.

    References
    ----------
    Mabrok, Kallapur, Petersen, Lanzon, IEEE TAC 59(10), 2014, Definition (NI with free body
    dynamics) and the lemma that ``G`` is NI iff ``s (G(s) - D)`` is positive real; the
    proof that this ``M~`` makes it so is in docs/soundness.md [derived].
    """
    P, V = proof.positions, proof.velocities
    checks: list[Check] = []

    def add(name: str, ok: bool, meaning: str) -> VerificationReport | None:
        checks.append(Check(name, 0.0 if ok else 1.0, 0.0, ok, meaning))
        return None if ok else VerificationReport(False, tuple(checks))

    p = len(P)
    if p == 0 or p > SECOND_ORDER_MAX or len(V) != p or proof.M.nrows() != p:
        return VerificationReport(False, (Check("size", float(p), SECOND_ORDER_MAX, False,
                                                "positions, velocities and M~ must fit, "
                                                f"p <= {SECOND_ORDER_MAX}"),))
    bad = add("position/velocity form", sorted(P + V) == list(range(plant.n_states))
              and _is_form(plant, P, V),
              "A[q, q] = 0, A[q, v] = I, B[q] = 0 and C[:, v] = 0 exactly")
    if bad is not None:
        return bad
    bad = add("D = D^T", bool(np.array_equal(plant.D, plant.D.T)), "exact")
    if bad is not None:
        return bad
    Mt = proof.M
    bad = add("M~ = M~^T > 0", is_pd(Mt), "exact symmetric elimination, p positive pivots")
    if bad is not None:
        return bad
    A, B, C = plant.A, plant.B, plant.C
    Pi, Vi = list(P), list(V)
    X, Y = exact(A[np.ix_(Vi, Pi)]), exact(A[np.ix_(Vi, Vi)])
    Bv, C0 = exact(B[Vi]), exact(C[:, Pi])
    bad = add("M~ B_v = C_0^T", _zero(Mt * Bv - C0.transpose()), "exact")
    if bad is not None:
        return bad
    Kt = -(Mt * X)
    bad = add("K~ = -M~ X symmetric PSD", is_psd(Kt), "exact symmetric elimination")
    if bad is not None:
        return bad
    Dt = -(Mt * Y)
    add("D~ + D~^T >= 0", is_psd(Dt + Dt.transpose()), "exact symmetric elimination")
    return VerificationReport(all(c.passed for c in checks), tuple(checks))


def second_order_proof(plant: Plant, guess: Array | None = None) -> SecondOrderProof | None:
    """Propose ``M~`` for :func:`check_second_order`: the exact solution of its equalities.

    The equalities ``M~ = M~^T``, ``M~ B_v = C_0^T`` and ``M~ X = X^T M~`` are linear in the
    ``p (p + 1) / 2`` entries of ``M~``; they are solved exactly (reduced row echelon form).
    Where the solution is not unique, the free parameters come from a float least-squares fit
    to ``guess`` (the mass matrix when the plant carries it, else ``I``), rounded to floats:
    any choice is exact, the checker decides whether it is positive definite.

    Parameters
    ----------
    plant : Plant
    guess : ndarray, shape (p, p), optional

    Returns
    -------
    SecondOrderProof or None
        None when the plant is not in position/velocity form, is too large, or the
        equalities have no exact solution (e.g. the rounding of ``M^-1 B`` broke a MIMO
        collocation).
    """
    form = second_order_form(plant)
    if form is None:
        return None
    P, V = form
    p, m = len(P), plant.n_io
    if p > SECOND_ORDER_MAX:
        return None
    Pi, Vi = list(P), list(V)
    X = exact(plant.A[np.ix_(Vi, Pi)])
    Bv, C0 = exact(plant.B[Vi]), exact(plant.C[:, Pi])
    unk = [(i, j) for i in range(p) for j in range(i, p)]
    col = {ij: c for c, ij in enumerate(unk)}

    def var(i: int, j: int) -> int:
        return col[(i, j) if i <= j else (j, i)]

    eqs: list[tuple[dict[int, flint.fmpq], flint.fmpq]] = []
    for i in range(p):  # (M~ B_v)[i, k] = C_0[k, i]
        for k in range(m):
            row: dict[int, flint.fmpq] = {}
            for j in range(p):
                if Bv[j, k] != 0:
                    c = var(i, j)
                    row[c] = row.get(c, flint.fmpq(0)) + Bv[j, k]
            eqs.append((row, C0[k, i]))
    for i in range(p):  # (M~ X)[i, j] = (M~ X)[j, i]
        for j in range(i + 1, p):
            row = {}
            for t in range(p):
                for c, coef in ((var(i, t), X[t, j]), (var(j, t), -X[t, i])):
                    if coef != 0:
                        row[c] = row.get(c, flint.fmpq(0)) + coef
            eqs.append((row, flint.fmpq(0)))
    nu = len(unk)
    E = flint.fmpq_mat(len(eqs), nu + 1)
    for r, (row, rhs) in enumerate(eqs):
        for c, v in row.items():
            E[r, c] = v
        E[r, nu] = rhs
    R, rank = E.rref()
    piv = _pivots(R, rank)
    if nu in piv:  # inconsistent
        return None
    free = [c for c in range(nu) if c not in piv]
    g = np.eye(p) if guess is None else np.asarray(guess, dtype=float)
    target = np.array([g[i, j] for i, j in unk])
    z = np.zeros(len(free))
    if free:
        # x = x_p + N z with x_p (free = 0) and the null-space columns N, in floats
        xp = np.zeros(nu)
        Nf = np.zeros((nu, len(free)))
        for r, c in enumerate(piv):
            xp[c] = float(R[r, nu])
            for k, f in enumerate(free):
                Nf[c, k] = -float(R[r, f])
        for k, f in enumerate(free):
            Nf[f, k] = 1.0
        z = np.linalg.lstsq(Nf, target - xp, rcond=None)[0]
        if not np.all(np.isfinite(z)):
            return None
    x = [flint.fmpq(0)] * nu
    for k, f in enumerate(free):
        x[f] = flint.fmpq(*float(z[k]).as_integer_ratio())
    for r, c in enumerate(piv):
        val = R[r, nu]
        for f in free:
            if R[r, f] != 0:
                val -= R[r, f] * x[f]
        x[c] = val
    Mt = flint.fmpq_mat(p, p)
    for (i, j), c in col.items():
        Mt[i, j] = x[c]
        Mt[j, i] = x[c]
    return SecondOrderProof(P, V, Mt)


# ------------------------------------------------------------------ the exact split
def _nilpotent(M: Array) -> bool:
    """Whether the float matrix ``M`` (taken as exact) is nilpotent: ``M^k = 0``."""
    k = M.shape[0]
    E = exact(M)
    P = E
    for _ in range(k - 1):
        if _zero(P):
            return True
        P = P * E
    return _zero(P)


def split_states(plant: Plant) -> tuple[int, ...] | None:
    """States of the exactly decoupled, exactly nilpotent blocks of ``A``, if any.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    tuple of int or None
        The union of the connected components of the pattern of ``A`` whose block is
        nilpotent in exact arithmetic; None when there is none or the plant is too large.
    """
    if plant.n_states > ORIGIN_MAX:
        return None
    A = plant.A
    out: list[int] = []
    for idx in components(A, A):
        if _nilpotent(A[np.ix_(idx, idx)]):
            out.extend(int(i) for i in idx)
    return tuple(sorted(out)) or None


@dataclass(frozen=True, eq=False)
class SplitProof:
    """The split proof: rigid-body blocks ``origin_states``, the remainder's NI-lemma ``Y``.

    Attributes
    ----------
    origin_states : tuple of int
        States of the exactly decoupled nilpotent blocks (``G_0``).
    Y : ndarray or None
        The Definition-1 NI-lemma matrix of the remainder ``G_r`` (None when there is no
        remainder).
    """

    origin_states: tuple[int, ...]
    Y: Array | None

    def parts(self, plant: Plant) -> tuple[Plant, Plant | None]:
        """``G_0`` (the origin blocks, ``D = 0``) and ``G_r`` (the rest, with ``D``).

        Parameters
        ----------
        plant : Plant
        """
        S0 = list(self.origin_states)
        S1 = [i for i in range(plant.n_states) if i not in set(S0)]
        A, B, C = plant.A, plant.B, plant.C
        m = plant.n_io
        G0 = Plant(A[np.ix_(S0, S0)], B[S0], C[:, S0], np.zeros((m, m)))
        Gr = Plant(A[np.ix_(S1, S1)], B[S1], C[:, S1], plant.D) if S1 else None
        return G0, Gr

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary."""
        return {"route": "split", "origin_states": list(self.origin_states),
                "Y": None if self.Y is None else np.asarray(self.Y).tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any], n_states: int,
                  read_matrix: Callable[[Any, str], Array]) -> SplitProof:
        """Validate a ``free_body`` field of route ``split``.

        Parameters
        ----------
        data : dict
        n_states : int
        read_matrix : callable
            The certificate reader's matrix field parser
            (:func:`nicert.ni.certificate.matrix_field`).

        Raises
        ------
        CertificateFormatError
            Naming the field.
        """
        v = data.get("origin_states")
        if (not isinstance(v, list) or not v or len(set(v)) != len(v) or not all(
                isinstance(x, int) and not isinstance(x, bool) and 0 <= x < n_states
                for x in v)):
            raise CertificateFormatError("field 'free_body.origin_states': expected distinct "
                                         "state indices")
        Y = data.get("Y")
        if Y is not None:
            Y = read_matrix(Y, "free_body.Y")
            k = n_states - len(v)
            if Y.shape != (k, k):
                raise CertificateFormatError(f"field 'free_body.Y': expected {k} x {k}")
        return cls(tuple(sorted(v)), Y)


def check_split(plant: Plant, proof: SplitProof) -> VerificationReport:
    """The exact half of the split proof (module docstring).

    Parameters
    ----------
    plant : Plant
    proof : SplitProof

    Returns
    -------
    VerificationReport
        Checks: ``D = D^T``, the blocks exactly decoupled, the origin blocks exactly nilpotent, the
        principal part ``G_0`` of order at most two with ``R2`` symmetric PSD and
        ``R1 + R1^T`` PSD, and a ``Y`` exactly when there is a remainder. The remainder's
        Definition-1 conditions are checked by the caller.
    """
    checks: list[Check] = []

    def add(name: str, ok: bool, meaning: str) -> bool:
        checks.append(Check(name, 0.0 if ok else 1.0, 0.0, ok, meaning))
        return ok

    n = plant.n_states
    S0 = list(proof.origin_states)
    S1 = [i for i in range(n) if i not in set(S0)]
    ok = add("states", n <= ORIGIN_MAX and all(0 <= i < n for i in S0) and len(set(S0)) ==
             len(S0) > 0 and (proof.Y is None) == (not S1),
             f"origin states within the plant (n <= {ORIGIN_MAX}), a Y iff there is a rest")
    if ok:
        ok = add("D = D^T", bool(np.array_equal(plant.D, plant.D.T)),
                 "exact (with no remainder, nothing else checks D)")
    if ok:
        A = plant.A
        ok = add("blocks decoupled", not np.any(A[np.ix_(S0, S1)]) and not np.any(
            A[np.ix_(S1, S0)]), "A[origin, rest] = 0 and A[rest, origin] = 0 exactly")
    if ok:
        ok = add("origin blocks nilpotent", _nilpotent(plant.A[np.ix_(S0, S0)]),
                 "A[origin, origin]^k = 0 in exact arithmetic")
    if ok:
        G0, _ = proof.parts(plant)
        part = origin_part(G0)
        found = None if part is None else origin_witness_kind(part)
        add("G_0 = R1/s + R2/s^2 NI", part is not None and found is None,
            "exact: order <= 2, R2 symmetric PSD, R1 + R1^T PSD"
            + ("" if found is None else f" ({found[1]})"))
    return VerificationReport(all(c.passed for c in checks), tuple(checks))


def proof_from_dict(data: Any, n_states: int, read_matrix: Callable[[Any, str], Array]
                    ) -> SecondOrderProof | SplitProof:
    """The ``free_body`` field of a certificate file, validated.

    Parameters
    ----------
    data : object
    n_states : int
    read_matrix : callable
        Parser of a float matrix field (see :meth:`SplitProof.from_dict`).

    Raises
    ------
    CertificateFormatError
        Naming the field.
    """
    if isinstance(data, dict) and data.get("route") == "split":
        return SplitProof.from_dict(data, n_states, read_matrix)
    if isinstance(data, dict) and data.get("route") == "second_order":
        return SecondOrderProof.from_dict(data, n_states)
    raise CertificateFormatError("field 'free_body': expected an object with route "
                                 "'second_order' or 'split'")
