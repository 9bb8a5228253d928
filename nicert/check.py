"""The trusted checker: decides whether an NI-lemma matrix ``Y`` or a not-NI witness holds.

This module is the small kernel that every verdict of nicert goes through, in
:func:`nicert.certify` and in :meth:`nicert.NICertificate.verify` alike. It imports no solver,
no route to ``Y`` and no frequency search: only numpy, scipy's dense linear algebra and
python-flint's ball and rational arithmetic. What it proves, and the bound behind each
comparison, is written out in ``docs/soundness.md``; the short form:

``check_lemma(plant, Y)``
    Works in the coordinates ``S = diag(Y)^{-1/2}`` rounded to powers of two, so the change of
    coordinates is exact. ``Y > 0`` by Rump's floating-point Cholesky test (rigorous).
    ``A Y + Y A^T <= delta I`` with ``delta`` an upper bound that includes the rounding of the
    product (ball arithmetic for ``n <= 400``, Higham's ``gamma_k`` bound above) and of the
    symmetric eigensolver. From it, every pole ``p`` satisfies ``Re p <= mu = delta /
    (2 lambda_min(Y))`` (exact for the data). The check demands ``delta`` at the rounding
    level *and*, for every pole not resolved as strictly stable, ``mu <= resolution * u * |p|``
    (``u = 2^-53``): no pole may hide a damping ratio below ``-resolution * u``, whatever the
    scale of the other poles. Exactly decoupled blocks of ``(A, Y)`` are judged on their own.
    ``||B + A Y C^T|| + rounding <= equality ||B||`` (all in the scaled coordinates), and
    ``D = D^T`` exactly.
``check_witness(plant, witness)``
    ``feedthrough``: ``D != D^T`` exactly. ``dc_gain``: ``G(0) != G(0)^T`` in exact rational
    arithmetic. ``frequency``: ``G(j omega)`` enclosed in ball arithmetic and
    ``v^* j(G - G^*) v < -witness * scale ||v||^2`` proved for an explicit ``v``. ``pole``
    (right half plane): a symmetric ``X`` with ``A X + X A^T > 0`` (proved) and
    ``v^T X v > 0`` (proved) shows an eigenvalue in ``Re s > 0`` by the inertia theorem, and
    the mode is controllable and observable by a PBH margin; ``pole`` at the origin: ``A`` is
    singular in exact rational arithmetic and the pole is one of ``G``. ``residue``: the
    residue is recomputed by a contour integral of ``G`` independent of the eigenvectors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import flint
import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from nicert.errors import ToleranceError
from nicert.plant import Plant

__all__ = [
    "Check",
    "LemmaCheck",
    "Tolerances",
    "VerificationReport",
    "Witness",
    "check_lemma",
    "check_witness",
    "is_spd",
    "pole_bounds",
    "pole_bounds_full",
]

Array = NDArray[Any]
#: Unit roundoff of IEEE double precision.
U = 2.0 ** -53
#: Largest order for which products are enclosed in ball arithmetic (above: gamma bounds).
BALL_MAX = 400
#: Largest order for which a frequency witness is enclosed in ball arithmetic.
WITNESS_BALL_MAX = 300
#: Largest order for the (slow) complex ball Gaussian elimination fallback.
ACB_MAX = 130
#: Largest order for exact rational arithmetic (origin poles, G(0) asymmetry).
EXACT_MAX = 60
_PREC = 160  # bits of the ball arithmetic
_REFINE = 12  # most steps of iterative refinement with exact residuals


def gamma(k: int) -> float:
    """Higham's ``gamma_k = k u / (1 - k u)``: the relative error of a sum of ``k`` terms."""
    return k * U / (1.0 - k * U)


