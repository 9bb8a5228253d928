"""The trusted checker: decides whether an NI-lemma matrix ``Y`` or a not-NI witness holds.

This module is the small kernel that every verdict of nicert goes through, in
:func:`nicert.certify` and in :meth:`nicert.NICertificate.verify` alike. It imports no solver,
no route to ``Y`` and no frequency search: only numpy, scipy's dense linear algebra,
python-flint's ball and rational arithmetic and the enclosures of :mod:`nicert.ni.enclosures`.
What it proves, and the bound behind each comparison, is written out in
``docs/soundness.md``; the short form:

``check_lemma(plant, Y)`` (and ``check_lemma_many`` for a stack of plants, each member judged
as if alone: ``check_lemma`` is a stack of one)
    Works in the coordinates ``S = diag(Y)^{-1/2}`` rounded to powers of two, so the change of
    coordinates is exact. ``Y > 0`` by Rump's floating-point Cholesky test (rigorous).
    ``A Y + Y A^T <= delta I`` with ``delta`` an upper bound that includes the rounding of the
    product (Higham's ``gamma_k`` bound on the float product; where that does not decide and
    ``n <= 400``, ball arithmetic) and of the symmetric eigensolver. From it, every pole ``p``
    satisfies ``Re p <= mu = delta / (2 lambda_min(Y))`` (exact for the data). The check
    demands ``delta`` within twice the rounding level of the float product (plus the
    eigensolver bound) *and* every pole proved strictly stable (a rigorous inclusion, the
    first-order bound, or ``delta < 0`` for its block) or exactly on the imaginary axis (the
    sign-symmetry proof of :func:`nicert.ni.enclosures.pole_bounds_full`): a pole that the data
    leave on either side of the axis is never accepted, whatever its damping ratio.
    Exactly decoupled blocks of ``(A, Y)`` are judged on their own.
    ``||B + A Y C^T|| + rounding <= equality ||B||`` (all in the scaled coordinates), and
    ``D = D^T`` exactly.
``check_witness(plant, witness)``
    ``feedthrough``: ``D != D^T`` exactly. ``dc_gain``: ``G(0) != G(0)^T`` in exact rational
    arithmetic. ``frequency``: ``G(j omega)`` enclosed for the exact data (first by float
    a-priori bounds, :func:`nicert.ni.enclosures.response_enclosures`, the proof a stack of
    plants shares; where that does not decide, in ball arithmetic) and
    ``v^* j(G - G^*) v < -witness * scale ||v||^2`` proved for an explicit ``v``. ``pole``
    (right half plane): a symmetric ``X`` with ``A X + X A^T > 0`` (proved) and
    ``v^T X v > 0`` (proved) shows an eigenvalue in ``Re s > 0`` by the inertia theorem, or
    else an isolated Gershgorin disc of the refined eigenpairs inside ``Re s > 0`` holds one,
    and the mode is controllable and observable by a PBH margin; ``pole`` at the origin: ``A`` is
    singular in exact rational arithmetic and the pole is one of ``G``. ``residue``: the
    pole is proved exactly on the imaginary axis by an inclusion of the given ``A``'s poles,
    and the residue is recomputed by a contour integral of ``G`` independent of the
    eigenvectors.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import flint
import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from nicert.errors import ToleranceError
from nicert.models.plant import Plant, balance
from nicert.ni.enclosures import (
    BALL_MAX,
    EXACT_MAX,
    PREC,
    WITNESS_BALL_MAX,
    U,
    ball_sym_product,
    block_pole_bounds_many,
    components,
    eig_stack,
    eigvalsh_stack,
    equality_enclosure,
    equality_enclosure_stack,
    exact,
    gamma,
    is_spd,
    lambda_min_from,
    lambda_min_lower,
    norm2,
    norm2_stack,
    norm2_upper_stack,
    pole_bounds,
    pole_bounds_full,
    pole_inclusion,
    pow2_scaling,
    precision,
    response_enclosures,
    rump_stack,
    sym_enclosure,
    sym_product_bound,
    sym_product_bound_stack,
    vector_norms,
    verified_response,
)

__all__ = [
    "Check",
    "LemmaCheck",
    "Tolerances",
    "VerificationReport",
    "Witness",
    "check_lemma",
    "check_lemma_many",
    "check_witness",
    "frequency_checks",
    "gain_scales",
    "modal_rows",
    "relative_residual",
    "residue_check",
    "residue_measures",
    "residue_scale",
    "residue_violation",
    "unresolved_poles",
    "within",
]

Array = NDArray[Any]
#: Unit roundoff of IEEE double precision.
# ------------------------------------------------------------------------- data types
@dataclass(frozen=True)
class Tolerances:
    """Stated margins of the checker (each is a margin, not a fudge factor).

    Every tolerance is a finite number, ``equality`` and ``witness`` in ``(0, 1)`` and
    ``resolution >= 1``; anything else is a :class:`~nicert.errors.ToleranceError`. Values
    down to the smallest subnormal are allowed: the checker never divides by a tolerance, it
    only multiplies the data's scale by it (``residual <= equality * scale + rounding``), so
    a smaller ``equality`` or ``resolution`` can never accept more, and a certificate file's
    tolerances are combined with the defaults by :meth:`for_ni` / :meth:`for_not_ni`, so
    a file can only tighten them.

    Attributes
    ----------
    equality : float
        Largest relative backward error of ``B`` that an ``ni`` certificate may leave, both
        for the whole ``B`` and for each mode's input vector on its own:
        ``||S(B + A Y C^T)|| <= equality * ||S B|| + rounding`` and, with ``w_k`` the left
        eigenvectors of each exactly decoupled block of ``S A S^-1``,
        ``||w_k^* S(B + A Y C^T)|| <= equality * ||w_k^* S B|| + rounding_k``. The
        certificate then proves that the plant with ``B`` replaced by ``-A Y C^T`` is NI, and
        a fast mode cannot dilute the tolerance of a slow one.
    witness : float
        Relative size of a violation of Definition 1 below which it is not reported (and
        above which ``ni`` is refused): ``lambda_min(j(G(jw) - G(jw)^*))`` against
        ``witness * max(||G(jw)||, ||G(0)||, ||D||)``.
    resolution : float
        Accepted and validated (``>= 1``) so that older certificate files load, but no longer
        used: every pole of an ``ni`` must be proved strictly stable or exactly on the
        imaginary axis, whatever its damping ratio (docs/soundness.md, "Poles").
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
            try:
                x = float(v)
            except OverflowError:
                raise ToleranceError(f"tolerance {f.name!r}: the integer is beyond the float "
                                     "range") from None
            if not math.isfinite(x) or x <= 0:
                raise ToleranceError(
                    f"tolerance {f.name!r}: must be finite and > 0, got {v!r}")
            object.__setattr__(self, f.name, x)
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
            if isinstance(v, int):
                try:
                    object.__setattr__(self, name, float(v))
                except OverflowError:
                    raise TypeError(f"witness field {name!r}: the integer is beyond the "
                                    "float range") from None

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

    def __repr__(self) -> str:
        bad = ", ".join(repr(c.name) for c in self.checks if not c.passed)
        return (f"VerificationReport(passed={self.passed}, checks={len(self.checks)}"
                + (f", failed=[{bad}])" if bad else ")"))

    def __str__(self) -> str:
        head = (f"verification {'passed' if self.passed else 'FAILED'}: "
                f"{sum(c.passed for c in self.checks)} of {len(self.checks)} checks hold")
        rows = [f"  [{'ok' if c.passed else 'FAIL':<4}] {c.name}: value {c.value:.3e}, limit "
                f"{c.limit:.1e}" + (f" ({c.meaning})" if c.meaning and not c.passed else "")
                for c in self.checks]
        return "\n".join([head, *rows])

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
# ----------------------------------------------------------------------- the NI lemma
@dataclass(frozen=True)
class _Block:
    """The Lyapunov and pole verdict of one block of ``(A, Y)``."""

    lmax: float  # lambda_max of the evaluated A Y + Y A^T (midpoints)
    lyap_ok: bool
    mu: float  # the bound on Re p
    delta: float  # the upper bound of lambda_max(A Y + Y A^T) of the exact data


def _lyapunov_block(L: Array, E: Array, float_level: float, lam_low: float) -> _Block:
    """Judge ``A Y + Y A^T`` of one block from an enclosure ``|exact - L| <= E``.

    ``delta = lambda_max(L) + max row sum of E + eigensolver bound`` is an upper bound on
    ``lambda_max`` of the exact matrix. The block passes when ``lambda_max(L)`` exceeds 0 by
    at most the rounding level ``float_level`` of the float evaluation (a backward error of
    that size in ``A``): then ``delta <= float_level + max row sum of E + eigensolver bound``,
    at most twice the rounding level (plus the eigensolver bound) for Higham's enclosure and
    barely more than once for the ball enclosure. ``mu = max(delta, 0) / (2 lam_low)`` bounds
    ``Re p`` of every pole; ``delta < 0`` proves every pole of the block strictly stable
    (``2 Re p w^* Y w = w^* (A Y + Y A^T) w < 0`` for a left eigenvector ``w``).
    """
    ev, ok = eigvalsh_stack(L[None])
    if not ok[0]:
        raise np.linalg.LinAlgError("eigvalsh did not converge")
    lmax, lyap_ok, mu, delta = _lyapunov_stack(ev, E[None], np.array([float_level]),
                                               np.array([lam_low]))
    return _Block(float(lmax[0]), bool(lyap_ok[0]), float(mu[0]), float(delta[0]))