# ------------------------------------------------------------------------- data types
@dataclass(frozen=True)
class Tolerances:
    """Stated margins of the checker (each is a margin, not a fudge factor).

    Attributes
    ----------
    equality : float
        Largest relative backward error of ``B`` that an ``ni`` certificate may leave:
        ``||S(B + A Y C^T)|| + rounding <= equality * ||S B||``. The certificate then proves
        that the plant with ``B`` replaced by ``-A Y C^T`` is NI.
    witness : float
        Relative size of a violation of Definition 1 below which it is not reported (and
        above which ``ni`` is refused): ``lambda_min(j(G(jw) - G(jw)^*))`` against
        ``witness * max(||G(jw)||, ||G(0)||, ||D||)``.
    resolution : float
        Pole resolution in units of the roundoff ``u = 2^-53``: a pole ``p`` that is not
        resolved as strictly stable must satisfy ``Re p <= resolution * u * |p|`` (a damping
        ratio of at least ``-resolution * u``).
    """

    equality: float = 1e-9
    witness: float = 1e-9
    resolution: float = 32.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ToleranceError(
                    f"tolerance {f.name!r}: expected a number, got {type(v).__name__}")
            if not math.isfinite(v) or v <= 0:
                raise ToleranceError(
                    f"tolerance {f.name!r}: must be finite and > 0, got {v!r}")
        if self.equality >= 1 or self.witness >= 1:
            raise ToleranceError("tolerances 'equality' and 'witness' must be < 1")
        if self.resolution < 1:
            raise ToleranceError(f"tolerance 'resolution': must be >= 1, got {self.resolution}")

    @classmethod
    def from_mapping(cls, data: Any) -> Tolerances:
        """Build from a mapping (a certificate file), rejecting unknown or bad fields.

        Parameters
        ----------
        data : mapping
            Field names to numbers.

        Raises
        ------
        ToleranceError
            If ``data`` is not a mapping, names an unknown field or holds a bad value.
        """
        if not isinstance(data, dict):
            raise ToleranceError(f"tolerances: expected an object, got {type(data).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ToleranceError(f"tolerances: unknown field(s) {unknown}")
        return cls(**data)

    def for_ni(self, other: Tolerances | None = None) -> Tolerances:
        """The stricter set for judging an ``ni`` claim (smaller everywhere).

        Parameters
        ----------
        other : Tolerances, optional
            Second set (default: the defaults).
        """
        o = other or Tolerances()
        return Tolerances(min(self.equality, o.equality), min(self.witness, o.witness),
                          min(self.resolution, o.resolution))

    def for_not_ni(self, other: Tolerances | None = None) -> Tolerances:
        """The stricter set for judging a witness (a violation must exceed the larger floor).

        Parameters
        ----------
        other : Tolerances, optional
            Second set (default: the defaults).
        """
        o = other or Tolerances()
        return Tolerances(min(self.equality, o.equality), max(self.witness, o.witness),
                          min(self.resolution, o.resolution))


@dataclass(frozen=True)
class Witness:
    """Why a plant is not NI, in a form anyone can re-check.

    Attributes
    ----------
    kind : str
        ``"frequency"`` (``j(G(jw) - G(jw)^*)`` has a negative eigenvalue at ``omega``),
        ``"pole"`` (a pole in the open right half plane or at the origin), ``"residue"``
        (the residue of a ``jw``-axis pole is not Hermitian PSD), ``"feedthrough"``
        (``D != D^T``) or ``"dc_gain"`` (``G(0)`` not symmetric).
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

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or not isinstance(self.detail, str):
            raise TypeError("witness: 'kind' and 'detail' must be strings")
        for name in ("omega", "eigenvalue", "pole_real", "pole_imag"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise TypeError(f"witness field {name!r}: expected a number or null, "
                                f"got {type(v).__name__}")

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
    """Result of a check.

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
    margins: dict[str, float] = field(default_factory=dict)
    residuals: dict[str, float] = field(default_factory=dict)


def _report(checks: list[Check]) -> VerificationReport:
    return VerificationReport(all(c.passed for c in checks), tuple(checks))


def _fail(name: str, meaning: str) -> VerificationReport:
    return VerificationReport(False, (Check(name, math.nan, 0.0, False, meaning),))


# ---------------------------------------------------------------- rigorous primitives
def is_spd(M: Array) -> bool:
    """Whether the symmetric floating-point matrix ``M`` is positive definite (proved).

    Rump's test: if the floating-point Cholesky factorization of ``M - c I`` succeeds with
    ``c = 2 gamma_{n+2} tr(M)`` (twice the constant of Rump 2006, Theorem 2.4, which also
    covers the rounding of the shift), then ``M`` is positive definite. When that fails (an
    ill-conditioned ``M``) and ``n <= BALL_MAX``, the same test on a preconditioned
    congruence ``Z M Z^T`` enclosed in ball arithmetic.

    Parameters
    ----------
    M : ndarray, shape (n, n)
        Exactly symmetric.

    Returns
    -------
    bool

    References
    ----------
    S. M. Rump, "Verification of positive definiteness", BIT 46 (2006) 433-452.
    """
    n = M.shape[0]
    d = np.diag(M)
    if not np.all(np.isfinite(M)) or np.any(d <= 0) or not np.array_equal(M, M.T):
        return False
    if _rump(M):
        return True
    return n <= BALL_MAX and _preconditioned_spd(M)


def _rump(M: Array) -> bool:
    n = M.shape[0]
    c = 2.0 * gamma(n + 2) * float(np.sum(np.diag(M))) + 4.0 * n * 2.0 ** -1022
    try:
        sla.cholesky(M - c * np.eye(n), lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return False
    return True


def _preconditioned_spd(M: Array) -> bool:
    """``M > 0`` through the congruence ``Z M Z^T ~ I`` with ``Z = R^{-T}`` (``M ~ R^T R``).

    ``Z`` is an exact floating-point matrix; ``Z M Z^T`` is enclosed in ball arithmetic and
    proved positive definite by Rump's test on its midpoint shifted by the enclosure radius.
    Then ``Z`` is nonsingular and ``M > 0`` (Sylvester's law of inertia). This proves
    definiteness of matrices far too ill-conditioned for the plain test.
    """
    n = M.shape[0]
    try:
        R = sla.cholesky(M, lower=False, check_finite=False)
        Z = sla.solve_triangular(R, np.eye(n), trans="T", lower=False, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return False
    if not np.all(np.isfinite(Z)):
        return False
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        Zb = _arb(Z)
        mid, rad = _ball_to_numpy(Zb * _arb(M) * Zb.transpose())
    finally:
        flint.ctx.prec = old
    mid = 0.5 * (mid + mid.T)
    r = float(np.max(np.sum(rad, axis=1))) * (1 + 4 * U)
    return _rump(mid - r * np.eye(n))


def _pow2_scaling(d: Array) -> Array:
    """Powers of two ``s`` with ``s^2 d`` close to one (so scaling by ``s`` is exact)."""
    return np.exp2(-np.round(np.log2(d) / 2.0))


def _ball_sym_product(A: Array, Y: Array) -> tuple[Array, Array]:
    """``A Y + Y A^T`` in ball arithmetic: midpoints (floats) and a radius bound."""
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        fa = flint.arb_mat(A.tolist())
        fy = flint.arb_mat(Y.tolist())
        P = fa * fy
        L = P + P.transpose()
        n = A.shape[0]
        mid = np.empty((n, n))
        rad = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                x = L[i, j]
                mid[i, j] = float(x.mid())
                rad[i, j] = float(x.rad())
    finally:
        flint.ctx.prec = old
    # the float midpoint is off the ball's midpoint by at most u |mid|; radius rounded up
    rad = (rad + U * np.abs(mid)) * (1.0 + 4 * U) + 2.0 ** -1022
    mid = 0.5 * (mid + mid.T)
    return mid, np.maximum(rad, rad.T)


def _sym_product_bound(A: Array, Y: Array) -> tuple[Array, Array]:
    """``fl(A Y + Y A^T)`` and Higham's elementwise bound ``gamma_{n+2} (|A||Y| + |Y||A|^T)``."""
    n = A.shape[0]
    P = A @ Y
    L = P + P.T
    L = 0.5 * (L + L.T)
    aA, aY = np.abs(A), np.abs(Y)
    Q = aA @ aY
    E = 2.0 * gamma(n + 2) * (Q + Q.T)  # factor 2 covers the rounding of the bound itself
    return L, E


def _lambda_max_upper(L: Array, E: Array) -> float:
    """Upper bound on ``lambda_max`` of every symmetric matrix within ``E`` of ``L``.

    ``lambda_max(L + F) <= lambda~ + ||E||_inf + n u ||L||_2``: Weyl's inequality for the
    enclosure, and the backward error ``p(n) u ||L||`` of the symmetric eigensolver with
    ``p(n) = n`` (LAPACK Users' Guide, section 4.7).
    """
    n = L.shape[0]
    ev = np.linalg.eigvalsh(L)
    nL = float(np.max(np.abs(ev))) if ev.size else 0.0
    return float(ev[-1]) + float(np.max(np.sum(E, axis=1))) + n * U * nL * (1 + 4 * n * U)


def _lambda_min_lower(Y: Array) -> float:
    """Lower bound on ``lambda_min(Y)`` (same eigensolver bound as above)."""
    n = Y.shape[0]
    ev = np.linalg.eigvalsh(Y)
    return float(ev[0]) - n * U * float(np.max(np.abs(ev))) * (1 + 4 * n * U)


def _components(A: Array, Y: Array) -> list[Array]:
    """Index sets of the exactly decoupled blocks of ``(A, Y)`` (connected components)."""
    G = (A != 0) | (Y != 0)
    n = G.shape[0]
    if np.count_nonzero(G) == n * n:  # dense: one block
        return [np.arange(n)]
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    k, labels = connected_components(csr_matrix(G | G.T), directed=False)
    return [np.flatnonzero(labels == i) for i in range(k)]


def pole_bounds(A: Array) -> tuple[NDArray[np.complex128], Array]:
    """Eigenvalues of ``A`` and a first-order bound on the error of each.

    Exactly decoupled blocks of ``A`` (connected components of its sparsity pattern) are
    treated one by one, so a slow block is judged by its own norm. Within a block the
    eigenvalues are computed on the balanced matrix ``A_b`` (exact diagonal similarity by
    powers of two); the computed ``p~_i`` are exact for ``A_b + F`` with
    ``||F|| <= n u ||A_b||`` (backward stability of the QR algorithm, ``p(n) = n``), so to first
    order ``|p_i - p~_i| <= kappa_i n u ||A_b||_F`` with ``kappa_i = ||x_i|| ||y_i|| /
    |y_i^* x_i|`` the condition number of the eigenvalue (right and left eigenvectors).

    Parameters
    ----------
    A : ndarray, shape (n, n)

    Returns
    -------
    poles : ndarray of complex, shape (n,)
    err : ndarray, shape (n,)
        ``inf`` where the eigenvectors are numerically dependent (``kappa`` not finite).
    """
    poles, err, _ = pole_bounds_full(A)
    return poles, err


def pole_bounds_full(A: Array) -> tuple[NDArray[np.complex128], Array, NDArray[np.bool_]]:
    """:func:`pole_bounds` and which poles are proved to lie exactly on the imaginary axis.

    The proof applies to blocks whose sparsity graph is bipartite with a zero diagonal
    (``S A S = -A`` for a diagonal ``S`` of signs, e.g. an undamped mechanical model
    ``[[0, E], [-F, 0]]`` in any ordering of positions and velocities), see
    :func:`_gershgorin_radii`.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    """
    n = A.shape[0]
    poles = np.empty(n, dtype=complex)
    err = np.empty(n)
    axis = np.zeros(n, dtype=bool)
    for idx in _components(A, np.zeros_like(A)):
        w, e, ax = _block_pole_bounds(A[np.ix_(idx, idx)])
        poles[idx] = w
        err[idx] = e
        axis[idx] = ax
    return poles, err, axis


def _mirror_symmetric(A: Array) -> bool:
    """Whether ``S A S = -A`` for a diagonal ``S`` of signs (bipartite sparsity, zero diagonal)."""
    n = A.shape[0]
    if n % 2 or np.any(np.diag(A) != 0):
        return False
    G = (A != 0) | (A.T != 0)
    color = np.zeros(n, dtype=int)
    for start in range(n):
        if color[start]:
            continue
        color[start] = 1
        stack = [start]
        while stack:
            i = stack.pop()
            for j in np.flatnonzero(G[i]):
                if color[j] == 0:
                    color[j] = -color[i]
                    stack.append(int(j))
                elif color[j] == color[i]:
                    return False
    return True


def _block_pole_bounds(A: Array) -> tuple[NDArray[np.complex128], Array, NDArray[np.bool_]]:
    n = A.shape[0]
    Ab, _ = sla.matrix_balance(A, permute=False, separate=True)
    w, vl, vr = sla.eig(Ab, left=True, right=True, check_finite=False)
    num = np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0)
    den = np.abs(np.sum(vl.conj() * vr, axis=0))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        kappa = np.where(den > 0, num / den, np.inf)
        nA = float(np.linalg.norm(Ab))
        err = kappa * n * U * nA * 2.0  # factor 2: rounding of kappa and of the norm
    err = np.where(np.isfinite(err), err, np.inf)
    w = np.asarray(w, dtype=complex)
    axis = np.zeros(n, dtype=bool)
    # where the verdict on a pole rests on a margin of less than 64 first-order error bounds,
    # replace the first-order bound by a rigorous inclusion when one can be proved
    close = (np.abs(w.real) <= 64 * err) | (np.abs(w) <= 64 * err)
    if np.any(close) and n <= WITNESS_BALL_MAX:
        res = _gershgorin_radii(Ab, w, vr, np.flatnonzero(close),
                                reflect=_mirror_symmetric(Ab))
        if res is not None:
            tight, axis = res
            err = np.where(np.isfinite(tight), tight, err)
    return w, np.asarray(err), axis


def _acb_pair(hi: NDArray[np.complex128], lo: NDArray[np.complex128]) -> tuple[Any, Any]:
    """Real and imaginary arb matrices of the exact sum ``hi + lo``."""
    return _arb(hi.real) + _arb(lo.real), _arb(hi.imag) + _arb(lo.imag)


def _gershgorin_radii(A: Array, w: NDArray[np.complex128], V: NDArray[np.complex128],
                      targets: Array, reflect: bool = False
                      ) -> tuple[Array, NDArray[np.bool_]] | None:
    """Rigorous radii of isolated inclusions of the eigenvalues ``targets`` (else ``inf``).

    The target eigenpairs are refined by two Newton steps on the bordered system with
    residuals in ball arithmetic, and kept as unevaluated sums ``hi + lo``. With the exact
    matrix ``V = V_hi + V_lo``, ``E = V^{-1} (A V - V Lambda)`` is enclosed (``Z ~ V_hi^{-1}``,
    ``F = I - Z V`` in ball arithmetic, ``|E - Z W| <= ||F|| ||Z W|| / (1 - ||F||)``); the
    eigenvalues of ``A`` are those of ``Lambda + E``. For each target ``i`` a diagonal
    similarity scales row ``i`` by ``eps`` and column ``i`` by ``1/eps``
    (``eps = sqrt(max_j |E_ji| / R_i)``); when disc ``i`` is then disjoint from all others it
    holds exactly one eigenvalue (Gershgorin's theorem), within ``|E_ii| + eps R_i`` of
    ``lambda_i``.

    With ``reflect`` (``A`` is exactly similar to ``-A``, so its spectrum is symmetric under
    ``lambda -> -conj(lambda)``), disc ``i`` is also tried centred on the imaginary axis
    (radius enlarged by ``|Re centre|``): isolated, it holds one eigenvalue together with its
    mirror image, which is then the same eigenvalue -- exactly on the imaginary axis. The
    second return value marks those proofs.
    """
    n = A.shape[0]
    V = V.astype(complex).copy()
    Vlo = np.zeros_like(V)
    lam = w.astype(complex).copy()
    lam_lo = np.zeros_like(lam)
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        Ab = _arb(A)
        for i in targets:
            k = int(np.argmax(np.abs(V[:, i])))
            V[:, i] = V[:, i] / V[k, i]
            for _ in range(2):
                xr, xi = _acb_pair(V[:, i:i + 1], Vlo[:, i:i + 1])
                lr = float(lam[i].real) + flint.arb(float(lam_lo[i].real))
                li = float(lam[i].imag) + flint.arb(float(lam_lo[i].imag))
                rr = Ab * xr - (xr * lr - xi * li)
                ri = Ab * xi - (xr * li + xi * lr)
                r = _ball_to_numpy(rr)[0][:, 0] + 1j * _ball_to_numpy(ri)[0][:, 0]
                J = np.zeros((n + 1, n + 1), dtype=complex)
                J[:n, :n] = A - lam[i] * np.eye(n)
                J[:n, n] = -V[:, i]
                J[n, k] = 1.0
                try:
                    sol = np.linalg.solve(J, np.append(-r, 0.0))
                except np.linalg.LinAlgError:
                    break
                Vlo[:, i] += sol[:n]
                lam_lo[i] += sol[n]
        Vr, Vi = _acb_pair(V, Vlo)
        Lr = [float(lam[j].real) + flint.arb(float(lam_lo[j].real)) for j in range(n)]
        Li = [float(lam[j].imag) + flint.arb(float(lam_lo[j].imag)) for j in range(n)]
        Dr = flint.arb_mat(n, n)
        Di = flint.arb_mat(n, n)
        for j in range(n):
            Dr[j, j] = Lr[j]
            Di[j, j] = Li[j]
        Wr = Ab * Vr - (Vr * Dr - Vi * Di)
        Wi = Ab * Vi - (Vr * Di + Vi * Dr)
        try:
            Z = np.linalg.inv(V)
        except np.linalg.LinAlgError:
            return None
        Zr, Zi = _arb(Z.real), _arb(Z.imag)
        Fr, Fi = _cmul(Zr, Zi, Vr, Vi)
        f_m, f_r = _ball_to_numpy(Fr)
        g_m, g_r = _ball_to_numpy(Fi)
        F = np.abs(np.eye(n) - f_m) + f_r + np.abs(g_m) + g_r
        rho = float(np.max(np.sum(F, axis=1)))
        Pr, Pi = _cmul(Zr, Zi, Wr, Wi)
        p_m, p_r = _ball_to_numpy(Pr)
        q_m, q_r = _ball_to_numpy(Pi)
    finally:
        flint.ctx.prec = old
    if not rho < 0.5:
        return None
    P = np.abs(p_m + 1j * q_m) + p_r + q_r
    E = P + rho / (1 - rho) * float(np.max(np.sum(P, axis=1))) * (1 + 8 * U)
    centers = lam + lam_lo
    E = E + np.diag(2 * U * np.abs(centers))  # rounding of the centres to complex floats
    d = np.diag(E).copy()
    off = E - np.diag(d)
    R = off.sum(axis=1)
    out = np.full(n, np.inf)
    axis = np.zeros(n, dtype=bool)
    for i in targets:
        col = off[:, i]
        c = float(np.max(col)) if n > 1 else 0.0
        eps = math.sqrt(c / R[i]) if R[i] > 0 and c > 0 else (1e-30 if R[i] > 0 else 1.0)
        ri = d[i] + eps * R[i]
        others = d + R - col + col / eps
        dist = np.abs(centers - centers[i])
        dist[i] = np.inf
        if np.all(dist > ri + others):
            out[i] = ri + abs(centers[i] - w[i])
        if reflect:
            ci = 1j * centers[i].imag
            rr = ri + abs(centers[i].real)
            dist = np.abs(centers - ci)
            dist[i] = np.inf
            axis[i] = bool(np.all(dist > rr + others))
    return out, axis


def _equality_bound(A: Array, B: Array, C: Array, Y: Array) -> float:
    """Upper bound on ``||B + A Y C^T||_F`` for the exact data.

    Ball arithmetic for ``n <= BALL_MAX``; above, the float residual plus Higham's bound
    ``2 gamma_{2n+2} || |B| + |A| |Y| |C|^T ||``.
    """
    n = A.shape[0]
    if n > BALL_MAX:
        R = B + A @ (Y @ C.T)
        rnd = 2.0 * gamma(2 * n + 2) * float(np.linalg.norm(
            np.abs(B) + np.abs(A) @ (np.abs(Y) @ np.abs(C).T)))
        return float(np.linalg.norm(R)) + rnd
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        Rb = _arb(B) + _arb(A) * (_arb(Y) * _arb(C.T))
        mid, rad = _ball_to_numpy(Rb)
    finally:
        flint.ctx.prec = old
    return float(np.sqrt(np.sum((np.abs(mid) + rad) ** 2))) * (1 + 4 * U)


# ----------------------------------------------------------------------- the NI lemma
def check_lemma(plant: Plant, Y: Array, tol: Tolerances | None = None) -> LemmaCheck:
    """Decide whether ``Y`` proves the NI lemma for ``plant`` (see the module docstring).

    Parameters
    ----------
    plant : Plant
        The realization ``(A, B, C, D)``; shapes ``(n, n)``, ``(n, m)``, ``(m, n)``, ``(m, m)``.
    Y : ndarray, shape (n, n)
        The candidate; its symmetric part ``(Y + Y^T) / 2`` (exactly symmetric in floating
        point) is what is judged.
    tol : Tolerances, optional

    Returns
    -------
    LemmaCheck
        The report (checks ``Y > 0``, ``AY + YA^T <= 0``, ``poles``, ``B + AYC^T = 0``,
        ``D = D^T``), the margins (``y_min_eig``: smallest eigenvalue of the scaled ``Y``;
        ``lyapunov_max_eig``: upper bound on ``lambda_max`` of the scaled ``AY + YA^T``
        relative to ``||An|| ||Yn||``; ``abscissa_bound``: ``mu``, the bound on ``Re p``
        this ``Y`` implies, in rad/s) and the residuals (``equality``, ``symmetry_Y``).

    References
    ----------
    Lemma 1 (NI lemma) of the paper; sufficiency holds without minimality.
    """
    tol = tol or Tolerances()
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    n = A.shape[0]
    Y = np.asarray(Y, dtype=float)
    if Y.shape != (n, n) or not np.all(np.isfinite(Y)):
        return LemmaCheck(_fail("shape", f"Y must be a finite {n}x{n} matrix"))
    checks: list[Check] = []
    nYraw = max(float(np.linalg.norm(Y)), 1e-300)
    asym = float(np.linalg.norm(Y - Y.T)) / nYraw
    Ys = 0.5 * (Y + Y.T)
    d = np.diag(Ys)
    if np.any(d <= 0):
        chk = Check("Y > 0", float(np.min(d)), 0.0, False, "Y has a non-positive diagonal entry")
        return LemmaCheck(_report([chk]))
    s = _pow2_scaling(d)
    Yn = s[:, None] * Ys * s[None, :]
    An = s[:, None] * A / s[None, :]
    Bn = s[:, None] * B
    Cn = C / s[None, :]
    if not all(np.all(np.isfinite(M)) for M in (Yn, An, Bn, Cn)):
        return LemmaCheck(_fail("scaling", "the scaling by diag(Y) overflows"))
    # Y > 0 (Rump)
    ymin = float(np.linalg.eigvalsh(Yn)[0]) / max(float(np.max(np.abs(Yn))), 1e-300)
    pd = is_spd(Yn)
    checks.append(Check("Y > 0", ymin, 0.0, pd,
                        "Rump's Cholesky test on S Y S (value: lambda_min / max |entry|)"))
    if not pd:
        return LemmaCheck(_report(checks), {"y_min_eig": ymin}, {"symmetry_Y": asym})
    # A Y + Y A^T <= 0 up to its rounding, and the abscissa bound, block by block
    worst_rel = -math.inf
    worst_pole = -math.inf
    lyap_ok = True
    pole_ok = True
    mu_max = -math.inf
    for idx in _components(An, Yn):
        Ak = An[np.ix_(idx, idx)]
        Yk = Yn[np.ix_(idx, idx)]
        k = idx.size
        # the rounding level of A Y + Y A^T in floating point (what a float Y can reach)
        Lf, Ef = _sym_product_bound(Ak, Yk)
        float_level = float(np.max(np.sum(Ef, axis=1)))
        # a sharp enclosure of the exact A Y + Y A^T for the abscissa bound
        Lk, Ek = _ball_sym_product(Ak, Yk) if k <= BALL_MAX else (Lf, Ef)
        ev = np.linalg.eigvalsh(Lk)
        nL = float(np.max(np.abs(ev)))
        rounding = float(np.max(np.sum(Ek, axis=1))) + k * U * nL * (1 + 4 * k * U)
        delta = float(ev[-1]) + rounding
        scale_k = max(float(np.linalg.norm(Ak, 2)) * float(np.linalg.norm(Yk, 2)), 1e-300)
        worst_rel = max(worst_rel, float(ev[-1]) / scale_k)
        # lambda_max(A Y + Y A^T) may exceed 0 by at most the rounding level of its float
        # evaluation (a backward error of that size in A); stability is decided below
        if delta > float_level + rounding:
            lyap_ok = False
        poles, err, on_axis = pole_bounds_full(Ak)
        # poles proved neither strictly stable nor exactly on the imaginary axis
        need = ~((poles.real + err < 0) | on_axis)
        if not np.any(need):
            continue
        lam_low = _lambda_min_lower(Yk)
        if lam_low <= 0:  # Y > 0 is proved, but no positive lower bound for mu
            pole_ok = False
            worst_pole = math.inf
            continue
        mu = max(delta, 0.0) / (2.0 * lam_low)
        mu_max = max(mu_max, mu)
        if np.any(need):
            allowed = tol.resolution * U * np.abs(poles[need])
            ratio = float(np.max(mu / np.maximum(allowed, 1e-300)))
            worst_pole = max(worst_pole, ratio)
            if ratio > 1.0:
                pole_ok = False
    checks.append(Check("AY + YA^T <= 0", worst_rel, 0.0, lyap_ok,
                        "lambda_max(S(AY + YA^T)S) / (||An|| ||Yn||), within the rounding "
                        "bound of its evaluation"))
    checks.append(Check(
        "poles", worst_pole if worst_pole > -math.inf else 0.0, 1.0, pole_ok,
        "max over poles not resolved as stable of mu / (resolution u |p|), "
        "mu = lambda_max^+(AY + YA^T) / (2 lambda_min^-(Y)) >= Re p"))
    # B + A Y C^T = 0 (relative backward error of B)
    nB = float(np.linalg.norm(Bn))
    # what a floating-point Y can reach: the rounding level of A Y C^T (Higham's gamma bound)
    level = 2.0 * gamma(2 * n + 2) * float(np.linalg.norm(
        np.abs(An) @ (np.abs(Yn) @ np.abs(Cn).T)))
    eq = _equality_bound(An, Bn, Cn, Yn) / max(nB + level / tol.equality, 1e-300)
    checks.append(Check("B + AYC^T = 0", eq, tol.equality, eq <= tol.equality,
                        "||S(B + AYC^T)|| (exact, enclosed) / (||SB|| + rounding level of "
                        "AYC^T / equality)"))
    # det A != 0: every pole resolved away from the origin
    poles, err = pole_bounds(An)
    gap = float(np.min(np.abs(poles) / np.maximum(err, 1e-300))) if n else math.inf
    checks.append(Check("det A != 0", gap, 1.0, gap > 1.0,
                        "min |p| / (first-order error bound of p) over the poles"))
    # D = D^T exactly
    dsym = bool(np.array_equal(D, D.T))
    checks.append(Check("D = D^T", float(np.max(np.abs(D - D.T))) if D.size else 0.0, 0.0,
                        dsym, "max |D - D^T| (exact)"))
    margins = {"y_min_eig": ymin, "lyapunov_max_eig": worst_rel,
               "abscissa_bound": float(mu_max) if math.isfinite(mu_max) else 0.0}
    residuals = {"equality": eq, "symmetry_Y": asym}
    return LemmaCheck(_report(checks), margins, residuals)


# --------------------------------------------------------------------------- witnesses
def _gain_scale(plant: Plant) -> float:
    """``max(||G(0)||, ||D||)`` in floating point (a threshold, not part of a proof)."""
    dn = float(np.linalg.norm(plant.D, 2))
    try:
        with np.errstate(all="ignore"):
            g0 = float(np.linalg.norm(plant.D - plant.C @ np.linalg.solve(plant.A, plant.B), 2))
    except np.linalg.LinAlgError:
        g0 = 0.0
    return max(dn, g0) if math.isfinite(g0) else dn


def _arb(M: Array) -> flint.arb_mat:
    return flint.arb_mat(np.asarray(M, dtype=float).tolist())


def _ball_to_numpy(M: flint.arb_mat) -> tuple[Array, Array]:
    r, c = M.nrows(), M.ncols()
    mid = np.empty((r, c))
    rad = np.empty((r, c))
    for i in range(r):
        for j in range(c):
            x = M[i, j]
            mid[i, j] = float(x.mid())
            rad[i, j] = float(x.rad())
    return mid, (rad + U * np.abs(mid)) * (1 + 4 * U)


def _cmul(Ar: Any, Ai: Any, Br: Any, Bi: Any) -> tuple[Any, Any]:
    """Complex product from real parts (works for arb matrices and numpy arrays)."""
    return Ar * Br - Ai * Bi, Ar * Bi + Ai * Br


def verified_solve(M: NDArray[np.complex128], B: Array
                   ) -> tuple[list[NDArray[Any]], Array] | None:
    """Enclose ``X = M^{-1} B`` (``M`` complex, exact data) as ``sum(parts) +- rad``.

    With ``Z ~ M^{-1}`` (float) and ``rho >= ||I - Z M||_inf`` (float product plus Higham's
    ``gamma_{n+1} |Z| |M|`` bound), ``X = X~ + Z R + e`` with ``R = B - M X~`` enclosed in
    ball arithmetic and ``||e||_inf <= rho ||Z R||_inf / (1 - rho)`` (a Neumann series). The
    correction ``Z R`` makes the enclosure second-order small; it is repeated ``_REFINE``
    times (iterative refinement with exact residuals) and the parts are kept as separate
    float arrays, so no rounding of their sum enters. Returns ``None`` if ``rho >= 1/2``.

    Parameters
    ----------
    M : ndarray of complex, shape (n, n)
    B : ndarray, shape (n, k)
        Real or complex.
    """
    n = M.shape[0]
    try:
        Z = np.linalg.inv(M)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(Z)):
        return None
    E = np.eye(n) - Z @ M
    rho = float(np.max(np.sum(np.abs(E), axis=1))) + 2 * gamma(n + 2) * float(
        np.max(np.sum(np.abs(Z) @ np.abs(M) + np.eye(n), axis=1)))
    if not rho < 0.5:  # the a-priori bound is too crude: enclose I - Z M itself
        old = flint.ctx.prec
        flint.ctx.prec = _PREC
        try:
            Fr, Fi = _cmul(_arb(Z.real), _arb(Z.imag), _arb(M.real), _arb(M.imag))
            f_m, f_r = _ball_to_numpy(Fr)
            g_m, g_r = _ball_to_numpy(Fi)
        finally:
            flint.ctx.prec = old
        F = np.abs(np.eye(n) - f_m) + f_r + np.abs(g_m) + g_r
        rho = float(np.max(np.sum(F, axis=1))) * (1 + 4 * n * U)
        if not rho < 0.5:
            return None
    B = np.asarray(B, dtype=complex)
    parts = [Z @ B]
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        Mr, Mi = _arb(M.real), _arb(M.imag)
        Zr, Zi = _arb(Z.real), _arb(Z.imag)
        x0 = max(float(np.max(np.abs(parts[0]))), 1e-300)
        for _ in range(_REFINE):
            if len(parts) > 3 and float(np.max(np.abs(parts[-1]))) < 1e-24 * x0:
                break
            Rr, Ri = _arb(B.real), _arb(B.imag)
            for P in parts:
                Pr, Pi = _cmul(Mr, Mi, _arb(P.real), _arb(P.imag))
                Rr, Ri = Rr - Pr, Ri - Pi
            Dr, Di = _cmul(Zr, Zi, Rr, Ri)
            dr_m, dr_r = _ball_to_numpy(Dr)
            di_m, di_r = _ball_to_numpy(Di)
            parts.append(dr_m + 1j * di_m)
    finally:
        flint.ctx.prec = old
    rad = dr_r + di_r
    dnorm = float(np.max(np.sum(np.abs(parts[-1]) + rad, axis=0)))
    tail = rho * dnorm / (1 - rho) * (1 + 8 * U)
    return parts, rad + tail


def _acb_response(plant: Plant, omega: float
                  ) -> tuple[NDArray[np.complex128], Array] | None:
    """``G(j omega)`` by Gaussian elimination in complex ball arithmetic (slow, robust)."""
    n, m = plant.n_states, plant.n_io
    old = flint.ctx.prec
    flint.ctx.prec = 2 * _PREC
    try:
        rows = [[flint.acb(-float(plant.A[i, j]), omega if i == j else 0.0) for j in range(n)]
                for i in range(n)]
        try:
            X = flint.acb_mat(rows).solve(flint.acb_mat(plant.B.tolist()))
        except (ZeroDivisionError, ValueError, ArithmeticError):
            return None
        Gb = flint.acb_mat(plant.C.tolist()) * X + flint.acb_mat(plant.D.tolist())
        G = np.empty((m, m), dtype=complex)
        rad = np.empty((m, m))
        for i in range(m):
            for j in range(m):
                x = Gb[i, j]
                G[i, j] = complex(float(x.real.mid()), float(x.imag.mid()))
                rad[i, j] = float(x.real.rad()) + float(x.imag.rad())
    finally:
        flint.ctx.prec = old
    rad = (rad + 2 * U * np.abs(G)) * (1 + 4 * U)
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(rad))):
        return None
    return G, rad