def _lyapunov_stack(ev: Array, E: Array, float_level: Array, lam_low: Array
                    ) -> tuple[Array, NDArray[np.bool_], Array, Array]:
    """:func:`_lyapunov_block` of each block of a stack from the eigenvalues ``ev`` of ``L``:
    ``(lmax, lyap_ok, mu, delta)``, one entry per member."""
    k = ev.shape[1]
    nL = np.abs(ev).max(axis=1)
    rounding = E.sum(axis=2).max(axis=1) + k * U * nL * (1 + 4 * k * U)
    delta = ev[:, -1] + rounding
    lyap_ok = delta <= float_level + rounding
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(lam_low > 0, np.maximum(delta, 0.0) / (2.0 * lam_low), math.inf)
    return ev[:, -1], np.asarray(lyap_ok), mu, delta


def _scaled_exactly(A: Array, B: Array, C: Array, Y: Array, An: Array, Bn: Array, Cn: Array,
                    s: Array) -> NDArray[np.bool_]:
    """Whether ``S A S^-1``, ``S B``, ``C S^-1`` and ``S Y S`` are exact (``S = diag(s)``),
    for each member of a stack (leading axis).

    Scaling by powers of two is exact while every result stays in the normal range; the
    inverse scaling of an exact result gives the data back, of an inexact one (an entry
    rounded to a subnormal or to 0) not. In blocks of rows (no ``n x n`` temporary).
    """
    with np.errstate(all="ignore"):
        ok = ((Bn / s[:, :, None] == B).all(axis=(1, 2))
              & (Cn * s[:, None, :] == C).all(axis=(1, 2)))
        for i in range(0, A.shape[1], _ROWS):
            r = slice(i, i + _ROWS)
            si = s[:, r, None]
            sj = s[:, None, :]
            ok &= (An[:, r] / si * sj == A[:, r]).all(axis=(1, 2))
            ok &= ((si * Y[:, r] * sj) / si / sj == Y[:, r]).all(axis=(1, 2))
    return np.asarray(ok)


_ROWS = 256
#: Largest order the stacked core of :func:`check_lemma_many` takes (above: the general code).
_CORE_MAX = BALL_MAX