def _verified_response(plant: Plant, omega: float
                       ) -> tuple[NDArray[np.complex128], Array] | None:
    """``G(j omega)`` for the exact data: midpoint and entrywise radius, or ``None``."""
    n = plant.n_states
    M = 1j * omega * np.eye(n) - plant.A
    enc = verified_solve(M, plant.B)
    if enc is None:
        return _acb_response(plant, omega) if n <= ACB_MAX else None
    parts, xr = enc
    C, D = plant.C, plant.D
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        Cb = _arb(C)
        Gr, Gi = _arb(D), _arb(np.zeros_like(D))
        for P in parts:
            Gr, Gi = Gr + Cb * _arb(P.real), Gi + Cb * _arb(P.imag)
        gr_m, gr_r = _ball_to_numpy(Gr)
        gi_m, gi_r = _ball_to_numpy(Gi)
    finally:
        flint.ctx.prec = old
    G = gr_m + 1j * gi_m
    rad = gr_r + gi_r + np.abs(C) @ xr * (1 + 4 * n * U)
    return G, rad


def _frequency_check(plant: Plant, witness: Witness, tol: Tolerances) -> VerificationReport:
    w = witness.omega
    if w is None or not math.isfinite(w) or w <= 0:
        return _fail("frequency witness", "omega must be a finite number > 0")
    n, m = plant.n_states, plant.n_io
    G = plant.freqresp(np.array([w]))[0]
    Phi = 1j * (G - G.conj().T)
    Phi = 0.5 * (Phi + Phi.conj().T)
    lam, V = np.linalg.eigh(Phi)
    v = V[:, 0]
    scale = max(float(np.linalg.norm(G, 2)), _gain_scale(plant), 1e-300)
    floor = tol.witness * scale
    enc = _verified_response(plant, float(w)) if n <= WITNESS_BALL_MAX else None
    if enc is not None:
        Gm, Gr = enc
        # v^* j(G - G^*) v = -2 Im(v^* G v); |error| <= 2 |v|^T Gr |v|
        q = complex(v.conj() @ Gm @ v)
        err = 2.0 * float(np.abs(v) @ Gr @ np.abs(v)) + 8 * m * U * float(
            np.abs(v) @ np.abs(Gm) @ np.abs(v))
        upper = (-2.0 * q.imag + err) / max(float(np.vdot(v, v).real) * (1 - 4 * m * U), 1e-300)
        ok = math.isfinite(upper) and upper < -floor
        meaning = ("upper end of v^* j(G - G^*) v / v^* v with G(j omega) enclosed for the "
                   "exact data (verified solve), below -witness * max(||G(jw)||, ||G(0)||, ||D||)")
        value = upper
    else:
        sens = _response_sensitivity(plant, float(w))
        rounding = 8 * (n + m) * U * sens
        value = float(lam[0]) + rounding
        ok = value < -floor
        meaning = ("lambda_min + first-order rounding bound of G(jw) (n above the ball limit), "
                   "below -witness * max(||G(jw)||, ||G(0)||, ||D||)")
    chk = Check("j(G - G*) has a negative eigenvalue", value / scale, -tol.witness, ok, meaning)
    return VerificationReport(ok, (chk,))


def _response_sensitivity(plant: Plant, omega: float) -> float:
    """``||Yr|| ||A|| ||X|| + ||C|| ||X|| + ||Yr|| ||B|| + ||D||`` on the balanced plant."""
    t = plant.scaling().t
    A = plant.A / t[:, None] * t[None, :]
    B = plant.B / t[:, None]
    C = plant.C * t[None, :]
    M = 1j * omega * np.eye(A.shape[0]) - A
    X = np.linalg.solve(M, B)
    Yr = np.linalg.solve(M.T, C.T).T
    nrm = np.linalg.norm
    return (float(nrm(Yr, 2) * nrm(A, 2) * nrm(X, 2)) + float(nrm(C, 2) * nrm(X, 2))
            + float(nrm(Yr, 2) * nrm(B, 2)) + float(nrm(plant.D, 2)))


def _sym_enclosure(A: Array, X: Array) -> tuple[Array, Array]:
    if A.shape[0] <= BALL_MAX:
        return _ball_sym_product(A, X)
    return _sym_product_bound(A, X)


def _rhp_pole_check(plant: Plant, p: complex) -> VerificationReport:
    """Inertia proof of an eigenvalue in ``Re s > 0`` plus a PBH margin for the mode."""
    A = plant.A
    n = A.shape[0]
    Ab, _ = sla.matrix_balance(A, permute=False, separate=True)
    checks: list[Check] = []
    try:
        with np.errstate(all="ignore"):
            X = sla.solve_continuous_lyapunov(Ab, np.eye(n))
    except (np.linalg.LinAlgError, ValueError):
        return _fail("A X + X A^T > 0", "the Lyapunov equation A X + X A^T = I has no "
                     "solution (eigenvalues symmetric about the imaginary axis)")
    X = 0.5 * (X + X.T)
    if not np.all(np.isfinite(X)):
        return _fail("A X + X A^T > 0", "the Lyapunov solution is not finite")
    Qm, Qr = _sym_enclosure(Ab, X)
    r = float(np.max(np.sum(Qr, axis=1))) * (1 + 4 * U)
    q_ok = is_spd(Qm - r * np.eye(n))
    checks.append(Check("A X + X A^T > 0", r, 0.0, q_ok,
                        "Rump's test on the enclosure of A X + X A^T (value: its radius)"))
    V = np.linalg.eigh(X)[1]
    v = V[:, -1]
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        vb = flint.arb_mat([[float(x)] for x in v])
        q = (vb.transpose() * flint.arb_mat(X.tolist()) * vb)[0, 0]
        low = float(q.mid()) - float(q.rad())
    finally:
        flint.ctx.prec = old
    checks.append(Check("X has a positive eigenvalue", low, 0.0, low > 0,
                        "lower end of v^T X v in ball arithmetic; with A X + X A^T > 0 the "
                        "inertia theorem gives an eigenvalue of A in Re s > 0"))
    # the unstable mode is a pole of G: PBH margins at p beyond the first-order error of p
    poles, err = pole_bounds(A)
    i = int(np.argmin(np.abs(poles - p)))
    close = abs(poles[i] - p) <= max(err[i], 1e-300) + 1e-12 * abs(p)
    checks.append(Check("p is an eigenvalue of A", abs(poles[i] - p), float(err[i]),
                        bool(close), "|p - eig(A)| within the first-order error bound"))
    e = float(err[i]) if math.isfinite(err[i]) else math.inf
    for name, M in (("controllable", np.hstack([A - poles[i] * np.eye(n), plant.B])),
                    ("observable", np.vstack([A - poles[i] * np.eye(n), plant.C]))):
        sv = np.linalg.svd(M, compute_uv=False)
        need = e + 2 * max(M.shape) * U * float(sv[0])
        checks.append(Check(f"mode {name}", float(sv[-1]), need, float(sv[-1]) > need,
                            "smallest singular value of the PBH matrix above the error of p "
                            "and the SVD's rounding"))
    return _report(checks)