def unresolved_poles(A: Array) -> int:
    """How many eigenvalues of ``A`` are proved neither strictly stable nor on the axis.

    The pole rule of :func:`check_lemma` without a ``Y`` (so without its ``delta < 0``
    proof): the bounds of :func:`nicert.ni.enclosures.pole_bounds_full`, block by block.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    """
    poles, err, on_axis = pole_bounds_full(np.asarray(A, dtype=float))
    return int(np.count_nonzero(~((poles.real + err < 0) | on_axis)))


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
        relative to upper bounds of ``||An||_2 ||Yn||_2`` (``min(||.||_F,
        sqrt(||.||_1 ||.||_inf))``, no SVD); ``abscissa_bound``: ``mu``, the bound on ``Re p``
        this ``Y`` implies, in rad/s) and the residuals (``equality``, ``symmetry_Y``).

    References
    ----------
    Lemma 1 (NI lemma) of the paper; sufficiency holds without minimality.
    """
    return check_lemma_many([plant], [Y], tol)[0]


def check_lemma_many(plants: Sequence[Plant], Ys: Sequence[Array],
                     tol: Tolerances | None = None) -> list[LemmaCheck]:
    """:func:`check_lemma` of each ``(plant, Y)`` pair, members of one size together.

    Members of one size ``(n, m)`` go through one stacked core (the case of one block of
    ``(A, Y)`` whose every decision the float bounds make: Rump's Cholesky test, Higham's
    bound of ``A Y + Y A^T``, the pole bounds, the equality enclosure and the per-mode rows).
    The members it does not decide (several exactly decoupled blocks, a block that needs the
    ball enclosure, a non-positive-definite or non-finite ``Y``, a failed LAPACK call) get the
    general per-block code of :func:`check_lemma`. Each member's report is the one it gets
    alone: nothing is shared between members, and one member's failure never changes another.

    Parameters
    ----------
    plants : sequence of Plant
    Ys : sequence of ndarray
        One candidate per plant (see :func:`check_lemma`).
    tol : Tolerances, optional

    Returns
    -------
    list of LemmaCheck
        In the order of ``plants``.

    Raises
    ------
    ValueError
        If ``plants`` and ``Ys`` differ in length.
    """
    tol = tol or Tolerances()
    if len(plants) != len(Ys):
        raise ValueError(f"check_lemma_many: {len(plants)} plants but {len(Ys)} candidates Y")
    Yf = [np.asarray(Y, dtype=float) for Y in Ys]
    out: list[LemmaCheck | None] = [None] * len(plants)
    groups: dict[tuple[int, int], list[int]] = {}
    for i, (p, Y) in enumerate(zip(plants, Yf, strict=True)):
        n = p.n_states
        if 2 <= n <= _CORE_MAX and Y.shape == (n, n):
            groups.setdefault((n, p.n_io), []).append(i)
    for idx in groups.values():
        res = _lemma_core([plants[i] for i in idx], np.stack([Yf[i] for i in idx]), tol)
        for i, r in zip(idx, res, strict=True):
            out[i] = r
    return [r if r is not None else _check_lemma_blocks(p, Y, tol)
            for r, p, Y in zip(out, plants, Yf, strict=True)]


_M_Y = "Rump's Cholesky test on S Y S (value: lambda_min / max |entry|)"
_M_LYAP = ("lambda_max(S(AY + YA^T)S) / (||An|| ||Yn||, upper bounds), within the rounding "
           "bound of its evaluation")
_M_POLES = ("number of poles proved neither strictly stable (rigorous inclusion, else the "
            "first-order bound, or lambda_max(AY + YA^T) < 0 for the exact data) nor exactly "
            "on the imaginary axis (sign-symmetry proof)")
_M_EQ = ("max over the whole B and each mode k of (||w_k S(B + AYC^T)|| (exact, enclosed) - "
         "its rounding level) / ||w_k SB||, w_k the left eigenvectors of each decoupled block "
         "(the whole: w = I)")
_M_EQ_FAIL = "the modes' left eigenvectors could not be computed"
_M_DET = "min |p| / (first-order error bound of p) over the poles"


def _d_symmetry(D: Array) -> tuple[Array, NDArray[np.bool_]]:
    """``max |D - D^T|`` and whether ``D = D^T`` exactly, for a stack ``(k, m, m)``."""
    diff = D - np.swapaxes(D, 1, 2)
    return (np.abs(diff).max(axis=(1, 2), initial=0.0),
            np.asarray((diff == 0).all(axis=(1, 2))))


def _lemma_result(ymin: float, worst_rel: float, lyap_ok: bool, unresolved: int,
                  eq_chk: Check, gap: float, d_asym: float, d_sym: bool, mu_max: float,
                  asym: float) -> LemmaCheck:
    """The report of a ``Y > 0`` that passed, from the measured quantities
    (``d_asym, d_sym``: :func:`_d_symmetry`)."""
    checks = [Check("Y > 0", ymin, 0.0, True, _M_Y),
              Check("AY + YA^T <= 0", worst_rel, 0.0, lyap_ok, _M_LYAP),
              Check("poles", float(unresolved), 0.0, unresolved == 0, _M_POLES),
              eq_chk,
              # det A != 0: every pole resolved away from the origin (the poles of the
              # blocks: the decoupled blocks of A refine those of (A, Y), so these are
              # pole_bounds(A))
              Check("det A != 0", gap, 1.0, gap > 1.0, _M_DET),
              # D = D^T exactly
              Check("D = D^T", d_asym, 0.0, d_sym, "max |D - D^T| (exact)")]
    margins = {"y_min_eig": ymin, "lyapunov_max_eig": worst_rel,
               "abscissa_bound": float(mu_max) if math.isfinite(mu_max) else 0.0}
    return LemmaCheck(_report(checks), margins, {"equality": eq_chk.value, "symmetry_Y": asym})


def _prepare(A: Array, B: Array, C: Array, Y: Array
             ) -> tuple[Array, Array, Array, Array, Array, Array, Array, NDArray[np.bool_]]:
    """The symmetric part of ``Y``, its scaling and the scaled data, for a stack.

    Returns ``(asym, d, s, An, Bn, Cn, Yn, exact)``: the relative asymmetry of ``Y``, the
    diagonal of ``(Y + Y^T) / 2``, the powers of two ``s`` (ones where the diagonal is not
    positive), the scaled matrices, and whether the scaling is exact (elsewhere the scaled
    matrices are the unscaled ones: an underflowed coupling would decouple blocks that the
    data couple).
    """
    with np.errstate(over="ignore", invalid="ignore"):  # a huge Y: its norm is inf
        nYraw = np.maximum(np.sqrt((Y * Y).sum(axis=(1, 2))), 1e-300)
        asym = np.sqrt(((Y - np.swapaxes(Y, 1, 2)) ** 2).sum(axis=(1, 2))) / nYraw
    Ys = 0.5 * (Y + np.swapaxes(Y, 1, 2))
    d = np.diagonal(Ys, axis1=1, axis2=2).copy()
    pos = np.asarray((d > 0).all(axis=1))
    with np.errstate(all="ignore"):
        s = pow2_scaling(np.where(pos[:, None], d, 1.0))
        An = s[:, :, None] * A / s[:, None, :]
        Bn = s[:, :, None] * B
        Cn = C / s[:, None, :]
        exact = _scaled_exactly(A, B, C, Ys, An, Bn, Cn, s)
        if not exact.all():
            s = np.where(exact[:, None], s, 1.0)
            An = np.where(exact[:, None, None], An, A)
            Bn = np.where(exact[:, None, None], Bn, B)
            Cn = np.where(exact[:, None, None], Cn, C)
        Yn = Ys
        Yn *= s[:, :, None]  # in place (Ys is not needed after): exact, as just checked
        Yn *= s[:, None, :]
    return asym, d, s, An, Bn, Cn, Yn, exact


def _y_min(ev: Array, Yn: Array) -> Array:
    """``lambda_min / max |entry|`` of each scaled ``Y`` (the ``Y > 0`` check's value)."""
    return np.asarray(ev[:, 0] / np.maximum(np.abs(Yn).max(axis=(1, 2)), 1e-300))


def _lemma_core(plants: list[Plant], Y: Array, tol: Tolerances) -> list[LemmaCheck | None]:
    """The stacked core of :func:`check_lemma_many` for plants of one size ``(n, m)``.

    ``None`` for a member it does not decide. Every quantity is computed per member (an
    axis of the stack), so a member's report is the one it has alone.
    """
    N, n = Y.shape[0], Y.shape[1]
    A = np.stack([p.A for p in plants])
    B = np.stack([p.B for p in plants])
    C = np.stack([p.C for p in plants])
    live = np.asarray(np.isfinite(Y).all(axis=(1, 2)))
    if not live.all():  # a non-finite Y: the general code reports it
        Y = np.where(live[:, None, None], Y, 1.0)
    asym, d, _s, An, Bn, Cn, Yn, exact = _prepare(A, B, C, Y)
    live &= (d > 0).all(axis=1) & exact
    live &= (np.isfinite(Yn).all(axis=(1, 2)) & np.isfinite(An).all(axis=(1, 2))
             & np.isfinite(Bn).all(axis=(1, 2)) & np.isfinite(Cn).all(axis=(1, 2)))
    # one exactly decoupled block of (A, Y) (the given pattern) and of (An, A) (the modes)
    denseA = np.count_nonzero(A, axis=(1, 2)) == n * n
    for q in (live & ~denseA).nonzero()[0].tolist():
        live[q] = (len(components(A[q], Y[q])) == 1
                   and len(components(An[q], A[q])) == 1)
    # Y > 0 (Rump); where the plain test fails, the general code tries the others. S Y S is
    # exactly symmetric (the scaling is exact), as is_spd demands: checked all the same
    evY, ok = eigvalsh_stack(Yn)
    live &= ok & (Yn == np.swapaxes(Yn, 1, 2)).all(axis=(1, 2))
    if live.all():
        live = rump_stack(Yn)
    else:
        idx = np.flatnonzero(live)
        live[idx] = rump_stack(Yn[idx])
    if not live.any():
        return [None] * N
    L = np.flatnonzero(live)
    if L.size < N:
        A, An, Bn, Cn, Yn, evY = A[L], An[L], Bn[L], Cn[L], Yn[L], evY[L]
    ymin = _y_min(evY, Yn)
    # the poles of the given A: dense members together, the others block by block
    poles = np.empty((L.size, n), dtype=complex)
    err = np.empty((L.size, n))
    on_axis = np.zeros((L.size, n), dtype=bool)
    use = np.ones(L.size, dtype=bool)
    dense = denseA[L].nonzero()[0]
    for j, r in zip(dense.tolist(), block_pole_bounds_many(A if dense.size == L.size
                                                           else A[dense]), strict=True):
        if r is None:
            use[j] = False
        else:
            poles[j], err[j], on_axis[j] = r
    for j in (~denseA[L]).nonzero()[0].tolist():
        try:
            poles[j], err[j], on_axis[j] = pole_bounds_full(A[j])
        except (np.linalg.LinAlgError, ValueError):
            use[j] = False
    need = ~((poles.real + err < 0) | on_axis)
    anyneed = need.any(axis=1)
    lam_low = np.where(anyneed, lambda_min_from(evY), math.inf)
    # A Y + Y A^T <= 0 by the float product with Higham's bound; where that does not
    # decide, the general code (the ball enclosure)
    Lf, Ef = sym_product_bound_stack(An, Yn)
    float_level = Ef.sum(axis=2).max(axis=1)
    evL, ok = eigvalsh_stack(Lf)
    use &= ok
    lmax, lyap_ok, _mu, delta = _lyapunov_stack(evL, Ef, float_level, lam_low)
    use &= lyap_ok & ((delta < 0) | ~anyneed)
    nAY = norm2_upper_stack(np.concatenate([An, Yn]))
    worst_rel = lmax / np.maximum(nAY[:L.size] * nAY[L.size:], 1e-300)
    # B + A Y C^T = 0 (relative backward error of B, as a whole and mode by mode)
    eq = _equality_stack(An, Bn, Cn, Yn, tol, use)
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = (np.abs(poles) / np.maximum(err, 1e-300)).min(axis=1)
    out: list[LemmaCheck | None] = [None] * N
    d_asym, d_sym = _d_symmetry(np.stack([plants[i].D for i in L.tolist()]))
    for t, i in enumerate(L.tolist()):
        e = eq[t]
        if not use[t] or e is None:
            continue
        out[i] = _lemma_result(float(ymin[t]), float(worst_rel[t]), True, 0, e,
                               float(gap[t]), float(d_asym[t]), bool(d_sym[t]), -math.inf,
                               float(asym[i]))
    return out


def _check_lemma_blocks(plant: Plant, Y: Array, tol: Tolerances) -> LemmaCheck:
    """The general code of :func:`check_lemma`: every case, block by block."""
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    n = A.shape[0]
    if Y.shape != (n, n) or not np.all(np.isfinite(Y)):
        return LemmaCheck(_fail("shape", f"Y must be a finite {n}x{n} matrix"))
    asym_, d_, _s, An_, Bn_, Cn_, Yn_, _exact = _prepare(A[None], B[None], C[None], Y[None])
    asym, d, An, Bn, Cn, Yn = float(asym_[0]), d_[0], An_[0], Bn_[0], Cn_[0], Yn_[0]
    if np.any(d <= 0):
        chk = Check("Y > 0", float(np.min(d)), 0.0, False, "Y has a non-positive diagonal entry")
        return LemmaCheck(_report([chk]))
    if not all(np.all(np.isfinite(M)) for M in (Yn, An, Bn, Cn)):
        return LemmaCheck(_fail("scaling", "the scaling by diag(Y) overflows"))
    # Y > 0 (Rump)
    ymin = float(_y_min(np.linalg.eigvalsh(Yn)[None], Yn[None])[0])
    pd = is_spd(Yn)
    if not pd:
        return LemmaCheck(_report([Check("Y > 0", ymin, 0.0, False, _M_Y)]),
                          {"y_min_eig": ymin}, {"symmetry_Y": asym})
    # A Y + Y A^T <= 0 up to its rounding, and the abscissa bound, block by block
    worst_rel = -math.inf
    lyap_ok = True
    unresolved = 0
    mu_max = -math.inf
    all_poles = np.empty(n, dtype=complex)
    all_err = np.empty(n)
    for idx in components(A, Y):  # the given pattern (a scaled entry may underflow to 0)
        whole = idx.size == n  # one block: no copies (memory at n = 2000)
        Ak = An if whole else An[np.ix_(idx, idx)]
        Yk = Yn if whole else Yn[np.ix_(idx, idx)]
        k = idx.size
        # the rounding level of A Y + Y A^T in floating point (what a float Y can reach)
        Lf, Ef = sym_product_bound(Ak, Yk)
        float_level = float(np.max(np.sum(Ef, axis=1)))
        # the poles of the block of the given A (S is an exact similarity, so the same
        # eigenvalues; the pole screen judges the same blocks, whose bounds are then reused)
        poles, err, on_axis = pole_bounds_full(A if whole else A[np.ix_(idx, idx)])
        all_poles[idx] = poles
        all_err[idx] = err
        # poles proved neither strictly stable nor exactly on the imaginary axis: an `ni`
        # needs every pole in Re s < 0 or proved on the axis, so such a pole passes only when
        # delta < 0 proves the whole block strictly stable (no damping ratio is "close
        # enough": +1e-17 + 39j with a PSD residue has j(G - G^*) = -2 ||G|| at 39 rad/s)
        need = ~((poles.real + err < 0) | on_axis)
        lam_low = lambda_min_lower(Yk) if np.any(need) else math.inf
        # the float product with Higham's bound first; where it does not decide (a Y whose
        # A Y + Y A^T is above the rounding level, or a pole only delta < 0 can resolve),
        # the sharp ball enclosure of the exact A Y + Y A^T (k <= BALL_MAX)
        bl = _lyapunov_block(Lf, Ef, float_level, lam_low)
        del Lf, Ef  # two n x n arrays, not needed past this block (memory at n = 2000)
        if k <= BALL_MAX and not (bl.lyap_ok and (bl.delta < 0 or not np.any(need))):
            Lk, Ek = ball_sym_product(Ak, Yk)
            bl = _lyapunov_block(Lk, Ek, float_level, lam_low)
        scale_k = max(float(norm2_upper_stack(Ak[None])[0] * norm2_upper_stack(Yk[None])[0]),
                      1e-300)
        worst_rel = max(worst_rel, bl.lmax / scale_k)
        lyap_ok = lyap_ok and bl.lyap_ok
        if not np.any(need) or bl.delta < 0:
            continue
        mu_max = max(mu_max, bl.mu)
        unresolved += int(np.count_nonzero(need))
    eq_chk = _equality_check(A, An, Bn, Cn, Yn, tol)
    gap = float(np.min(np.abs(all_poles) / np.maximum(all_err, 1e-300))) if n else math.inf
    d_asym, d_sym = _d_symmetry(D[None])
    return _lemma_result(ymin, worst_rel, lyap_ok, unresolved, eq_chk, gap, float(d_asym[0]),
                         bool(d_sym[0]), mu_max, asym)


def within(value: float, margin: float, scale: float, rounding: float) -> bool:
    """``value <= margin * scale + rounding``: a stated margin, monotone in ``margin``.

    Nothing is divided by the margin (a subnormal margin made ``rounding / margin``
    overflow once and switched a check off); IEEE multiplication and addition are monotone,
    so a smaller ``margin`` can never accept more.

    Parameters
    ----------
    value : float
        The measured quantity (an upper bound of it).
    margin : float
        The tolerance (``>= 0``).
    scale : float
        The unit the margin is relative to.
    rounding : float
        The rounding level that is always allowed.
    """
    return bool(value <= margin * scale + rounding)


def modal_rows(A: Array, pattern: Array | None = None
               ) -> list[tuple[Array, Array, list[Array]]]:
    """Left eigenvectors of each exactly decoupled block of ``A``, as unit rows, and clusters.

    For each connected component ``idx`` of the sparsity pattern of ``A`` (and of
    ``pattern``, if given), the rows ``W`` (complex, shape ``(k, k)``, unit 2-norm) with
    ``W A[idx, idx] ~ Lambda W``, computed on the balanced block. Any nonsingular ``W`` makes
    a row-wise statement ``|| W_k x || <= ...`` rigorous for the exact data; the left
    eigenvectors make it one about each mode, which no other mode can dilute.

    Nearly defective modes have nearly parallel left eigenvectors: their rows then see
    almost nothing of a residual in the direction that tells them apart, which moves their
    large, nearly cancelling residues and so ``G`` (a red-team pass had ``check_lemma``
    accept a residual leaving a relative violation of 1.6e-5 at ``equality = 1e-9``). Modes
    whose left eigenvectors are at an angle below 60 degrees (``|w_j w_k^*| >= 1/2``) are
    joined into clusters; each cluster of two or more modes also gets the orthonormal rows
    ``Q`` of the span of its rows, to be judged as one (see :func:`relative_residual`).

    Parameters
    ----------
    A : ndarray, shape (n, n)
    pattern : ndarray, shape (n, n), optional

    Returns
    -------
    list of (ndarray of int, ndarray of complex, list of ndarray of complex)
        ``(idx, W, clusters)`` per block, ``clusters`` the orthonormal row sets ``Q``
        (shape ``(c, k)``). An empty list when an eigen-decomposition fails.
    """
    out: list[tuple[Array, Array, list[Array]]] = []
    for idx in components(A, A if pattern is None else pattern):
        if idx.size == 1:
            out.append((idx, np.ones((1, 1), dtype=complex), []))
            continue
        W, ok = _modal_rows_stack(A[np.ix_(idx, idx)][None])
        if not ok[0]:
            return []
        out.append((idx, W[0], _clusters(W[0])))
    return out


def _modal_rows_stack(A: Array) -> tuple[Array, NDArray[np.bool_]]:
    """The unit left eigenvector rows ``W`` of :func:`modal_rows` of each block of a stack
    ``(k, n, n)`` (each one block), and which succeeded (balancing and ``geev`` per member)."""
    k, n = A.shape[0], A.shape[1]
    Ab = np.empty_like(A)
    dd = np.ones((k, n))
    ok = np.ones(k, dtype=bool)
    for i in range(k):
        try:
            Ab[i], dd[i] = balance(A[i])
        except ValueError:
            ok[i] = False
            Ab[i] = 0.0
    _w, vl, _vr, good = eig_stack(Ab, left=True, right=False)
    assert vl is not None
    ok &= good
    with np.errstate(all="ignore"):
        W = np.swapaxes(vl.conj(), 1, 2) / dd[:, None, :]
        W = W / vector_norms(W, 2)[:, :, None]
    ok &= np.isfinite(W).all(axis=(1, 2))
    return W, ok


def _clusters(W: Array) -> list[Array]:
    """Orthonormal rows of the span of each group of nearly parallel unit rows of ``W``."""
    out: list[Array] = []
    for _mem, Q in _cluster_groups(W[None]).values():
        out.extend(np.asarray(q) for q in Q)
    return out


#: Clusters of a stack by size: ``c -> (members, Q)``, ``Q`` of shape ``(len(members), c, k)``.
_Groups = dict[int, tuple[Array, Array]]


def _cluster_groups(W: Array) -> _Groups:
    """:func:`_clusters` of each member of a stack ``(N, k, k)`` of unit rows, by size.

    The groups are the connected components of the relation ``|w_i w_j^*| >= 1/2`` (its
    transitive closure by repeated squaring, for the whole stack); each group of ``c >= 2``
    rows gets the orthonormal rows ``Q`` of its span (one QR factorization per group, the
    groups of one size together). Returns, per size ``c``, the member of each group and
    the stack of its ``Q``.
    """
    N, k = W.shape[0], W.shape[1]
    if k < 2 or N == 0:
        return {}
    close = np.abs(W @ np.swapaxes(W.conj(), 1, 2)) >= 0.5
    R = close | np.swapaxes(close, 1, 2) | np.eye(k, dtype=bool)[None]
    count = np.count_nonzero(R)
    for _ in range(k):  # at most ceil(log2 k) squarings change it
        Rf = R.astype(float)
        R = (Rf @ Rf) > 0
        grown = np.count_nonzero(R)  # R only grows: the same count is the same relation
        if grown == count:
            break
        count = grown
    size = R.sum(axis=2)
    first = np.argmax(R, axis=2)  # the lowest row of each row's group
    mem, head = ((first == np.arange(k)[None, :]) & (size > 1)).nonzero()
    sizes = size[mem, head]
    out: _Groups = {}
    for c in np.unique(sizes).tolist():
        sel = sizes == c
        m_c = mem[sel]
        rows = R[m_c, head[sel]].nonzero()[1].reshape(-1, c)  # ascending in each group
        X = np.swapaxes(W[m_c[:, None], rows], 1, 2)  # (groups, k, c): the rows as columns
        Q, _ = np.linalg.qr(X)
        out[c] = (m_c, np.swapaxes(Q, 1, 2))
    return out


def _row_bounds(W: Array, mi: Array, ra: Array, rf: Array, lv: Array
                ) -> tuple[Array, Array, Array]:
    """Per row ``w`` of ``W``: an upper bound of ``||w R||`` (``|R - mi| <= ra``), a lower
    bound of ``||w rf||`` and ``|| |w| lv ||``, with the rounding of the complex products
    (``2 gamma_{k+1}``). Stacks (a leading axis) too."""
    gk = 2.0 * gamma(W.shape[-1] + 1)
    aW = np.abs(W)
    WR = (np.abs(W @ mi) + gk * (aW @ np.abs(mi)) + aW @ ra) * (1 + 4 * U)
    res = vector_norms(WR, -1) * (1 + 4 * U)
    wref = np.maximum(vector_norms(W @ rf, -1) * (1 - 4 * U)
                      - gk * vector_norms(aW @ np.abs(rf), -1), 0.0)
    return res, wref, vector_norms(aW @ lv, -1)


def _ratio(res: Array, lev: Array, ref: Array) -> Array:
    """Largest ``(res - lev) / ref`` along the last axis where positive (``inf`` where
    ``ref`` vanishes; 0 for none)."""
    over = res - lev
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(over > 0, over / ref, 0.0)
    return np.asarray((np.where(np.isnan(q), math.inf, q)).max(axis=-1, initial=0.0))


def _whole(mid: Array, rad: Array, ref: Array, level: Array) -> tuple[Array, Array, Array]:
    """The Frobenius upper bound of the residual, ``||ref||`` and ``||level||`` over the last
    two axes."""
    res = np.sqrt(((np.abs(mid) + rad) ** 2).sum(axis=(-2, -1))) * (1 + 4 * U)
    return (res, np.sqrt((ref * ref).sum(axis=(-2, -1))),
            np.sqrt((level * level).sum(axis=(-2, -1))))


def _within_all(res: Array, margin: float, ref: Array, lev: Array) -> NDArray[np.bool_]:
    """:func:`within` along the last axis (every entry)."""
    return np.asarray((res <= margin * ref + lev).all(axis=-1))


def relative_residual(mid: Array, rad: Array, ref: Array, level: Array, margin: float,
                      blocks: list[tuple[Array, Array, list[Array]]]) -> tuple[bool, float]:
    """Whether a residual ``R`` (``|R - mid| <= rad``) is within ``margin`` of ``ref``, as a
    whole, block by block, mode by mode and cluster by cluster.

    Whole: ``||R|| <= margin ||ref|| + ||level||``; the same for the rows ``idx`` of each
    block of ``blocks`` (a fast lag decoupled from a slow block cannot dilute it). For each
    ``(idx, W, clusters)`` and each row ``w`` of ``W``: ``||w R[idx]|| <= margin
    ||w ref[idx]|| + || |w| level[idx] ||``, and for each cluster ``Q`` (orthonormal rows of
    nearly parallel modes) the same with the Frobenius norms of the rows of ``Q`` taken
    together (an upper bound on the left, a lower bound of ``||w ref||`` on the right, with
    the rounding of the products, ``2 gamma_{k+1}`` for a complex ``w``). ``level``
    (entrywise, ``>= 0``) is the rounding level always allowed. Every comparison is
    :func:`within`, so a smaller margin never accepts more.

    Parameters
    ----------
    mid, rad : ndarray, shape (n, m)
        Enclosure of the residual.
    ref : ndarray, shape (n, m)
        What the residual is relative to (e.g. ``S B``).
    level : ndarray, shape (n, m)
    margin : float
    blocks : list of (ndarray of int, ndarray of complex, list of ndarray of complex)
        From :func:`modal_rows`.

    Returns
    -------
    (bool, float)
        The verdict, and the largest ``(upper ||w R|| - ||w level||) / ||w ref||`` (the
        relative residual beyond the rounding level; ``inf`` where ``w ref`` vanishes).
    """
    ok, rel = _whole_verdict(mid[None], rad[None], ref[None], level[None], margin)
    good, worst = bool(ok[0]), float(rel[0])
    for idx, W, clusters in blocks:
        mi, ra, rf, lv = mid[idx], rad[idx], ref[idx], level[idx]
        if len(blocks) > 1:  # the block's rows as a whole
            rb, fb, lb = _whole(mi, ra, rf, lv)
            good = good and bool(rb <= margin * fb + lb)
            worst = max(worst, float(_ratio(rb[None], lb[None], fb[None])))
        by: dict[int, list[Array]] = {}
        for Q in clusters:
            by.setdefault(Q.shape[0], []).append(Q)
        groups = {c: (np.zeros(len(qs), dtype=np.intp), np.stack(qs)) for c, qs in by.items()}
        o, r = _modes_verdict(W[None], mi[None], ra[None], rf[None], lv[None], margin, groups)
        good, worst = good and bool(o[0]), max(worst, float(r[0]))
    return good, worst


def _whole_verdict(mid: Array, rad: Array, ref: Array, level: Array, margin: float
                   ) -> tuple[NDArray[np.bool_], Array]:
    """The whole-residual part of :func:`relative_residual` for a stack."""
    res, nref, lev = _whole(mid, rad, ref, level)
    ok = res <= margin * nref + lev
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(nref > 0, np.maximum(res - lev, 0.0) / nref,
                       np.where(res <= lev, 0.0, math.inf))
    return np.asarray(ok), np.asarray(rel)


def _modes_verdict(W: Array, mi: Array, ra: Array, rf: Array, lv: Array, margin: float,
                   groups: _Groups) -> tuple[NDArray[np.bool_], Array]:
    """The mode-by-mode and cluster-by-cluster part of :func:`relative_residual` for a stack
    of one block each (``groups``: the clusters, see :func:`_cluster_groups`)."""
    res_k, wref, lev_k = _row_bounds(W, mi, ra, rf, lv)
    ok = _within_all(res_k, margin, wref, lev_k)
    rel = _ratio(res_k, lev_k, wref)
    for mem, Q in groups.values():  # the clusters of one size together
        rq, fq, lq = (vector_norms(x, -1)[:, None] for x in _row_bounds(
            Q, mi[mem], ra[mem], rf[mem], lv[mem]))
        # the lower bound of ||Q rf||_F from the rows' lower bounds (each >= 0)
        np.logical_and.at(ok, mem, _within_all(rq, margin, fq, lq))
        np.maximum.at(rel, mem, _ratio(rq, lq, fq))
    return ok, rel


def _equality_level(An: Array, Cn: Array, Yn: Array) -> Array:
    """Higham's ``2 gamma_{2n+2} |A||Y||C|^T``: what a floating-point ``Y`` can reach (stacks
    too)."""
    n = An.shape[-1]
    return np.asarray(2.0 * gamma(2 * n + 2)
                      * (np.abs(An) @ (np.abs(Yn) @ np.swapaxes(np.abs(Cn), -1, -2))))


def _equality_check(A: Array, An: Array, Bn: Array, Cn: Array, Yn: Array,
                    tol: Tolerances) -> Check:
    """``B + A Y C^T = 0`` within ``equality`` of ``B``: for the whole ``B`` and per mode.

    ``R = S(B + A Y C^T)`` is enclosed for the exact data (:func:`equality_enclosure`). The
    level a floating-point ``Y`` can reach is Higham's ``2 gamma_{2n+2} |A||Y||C|^T``
    (entrywise). Whole: ``||R|| <= equality ||SB|| + ||level||``. Per mode, with the unit
    left eigenvectors ``w_k`` of each exactly decoupled block of ``An`` (:func:`modal_rows`):
    ``||w_k R|| <= equality ||w_k SB|| + || |w_k| level ||`` -- each mode's input vector is
    judged against its own size, so a fast lag, whose ``||SB||`` can be 1e8 times a slow
    mode's, cannot dilute the tolerance (it did: a slow block's ``B`` could be off by 30 %
    at ``equality = 1e-9``). See :func:`relative_residual`.
    """
    mid, rad = equality_enclosure(An, Bn, Cn, Yn)
    level = _equality_level(An, Cn, Yn)
    blocks = modal_rows(An, A)
    if not blocks:
        return Check("B + AYC^T = 0", math.inf, tol.equality, False, _M_EQ_FAIL)
    ok, rel = relative_residual(mid, rad, Bn, level, tol.equality, blocks)
    return Check("B + AYC^T = 0", rel, tol.equality, ok, _M_EQ)


def _equality_stack(An: Array, Bn: Array, Cn: Array, Yn: Array, tol: Tolerances,
                    use: NDArray[np.bool_]) -> list[Check | None]:
    """:func:`_equality_check` of the members ``use`` of a stack whose ``An`` (with the given
    ``A``'s pattern) is one block; ``None`` elsewhere and where the modes' rows fail (the
    general code reports that)."""
    out: list[Check | None] = [None] * An.shape[0]
    U_ = np.flatnonzero(use)
    if U_.size == 0:
        return out
    if U_.size < An.shape[0]:
        An, Bn, Cn, Yn = An[U_], Bn[U_], Cn[U_], Yn[U_]
    mid, rad = equality_enclosure_stack(An, Bn, Cn, Yn)
    level = _equality_level(An, Cn, Yn)
    W, ok_w = _modal_rows_stack(An)
    W = np.where(ok_w[:, None, None], W, 0.0)
    groups = _cluster_groups(W)
    ok, rel = _whole_verdict(mid, rad, Bn, level, tol.equality)
    o, r = _modes_verdict(W, mid, rad, Bn, level, tol.equality, groups)
    ok &= o
    rel = np.maximum(rel, r)
    for j, i in enumerate(U_):
        if ok_w[j]:
            out[i] = Check("B + AYC^T = 0", float(rel[j]), tol.equality, bool(ok[j]), _M_EQ)
    return out


# --------------------------------------------------------------------------- witnesses
def _gain_scale(plant: Plant) -> float:
    """An upper bound of ``max(||G(0)||, ||D||)``, the unit of the witness floors.

    A witness must exceed ``witness`` times it, so it must not be too small: a float solve of
    a nearly singular ``A`` can return a tiny ``G(0)`` or fail outright (a red-team pass had
    a ``dc_gain`` witness accepted at a relative asymmetry of 2e-16 because of it). Up to
    ``_GAIN_BALL_MAX`` states ``G(0)`` is enclosed in ball arithmetic (``inf`` when ``A``
    cannot be inverted there); above, the float ``G(0)`` with its first-order error from
    LAPACK's condition estimate (:func:`_float_gain_upper`). From ``_GAIN_VERIFIED_MIN``
    states on, the enclosure is that of :func:`nicert.ni.enclosures.verified_response` at
    ``omega = 0`` (``G(0) = D + C (-A)^{-1} B``, the verified solve the frequency witness
    uses), and the ball solve of :func:`_g0_enclosure` only where that returns none: measured
    here (one BLAS thread, 2026-12-22) the verified solve is 4x faster at n = 40, 5x at 100 and
    9x at 200, equal at 20 and 4x slower at 10. Before either, up to ``_GAIN_BALL_MAX``
    states, the float-only enclosure of :func:`gain_scales` (the one a stack of plants
    shares); the ball enclosures only where it does not hold. Kept per plant.
    """
    done = plant.memo.get("gain_upper")
    if isinstance(done, float):
        return done
    if plant.n_states <= _GAIN_BALL_MAX:
        first, tight = gain_scales([plant])
        if tight[0]:
            return float(first[0])
        enc = verified_response(plant, 0.0) if plant.n_states >= _GAIN_VERIFIED_MIN else None
        if enc is not None and np.all(np.isfinite(enc[0])) and np.all(np.isfinite(enc[1])):
            # entrywise |mid| + rad bounds every matrix of the enclosure: Frobenius >= 2-norm
            m = plant.n_io  # rounding of the m^2 squares, their sum, the sqrt and mid + rad
            g0 = float(np.linalg.norm(np.abs(enc[0]) + enc[1])) * (1 + gamma(m * m + 4))
        else:
            G0 = _g0_enclosure(plant)
            g0 = math.inf if G0 is None else _upper_norm(G0)
    else:
        g0 = _float_gain_upper(plant)
    out = max(norm2(plant.D), g0) if not math.isnan(g0) else math.inf
    plant.memo["gain_upper"] = out
    return out


def gain_scales(plants: list[Plant]) -> tuple[Array, NDArray[np.bool_]]:
    """``max(||D||, ||G(0)||)`` bounded above for plants of one size, from floats alone.

    ``G(0)`` is enclosed by :func:`nicert.ni.enclosures.response_enclosures` at
    ``omega = 0`` for the whole stack; entrywise ``|mid| + rad`` bounds every matrix of the
    enclosure, so its Frobenius norm (times ``1 + gamma_{m^2+4}`` for its rounding) bounds
    ``||G(0)||_2``. Where the enclosure does not hold the value is NaN. A bound whose radius
    is at most ``_GAIN_FLOAT_RTOL`` of ``||G(0)||`` is *tight* (as the unit of the witness
    floors it raises them by no more than that) and is kept in the plant's memo, where
    :func:`_gain_scale` finds it; a looser one is still an upper bound, which makes a
    witness floor stricter, never weaker.

    Parameters
    ----------
    plants : list of Plant
        All with the same ``n`` and ``m``.

    Returns
    -------
    value : ndarray, shape (k,)
    tight : ndarray of bool, shape (k,)
    """
    out = np.full(len(plants), math.nan)
    tight = np.zeros(len(plants), dtype=bool)
    todo = []
    for i, p in enumerate(plants):
        done = p.memo.get("gain_upper")
        if isinstance(done, float):
            out[i], tight[i] = done, True
        else:
            todo.append(i)
    if not todo:
        return out, tight
    sub = [plants[i] for i in todo]
    A = np.stack([p.A for p in sub])
    B = np.stack([p.B for p in sub])
    C = np.stack([p.C for p in sub])
    D = np.stack([p.D for p in sub])
    G, rad, ok = response_enclosures(A, B, C, D, np.zeros(len(sub)))
    m = D.shape[1]
    with np.errstate(all="ignore"):
        g0 = np.linalg.norm(np.abs(G) + rad, axis=(1, 2)) * (1 + gamma(m * m + 4))
        val = np.maximum(norm2_stack(D), g0)
        close = (np.linalg.norm(rad, axis=(1, 2))
                 <= _GAIN_FLOAT_RTOL * np.linalg.norm(G, axis=(1, 2)))
    for j, i in enumerate(todo):
        if ok[j] and math.isfinite(float(val[j])):
            out[i] = float(val[j])
            if close[j]:
                tight[i] = True
                sub[j].memo["gain_upper"] = out[i]
    return out, tight


def _g0_enclosure(plant: Plant) -> flint.arb_mat | None:
    """``G(0) = D - C A^{-1} B`` in ball arithmetic (None when ``A`` is not invertible there).

    Kept per plant: the DC-gain check and the witness floors share it.
    """
    key = "g0_enclosure"
    if key not in plant.memo:
        with precision(PREC):
            try:
                X = flint.arb_mat(plant.A.tolist()).solve(flint.arb_mat(plant.B.tolist()))
            except (ZeroDivisionError, ValueError, ArithmeticError):
                plant.memo[key] = None
            else:
                plant.memo[key] = (flint.arb_mat(plant.D.tolist())
                                   - flint.arb_mat(plant.C.tolist()) * X)
    out = plant.memo[key]
    return out if isinstance(out, flint.arb_mat) else None


def _upper_norm(M: flint.arb_mat) -> float:
    """An upper bound of the 2-norm of every matrix in the ball matrix ``M`` (Frobenius)."""
    up = [abs(float(M[i, j].mid())) + float(M[i, j].rad())
          for i in range(M.nrows()) for j in range(M.ncols())]
    return math.sqrt(sum(u * u for u in up)) * (1 + 4 * U)


def _float_gain_upper(plant: Plant) -> float:
    """``||G(0)||`` from a float solve plus its first-order error (``inf`` if meaningless).

    With ``e = 4 n u / rcond`` (LAPACK's estimate of the reciprocal condition number),
    ``||X - X~|| <= e / (1 - e) ||X~||`` for ``X = A^{-1} B`` to first order, so
    ``||G(0)|| <= ||D - C X~|| + ||C|| ||X~|| e / (1 - e) + gamma_n || |C| |X~| ||``.
    """
    n = plant.n_states
    getrf, getrs, gecon = sla.get_lapack_funcs(("getrf", "getrs", "gecon"), (plant.A,))
    with np.errstate(all="ignore"):
        lu, piv, info = getrf(plant.A)
        if info != 0:
            return math.inf
        rcond, _ = gecon(lu, float(np.linalg.norm(plant.A, 1)), norm="1")
        e = 4.0 * n * U / rcond if rcond > 0 else math.inf
        if not e < 0.5:
            return math.inf
        X, _ = getrs(lu, piv, plant.B)
        g0 = (norm2(plant.D - plant.C @ X)
              + float(np.linalg.norm(plant.C)) * float(np.linalg.norm(X)) * e / (1.0 - e)
              + gamma(n) * float(np.linalg.norm(np.abs(plant.C) @ np.abs(X))))
    return g0 * (1.0 + 4.0 * U) if math.isfinite(g0) else math.inf


_GAIN_BALL_MAX = 200
#: The float-only bound of :func:`gain_scales` is used when its radius is at most this
#: fraction of ``||G(0)||_F``: it then raises a witness floor by no more than that.
_GAIN_FLOAT_RTOL = 1e-9
_GAIN_VERIFIED_MIN = 24


def rayleigh_uppers(Gm: NDArray[np.complex128], Gr: Array) -> Array:
    """Upper bounds of ``v^* j(G - G^*) v / v^* v`` over enclosures ``Gm +- Gr`` (a stack).

    ``v`` is the eigenvector of the smallest eigenvalue of the midpoint's ``j(G - G^*)``; any
    ``v`` gives an upper bound of ``lambda_min`` (Rayleigh). ``v^* j(G - G^*) v =
    -2 Im(v^* G v)`` with ``|error| <= 2 |v|^T Gr |v|`` plus twice the rounding of the complex
    quadratic form, at most ``2 gamma_{m^2+8} |v|^T |Gm| |v|`` (``m^2`` terms of two complex
    products each, summed in any order); the bounds themselves, the sum and the quotient are
    rounded upward by ``gamma`` factors, and ``v^* v`` (relative error ``gamma_{m+4}``) is
    taken at the end of its interval that makes the quotient larger.

    Parameters
    ----------
    Gm : ndarray of complex, shape (k, m, m)
    Gr : ndarray, shape (k, m, m)

    Returns
    -------
    ndarray, shape (k,)
    """
    m = Gm.shape[1]
    Pm = 1j * (Gm - np.conj(np.swapaxes(Gm, 1, 2)))
    v = np.linalg.eigh(0.5 * (Pm + np.conj(np.swapaxes(Pm, 1, 2))))[1][:, :, 0]
    av = np.abs(v)
    q = np.einsum("ki,kij,kj->k", v.conj(), Gm, v)
    g = gamma(m * m + 8)
    err = (2.0 * np.einsum("ki,kij,kj->k", av, Gr, av)
           + 4.0 * g * np.einsum("ki,kij,kj->k", av, np.abs(Gm), av)) * (1 + g)
    num = -2.0 * q.imag + err
    num = num + 2 * U * np.abs(num)
    vv = np.sum(av * av, axis=1)
    gv = gamma(m + 4)
    den = np.maximum(np.where(num < 0, vv * (1 + gv), vv * (1 - gv)), 1e-300)
    out = num / den
    return np.asarray(out + 2 * U * np.abs(out))


def frequency_checks(plants: list[Plant], omega: Array, witness: float
                     ) -> tuple[NDArray[np.bool_], Array, NDArray[np.complex128]]:
    """The frequency-witness proof for plants of one size, in floats alone.

    ``G_k(j omega_k)`` enclosed by :func:`nicert.ni.enclosures.response_enclosures` and the
    Rayleigh bound of :func:`rayleigh_uppers` must lie below ``-witness * scale``, ``scale =
    max(||G(jw)||, ||G(0)||, ||D||)`` (the last two bounded above, :func:`gain_scales`, tight
    or not: a larger scale only makes the floor stricter).
    :func:`check_witness` runs it on a stack of one first; a member it does not prove goes
    to the ball enclosure there.

    Parameters
    ----------
    plants : list of Plant
        All with the same ``n`` and ``m``.
    omega : ndarray, shape (k,)
        Finite frequencies > 0 (rad/s).
    witness : float
        The relative witness floor (:attr:`Tolerances.witness`).

    Returns
    -------
    passed : ndarray of bool, shape (k,)
    value : ndarray, shape (k,)
        The proved upper bound over ``scale`` (NaN where the enclosure does not hold).
    G : ndarray of complex, shape (k, m, m)
        The enclosures' midpoints (zero where they do not hold).
    """
    A = np.stack([p.A for p in plants])
    B = np.stack([p.B for p in plants])
    C = np.stack([p.C for p in plants])
    D = np.stack([p.D for p in plants])
    Gm, Gr, ok = response_enclosures(A, B, C, D, np.asarray(omega, dtype=float))
    Gm[~ok], Gr[~ok] = 0.0, 0.0
    first = (gain_scales(plants)[0] if plants and plants[0].n_states <= _GAIN_BALL_MAX
             else np.full(len(plants), math.nan))
    gain = np.array([_gain_scale(p) if math.isnan(g) else g
                     for p, g in zip(plants, first, strict=True)])
    with np.errstate(all="ignore"):
        scale = np.maximum(np.maximum(norm2_stack(Gm), gain), 1e-300)
        upper = rayleigh_uppers(Gm, Gr)
        value = np.where(ok, upper / scale, math.nan)
    passed = ok & np.isfinite(upper) & np.isfinite(scale) & (upper < -witness * scale)
    return passed, value, Gm


def _frequency_check(plant: Plant, witness: Witness, tol: Tolerances) -> VerificationReport:
    w = witness.omega
    if w is None or not math.isfinite(w) or w <= 0:
        return _fail("frequency witness", "omega must be a finite number > 0")
    n = plant.n_states
    # every size: above WITNESS_BALL_MAX this float-only enclosure is the only rigorous one
    passed, fvalue, _ = frequency_checks([plant], np.array([float(w)]), tol.witness)
    if passed[0]:
        chk = Check("j(G - G*) has a negative eigenvalue", float(fvalue[0]), -tol.witness, True,
                    "upper end of v^* j(G - G^*) v / v^* v with G(j omega) enclosed for the "
                    "exact data (float a-priori bounds), below -witness * max(||G(jw)||, "
                    "||G(0)||, ||D||)")
        return VerificationReport(True, (chk,))
    try:
        G = plant.freqresp(np.array([w]))[0]
    except np.linalg.LinAlgError:
        return _fail("frequency witness", "G(j omega) is not defined: j omega I - A is "
                     "singular (omega is a pole)")
    if not np.all(np.isfinite(G)):
        return _fail("frequency witness", "G(j omega) is not finite (omega is at a pole)")
    scale = max(norm2(G), _gain_scale(plant), 1e-300)
    floor = tol.witness * scale
    enc = verified_response(plant, float(w)) if n <= WITNESS_BALL_MAX else None
    if enc is not None:
        Gm, Gr = enc
        # any v gives an upper bound of lambda_min (Rayleigh): the eigenvector of the
        # enclosure's midpoint, which the float G of ill-conditioned data can miss
        upper = float(rayleigh_uppers(Gm[None], Gr[None])[0])
        ok = math.isfinite(upper) and upper < -floor
        meaning = ("upper end of v^* j(G - G^*) v / v^* v with G(j omega) enclosed for the "
                   "exact data (verified solve), below -witness * max(||G(jw)||, ||G(0)||, ||D||)")
        value = upper
    else:  # no rigorous enclosure: a first-order rounding estimate is not a proof
        return _fail("frequency witness", "G(j omega) could not be enclosed for the exact "
                     "data (omega is at a pole, or too near one, or j omega I - A is too "
                     "ill-conditioned for the float enclosure)")
    chk = Check("j(G - G*) has a negative eigenvalue", value / scale, -tol.witness, ok, meaning)
    return VerificationReport(ok, (chk,))


def _rhp_pole_check(plant: Plant, p: complex) -> VerificationReport:
    """An eigenvalue in ``Re s > 0`` proved, plus a PBH margin for the mode.

    The inertia proof first (:func:`_inertia_check`); where it fails (its Lyapunov solve is
    inaccurate for a realization with slow modes under fast ones), a rigorous isolated
    inclusion of the eigenvalue nearest ``p`` lying in ``Re s > 0``
    (:func:`_inclusion_check`).
    """
    first = _inertia_check(plant, p)
    if first.passed:
        return first
    second = _inclusion_check(plant, p)
    return second if second is not None and second.passed else first


def _pbh_checks(plant: Plant, s: complex, e: float) -> list[Check]:
    """PBH margins at ``s``, an eigenvalue known to within ``e``: the mode is one of ``G``.

    ``sigma_min([A - s' I, B]) >= sigma_min([A - s I, B]) - |s' - s|`` for every ``s'`` within
    ``e`` of ``s``; the SVD's rounding is taken as ``2 max(shape) u sigma_max``.
    """
    A = plant.A
    n = A.shape[0]
    checks = []
    for name, M in (("controllable", np.hstack([A - s * np.eye(n), plant.B])),
                    ("observable", np.vstack([A - s * np.eye(n), plant.C]))):
        sv = np.linalg.svd(M, compute_uv=False)
        need = e + 2 * max(M.shape) * U * float(sv[0])
        checks.append(Check(f"mode {name}", float(sv[-1]), need, float(sv[-1]) > need,
                            "smallest singular value of the PBH matrix above the error of p "
                            "and the SVD's rounding"))
    return checks


def _inclusion_check(plant: Plant, p: complex) -> VerificationReport | None:
    """A rigorous isolated disc holding one eigenvalue, inside ``Re s > 0``, near ``p``."""
    inc = pole_inclusion(plant.A, p)
    if inc is None:
        return None
    c, r = inc
    checks = [
        Check("inclusion in Re s > 0", c.real - r, 0.0, c.real - r > 0,
              "Re centre - radius of an isolated Gershgorin disc (refined eigenpairs, ball "
              "arithmetic) that holds exactly one eigenvalue of A"),
        Check("p is an eigenvalue of A", abs(c - p), r + 1e-12 * abs(p),
              abs(c - p) <= r + 1e-12 * abs(p), "|p - centre| within the disc"),
    ]
    return _report(checks + _pbh_checks(plant, c, r))


def _inertia_check(plant: Plant, p: complex) -> VerificationReport:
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
    Qm, Qr = sym_enclosure(Ab, X)
    r = float(np.max(np.sum(Qr, axis=1))) * (1 + 4 * U)
    q_ok = is_spd(Qm - r * np.eye(n))
    checks.append(Check("A X + X A^T > 0", r, 0.0, q_ok,
                        "Rump's test on the enclosure of A X + X A^T (value: its radius)"))
    V = np.linalg.eigh(X)[1]
    v = V[:, -1]
    with precision(PREC):
        vb = flint.arb_mat([[float(x)] for x in v])
        q = (vb.transpose() * flint.arb_mat(X.tolist()) * vb)[0, 0]
        low = float(q.mid()) - float(q.rad())
    checks.append(Check("X has a positive eigenvalue", low, 0.0, low > 0,
                        "lower end of v^T X v in ball arithmetic; with A X + X A^T > 0 the "
                        "inertia theorem gives an eigenvalue of A in Re s > 0"))
    # the unstable mode is a pole of G: p must be an eigenvalue resolved in Re s > 0 (the
    # inertia theorem proves that *some* eigenvalue lies there, perhaps a hidden mode; an
    # eigenvalue next to p that is not resolved there would let a stable, controllable and
    # observable pole pass the PBH margins), and the PBH margins hold beyond its error
    poles, err = pole_bounds(A)
    rhp = np.flatnonzero(poles.real > err)
    if rhp.size == 0:
        checks.append(Check("p is an eigenvalue of A in Re s > 0", math.inf, 0.0, False,
                            "no eigenvalue of A is resolved in Re s > 0 by its first-order "
                            "error bound"))
        return _report(checks)
    i = int(rhp[np.argmin(np.abs(poles[rhp] - p))])
    slack = float(err[i]) + 1e-12 * abs(p)
    close = abs(poles[i] - p) <= slack
    checks.append(Check("p is an eigenvalue of A in Re s > 0", abs(poles[i] - p), slack,
                        bool(close), "|p - eig(A)| within the first-order error bound (+ 1e-12 "
                        "|p|) of an eigenvalue resolved in Re s > 0 by that bound"))
    return _report(checks + _pbh_checks(plant, complex(poles[i]), float(err[i])))


def _origin_pole_check(plant: Plant) -> VerificationReport:
    """Exact rational test: the minimal realization of ``G`` has a singular ``A``."""
    n, m = plant.n_states, plant.n_io
    if n > EXACT_MAX:
        return _fail("pole at the origin", f"exact arithmetic is limited to n <= {EXACT_MAX}")
    A, B, C = exact(plant.A), exact(plant.B), exact(plant.C)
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
    scale = max(norm2(D), _gain_scale(plant), 1e-300)
    ok = asym > tol.witness * scale
    chk = Check("D != D^T", asym / scale, tol.witness, ok,
                "max |D - D^T| / max(||D||, ||G(0)||): j(G - G^*) -> j(D - D^T) as w -> oo")
    return VerificationReport(ok, (chk,))


def _dc_gain_check(plant: Plant, tol: Tolerances) -> VerificationReport:
    n = plant.n_states
    if n > BALL_MAX:
        return _fail("G(0) != G(0)^T", f"ball arithmetic is limited to n <= {BALL_MAX}")
    G0 = _g0_enclosure(plant)
    if G0 is None:
        return _fail("G(0) defined", "A could not be inverted in ball arithmetic")
    m = plant.n_io
    low = 0.0
    with precision(PREC):
        for i in range(m):
            for j in range(m):
                dlt = G0[i, j] - G0[j, i]
                low = max(low, abs(float(dlt.mid())) - float(dlt.rad()))
    # the floor's unit from this enclosure: an upper bound of max(||G(0)||, ||D||)
    scale = max(norm2(plant.D), _upper_norm(G0), 1e-300)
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
    if K.shape == (1, 1):  # the same measures of a number, without norms and eigvalsh
        k = complex(K[0, 0])
        nK = abs(k)
        if nK == 0.0:
            return 0.0, 0.0, 0.0
        return nK, 2.0 * abs(k.imag) / nK, k.real / nK
    nK = norm2(K)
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
    nA = norm2(ps.A)
    nB = norm2(ps.B)
    nC = norm2(ps.C)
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

    The nearest pole must be proved to lie exactly on the axis. The contour (32-point
    trapezoidal rule on a circle of radius ``r`` about ``j omega``) holds the inclusions of
    that pole and of the poles proved on the axis that the inclusions do not tell apart from
    it within ``r / 4``, and every other pole's beyond ``4 r``: the rule's aliasing of a pole
    is then below ``4^-32`` (5e-20) of its residue. The residue of such a cluster is the sum
    of its poles' residues, and a sum of Hermitian PSD matrices is Hermitian PSD, so a
    violation of the sum is a violation at one of its poles, all on the axis. (A damped pole
    next to the axis pole is never summed in: its residue is unconstrained.)

    Parameters
    ----------
    plant : Plant
    omega : float
        Pole frequency in rad/s.
    tol : Tolerances

    Returns
    -------
    (VerificationReport, float)
        The report (a violation proved above ``witness`` of :func:`residue_scale`) and an
        upper bound of the violation ``max(||K0 - K0^*||, -lambda_min((K0 + K0^*)/2))``
        (``inf`` when the pole is not proved on the axis or not isolated).
    """
    # condition 3 constrains poles exactly on the axis only: a residue of a pole with
    # damping ratio 1e-10 may be far from Hermitian, so the pole must be *proved* to lie on
    # the axis (an exact inclusion of the given A's poles; float closeness is not enough)
    pb, eb, axis = pole_bounds_full(plant.A)
    if pb.size == 0:
        return _fail("j omega is a pole", "A has no eigenvalues"), math.inf
    s = 1j * omega
    j = int(np.argmin(np.abs(pb - s)))
    pdist = float(abs(pb[j] - s))
    near = float(eb[j]) + 1e-6 * float(abs(pb[j]))
    present = Check("j omega is a pole proved to lie on the imaginary axis", pdist, near,
                    pdist <= near and bool(axis[j]),
                    "|p - j omega| for the nearest pole p of A, within its inclusion's radius + "
                    "1e-6 |p|, and p proved exactly on the axis by its inclusion")
    if not present.passed:
        return VerificationReport(False, (present,)), math.inf
    # the residue is that of the poles proved on the axis that their inclusions do not tell
    # apart from p (a sum of Hermitian PSD residues is Hermitian PSD, so a violation of the
    # sum is one of a pole on the axis); the contour must hold exactly those: their
    # inclusions within a quarter of its radius, every other pole's beyond four times it, so
    # that the trapezoidal rule's aliasing of any pole is below 4^-32 of its term
    ps, sc = plant.scaled()
    ev = pb / sc.alpha  # the poles just enclosed, in the scaled plant's units (no second eig)
    e = eb / sc.alpha
    s0 = s / sc.alpha
    d = np.abs(ev - s0)
    cluster = axis & (np.abs(pb - pb[j]) <= eb + eb[j])
    cluster[j] = True
    r_in = float(np.max(d[cluster] + e[cluster]))
    others = d[~cluster] - e[~cluster]
    r_out = float(np.min(others)) if others.size else math.inf
    radius = min(0.25 * r_out, 0.5 * abs(s0))
    ok_r = bool(math.isfinite(radius) and radius > 0 and r_in <= 0.25 * radius)
    isolated = Check("the pole is isolated from the other poles",
                     r_in / radius if radius > 0 else math.inf, 0.25, ok_r,
                     "the contour's radius r: the inclusions of the poles it holds within "
                     "r / 4 of its centre, every other pole's beyond 4 r (and r <= |s0| / 2)")
    if not isolated.passed:
        return VerificationReport(False, (present, isolated)), math.inf
    R, noise = _contour_residue(ps, s0, radius)
    kscale = sc.alpha * sc.beta * sc.gamma
    K = 1j * R * kscale
    viol = residue_violation(K)
    err = 2.0 * noise * kscale  # |change of the violation| <= 2 ||K - K~|| (Weyl)
    scale = residue_scale(K, omega, _gain_scale(plant))
    low = (viol - err) / scale
    bad = Check("residue K0 is not Hermitian PSD", low, tol.witness, low > tol.witness,
                "lower end of max(||K0 - K0^*||, -lambda_min((K0 + K0^*)/2)) (contour integral "
                "minus twice its first-order rounding bound) / max(||K0||, omega ||G(0)||)")
    return VerificationReport(bad.passed, (present, isolated, bad)), viol + err


def residue_violation(K: NDArray[np.complex128]) -> float:
    """``max(||K - K^*||, -lambda_min((K + K^*) / 2), 0)`` of a residue ``K``.

    Parameters
    ----------
    K : ndarray of complex, shape (m, m)
    """
    nK, asym, lmin = residue_measures(K)
    return max(asym, -lmin, 0.0) * nK


def residue_scale(K: NDArray[np.complex128], omega: float, g0: float) -> float:
    """``max(||K||, omega g0, tiny)``: the size a residue violation is judged against.

    ``g0 = max(||G(0)||, ||D||)``. A residue ``K0 = lim (s - j w0) j G(s)`` of the size of
    that of a mode of frequency ``w0`` and static gain ``g0`` (``j g0 w0^2 / (s^2 + w0^2)``
    has ``K0 = g0 w0 / 2``) is the natural unit, as ``max(||G(jw)||, ||G(0)||, ||D||)`` is
    for ``j(G - G^*)``: a violation below ``witness`` of it is within tolerance, as is one of
    a lossless mode whose own residue is below the rounding level of the data.

    Parameters
    ----------
    K : ndarray of complex, shape (m, m)
    omega : float
        The pole frequency (rad/s).
    g0 : float
    """
    return max(norm2(K), abs(omega) * g0, 1e-300)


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
    A, B, C = exact(plant.A), exact(plant.B), exact(plant.C)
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