def _exact(M: Array) -> flint.fmpq_mat:
    return flint.fmpq_mat([[flint.fmpq(*float(x).as_integer_ratio()) for x in row]
                           for row in np.atleast_2d(M)])


def _origin_pole_check(plant: Plant) -> VerificationReport:
    """Exact rational test: the minimal realization of ``G`` has a singular ``A``."""
    n, m = plant.n_states, plant.n_io
    if n > EXACT_MAX:
        return _fail("pole at the origin", f"exact arithmetic is limited to n <= {EXACT_MAX}")
    A, B, C = _exact(plant.A), _exact(plant.B), _exact(plant.C)
    # Hankel matrices H0 = [C A^(i+j) B], H1 = [C A^(i+j+1) B]: rank H1 < rank H0 iff the
    # minimal realization has a singular state matrix, i.e. G has a pole at s = 0
    pw = [B]
    for _ in range(2 * n):
        pw.append(A * pw[-1])
    blocks = [C * P for P in pw]
    H0 = flint.fmpq_mat(n * m, n * m)
    H1 = flint.fmpq_mat(n * m, n * m)
    for bi in range(n):
        for bj in range(n):
            b0, b1 = blocks[bi + bj], blocks[bi + bj + 1]
            for i in range(m):
                for j in range(m):
                    H0[bi * m + i, bj * m + j] = b0[i, j]
                    H1[bi * m + i, bj * m + j] = b1[i, j]
    r0, r1 = H0.rank(), H1.rank()
    chk = Check("G has a pole at s = 0", float(r0 - r1), 0.0, r1 < r0,
                "rank [C A^(i+j) B] - rank [C A^(i+j+1) B] in exact rational arithmetic")
    return _report([chk])


def _feedthrough_check(plant: Plant, tol: Tolerances) -> VerificationReport:
    D = plant.D
    asym = float(np.max(np.abs(D - D.T))) * (1 - 2 * U) if D.size else 0.0
    scale = max(float(np.linalg.norm(D, 2)), _gain_scale(plant), 1e-300)
    ok = asym > tol.witness * scale
    chk = Check("D != D^T", asym / scale, tol.witness, ok,
                "max |D - D^T| / max(||D||, ||G(0)||): j(G - G^*) -> j(D - D^T) as w -> oo")
    return VerificationReport(ok, (chk,))


def _dc_gain_check(plant: Plant, tol: Tolerances) -> VerificationReport:
    n = plant.n_states
    if n > BALL_MAX:
        return _fail("G(0) != G(0)^T", f"ball arithmetic is limited to n <= {BALL_MAX}")
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        try:
            X = flint.arb_mat(plant.A.tolist()).solve(flint.arb_mat(plant.B.tolist()))
        except (ZeroDivisionError, ValueError, ArithmeticError):
            return _fail("G(0) defined", "A could not be inverted in ball arithmetic")
        G0 = flint.arb_mat(plant.D.tolist()) - flint.arb_mat(plant.C.tolist()) * X
        m = plant.n_io
        low = 0.0
        for i in range(m):
            for j in range(m):
                dlt = G0[i, j] - G0[j, i]
                low = max(low, abs(float(dlt.mid())) - float(dlt.rad()))
    finally:
        flint.ctx.prec = old
    scale = max(_gain_scale(plant), 1e-300)
    ok = low > tol.witness * scale
    chk = Check("G(0) != G(0)^T", low / scale, tol.witness, ok,
                "lower bound of max |G(0) - G(0)^T| (ball arithmetic) / max(||G(0)||, ||D||)")
    return VerificationReport(ok, (chk,))


_CONTOUR_POINTS = 32


def residue_measures(K: NDArray[np.complex128]) -> tuple[float, float, float]:
    """``||K||``, ``||K - K^*|| / ||K||`` and ``lambda_min((K + K^*)/2) / ||K||``.

    Parameters
    ----------
    K : ndarray of complex, shape (m, m)
    """
    nK = float(np.linalg.norm(K, 2))
    if nK == 0.0:
        return 0.0, 0.0, 0.0
    asym = float(np.linalg.norm(K - K.conj().T, 2)) / nK
    lmin = float(np.linalg.eigvalsh(0.5 * (K + K.conj().T))[0]) / nK
    return nK, asym, lmin


def _contour_residue(ps: Plant, s0: complex, radius: float
                     ) -> tuple[NDArray[np.complex128], float]:
    """``(1 / 2 pi j) \\oint G(s) ds`` on ``|s - s0| = radius`` and its rounding bound."""
    n, m = ps.n_states, ps.n_io
    eye = np.eye(n)
    acc = np.zeros((m, m), dtype=complex)
    noise = 0.0
    nA = float(np.linalg.norm(ps.A, 2))
    nB = float(np.linalg.norm(ps.B, 2))
    nC = float(np.linalg.norm(ps.C, 2))
    theta = 2.0 * np.pi * (np.arange(_CONTOUR_POINTS) + 0.5) / _CONTOUR_POINTS
    for z in radius * np.exp(1j * theta):
        lu = sla.lu_factor((s0 + z) * eye - ps.A, check_finite=False)
        X = sla.lu_solve(lu, ps.B.astype(complex), check_finite=False)
        YH = sla.lu_solve(lu, ps.C.T.astype(complex), trans=2, check_finite=False)
        acc += (ps.C @ X) * z
        nx, ny = float(np.linalg.norm(X)), float(np.linalg.norm(YH))
        noise += ny * nA * nx + nC * nx + ny * nB
    scale = 8.0 * (n + m) * U * 2 * radius / _CONTOUR_POINTS
    return np.asarray(acc / _CONTOUR_POINTS), scale * noise


def residue_check(plant: Plant, omega: float, tol: Tolerances
                  ) -> tuple[VerificationReport, float]:
    """Re-check a residue witness at ``j omega`` by a contour integral of ``G``.

    Parameters
    ----------
    plant : Plant
    omega : float
        Pole frequency in rad/s.
    tol : Tolerances

    Returns
    -------
    (VerificationReport, float)
        The report and the relative limit a violation had to exceed.
    """
    ps, sc = plant.scaled()
    ev = np.linalg.eigvals(ps.A)
    scale = max(float(np.max(np.abs(ev))), 1e-300)
    s0 = 1j * omega / sc.alpha
    d = np.abs(ev - s0)
    i = int(np.argmin(d))
    dist = float(d[i]) / scale
    on_axis = abs(float(ev[i].real)) <= 1e-9 * scale
    present = Check("j omega is a pole on the imaginary axis", dist, 1e-6,
                    dist <= 1e-6 and on_axis,
                    "min |eig(A) - j omega| / max |eig(A)|, with |Re| <= 1e-9 max |eig(A)|")
    if not present.passed:
        return VerificationReport(False, (present,)), math.inf
    cluster = d <= 1e-6 * scale
    others = d[~cluster]
    radius = 0.25 * float(np.min(others)) if others.size else 0.5 * abs(s0)
    radius = min(radius, 0.5 * abs(s0))
    R, noise = _contour_residue(ps, s0, radius)
    nK, asym, lmin = residue_measures(1j * R * (sc.alpha * sc.beta * sc.gamma))
    viol = max(asym, -lmin)
    limit = max(tol.witness, 2.0 * noise / max(float(np.linalg.norm(R, 2)), 1e-300))
    bad = Check("residue K0 is not Hermitian PSD", viol, limit, nK > 0 and viol > limit,
                "max(||K0 - K0^*||, -lambda_min((K0 + K0^*)/2)) / ||K0|| (contour integral, "
                "first-order rounding bound); limit: witness tolerance or rounding bound")
    return VerificationReport(bad.passed, (present, bad)), limit


def check_witness(plant: Plant, witness: Witness, tol: Tolerances | None = None
                  ) -> VerificationReport:
    """Re-check a not-NI witness against the plant, independently of how it was found.

    Parameters
    ----------
    plant : Plant
        The (minimal) realization the witness refers to.
    witness : Witness
    tol : Tolerances, optional

    Returns
    -------
    VerificationReport
        See the module docstring for what each kind's check proves.
    """
    tol = tol or Tolerances()
    kind = witness.kind
    if kind == "frequency":
        return _frequency_check(plant, witness, tol)
    if kind == "feedthrough":
        return _feedthrough_check(plant, tol)
    if kind == "dc_gain":
        return _dc_gain_check(plant, tol)
    if kind == "residue":
        w0 = witness.omega
        if w0 is None or not math.isfinite(w0) or w0 <= 0:
            return _fail("residue witness", "omega must be a finite number > 0")
        return residue_check(plant, float(w0), tol)[0]
    if kind == "pole":
        p = witness.pole
        if p is None or not (math.isfinite(p.real) and math.isfinite(p.imag)):
            return _fail("pole witness", "the pole must be a finite complex number")
        if p.real > 0:
            return _rhp_pole_check(plant, p)
        if p == 0:
            return _origin_pole_check(plant)
        if p.real == 0:
            return _repeated_axis_check(plant)
        return _fail("pole witness", "a pole witness must lie in Re s > 0, at s = 0, or "
                     "on the imaginary axis (repeated)")
    return _fail("witness kind", f"unknown witness kind {kind!r}")


def phi_bounds(plant: Plant, omega: float) -> tuple[float, float, float] | None:
    """Enclose ``lambda_min(j(G(jw) - G(jw)^*))`` for the exact data.

    Parameters
    ----------
    plant : Plant
    omega : float
        Frequency in rad/s, ``> 0``.

    Returns
    -------
    (low, high, gain) or None
        A lower and an upper bound on ``lambda_min``, and ``||G(j omega)||_2`` (float), or
        ``None`` when ``n`` exceeds the limit or the enclosure fails (next to a pole).
    """
    n, m = plant.n_states, plant.n_io
    if n > WITNESS_BALL_MAX or not (math.isfinite(omega) and omega > 0):
        return None
    enc = _verified_response(plant, float(omega))
    if enc is None:
        return None
    Gm, Gr = enc
    Phi = 1j * (Gm - Gm.conj().T)
    Phi = 0.5 * (Phi + Phi.conj().T)
    rad = Gr + Gr.T
    if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(rad))):
        return None
    ev = np.linalg.eigvalsh(Phi)
    r = float(np.max(np.sum(rad, axis=1))) + (2 * m + 4) * U * float(np.max(np.abs(ev)))
    return float(ev[0]) - r, float(ev[0]) + r, float(np.linalg.norm(Gm, 2))


def _repeated_axis_check(plant: Plant) -> VerificationReport:
    """Exact proof that a SISO minimal realization has a repeated pole with ``Re >= 0``.

    In exact rational arithmetic: the Hankel matrix has rank ``n`` (the realization is
    minimal, so the poles of ``G`` are the eigenvalues of ``A`` with their multiplicities);
    ``g = gcd(p, p')`` of the characteristic polynomial ``p`` collects the repeated roots; and
    ``gcd(g(s), g(-s))`` is not constant, so some repeated root ``r`` has ``-r`` repeated too
    (an imaginary-axis root does, being paired with its conjugate) -- one of the two lies in
    ``Re s >= 0``, which Definition 1 forbids (simple imaginary-axis poles only).
    """
    n, m = plant.n_states, plant.n_io
    if m != 1 or n > EXACT_MAX:
        return _fail("repeated pole", "exact proof available for SISO plants with "
                     f"n <= {EXACT_MAX} only")
    A, B, C = _exact(plant.A), _exact(plant.B), _exact(plant.C)
    pw = [B]
    for _ in range(2 * n):
        pw.append(A * pw[-1])
    H0 = flint.fmpq_mat(n, n)
    for i in range(n):
        for j in range(n):
            H0[i, j] = (C * pw[i + j])[0, 0]
    minimal = H0.rank() == n
    p = A.charpoly()
    g = p.gcd(p.derivative())
    coeffs = g.coeffs()
    gm = flint.fmpq_poly([c * (-1) ** k for k, c in enumerate(coeffs)])
    q = g.gcd(gm)
    ok = minimal and q.degree() >= 1
    chk = Check("repeated pole in Re s >= 0", float(q.degree()), 1.0, ok,
                "exact: rank of the Hankel matrix = n and deg gcd(g(s), g(-s)) >= 1 with "
                "g = gcd(p, p')")
    return _report([chk])
