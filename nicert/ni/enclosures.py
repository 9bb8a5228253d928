"""Rigorous arithmetic for the checker: enclosures of products, solves and eigenvalues.

Everything here bounds a quantity of the *exact* data (the floating-point matrices taken as
exact rationals) and says how: Rump's floating-point Cholesky test and a preconditioned
version for positive definiteness; ball arithmetic (python-flint / Arb) for products, for
linear solves (iterative refinement with exact residuals and a Neumann bound) and for
frequency responses; Higham's ``gamma_k`` bounds where ball arithmetic would be too slow;
rigorous Gershgorin inclusions of refined eigenpairs; exact rational arithmetic. The
decisions that use them are in :mod:`nicert.ni.check`.
"""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Literal

import flint
import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from nicert.models.plant import Plant, balance

__all__ = ["U", "gamma", "is_spd", "phi_bounds", "pole_bounds", "pole_bounds_full",
           "pole_inclusion", "verified_solve"]

Array = NDArray[Any]

U = 2.0 ** -53
#: Largest order for which products are enclosed in ball arithmetic (above: gamma bounds).
BALL_MAX = 400
#: Above this order :func:`equality_bound` evaluates the residual in extended precision
#: (where the platform has one) instead of ball arithmetic: at every order, since the
#: extended-precision enclosure is also the faster one at small orders (measured here,
#: 2026-12-22: 62 vs 135 us at n = 10, 71 vs 378 us at n = 20 for one plant; 2.7 vs 109 and
#: 9 vs 322 us per member of a stack of 200).
EQUALITY_BALL_MAX = 0
#: Columns per block of :func:`eigen_residuals` (its temporaries stay at ``O(n)`` columns).
_RESIDUAL_COLUMNS = 256
#: Largest order for which :func:`components` searches the graph in Python (above: scipy).
_BFS_MAX = 256
#: Largest order for which a frequency witness is enclosed in ball arithmetic.
WITNESS_BALL_MAX = 300
#: Largest block with ``S A S = -A`` (an undamped mechanical model) whose poles are proved to
#: lie on the imaginary axis by the refined Gershgorin inclusion: for such a block the
#: first-order bounds never decide (its poles are on the axis), so without the inclusion the
#: plant is inconclusive. About 4 s at n = 400 on this machine (a chain of 200 masses).
AXIS_PROOF_MAX = 400
#: Largest order for the (slow) complex ball Gaussian elimination fallback.
ACB_MAX = 130
#: Largest order for exact rational arithmetic (origin poles, G(0) asymmetry).
EXACT_MAX = 60
PREC = 160  # bits of the ball arithmetic
#: Largest order for Arb's rigorous eigenvalue enclosures (:func:`arb_eigenvalues`).
ARB_EIG_MAX = 60
REFINE = 12  # most steps of iterative refinement with exact residuals
#: Most steps of the simultaneous refinement of all eigenpairs in :func:`gershgorin_radii`.
EIG_REFINE = 12


def gamma(k: int) -> float:
    """Higham's ``gamma_k = k u / (1 - k u)``: the relative error of a sum of ``k`` terms."""
    return k * U / (1.0 - k * U)


def fro_upper(X: Array, axis: int | None = None) -> Any:
    """Upper bound on the Euclidean (Frobenius) norm of ``|X|``, whole or along ``axis``, in
    any range of magnitudes.

    A plain ``sqrt(sum(x^2))`` is 0 when every entry is below ``1e-162`` (the squares
    underflow), so it bounds nothing there. Here each slice is scaled by the power of two
    ``2^-e`` of its largest entry (exact, except an entry that underflows, which loses less
    than ``2^-1074`` in scaled units); the sum of its ``N`` squares is evaluated in floating
    point (relative error ``gamma_(N+1)`` with the squares, and less than ``2^-1074`` for
    each square that underflows); the root (``u``) and the scaling back (exact in the normal
    range) follow, with ``2^-1072`` added for a result below the normal range. Not finite
    where ``X`` has an entry that is not finite.

    Parameters
    ----------
    X : ndarray
        Any real or complex array (its moduli are taken).
    axis : int, optional
        The axis to take the norm along (default: the whole array).

    Returns
    -------
    float or ndarray
        The bound (a float for ``axis=None``, else an array without ``axis``).
    """
    A = np.abs(np.asarray(X))
    if axis is None:
        A = A.reshape(-1)
        axis = 0
    N = A.shape[axis]
    with np.errstate(all="ignore"):
        mx = np.max(A, axis=axis, keepdims=True, initial=0.0)
        good = np.isfinite(mx) & (mx > 0)
        e = np.frexp(np.where(good, mx, 1.0))[1]
        S = np.sum(np.square(np.ldexp(A, -e)), axis=axis)
        r = np.sqrt(S * (1.0 + gamma(N + 1)) + N * 2.0 ** -1074) * (1.0 + 2.0 * U)
        out = np.ldexp(r, np.squeeze(e, axis=axis)) * (1.0 + 2.0 * U) + _SUBNORMAL_ULPS
        mxs = np.squeeze(mx, axis=axis)
        out = np.where(mxs == 0, 0.0, np.where(np.isfinite(mxs), out, mxs))
    return float(out) if out.ndim == 0 else out


def norm2(M: Array) -> float:
    """``||M||_2``: the Euclidean norm for a row or a column (no SVD), else the largest
    singular value."""
    if M.ndim == 2 and min(M.shape) > 1:
        return float(np.linalg.norm(M, 2))
    if M.dtype == np.float64:  # numpy.linalg.norm's own steps (the same floats), no overhead
        v = M.ravel(order="K")
        return math.sqrt(float(v.dot(v)))
    return float(np.linalg.norm(M))


def norm2_stack(M: Array) -> Array:
    """``||M_k||_2`` of each matrix of a stack ``(k, p, q)``; ``|M_k|`` for ``1 x 1``."""
    if M.shape[1] == 1 and M.shape[2] == 1:
        return np.asarray(np.abs(M[:, 0, 0]))
    return np.asarray(np.linalg.norm(M, 2, axis=(1, 2)))


def vector_norms(x: Array, axis: int) -> Array:
    """Euclidean norms along ``axis``: ``numpy.linalg.norm(x, axis=axis)`` (the same formula,
    so the same values), without its per-call overhead."""
    return np.asarray(np.sqrt(np.add.reduce((x.conj() * x).real, axis=axis)))


def norm2_upper(M: Array) -> float:
    """``min(||M||_F, sqrt(||M||_1 ||M||_inf)) >= ||M||_2``, without an SVD."""
    return float(norm2_upper_stack(np.asarray(M)[None])[0])


def norm2_upper_stack(M: Array) -> Array:
    """:func:`norm2_upper` of each matrix of a stack ``(k, p, q)`` (each member on its own)."""
    aM = np.abs(M)
    fro = np.sqrt((aM * aM).sum(axis=(1, 2)))
    n1 = aM.sum(axis=1).max(axis=1, initial=0.0)
    ninf = aM.sum(axis=2).max(axis=1, initial=0.0)
    return np.asarray(np.minimum(fro, np.sqrt(n1 * ninf)))


def _split_bits(n: int) -> int:
    """``s`` for :func:`_split` at inner dimension ``n``: ``A_hi V_hi`` is then exact, since
    ``n (1 + 2^(s - 52))^2 <= 2^(2 s - 53)`` (``s = ceil((53 + log2 n) / 2) + 1``)."""
    return math.ceil((53 + math.log2(max(n, 2))) / 2) + 1


def _split(X: Array, axis: int, s: int) -> tuple[Array, Array, Array] | None:
    """``X = hi + lo`` exactly, ``hi`` on a grid of ``2^(e + s - 53)`` per row/column.

    Rump, Ogita and Oishi's ExtractScalar (SIAM J. Sci. Comput. 31 (2008), Lemma 3.2): with
    ``sigma = 2^(e + s)`` and ``|x| < 2^e``, ``hi = fl(fl(sigma + x) - sigma)`` is a multiple of
    ``u sigma`` and ``lo = fl(x - hi)`` is exact with ``|lo| <= u sigma``. ``axis=1``: one
    exponent per row; ``axis=0``: per column. Returns ``(hi, lo, e)`` or None when a grid
    would leave the normal range.
    """
    xmax = np.max(np.abs(X), axis=axis)
    _, e = np.frexp(xmax)  # 2^e > xmax (e = 0 for a zero row/column)
    e = e.astype(float)
    if np.any(e + s > 1000) or np.any(e + s - 53 < -960):
        return None
    sig = np.exp2(e + s)
    sig = sig[:, None] if axis == 1 else sig[None, :]
    hi = (sig + X) - sig
    return hi, X - hi, e


def _split_stack(X: Array, axis: int, s: int) -> tuple[Array, Array, Array]:
    """:func:`_split` of each matrix of a stack ``(k, p, q)``, without its range check.

    ``axis=2``: one exponent per row of each matrix; ``axis=1``: per column. Returns
    ``(hi, lo, e)``, ``e`` of shape ``(k, p)`` or ``(k, q)``; ``hi + lo = X`` exactly only for
    the members whose grids stay in the normal range (``e + s <= 1000``,
    ``e + s - 53 >= -960``: the caller checks).
    """
    xmax = np.max(np.abs(X), axis=axis)
    _, e = np.frexp(xmax)  # 2^e > xmax (e = 0 for a zero row/column)
    e = e.astype(float)
    with np.errstate(over="ignore", invalid="ignore"):
        sig = np.exp2(np.minimum(e + s, 1023.0))
        sig = sig[:, :, None] if axis == 2 else sig[:, None, :]
        hi = (sig + X) - sig
    return hi, X - hi, e


def eigen_residuals(A: Array, V: NDArray[np.complex128], lam: NDArray[np.complex128]
                    ) -> Array | None:
    """Upper bounds of ``||A v_j - lambda_j v_j||_2``, the float data taken as exact.

    :func:`eigen_residuals_stack` on a stack of one: None where it gives NaN (a grid that
    would leave the normal range; the caller keeps the plain bound).
    """
    out = eigen_residuals_stack(A[None], V[None], lam[None])[0]
    return out if np.all(np.isfinite(out)) else None


def eigen_residuals_stack(A: Array, V: NDArray[np.complex128], lam: NDArray[np.complex128]
                          ) -> Array:
    """Upper bounds of ``||A_k v_j - lambda_j v_j||_2`` for a stack, the float data exact.

    ``A`` (k, n, n) real, ``V`` (k, n, n) and ``lam`` (k, n) the eigenpairs of each member;
    returns (k, n), a row of NaN for a member whose split grid would leave the normal range.

    The product ``A V`` is split (:func:`_split_stack`: rows of ``A``, columns of the real
    and imaginary parts of ``V``, ``s = ceil((53 + log2 n) / 2) + 1`` bits) so that
    ``A_hi V_hi`` is *exact* in floating point, whatever the summation order of the BLAS:
    every product lies on the grid ``u^2 sigma_i tau_j`` and every partial sum is below
    ``n 2^(e_i + f_j) (1 + 2^(s - 52))^2 <= 2^53 u^2 sigma_i tau_j``. What remains,
    ``A_hi V_lo + A_lo V``, is ``2^(53 - s)`` times smaller and evaluated in floating point
    with Higham's elementwise ``gamma_n (|A_hi||V_lo| + |A_lo||V|)`` (itself a product of
    non-negative matrices, so badly scaled rows of ``A`` meeting tiny entries of ``V`` are
    bounded as they are). The products ``lambda_j v_ij`` (``2.1 u (|Re v| + |Im v|)
    (|Re l| + |Im l|)`` for each part) and the three sums (``u`` of their results) are the
    other roundings; norms are inflated by ``1 + 4 n u``. Every bound holds for any
    summation order, so a member's values do not depend on the stack it is computed in
    (each matrix product of the stack is its own BLAS call). The result is at the level of
    the true residual, where the plain ``gamma_{n+1} || |A||v_j| + |lambda_j||v_j| ||`` is up
    to 1e4 times above it (Gaussian coordinates, n = 2000). Cost: five real products of
    ``n x n`` by ``n x 2n`` per member.
    """
    k, n = lam.shape
    out = np.full((k, n), np.nan)
    s = _split_bits(n)
    if k == 0 or not n * (1 + 2.0 ** (s - 52)) ** 2 <= 2.0 ** (2 * s - 53):  # pragma: no cover
        return out
    A_hi, A_lo, ea = _split_stack(A, 2, s)
    # the exponents of the columns of [Re V, Im V] (each block below splits its own)
    _, ep = np.frexp(np.concatenate([np.max(np.abs(V.real), axis=1),
                                     np.max(np.abs(V.imag), axis=1)], axis=1))
    ep = ep.astype(float)
    ea_max, ea_min = np.max(ea, axis=1), np.min(ea, axis=1)
    ep_max, ep_min = np.max(ep, axis=1), np.min(ep, axis=1)
    ok = ((ea_max + s <= 1000) & (ea_min + s - 53 >= -960) & (ep_max + s <= 1000)
          & (ep_min + s - 53 >= -960) & (ea_max + ep_max + math.log2(n) <= 1000)
          & (ea_min + ep_min + 2 * s - 106 >= -1000))
    if not np.any(ok):
        return out
    idx = np.flatnonzero(ok)
    if idx.size < k:
        A_hi, A_lo, V, lam = A_hi[idx], A_lo[idx], V[idx], lam[idx]
    g = gamma(n)
    lr, li = lam.real[:, None, :], lam.imag[:, None, :]
    Vr, Vi = V.real, V.imag
    w_err = 2.1 * U * (np.abs(lam.real) + np.abs(lam.imag)) * np.linalg.norm(
        np.abs(Vr) + np.abs(Vi), axis=1)
    aA_hi, aA_lo = np.abs(A_hi), np.abs(A_lo)
    sq = np.empty((idx.size, 2 * n))
    err = np.empty((idx.size, 2 * n))
    # column c < n: the real part of lambda_c v_c (Re l Re v - Im l Im v) against Re v_c;
    # column n + c: its imaginary part (Im l Re v + Re l Im v) against Im v_c
    W_all = np.concatenate([Vr * lr - Vi * li, Vr * li + Vi * lr], axis=2)
    P_all = np.concatenate([Vr, Vi], axis=2)
    for j in range(0, 2 * n, _RESIDUAL_COLUMNS):  # in column blocks: bounded temporaries
        c = slice(j, min(j + _RESIDUAL_COLUMNS, 2 * n))
        W, Pc = W_all[:, :, c], P_all[:, :, c]
        Pc_hi, Pc_lo, _ = _split_stack(Pc, 1, s)
        S1 = A_hi @ Pc_hi - W  # A_hi P_hi is exact
        P23 = A_hi @ Pc_lo + A_lo @ Pc  # A_lo P = A_lo P_hi + A_lo P_lo
        Eabs = aA_hi @ np.abs(Pc_lo) + aA_lo @ np.abs(Pc)
        R = S1 + P23
        sq[:, c] = np.sum(R * R, axis=1)
        err[:, c] = (g * (1.0 + 3.0 * g) * np.linalg.norm(Eabs, axis=1)  # the two products
                     + U * np.linalg.norm(P23, axis=1)  # their sum
                     + U * (np.linalg.norm(S1, axis=1) + np.linalg.norm(R, axis=1)))
    res = (np.sqrt(sq[:, :n] + sq[:, n:]) + err[:, :n] + err[:, n:] + 2.0 * w_err) * (
        1.0 + 4.0 * n * U)
    res[~np.all(np.isfinite(res), axis=1)] = np.nan
    out[idx] = res
    return out


def ball_product(A: Array, P: Array, *, left: bool = False) -> flint.arb_mat:
    """The exact ``A P`` (or ``P A`` with ``left=True``) of float matrices as a ball matrix.

    For a square ``A`` of any order without an ``n x n`` ball matrix (which costs about 48
    bytes an entry plus a Python list of the entries while converting: 320 MB at n = 2000):
    the error-free split of :func:`eigen_residuals` (rows of ``A`` and columns of ``P``;
    for ``left``, columns of ``A`` and rows of ``P``), in blocks of ``A``, gives the exact
    ``A_hi P_hi`` and ``A_hi P_lo + A_lo P`` with Higham's elementwise bound
    ``gamma_n (1 + 3 gamma_n)(|A_hi||P_lo| + |A_lo||P|) + u |sum|``; the balls are
    ``E1 + (F +- rad)``, added in ball arithmetic. Raises ``ValueError`` when a grid would
    leave the normal range.
    """
    if left:
        return ball_product(A.T, P.T).transpose()
    n = A.shape[0]
    s = _split_bits(n)
    sp = _split(P, 0, s)
    if sp is None:
        raise ValueError("ball_product: the split of P leaves the normal range")
    P_hi, P_lo, ep = sp
    g = gamma(n)
    E1 = np.empty((n, P.shape[1]))
    F = np.empty_like(E1)
    rad = np.empty_like(E1)
    aP, aP_lo = np.abs(P), np.abs(P_lo)
    for i in range(0, n, _RESIDUAL_COLUMNS):  # rows of A in blocks: bounded temporaries
        sl = slice(i, i + _RESIDUAL_COLUMNS)
        sa = _split(A[sl], 1, s)
        if sa is None or (sa[2].size and (
                float(np.max(sa[2])) + float(np.max(ep, initial=-1074)) + math.log2(n) > 1000
                or float(np.min(sa[2])) + float(np.min(ep, initial=0)) + 2 * s - 106 < -1000)):
            raise ValueError("ball_product: the split of A leaves the normal range")
        A_hi, A_lo, _ = sa
        E1[sl] = A_hi @ P_hi  # exact
        F[sl] = A_hi @ P_lo + A_lo @ P
        rad[sl] = (g * (1.0 + 3.0 * g) * (np.abs(A_hi) @ aP_lo + np.abs(A_lo) @ aP)
                   + U * np.abs(F[sl])) * (1.0 + 4.0 * U)
    with precision(PREC):
        balls = flint.arb_mat([[flint.arb(float(f), float(r)) for f, r in zip(fr, rr, strict=True)]
                               for fr, rr in zip(F, rad, strict=True)])
        return arb(E1) + balls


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
    if rump(M):
        return True
    if congruence_spd(M):
        return True
    return n <= BALL_MAX and preconditioned_spd(M)


def rump(M: Array, shift: float = 0.0) -> bool:
    """Whether ``lambda_min(M) > shift`` is proved (``M`` symmetric, floating point).

    The floating-point Cholesky factorization of ``fl(M - s I)``, ``s >= c + shift`` with
    ``c = 2 gamma_{n+2} tr(M)``, runs to completion. Then ``R^T R = F + dF`` with
    ``||dF|| <= gamma_{n+1} tr(F) / (1 - gamma_{n+1})`` (Higham, Theorem 10.3, and
    ``||R||_F^2 = tr(R^T R)``), and ``F`` differs from ``M - s I`` by at most
    ``u max F_ii / (1 - u)`` on the diagonal, so ``lambda_min(M) >= s - (n + 2) u tr(M)
    (1 + O(n u)) > shift``: the factor two in ``c`` covers these terms and the rounding of
    ``tr(M)``; ``4 n 2^-1022`` covers underflow (Rump 2006, Theorem 2.4).

    Parameters
    ----------
    M : ndarray, shape (n, n)
        Exactly symmetric, positive diagonal.
    shift : float
        ``>= 0``; at most ``tr(M) / n`` is meaningful.
    """
    return bool(rump_stack(M[None], np.array([shift]))[0])


def rump_stack(M: Array, shift: Array | None = None) -> NDArray[np.bool_]:
    """:func:`rump` of each matrix of a stack ``(k, n, n)`` (``shift``: one per member).

    One stacked Cholesky factorization; when it fails (numpy raises for the whole stack when
    one member is not positive definite), each member is factorized on its own, so a
    member's verdict never depends on the others. Members with non-finite entries are
    ``False`` without a factorization.
    """
    k, n = M.shape[0], M.shape[1]
    sh = np.zeros(k) if shift is None else np.asarray(shift, dtype=float)
    ok = np.asarray(np.isfinite(M).all(axis=(1, 2)))
    with np.errstate(all="ignore"):
        c = 2.0 * gamma(n + 2) * np.diagonal(M, axis1=1, axis2=2).sum(axis=1) + (
            4.0 * n * 2.0 ** -1022)
        s = (c + sh) * (1.0 + 2.0 * U)  # >= c + shift whatever the rounding of the sum
    ok &= np.isfinite(s)
    out = np.zeros(k, dtype=bool)
    if not ok.any():
        return out
    every = bool(ok.all())
    F = (M - s[:, None, None] * np.eye(n)) if every else M[ok] - s[ok, None, None] * np.eye(n)
    try:
        np.linalg.cholesky(F)
        out[ok] = True
    except np.linalg.LinAlgError:
        res = np.zeros(F.shape[0], dtype=bool)
        for i in range(F.shape[0]):
            try:
                np.linalg.cholesky(F[i])
                res[i] = True
            except np.linalg.LinAlgError:
                pass
        out[ok] = res
    return out




def _inverse_factor(M: Array) -> Array | None:
    """``R^{-T}`` for the floating-point Cholesky factor ``M ~ R^T R`` (an untrusted
    preconditioner: ``Z M Z^T ~ I``), or None when the factorization fails."""
    n = M.shape[0]
    try:
        R = sla.cholesky(M, lower=False, check_finite=False)
        Z = sla.solve_triangular(R, np.eye(n), trans="T", lower=False, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return None
    return Z if np.all(np.isfinite(Z)) else None


def congruence_spd(M: Array) -> bool:
    """``M > 0`` through ``P = fl(fl(Z M) Z^T) ~ I`` in floating point with Higham's bound.

    ``Z = D R^{-T}`` (``M ~ R^T R`` in floating point, ``D`` powers of two that make the
    diagonal of ``P`` close to one) is an exact floating-point matrix, not trusted.
    ``W = fl(Z M)`` is within ``gamma_n |Z||M|`` of ``Z M`` and ``fl(W Z^T)`` within
    ``gamma_n |W||Z|^T`` of ``W Z^T``, so ``|P - Z M Z^T| <= gamma_n (2 + gamma_n) G`` with
    ``G = |Z||M||Z|^T`` symmetric and non-negative: ``||P - Z M Z^T||_2 <= gamma_n (2 +
    gamma_n) max_i (G 1)_i``. ``G 1`` costs three matrix-vector products (each computed sum
    of non-negative terms is at least ``1 - gamma_n`` times the exact one). With the
    rounding of the symmetrisation, this is the shift ``e`` for which :func:`rump` proves
    ``lambda_min(fl((P + P^T) / 2)) > e``: then ``Z M Z^T > 0``, so ``Z`` is nonsingular and
    ``M > 0`` (Sylvester's law of inertia). Cost: a Cholesky factorization, a triangular
    inverse and two products, ``O(n^3)`` at BLAS speed, for any ``n``; it proves
    definiteness of matrices whose condition number is far beyond the plain test's
    ``1 / (2 n gamma_{n+2})``, up to about ``1 / (n u)`` times the preconditioner's quality.

    Parameters
    ----------
    M : ndarray, shape (n, n)
        Exactly symmetric, positive diagonal.
    """
    n = M.shape[0]
    Z = _inverse_factor(M)
    if Z is None:
        return False
    W = Z @ M
    d = np.einsum("ij,ij->i", W, Z)  # diag(Z M Z^T), approximately
    if not (np.all(np.isfinite(d)) and np.all(d > 0)):
        return False
    s = pow2_scaling(d)[:, None]  # exact scaling: fl(s * (Z M)) = s * fl(Z M)
    Z *= s
    W *= s
    P = W @ Z.T
    del W  # at most four n x n arrays at a time (memory at n = 2000)
    if not np.all(np.isfinite(P)):
        return False
    g = gamma(n)
    aZ = np.abs(Z)
    del Z
    r = aZ @ (np.abs(M) @ (aZ.T @ np.ones(n)))  # G 1, each step >= (1 - g) x exact
    del aZ
    prod = g * (2.0 + g) * float(np.max(r)) / (1.0 - g) ** 3
    # the rounding of the symmetrisation: <= u (|P| + |P|^T) / 2
    rows = float(np.max(np.sum(np.abs(P), axis=1)))
    cols = float(np.max(np.sum(np.abs(P), axis=0)))
    sym = U * 0.5 * (rows + cols) * (1.0 + 2.0 * g)
    P += P.T  # in place: P + P^T is computed entry by entry, then halved (exactly)
    P *= 0.5
    Ps = P
    under = 4.0 * n * n * 2.0 ** -1022  # underflow in the two products
    e = (prod + sym + under) * (1.0 + 4.0 * U)
    return rump(Ps, e)


@contextlib.contextmanager
def precision(bits: int) -> Iterator[None]:
    """Arb's working precision set to ``bits`` inside the block and restored after it.

    Parameters
    ----------
    bits : int
        Working precision in bits (e.g. :data:`PREC`).
    """
    old = flint.ctx.prec
    flint.ctx.prec = bits
    try:
        yield
    finally:
        flint.ctx.prec = old


def preconditioned_spd(M: Array) -> bool:
    """``M > 0`` through the congruence ``Z M Z^T ~ I`` with ``Z = R^{-T}`` (``M ~ R^T R``).

    ``Z`` is an exact floating-point matrix; ``Z M Z^T`` is enclosed in ball arithmetic and
    proved positive definite by Rump's test on its midpoint shifted by the enclosure radius.
    Then ``Z`` is nonsingular and ``M > 0`` (Sylvester's law of inertia). This proves
    definiteness of matrices far too ill-conditioned for the plain test.
    """
    Z = _inverse_factor(M)
    if Z is None:
        return False
    with precision(PREC):
        Zb = arb(Z)
        mid, rad = ball_to_numpy(Zb * arb(M) * Zb.transpose())
    sym = 0.5 * (mid + mid.T)  # its rounding: <= u |mid + mid^T| / 2 entrywise
    # ||(X - mid)|| and its transpose: the larger of the row and column sums of rad
    r = (max(float(np.max(np.sum(rad, axis=1))), float(np.max(np.sum(rad, axis=0))))
         + U * float(np.max(np.sum(np.abs(mid), axis=1)))) * (1 + 4 * U)
    return rump(sym, r)


def pow2_scaling(d: Array) -> Array:
    """Powers of two ``s`` with ``s^2 d`` close to one (so scaling by ``s`` is exact)."""
    return np.exp2(-np.round(np.log2(d) / 2.0))


def ball_sym_product(A: Array, Y: Array) -> tuple[Array, Array]:
    """``A Y + Y A^T`` in ball arithmetic: midpoints (floats) and a radius bound."""
    with precision(PREC):
        fa = flint.arb_mat(A.tolist())
        fy = flint.arb_mat(Y.tolist())
        P = fa * fy
        mid, rad = ball_to_numpy(P + P.transpose())
    rad = rad + 2.0 ** -1022
    mid = 0.5 * (mid + mid.T)
    return mid, np.maximum(rad, rad.T)


def sym_product_bound(A: Array, Y: Array) -> tuple[Array, Array]:
    """``fl(A Y + Y A^T)`` and Higham's elementwise bound ``gamma_{n+2} (|A||Y| + |Y||A|^T)``."""
    L, Q = sym_product_bound_stack(A[None], Y[None])
    return L[0], Q[0]


def sym_product_bound_stack(A: Array, Y: Array) -> tuple[Array, Array]:
    """:func:`sym_product_bound` of each pair of a stack ``(k, n, n)``."""
    n = A.shape[1]
    L = A @ Y
    L += np.swapaxes(L, 1, 2)  # P + P^T, entry by entry (exactly symmetric), in place
    Q = np.abs(A) @ np.abs(Y)
    Q += np.swapaxes(Q, 1, 2)
    Q *= 2.0 * gamma(n + 2)  # factor 2 covers the rounding of the bound itself
    return L, Q


def lambda_min_lower(Y: Array) -> float:
    """Lower bound on ``lambda_min(Y)`` (same eigensolver bound as above)."""
    return float(lambda_min_from(np.linalg.eigvalsh(Y)[None])[0])


def lambda_min_from(ev: Array) -> Array:
    """Lower bounds on ``lambda_min`` from the float eigenvalues ``ev`` (``(k, n)``, ascending,
    from ``eigvalsh``) of a stack of symmetric matrices: ``ev_0 - n u max |ev| (1 + 4 n u)``."""
    n = ev.shape[1]
    return np.asarray(ev[:, 0] - n * U * np.abs(ev).max(axis=1) * (1 + 4 * n * U))


def eigvalsh_stack(M: Array) -> tuple[Array, NDArray[np.bool_]]:
    """``eigvalsh`` of each matrix of a stack ``(k, n, n)`` and which succeeded.

    numpy raises for the whole stack when one member fails (no convergence, non-finite
    entries): then each member on its own, the failed ones marked (their values NaN), so a
    member's result never depends on the others.
    """
    k, n = M.shape[0], M.shape[1]
    ok = np.asarray(np.isfinite(M).all(axis=(1, 2)))
    if ok.all():
        try:
            return np.linalg.eigvalsh(M), ok
        except np.linalg.LinAlgError:
            pass
    ev = np.full((k, n), np.nan)
    if not ok.any():
        return ev, ok
    try:
        ev[ok] = np.linalg.eigvalsh(M[ok])
    except np.linalg.LinAlgError:
        for i in np.flatnonzero(ok):
            try:
                ev[i] = np.linalg.eigvalsh(M[i])
            except np.linalg.LinAlgError:
                ok[i] = False
    return ev, ok


def components(A: Array, Y: Array) -> list[Array]:
    """Index sets of the exactly decoupled blocks of ``(A, Y)`` (connected components)."""
    G = (A != 0) | (Y != 0)
    n = G.shape[0]
    if np.count_nonzero(G) == n * n:  # dense: one block
        return [np.arange(n)]
    G = G | G.T
    if n > _BFS_MAX:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import connected_components

        k, labels = connected_components(csr_matrix(G), directed=False)
        return [np.flatnonzero(labels == i) for i in range(k)]
    # small: a breadth-first search over the rows (building a sparse matrix costs ~1 ms)
    rows = [np.flatnonzero(r).tolist() for r in G]
    seen = [False] * n
    out: list[Array] = []
    for start in range(n):
        if seen[start]:
            continue
        seen[start] = True
        comp, stack = [start], [start]
        while stack:
            for j in rows[stack.pop()]:
                if not seen[j]:
                    seen[j] = True
                    comp.append(j)
                    stack.append(j)
        out.append(np.array(sorted(comp), dtype=np.intp))
    return out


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
    :func:`gershgorin_radii`.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    """
    n = A.shape[0]
    poles = np.empty(n, dtype=complex)
    err = np.empty(n)
    axis = np.zeros(n, dtype=bool)
    for idx in components(A, np.zeros_like(A)):
        w, e, ax = block_pole_bounds(A[np.ix_(idx, idx)])
        poles[idx] = w
        err[idx] = e
        axis[idx] = ax
    return poles, err, axis


def mirror_signs(A: Array) -> NDArray[np.int64] | None:
    """Signs ``s`` with ``S A S = -A`` for ``S = diag(s)``, or None (no such ``S``).

    Such an ``S`` exists exactly when the diagonal of ``A`` is zero and its sparsity graph is
    bipartite (a two-colouring; e.g. an undamped mechanical model ``[[0, E], [-F, 0]]`` in
    any ordering of positions and velocities). Each connected component gets the colour
    ``+1`` at its lowest-numbered state.
    """
    n = A.shape[0]
    if np.any(np.diag(A) != 0):
        return None
    G = (A != 0) | (A.T != 0)
    color = np.zeros(n, dtype=np.int64)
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
                    return None
    return color


def mirror_symmetric(A: Array) -> bool:
    """Whether ``S A S = -A`` for a diagonal ``S`` of signs, with ``n`` even (see
    :func:`mirror_signs`)."""
    return A.shape[0] % 2 == 0 and mirror_signs(A) is not None


def block_pole_bounds(A: Array) -> tuple[NDArray[np.complex128], Array, NDArray[np.bool_]]:
    """Poles of one block with an error bound each, and which are proved on the axis.

    See :func:`pole_bounds_full`. The answer depends on the matrix alone, and the pole
    screen and the lemma check often judge the same block (one ``eig`` with left and right
    eigenvectors each, about 1.2x one ``eig(A)``): the last few results are kept (keyed by
    the exact bytes) and copies are returned.
    """
    r = block_pole_bounds_many(np.asarray(A, dtype=float)[None])[0]
    if r is None:
        raise np.linalg.LinAlgError("eig algorithm (geev) did not converge")
    return r


def block_pole_bounds_many(As: Array
                           ) -> list[tuple[NDArray[np.complex128], Array, NDArray[np.bool_]]
                                     | None]:
    """:func:`block_pole_bounds` of each block of a stack ``(k, n, n)`` (copies).

    The members not in the cache are computed together (:func:`_block_pole_bounds_many`);
    each member's result is the one it has alone. ``None`` for a member whose ``eig`` failed
    (where :func:`block_pole_bounds` raises) or with non-finite entries.
    """
    As = np.ascontiguousarray(As, dtype=float)
    keys = [(As.shape[1:], As[i].tobytes()) for i in range(As.shape[0])]
    got = [_cached_block_pole_bounds.get(k) for k in keys]
    miss = [i for i, g in enumerate(got) if g is None]
    if miss:
        todo = As if len(miss) == len(keys) else As[miss]
        for i, r in zip(miss, _block_pole_bounds_many(todo), strict=True):
            if r is not None:
                _cached_block_pole_bounds.put(keys[i], r)
            got[i] = r
    return [None if g is None else (g[0].copy(), g[1].copy(), g[2].copy()) for g in got]


_PoleResult = tuple[NDArray[np.complex128], Array, NDArray[np.bool_]]


class _PoleCache:
    """The last results of :func:`_block_pole_bounds_many`, keyed by a block's bytes.

    At most ``maxsize`` entries and ``max_bytes`` of keys (a block's bytes, ``8 n^2``): a
    stack of small plants keeps every member's result between the lemma check and the pole
    screen of the Definition-1 test (both judge the same blocks), a large plant only a few.
    """

    def __init__(self, maxsize: int, max_bytes: int = 1 << 24) -> None:
        self.maxsize = maxsize
        self.max_bytes = max_bytes
        self._bytes = 0
        self._d: dict[tuple[tuple[int, ...], bytes], _PoleResult] = {}

    def get(self, key: tuple[tuple[int, ...], bytes]) -> _PoleResult | None:
        r = self._d.pop(key, None)
        if r is not None:
            self._d[key] = r  # most recent last
        return r

    def put(self, key: tuple[tuple[int, ...], bytes], value: _PoleResult) -> None:
        if self._d.pop(key, None) is not None:
            self._bytes -= len(key[1])
        self._d[key] = value
        self._bytes += len(key[1])
        while len(self._d) > 1 and (len(self._d) > self.maxsize
                                    or self._bytes > self.max_bytes):
            old = next(iter(self._d))
            del self._d[old]
            self._bytes -= len(old[1])

    def cache_clear(self) -> None:
        """Forget every result."""
        self._d.clear()
        self._bytes = 0


#: A stack of up to 4096 members (16 MB of keys: 4096 blocks of order 16, 4 of order 700).
_cached_block_pole_bounds = _PoleCache(4096)


@functools.lru_cache(maxsize=64)
def _lapack(name: str, char: str) -> Any:
    """scipy's LAPACK routine ``name`` for arrays of type ``char`` (looked up once)."""
    return sla.get_lapack_funcs(name, (np.zeros((1, 1), dtype=char),))


@functools.lru_cache(maxsize=64)
def _geev_lwork(n: int, left: bool, right: bool) -> int:
    """The workspace ``scipy.linalg.eig`` asks ``geev`` for (the same blocking, so the same
    rounding)."""
    from scipy.linalg.lapack import _compute_lwork

    geev_lwork = sla.get_lapack_funcs("geev_lwork", (np.zeros((1, 1)),))
    return int(_compute_lwork(geev_lwork, n, compute_vl=left, compute_vr=right))


def eig_stack(A: Array, *, left: bool, right: bool
              ) -> tuple[NDArray[np.complex128], NDArray[np.complex128] | None,
                         NDArray[np.complex128] | None, NDArray[np.bool_]]:
    """``scipy.linalg.eig`` of each matrix of a stack ``(k, n, n)``, and which succeeded.

    One LAPACK ``geev`` per member with scipy's workspace (the same eigenvalues and
    eigenvectors as ``scipy.linalg.eig(A_i, left=left, right=right)``, bit for bit), the
    complex eigenvectors assembled for the whole stack. A member that fails (no convergence,
    non-finite entries) is marked and its values are NaN; the others are unaffected.
    """
    k, n = A.shape[0], A.shape[1]
    ok = np.asarray(np.isfinite(A).all(axis=(1, 2)))
    wr = np.empty((k, n))
    wi = np.empty((k, n))
    vl = np.empty((k, n, n)) if left else None
    vr = np.empty((k, n, n)) if right else None
    if n:
        geev = _lapack("geev", A.dtype.char)
        lwork = _geev_lwork(n, left, right)
        for i in np.flatnonzero(ok).tolist():
            r_, i_, l_, v_, info = geev(A[i], lwork=lwork, compute_vl=int(left),
                                        compute_vr=int(right), overwrite_a=0)
            if info != 0:
                ok[i] = False
                continue
            wr[i] = r_
            wi[i] = i_
            if vl is not None:
                vl[i] = l_
            if vr is not None:
                vr[i] = v_
    if not ok.all():  # the failed members: NaN
        wr[~ok] = wi[~ok] = np.nan
        for V in (vl, vr):
            if V is not None:
                V[~ok] = np.nan
    w = wr + 1j * wi
    # scipy's _make_complex_eigvecs: a pair (i, i + 1) holds Re v_i and Im v_i
    first = wi > 0
    first[:, :-1] |= wi[:, 1:] < 0
    # scipy's sequential loop overwrites a column of two overlapping pairs: replay it
    odd = np.asarray((first[:, :-1] & first[:, 1:]).any(axis=1))
    ks, js = np.nonzero(first & ~odd[:, None])

    def assemble(V: Array | None) -> NDArray[np.complex128] | None:
        if V is None:
            return None
        # each member in Fortran order, as LAPACK (and so scipy) returns it: reductions over
        # its rows then run along memory, as they do on scipy's result
        out = np.swapaxes(np.swapaxes(V, 1, 2).astype(complex, order="C"), 1, 2)
        if ks.size:
            out[ks, :, js] += 1j * V[ks, :, js + 1]
            out[ks, :, js + 1] = out[ks, :, js].conj()
        for i in odd.nonzero()[0].tolist():
            v = np.array(V[i], dtype=complex)
            for j in np.flatnonzero(first[i]):
                v.imag[:, j] = V[i][:, j + 1]
                np.conj(v[:, j], v[:, j + 1])
            out[i] = v
        return np.asarray(out)

    return w, assemble(vl), assemble(vr), ok


def _block_pole_bounds_many(As: Array) -> list[_PoleResult | None]:
    """The poles of each block of a stack with their bounds (see :func:`pole_bounds_full`).

    Per member: the balancing, the mirror test and LAPACK's ``geev``; for the stack: the
    condition numbers and first-order bounds; per member again where a pole is close to the
    axis or the origin (the rigorous inclusions).
    """
    k, n = As.shape[0], As.shape[1]
    out: list[_PoleResult | None] = [None] * k
    Abs = np.empty_like(As)
    nA = np.empty(k)
    mirror = np.zeros(k, dtype=bool)
    failed = np.asarray(~np.isfinite(As).all(axis=(1, 2)))
    for i in range(k):
        if failed[i]:
            continue
        Ab, _ = balance(As[i])
        Abs[i] = Ab
        v = Ab.ravel(order="K")
        nA[i] = math.sqrt(float(v.dot(v)))  # numpy.linalg.norm(Ab): the same dot product
        # a block with S A S = -A has a spectrum symmetric about the imaginary axis: it is
        # either on the axis (what the square proof shows, without the eig below) or has a
        # pole in Re s > 0, which the eig below then resolves
        # (S A S = -A needs a zero diagonal: a quick test first)
        mirror[i] = (n <= AXIS_PROOF_MAX and not Ab.diagonal().any()
                     and mirror_symmetric(Ab))
        if mirror[i]:
            sq = axis_by_square(Ab)
            if sq is not None:
                out[i] = (sq[0], sq[1], np.ones(n, dtype=bool))
    rest = np.array([i for i in range(k) if out[i] is None and not failed[i]], dtype=np.intp)
    if rest.size:
        w, vl, vr, ok = eig_stack(Abs[rest], left=True, right=True)
        assert vl is not None and vr is not None
        num = vector_norms(vl, 1) * vector_norms(vr, 1)
        den = np.abs((vl.conj() * vr).sum(axis=1))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            kappa = np.where(den > 0, num / den, np.inf)
            err = kappa * n * U * nA[rest, None] * 2.0  # 2: rounding of kappa and the norm
        err = np.where(np.isfinite(err), err, np.inf)
        # where the verdict on a pole rests on a margin of less than 64 first-order error
        # bounds, replace the first-order bound by a rigorous inclusion when one can be proved
        close = (np.abs(w.real) <= 64 * err) | (np.abs(w) <= 64 * err)
        near = np.asarray(close.any(axis=1))
        # the poles _undecided counts
        open_ = np.asarray((~((np.abs(w.real) > err) & (np.abs(w) > err))).any(axis=1))
        for j, i in enumerate(rest.tolist()):
            if not ok[j]:
                continue
            wi, ei, ax = w[j], err[j], np.zeros(n, dtype=bool)
            if not (near[j] or open_[j]):  # decided by the first-order bounds
                out[i] = (wi, ei, ax)  # views: block_pole_bounds_many copies
                continue
            if near[j] and (n <= WITNESS_BALL_MAX or mirror[i]):
                res = gershgorin_radii(Abs[i], wi, vr[j], np.flatnonzero(close[j]),
                                       reflect=bool(mirror[i]))
                if res is not None:
                    centers, tight, ax = res
                    proved = np.isfinite(tight)
                    wi = np.where(proved, centers, wi)
                    ei = np.where(proved, tight, ei)
            # still a pole whose side of the axis (or of the origin) is not decided, and no
            # exact axis proof in the block: Arb's rigorous enclosures of all eigenvalues
            if _undecided(wi, ei) and not ax.any() and n <= ARB_EIG_MAX:
                enc = arb_eigenvalues(Abs[i])
                if enc is not None and _undecided(*enc) < _undecided(wi, ei):
                    wi, ei = enc
            out[i] = (np.asarray(wi), np.asarray(ei), ax)
    return out


def axis_by_square(A: Array) -> tuple[NDArray[np.complex128], Array] | None:
    """All eigenvalues of a block with ``S A S = -A``, proved simple and on the imaginary axis.

    With the colour classes ``P`` (``s = +1``) and ``Q`` (``s = -1``) of :func:`mirror_signs`
    of equal size ``N``, ``A`` is, up to a permutation, ``[[0, E], [F, 0]]`` and
    ``det(lambda I - A) = det(lambda^2 I - F E)``: the eigenvalues are ``+-sqrt(mu)`` for the
    ``N`` eigenvalues ``mu`` of ``F E``. ``F E`` is enclosed in ball arithmetic and its
    eigenvalues by the refined Gershgorin discs of :func:`gershgorin_radii` (``reflect="real"``:
    an isolated disc centred on the real axis holds one eigenvalue of the real matrix, hence
    a real one). When every disc is isolated and inside ``mu < 0``, the ``2N`` poles are
    ``+-j sqrt(-mu)``, simple and exactly on the axis; the error of each is the width of
    ``sqrt`` over its disc. Half the order of the direct inclusion and real arithmetic: about
    a thirtieth of its cost.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        A balanced block with a zero diagonal and bipartite sparsity.

    Returns
    -------
    (poles, err) or None
        ``None`` when the classes differ in size or a disc is not proved isolated and negative.
    """
    sgn = mirror_signs(A)
    if sgn is None:
        return None
    P, Q = np.flatnonzero(sgn > 0), np.flatnonzero(sgn < 0)
    N = P.size
    if N == 0 or Q.size != N:
        return None
    E, F = A[np.ix_(P, Q)], A[np.ix_(Q, P)]
    with precision(PREC):
        Mb = arb(F) * arb(E)  # the exact F E, enclosed
        Mm, _ = ball_to_numpy(Mb)
    if not np.all(np.isfinite(Mm)):
        return None
    try:
        mu, Vm = sla.eig(Mm, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return None
    res = gershgorin_radii(Mm, np.asarray(mu, dtype=complex), np.asarray(Vm, dtype=complex),
                           np.arange(N), reflect="real", ball=Mb)
    if res is None:
        return None
    centers, r_disc, real = res
    c = centers.real
    radius = r_disc + np.abs(centers.imag)  # the proved disc is centred at Re(centre)
    if not (np.all(real) and np.all(np.isfinite(radius)) and np.all(c + radius < 0)):
        return None
    with np.errstate(invalid="ignore"):
        om = np.sqrt(-c)
        # mu in [c - r, c + r] (real): sqrt(-mu) in [sqrt(-c - r), sqrt(-c + r)]; the
        # roundings of the square roots and of om itself inflate the width
        width = (np.sqrt(-c + radius) - np.sqrt(-(c + radius))) * (1 + 8 * U) + 4 * U * om
    if not (np.all(np.isfinite(width)) and np.all(om > width)):
        return None
    return (np.concatenate([1j * om, -1j * om]).astype(complex),
            np.concatenate([width, width]))


def _undecided(w: NDArray[np.complex128], err: Array) -> int:
    """How many poles are not resolved from the imaginary axis or from the origin."""
    return int(np.count_nonzero(~((np.abs(w.real) > err) & (np.abs(w) > err))))


def _two_sum(hi: NDArray[Any], lo: NDArray[Any]) -> tuple[NDArray[Any], NDArray[Any]]:
    """Renormalize the unevaluated sum ``hi + lo`` (Knuth's TwoSum, elementwise)."""
    s = hi + lo
    b = s - hi
    return s, (hi - (s - b)) + (lo - b)


def arb_eigenvalues(A: Array) -> tuple[NDArray[np.complex128], Array] | None:
    """Rigorous enclosures of all eigenvalues of ``A`` from Arb (``acb_mat.eig``).

    Arb computes approximations in high precision and certifies them (van der Hoeven and
    Mourrain's method): on success every eigenvalue is simple and lies in its own returned
    ball. Tried at 212 and then 424 bits; the fallback where a float eigen-decomposition is
    wrong even in its structure (a real 4 x 4 ``A`` with ``||A|| = 3.5e12`` whose float
    eigenvalues are all real, against a complex pair and a pole at ``+4.23``).

    Parameters
    ----------
    A : ndarray, shape (n, n)

    Returns
    -------
    (centres, radii) or None
        Centres rounded to complex floats, the rounding included in the radii; ``None`` when
        ``n > ARB_EIG_MAX`` or the eigenvalues cannot be isolated (multiple eigenvalues).
    """
    n = A.shape[0]
    if n == 0 or n > ARB_EIG_MAX or not np.all(np.isfinite(A)):
        return None
    for prec in (212, 424):
        with precision(prec):
            try:
                E = flint.acb_mat(arb(A)).eig()
            except ValueError:
                continue
            c = np.array([complex(float(e.real.mid()), float(e.imag.mid())) for e in E])
            r = np.array([float(e.real.rad()) + float(e.imag.rad()) for e in E])
        return c, (r + 2 * U * np.abs(c)) * (1 + 4 * U)
    return None


def pole_inclusion(A: Array, p: complex) -> tuple[complex, float] | None:
    """A rigorous disc holding exactly one eigenvalue of ``A``: the one nearest ``p``.

    The Gershgorin inclusion of :func:`gershgorin_radii` on the balanced matrix (an exact
    diagonal similarity by powers of two) for the computed eigenvalue nearest ``p``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    p : complex

    Returns
    -------
    (centre, radius) or None
        ``None`` when the disc is not isolated, ``n > WITNESS_BALL_MAX``, or the refinement
        breaks down.
    """
    n = A.shape[0]
    if n == 0 or n > WITNESS_BALL_MAX:
        return None
    if not np.all(np.isfinite(A)):
        return None
    Ab, _ = sla.matrix_balance(A, permute=False, separate=True)
    w, vr = sla.eig(Ab, check_finite=False)
    i = int(np.argmin(np.abs(w - p)))
    res = gershgorin_radii(Ab, np.asarray(w, dtype=complex), vr, np.array([i]))
    if res is not None and math.isfinite(float(res[1][i])):
        return complex(res[0][i]), float(res[1][i])
    enc = arb_eigenvalues(A)
    if enc is None:
        return None
    k = int(np.argmin(np.abs(enc[0] - p)))
    return complex(enc[0][k]), float(enc[1][k])


def acb_pair(hi: NDArray[np.complex128], lo: NDArray[np.complex128]) -> tuple[Any, Any]:
    """Real and imaginary arb matrices of the exact sum ``hi + lo``."""
    return arb(hi.real) + arb(lo.real), arb(hi.imag) + arb(lo.imag)


@dataclass
class RefinedEigen:
    """Eigenpairs of ``A`` refined together, as unevaluated sums ``hi + lo``.

    Attributes
    ----------
    lam, lam_lo : ndarray of complex, shape (n,)
    V, V_lo : ndarray of complex, shape (n, n)
        Eigenvectors (columns normalised to a largest entry of 1).
    Z : ndarray of complex, shape (n, n)
        An approximate inverse of ``V + V_lo``.
    balls : tuple of flint.arb_mat
        ``(Vr, Vi, Wr, Wi)``: the exact ``V`` and an enclosure of ``A V - V Lambda`` (real
        and imaginary parts) for the final decomposition, at :data:`PREC` bits.
    """

    lam: NDArray[np.complex128]
    lam_lo: NDArray[np.complex128]
    V: NDArray[np.complex128]
    V_lo: NDArray[np.complex128]
    Z: NDArray[Any]
    balls: tuple[Any, Any, Any, Any]


def refine_eigenpairs(A: Array, w: NDArray[np.complex128], V: NDArray[np.complex128], *,
                      done: Callable[[NDArray[np.complex128], NDArray[np.complex128]], bool]
                      | None = None, ball: Any = None) -> RefinedEigen | None:
    """Refine all eigenpairs of ``A`` together (Newton's method for the decomposition).

    With the residual ``R = A V - V Lambda`` in ball arithmetic and ``Z ~ V^{-1}``,
    ``E = Z R`` gives ``Lambda += diag(E)`` and ``V += V Q`` with
    ``Q_ij = E_ij / (lambda_j - lambda_i)`` (Ogita and Aishima's refinement); ``Z`` follows
    as ``(I + Q)^{-1} Z ~ (I - Q + Q^2) Z``. Eigenvalues and eigenvectors are kept as
    unevaluated sums ``hi + lo``, so the residual can fall far below the rounding level
    ``u ||A||`` of one float eigen-decomposition -- the case of slow modes of a strongly
    non-normal realization, whose float eigenvalues can be wrong in every digit of their
    real part. Pairs closer than the current correction are not coupled in ``Q`` (the
    first-order update would not hold); where the decrease is only linear, ``Z`` is refreshed
    by a Newton-Schulz step against ``I - Z V`` in ball arithmetic. It stops when the
    correction no longer halves, after :data:`EIG_REFINE` steps, or when ``done(E, centres)``
    says the float estimate ``E`` suffices; a step that makes it worse is undone. A
    heuristic: callers that need a proof enclose the result. Call with ``flint.ctx.prec`` set
    to :data:`PREC`.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    w : ndarray of complex, shape (n,)
        Float eigenvalues.
    V : ndarray of complex, shape (n, n)
        Their eigenvectors.
    done : callable, optional
    ball : flint.arb_mat, optional
        An enclosure of the exact matrix when it is not the float ``A`` itself (``A`` is
        then its midpoint); the residuals enclose every matrix in the ball.

    Returns
    -------
    RefinedEigen or None
        ``None`` when the eigenvector matrix is numerically singular.
    """
    n = A.shape[0]
    V = V.astype(complex)
    V = V / V[np.argmax(np.abs(V), axis=0), np.arange(n)]
    try:
        Z = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return None
    Ab = arb(A) if ball is None else ball
    lam = np.asarray(w, dtype=complex).copy()
    # pairs are coupled in Q only where |gap| > 4 |E| (safe); when that stalls short of
    # convergence, again from the start coupling every pair with |gap| > |E|, and the better
    ref, size, finished = _refine_pass(Ab, lam, V, Z, 4.0, done)
    scale = float(np.max(np.abs(lam))) if n else 0.0
    if not finished and not size <= 1e-14 * scale:
        ref2, size2, _ = _refine_pass(Ab, lam, V, Z, 1.0, done)
        if size2 < size:
            ref = ref2
    return ref


def _refine_pass(Ab: Any, lam: NDArray[np.complex128], V: NDArray[np.complex128],
                 Z: NDArray[Any], couple: float,
                 done: Callable[[NDArray[np.complex128], NDArray[np.complex128]], bool] | None
                 ) -> tuple[RefinedEigen, float, bool]:
    """One run of :func:`refine_eigenpairs`: the result, its correction size, ``done``."""
    n = V.shape[0]
    Vlo = np.zeros_like(V)
    lam_lo = np.zeros_like(lam)
    best = np.inf
    finished = False
    kept: tuple[Any, ...] | None = None
    for step in range(EIG_REFINE + 1):
        Vr, Vi = acb_pair(V, Vlo)
        Dr = flint.arb_mat(n, n)
        Di = flint.arb_mat(n, n)
        for j in range(n):
            Dr[j, j] = float(lam[j].real) + flint.arb(float(lam_lo[j].real))
            Di[j, j] = float(lam[j].imag) + flint.arb(float(lam_lo[j].imag))
        Wr = Ab * Vr - (Vr * Dr - Vi * Di)
        Wi = Ab * Vi - (Vr * Di + Vi * Dr)
        if step == EIG_REFINE:
            break
        Wm = ball_to_numpy(Wr)[0] + 1j * ball_to_numpy(Wi)[0]
        Em = Z @ Wm
        size = float(np.max(np.abs(Em)))
        if not size < best / 2:  # stagnating or diverging (or not finite): the best so far
            if kept is not None and not size < best:
                lam, lam_lo, V, Vlo, Z, (Vr, Vi, Wr, Wi) = kept
            else:
                best = min(best, size)
            break
        if size > best / 64:
            # linear convergence: Z ~ V^{-1} is the limit; one Newton-Schulz step against
            # I - Z V evaluated in ball arithmetic
            Fr, Fi = cmul(arb(Z.real), arb(Z.imag), Vr, Vi)
            F = np.eye(n) - (ball_to_numpy(Fr)[0] + 1j * ball_to_numpy(Fi)[0])
            Z = Z + F @ Z
            Em = Z @ Wm
        best = size
        kept = (lam, lam_lo, V, Vlo, Z, (Vr, Vi, Wr, Wi))
        if done is not None and done(Em, lam + lam_lo):
            finished = True
            break
        gap = lam[None, :] - lam[:, None]
        Q = np.divide(Em, gap, out=np.zeros_like(Em), where=np.abs(gap) > couple * np.abs(Em))
        np.fill_diagonal(Q, 0.0)
        lam, lam_lo = _two_sum(lam, lam_lo + np.diag(Em))
        V, Vlo = _two_sum(V, Vlo + (V + Vlo) @ Q)
        QZ = Q @ Z
        Z = Z - QZ + Q @ QZ  # (I + Q)^{-1} ~ I - Q + Q^2
    return (RefinedEigen(lam=lam, lam_lo=lam_lo, V=V, V_lo=Vlo, Z=Z, balls=(Vr, Vi, Wr, Wi)),
            best, finished)


def balanced_refinement(A: Array, B: Array, C: Array
                        ) -> tuple[Array, Array, Array, RefinedEigen | None]:
    """:func:`refine_eigenpairs` of the balanced ``A_b = S^{-1} A S`` (``S`` powers of two).

    Sets :data:`PREC` for the refinement itself; the returned balls are at that precision.

    Returns
    -------
    s : ndarray, shape (n,)
        The diagonal of ``S`` (exact: the balancing is a similarity by powers of two).
    B_b, C_b : ndarray
        ``S^{-1} B`` and ``C S`` (exact).
    refined : RefinedEigen or None
    """
    Ab, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
    w, V = sla.eig(Ab, check_finite=False)
    with precision(PREC):
        sd = np.asarray(s, dtype=float)
        return (sd, B / sd[:, None], C * sd[None, :],
                refine_eigenpairs(Ab, np.asarray(w, dtype=complex), V))


def gershgorin_radii(A: Array, w: NDArray[np.complex128], V: NDArray[np.complex128],
                      targets: Array, reflect: bool | Literal["real"] = False, ball: Any = None
                      ) -> tuple[NDArray[np.complex128], Array, NDArray[np.bool_]] | None:
    """Refined eigenvalues and rigorous radii of isolated inclusions of ``targets`` (else ``inf``).

    All eigenpairs are first refined together by :func:`refine_eigenpairs` (until the float
    estimate of the discs below would decide every target); the refinement is a heuristic,
    the inclusion does not rely on it.

    With the exact matrix ``V = V_hi + V_lo``, ``E = V^{-1} (A V - V Lambda)`` is enclosed
    (``F = I - Z V`` in ball arithmetic, ``|E - Z W| <= ||F|| ||Z W|| / (1 - ||F||)``); the
    eigenvalues of ``A`` are those of ``Lambda + E``. For each target ``i`` a diagonal
    similarity scales row ``i`` by ``eps`` and column ``i`` by ``1/eps``
    (``eps = sqrt(max_j |E_ji| / R_i)``); when disc ``i`` is then disjoint from all others it
    holds exactly one eigenvalue (Gershgorin's theorem), within ``|E_ii| + eps R_i`` of
    ``lambda_i`` (the refined value, rounded to a complex float, the rounding included in the
    radius).

    With ``reflect`` (``A`` is exactly similar to ``-A``, so its spectrum is symmetric under
    ``lambda -> -conj(lambda)``), disc ``i`` is also tried centred on the imaginary axis
    (radius enlarged by ``|Re centre|``): isolated, it holds one eigenvalue together with its
    mirror image, which is then the same eigenvalue -- exactly on the imaginary axis. The
    third return value marks those proofs. With ``reflect="real"`` (``A`` real: its spectrum
    is symmetric under ``lambda -> conj(lambda)``) the disc is centred on the real axis
    instead, and an isolated one proves its eigenvalue real. ``ball`` (an ``arb_mat`` with
    midpoint ``A``) encloses the exact matrix when it is not the float ``A``.
    """
    n = A.shape[0]
    centers0 = np.asarray(w, dtype=complex)

    def decided(Em: NDArray[np.complex128], centers: NDArray[np.complex128]) -> bool:
        # would the discs of the float estimate of E, four times enlarged, decide?
        radius, on_axis = _discs(4 * np.abs(Em), centers, targets, reflect)
        if reflect == "real":
            return bool(np.all(on_axis[targets]))
        return bool(np.all((np.abs(centers[targets].real) > radius[targets])
                           | on_axis[targets]))

    with precision(PREC):
        ref = refine_eigenpairs(A, centers0, V, done=decided, ball=ball)
        if ref is None:
            return None
        lam, lam_lo, Z = ref.lam, ref.lam_lo, ref.Z
        Vr, Vi, Wr, Wi = ref.balls
        Zr, Zi = arb(Z.real), arb(Z.imag)
        Fr, Fi = cmul(Zr, Zi, Vr, Vi)
        f_m, f_r = ball_to_numpy(Fr)
        g_m, g_r = ball_to_numpy(Fi)
        Pr, Pi = cmul(Zr, Zi, Wr, Wi)
        p_m, p_r = ball_to_numpy(Pr)
        q_m, q_r = ball_to_numpy(Pi)
    F = np.abs(np.eye(n) - (f_m + 1j * g_m)) + f_r + g_r
    rho = float(np.max(np.sum(F, axis=1)))
    if not rho < 0.5:
        return None
    P = np.abs(p_m + 1j * q_m) + p_r + q_r
    E = P + rho / (1 - rho) * float(np.max(np.sum(P, axis=1))) * (1 + 8 * U)
    centers = lam + lam_lo
    E = E + np.diag(2 * U * np.abs(centers))  # rounding of the centres to complex floats
    out, axis = _discs(E, centers, targets, reflect)
    return centers, out, axis


def _discs(E: Array, centers: NDArray[np.complex128], targets: Array,
           reflect: bool | Literal["real"]
           ) -> tuple[Array, NDArray[np.bool_]]:
    """Gershgorin radii of ``targets`` for ``diag(centers) + E``, ``|E|`` bounded by ``E``.

    See :func:`gershgorin_radii`: ``inf`` where the scaled disc is not isolated; the second
    value marks the discs that, centred on the imaginary axis (on the real axis with
    ``reflect="real"``), are isolated.
    """
    n = E.shape[0]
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
            out[i] = ri
        if reflect:
            real = reflect == "real"
            ci = complex(centers[i].real) if real else 1j * centers[i].imag
            rr = ri + abs(centers[i].imag if real else centers[i].real)
            dist = np.abs(centers - ci)
            dist[i] = np.inf
            axis[i] = bool(np.all(dist > rr + others))
    return out, axis


def equality_bound(A: Array, B: Array, C: Array, Y: Array) -> float:
    """Upper bound on ``||B + A Y C^T||_F`` for the exact data (see :func:`equality_enclosure`).
    """
    mid, rad = equality_enclosure(A, B, C, Y)
    return float(fro_upper(np.abs(mid) + rad))


def equality_enclosure(A: Array, B: Array, C: Array, Y: Array) -> tuple[Array, Array]:
    """``(mid, rad)`` with ``|B + A Y C^T - mid| <= rad`` entrywise, for the exact data.

    The residual evaluated in the platform's extended precision (``numpy.longdouble``: a
    64-bit significand on x86, ``O(n^2 m)``) with Higham's entrywise bound
    ``2 gamma_{2n+2} (|B| + |A| |Y| |C|^T)`` for that precision's unit roundoff (plus the
    rounding to double), for ``n > EQUALITY_BALL_MAX`` where ``longdouble`` is wider than
    ``double`` and for ``n > BALL_MAX`` everywhere (where ``longdouble`` is ``double``, the
    double bound); ball arithmetic otherwise. Measured here (2026-12-21): at n = 100, 200, 400
    the ball product takes 11, 41, 89 ms, the extended-precision one 0.6, 1.9, 5.5 ms. The
    rounding of ``mid`` to double and the double evaluation of the bound below the normal
    range (each at most half a subnormal unit, a few of them) are covered by
    ``2^-1072``, as in :func:`ball_to_numpy`; the extended-precision products of doubles
    do not underflow.
    """
    mid, rad = equality_enclosure_stack(A[None], B[None], C[None], Y[None])
    return mid[0], rad[0]


def equality_enclosure_stack(A: Array, B: Array, C: Array, Y: Array) -> tuple[Array, Array]:
    """:func:`equality_enclosure` of each member of a stack (leading axis): the extended
    precision evaluation for the whole stack, the ball arithmetic one member at a time."""
    n = A.shape[1]
    wide = float(np.finfo(np.longdouble).eps) < float(np.finfo(float).eps)
    if n > BALL_MAX or (wide and n > EQUALITY_BALL_MAX):
        ld = np.longdouble
        u_ext = float(np.finfo(ld).eps) / 2
        k = 2 * n + 2
        # in blocks of rows: no n x n copy in longdouble (memory at n = 2000)
        step = _RESIDUAL_COLUMNS
        Ct = np.asarray(np.swapaxes(C, 1, 2), dtype=ld)
        aCt = np.swapaxes(np.abs(C), 1, 2)
        rows = range(0, n, step)
        YC = np.concatenate([np.asarray(Y[:, i:i + step], dtype=ld) @ Ct for i in rows], axis=1)
        R = np.concatenate([np.asarray(B[:, i:i + step], dtype=ld)
                            + np.asarray(A[:, i:i + step], dtype=ld) @ YC for i in rows], axis=1)
        aYC = np.concatenate([np.abs(Y[:, i:i + step]) @ aCt for i in rows], axis=1)
        size = np.concatenate(
            [np.abs(B[:, i:i + step]) + np.abs(A[:, i:i + step]) @ aYC for i in rows], axis=1)
        # the bound itself is evaluated in double: inflate it by its own relative error
        rad = 2.0 * (k * u_ext / (1.0 - k * u_ext)) * size * (1.0 + gamma(k + 2))
        mid = R.astype(float)
        return mid, (rad + 2 * U * np.abs(mid) + _SUBNORMAL_ULPS) * (1 + 4 * U)
    mids, rads = [], []
    with precision(PREC):
        for i in range(A.shape[0]):
            Rb = arb(B[i]) + arb(A[i]) * (arb(Y[i]) * arb(C[i].T))
            m_, r_ = ball_to_numpy(Rb)
            mids.append(m_)
            rads.append(r_)
    shape = (A.shape[0], n, B.shape[2])
    return np.array(mids).reshape(shape), np.array(rads).reshape(shape)


def arb(M: Array) -> flint.arb_mat:
    return flint.arb_mat(np.asarray(M, dtype=float).tolist())


#: Absolute error of a conversion to double below the normal range (four subnormal units).
_SUBNORMAL_ULPS = 2.0 ** -1072


def ball_to_numpy(M: flint.arb_mat) -> tuple[Array, Array]:
    """Midpoints rounded to double and radii that cover the rounding, shape of ``M``.

    ``float`` of a ball is its midpoint within one ulp (``<= 2u |mid|``, whatever the
    rounding direction); the radius is inflated by that and by its own rounding. Below the
    normal range an ulp is ``2^-1074`` whatever ``|mid|`` (a midpoint of ``1e-330`` becomes
    0, a radius of ``1e-330`` too): ``2^-1072`` covers that for both conversions and the
    underflow of ``2u |mid|``.
    """
    r, c = M.nrows(), M.ncols()
    entries = M.entries()
    mid = np.fromiter(map(float, entries), dtype=float, count=r * c).reshape(r, c)
    rad = np.fromiter(map(float, map(flint.arb.rad, entries)), dtype=float,
                      count=r * c).reshape(r, c)
    return mid, (rad + 2 * U * np.abs(mid) + _SUBNORMAL_ULPS) * (1 + 4 * U)


def cmul(Ar: Any, Ai: Any, Br: Any, Bi: Any) -> tuple[Any, Any]:
    """Complex product from real parts (works for arb matrices and numpy arrays)."""
    return Ar * Br - Ai * Bi, Ar * Bi + Ai * Br


def approximate_inverses(M: NDArray[np.complex128]) -> tuple[NDArray[np.complex128], Array]:
    """``Z_k ~ M_k^{-1}`` and ``rho_k >= ||I - Z_k M_k||_inf`` for a stack ``(k, n, n)``.

    ``rho`` is the float ``||I - Z M||_inf`` plus Higham's bound ``2 gamma_{n+2} |Z| |M|`` on
    the rounding of the complex product and the subtraction (the bound of
    :func:`verified_solve`). A member that is singular in floating point, or whose inverse
    is not finite, has ``rho = inf`` (its ``Z`` is then zero); ``rho`` is NaN where the
    product overflowed.

    Parameters
    ----------
    M : ndarray of complex, shape (k, n, n)
    """
    k, n, _ = M.shape
    try:
        Z = np.linalg.inv(M)
    except np.linalg.LinAlgError:  # one member singular: the others one by one
        Z = np.zeros_like(M)
        for i in range(k):
            try:
                Z[i] = np.linalg.inv(M[i])
            except np.linalg.LinAlgError:
                Z[i] = np.nan
    bad = ~np.all(np.isfinite(Z), axis=(1, 2))
    Z[bad] = 0.0
    eye = np.eye(n)
    E = eye - Z @ M
    rho = np.max(np.sum(np.abs(E), axis=2), axis=1) + 2 * gamma(n + 2) * np.max(
        np.sum(np.abs(Z) @ np.abs(M) + eye, axis=2), axis=1)
    rho[bad] = math.inf
    return np.asarray(Z, dtype=complex), np.asarray(rho)


def response_enclosures(A: Array, B: Array, C: Array, D: Array, omega: Array
                        ) -> tuple[NDArray[np.complex128], Array, NDArray[np.bool_]]:
    """``G_k(j omega_k)`` of each member of a stack, enclosed for the exact data in floats.

    With ``M = j omega I - A`` (exact in floating point), ``Z ~ M^{-1}`` and
    ``rho >= ||I - Z M||_inf`` (:func:`approximate_inverses`): ``X~ = Z B``, the residual
    ``R = B - M X~`` in floats with its rounding bound ``2 gamma_{n+3} (|B| + |M| |X~|)``,
    the correction ``Z R`` with its own, and the Neumann tail
    ``||M^{-1} R - Z R||_inf <= rho / (1 - rho) ||Z R||_inf`` (per column) give
    ``X = M^{-1} B`` in ``X~ + Z R +- rad``; then ``G = D + C X`` with Higham's bound on its
    product. Every bound is multiplied by ``1 + gamma_{2n+8}`` for the rounding of the bounds
    themselves (absolute values, sums) and has an absolute term for underflow. The rigorous
    but float-only counterpart of :func:`verified_response` (no ball arithmetic): its
    radius is about ``n u cond(M)`` times ``|G|``, so it decides where ``M`` is reasonably
    conditioned; a member with ``rho >= 1/2`` or a non-finite value is marked not ``ok``.

    Parameters
    ----------
    A : ndarray, shape (k, n, n)
    B : ndarray, shape (k, n, m)
    C : ndarray, shape (k, m, n)
    D : ndarray, shape (k, m, m)
    omega : ndarray, shape (k,)
        Finite frequencies in rad/s (``0`` gives ``G(0)``).

    Returns
    -------
    G : ndarray of complex, shape (k, m, m)
        Midpoints.
    rad : ndarray, shape (k, m, m)
        Entrywise radii: ``|G_exact - G| <= rad``.
    ok : ndarray of bool, shape (k,)
        Whether the member's enclosure holds (``rho < 1/2`` and every value finite).
    """
    n = A.shape[1]
    w = np.asarray(omega, dtype=float)
    M = (1j * w)[:, None, None] * np.eye(n) - A  # exact: -A and omega on the diagonal
    Z, rho = approximate_inverses(M)
    ok = rho < 0.5  # False for NaN too
    slack = 1.0 + gamma(2 * n + 8)
    # Higham's bounds hold without underflow; each of the <= 2 n + 4 operations behind an
    # entry can add an absolute error of a few subnormal units besides
    eta = 8.0 * (2 * n + 4) * 2.0 ** -1074
    Bc = B.astype(complex)
    aM, aZ = np.abs(M), np.abs(Z)
    with np.errstate(all="ignore"):
        X = Z @ Bc
        R = Bc - M @ X
        r_rad = (2 * gamma(n + 3) * (np.abs(Bc) + aM @ np.abs(X)) + eta) * slack
        DX = Z @ R
        zr = (aZ @ r_rad + 2 * gamma(n + 2) * (aZ @ np.abs(R)) + eta) * slack  # |Z R - DX|
        zr_up = (np.abs(DX) + zr) * slack
        r = np.where(ok, rho, 0.0)
        tail = (r / (1.0 - r))[:, None, None] * np.max(zr_up, axis=1, keepdims=True) * slack
        Xm = X + DX
        x_rad = (zr + tail + 2 * U * np.abs(Xm) + eta) * slack
        G = D + C @ Xm
        g_rad = (2 * gamma(n + 2) * (np.abs(D) + np.abs(C) @ np.abs(Xm))
                 + np.abs(C) @ x_rad + eta) * slack
    ok &= np.all(np.isfinite(G), axis=(1, 2)) & np.all(np.isfinite(g_rad), axis=(1, 2))
    return G, g_rad, ok


def verified_solve(M: NDArray[np.complex128], B: Array
                   ) -> tuple[list[NDArray[Any]], Array] | None:
    """Enclose ``X = M^{-1} B`` (``M`` complex, exact data) as ``sum(parts) +- rad``.

    With ``Z ~ M^{-1}`` (float) and ``rho >= ||I - Z M||_inf`` (float product plus Higham's
    ``gamma_{n+1} |Z| |M|`` bound), ``X = X~ + Z R + e`` with ``R = B - M X~`` enclosed in
    ball arithmetic and ``||e||_inf <= rho ||Z R||_inf / (1 - rho)`` (a Neumann series). The
    correction ``Z R`` makes the enclosure second-order small; it is repeated ``REFINE``
    times (iterative refinement with exact residuals) and the parts are kept as separate
    float arrays, so no rounding of their sum enters. Returns ``None`` if ``rho >= 1/2``.

    Parameters
    ----------
    M : ndarray of complex, shape (n, n)
    B : ndarray, shape (n, k)
        Real or complex.
    """
    n = M.shape[0]
    Zs, rhos = approximate_inverses(M[None])
    Z, rho = Zs[0], float(rhos[0])
    if rho == math.inf:  # singular in floating point, or the inverse not finite
        return None
    if not rho < 0.5:  # the a-priori bound is too crude: enclose I - Z M itself
        with precision(PREC):
            Fr, Fi = cmul(arb(Z.real), arb(Z.imag), arb(M.real), arb(M.imag))
            f_m, f_r = ball_to_numpy(Fr)
            g_m, g_r = ball_to_numpy(Fi)
        F = np.abs(np.eye(n) - f_m) + f_r + np.abs(g_m) + g_r
        rho = float(np.max(np.sum(F, axis=1))) * (1 + 4 * n * U)
        if not rho < 0.5:
            return None
    B = np.asarray(B, dtype=complex)
    parts = [Z @ B]
    with precision(PREC):
        Mr, Mi = arb(M.real), arb(M.imag)
        Zr, Zi = arb(Z.real), arb(Z.imag)
        x0 = max(float(np.max(np.abs(parts[0]))), 1e-300)
        for _ in range(REFINE):
            if len(parts) > 3 and float(np.max(np.abs(parts[-1]))) < 1e-24 * x0:
                break
            Rr, Ri = arb(B.real), arb(B.imag)
            for P in parts:
                Pr, Pi = cmul(Mr, Mi, arb(P.real), arb(P.imag))
                Rr, Ri = Rr - Pr, Ri - Pi
            Dr, Di = cmul(Zr, Zi, Rr, Ri)
            dr_m, dr_r = ball_to_numpy(Dr)
            di_m, di_r = ball_to_numpy(Di)
            parts.append(dr_m + 1j * di_m)
    rad = dr_r + di_r
    dnorm = float(np.max(np.sum(np.abs(parts[-1]) + rad, axis=0)))
    tail = rho * dnorm / (1 - rho) * (1 + 8 * U)
    return parts, rad + tail


def acb_response(plant: Plant, omega: float
                  ) -> tuple[NDArray[np.complex128], Array] | None:
    """``G(j omega)`` by Gaussian elimination in complex ball arithmetic (slow, robust)."""
    n, m = plant.n_states, plant.n_io
    with precision(2 * PREC):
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
    rad = (rad + 2 * U * np.abs(G) + 2 * _SUBNORMAL_ULPS) * (1 + 4 * U)
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(rad))):
        return None
    return G, rad


def verified_response(plant: Plant, omega: float
                       ) -> tuple[NDArray[np.complex128], Array] | None:
    """``G(j omega)`` for the exact data: midpoint and entrywise radius, or ``None``."""
    n = plant.n_states
    M = 1j * omega * np.eye(n) - plant.A
    enc = verified_solve(M, plant.B)
    if enc is None:
        return acb_response(plant, omega) if n <= ACB_MAX else None
    parts, xr = enc
    C, D = plant.C, plant.D
    with precision(PREC):
        Cb = arb(C)
        Gr, Gi = arb(D), arb(np.zeros_like(D))
        for P in parts:
            Gr, Gi = Gr + Cb * arb(P.real), Gi + Cb * arb(P.imag)
        gr_m, gr_r = ball_to_numpy(Gr)
        gi_m, gi_r = ball_to_numpy(Gi)
    G = gr_m + 1j * gi_m
    # the float product |C| xr and the tail of verified_solve can underflow: a few
    # subnormal units per operation behind an entry
    rad = gr_r + gi_r + np.abs(C) @ xr * (1 + 4 * n * U) + (2 * n + 8) * _SUBNORMAL_ULPS
    return G, rad


def sym_enclosure(A: Array, X: Array) -> tuple[Array, Array]:
    if A.shape[0] <= BALL_MAX:
        return ball_sym_product(A, X)
    return sym_product_bound(A, X)


def exact(M: Array) -> flint.fmpq_mat:
    return flint.fmpq_mat([[flint.fmpq(*float(x).as_integer_ratio()) for x in row]
                           for row in np.atleast_2d(M)])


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
    n = plant.n_states
    if n > WITNESS_BALL_MAX or not (math.isfinite(omega) and omega > 0):
        return None
    enc = verified_response(plant, float(omega))
    if enc is None:
        return None
    Gm, Gr = enc
    return phi_from_enclosure(Gm, Gr)


def phi_from_enclosure(Gm: NDArray[np.complex128], Gr: Array, extra: float = 0.0
                       ) -> tuple[float, float, float] | None:
    """Bounds on ``lambda_min(j(G - G^*))`` for ``|G - Gm| <= Gr`` (entrywise) plus a
    perturbation of 2-norm at most ``extra``, and ``||Gm||_2``; ``None`` if not finite.

    ``|j(dG - dG^*)| <= Gr + Gr^T`` entrywise (its row sums bound the 2-norm), ``2 extra`` for
    the rest (Weyl), and the eigensolver's backward error ``(2m + 4) u ||Phi||``.
    """
    m = Gm.shape[0]
    Phi = 1j * (Gm - Gm.conj().T)
    Phi = 0.5 * (Phi + Phi.conj().T)
    rad = Gr + Gr.T
    if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(rad)) and math.isfinite(extra)):
        return None
    ev = np.linalg.eigvalsh(Phi)
    r = (float(np.max(np.sum(rad, axis=1))) + 2.0 * extra
         + (2 * m + 4) * U * float(np.max(np.abs(ev))))
    return float(ev[0]) - r, float(ev[0]) + r, float(np.linalg.norm(Gm, 2))


#: Margin on LAPACK's estimate of ``||M^{-1}||_1`` (Hager-Higham; a lower estimate, within a
#: factor of 3 on test matrices, Higham 2002, Sec. 15.3), used only in a second-order term.
ESTIMATE_MARGIN = 10.0
#: Refinement steps of :class:`AdjointResponse` (each gains a factor ``u cond(M)``).
_ADJOINT_STEPS = 4


class AdjointResponse:
    """``G(j omega)`` for the exact data from one LU, its adjoint and exact residuals.

    With ``M = j omega I - A``, float solutions ``X ~ M^{-1} B`` and ``W ~ C M^{-1}`` and the
    residuals ``R = B - M X``, ``S = C - W M`` enclosed in ball arithmetic (``O(n^2 m)``,
    no ``n x n`` ball product), ``G = D + C X + W R + S M^{-1} R`` exactly. The first three
    terms are enclosed; the last, a product of two residuals, is bounded by
    ``||S||_F sqrt(n) ||M^{-1}||_1 ||R||_F`` with ``||M^{-1}||_1`` from LAPACK's ``gecon``
    estimate times :data:`ESTIMATE_MARGIN`. That one factor is an estimate, not a proof; it
    enters only at second order in the rounding errors, so the enclosure is rigorous to
    first order (like the frequency sweep's bounds) and much tighter than a priori bounds.

    Parameters
    ----------
    plant : Plant
        The data, taken as exact (use a power-of-two scaled plant to keep it so).
    """

    def __init__(self, plant: Plant) -> None:
        self.A, self.B, self.C, self.D = plant.A, plant.B, plant.C, plant.D
        self.n, self.m = plant.n_states, plant.n_io
        self.a_norm1 = float(np.linalg.norm(self.A, 1))
        # above BALL_MAX no n x n ball matrix: products with A by the error-free split
        self._split = self.n > BALL_MAX
        with precision(PREC):
            self._A = None if self._split else arb(self.A)
            self._B = arb(self.B)
            self._C = arb(self.C)
            self._D = arb(self.D)

    def phi_bounds(self, omega: float) -> tuple[float, float, float] | None:
        """Bounds on ``lambda_min(j(G - G^*))`` at ``omega`` and ``||G||_2`` (see the class).

        Returns ``None`` next to a pole (singular ``M``) or if an enclosure is not finite.
        """
        n = self.n
        M = 1j * omega * np.eye(n) - self.A
        try:
            with np.errstate(all="ignore"):
                lu = sla.lu_factor(M, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return None
        gecon = sla.get_lapack_funcs("gecon", (lu[0],))
        m_norm1 = float(np.linalg.norm(M, 1))
        rcond, info = gecon(lu[0], m_norm1, norm="1")
        if info != 0 or not rcond > 0:
            return None
        inv_norm = ESTIMATE_MARGIN * math.sqrt(n) / (float(rcond) * m_norm1)
        with precision(PREC):
            w = flint.arb(float(omega))
            # X = sum of parts, refined with exact residuals R = B - M X, where
            # M P = (-w Pi - A Pr) + j (w Pr - A Pi)
            Rr, Ri = self._B, self._B * 0
            Xr, Xi = Rr * 0, Rr * 0
            # W = sum of parts, refined with exact residuals S = C - W M, where
            # P M = (-w Pi - Pr A) + j (w Pr - Pi A)
            Sr, Si = self._C, self._C * 0
            Wr, Wi = Sr * 0, Sr * 0
            for step in range(_ADJOINT_STEPS):
                rm, _ = ball_to_numpy(Rr)
                im, _ = ball_to_numpy(Ri)
                sm, _ = ball_to_numpy(Sr)
                jm, _ = ball_to_numpy(Si)
                with np.errstate(all="ignore"):
                    P = sla.lu_solve(lu, rm + 1j * im, check_finite=False)
                    Q = sla.lu_solve(lu, (sm + 1j * jm).conj().T, trans=2,
                                     check_finite=False).conj().T
                if not (np.all(np.isfinite(P)) and np.all(np.isfinite(Q))):
                    return None
                Pr, Pi = arb(P.real), arb(P.imag)
                Qr, Qi = arb(Q.real), arb(Q.imag)
                Xr, Xi = Xr + Pr, Xi + Pi
                Wr, Wi = Wr + Qr, Wi + Qi
                if self._A is None:
                    APr, APi = ball_product(self.A, P.real), ball_product(self.A, P.imag)
                    QrA = ball_product(self.A, Q.real, left=True)
                    QiA = ball_product(self.A, Q.imag, left=True)
                else:
                    APr, APi = self._A * Pr, self._A * Pi
                    QrA, QiA = Qr * self._A, Qi * self._A
                Rr, Ri = Rr + Pi * w + APr, Ri + APi - Pr * w
                Sr, Si = Sr + Qi * w + QrA, Si + QiA - Qr * w
                if step and _fro_upper(Rr) + _fro_upper(Ri) <= 1e-30 * _fro_upper(Xr):
                    break
            # G = D + C X + W R + S M^{-1} R (exact); the last term is bounded below
            Gr = self._D + self._C * Xr + Wr * Rr - Wi * Ri
            Gi = self._C * Xi + Wr * Ri + Wi * Rr
            g_m, g_r = ball_to_numpy(Gr)
            h_m, h_r = ball_to_numpy(Gi)
            r_up = _fro_upper(Rr) + _fro_upper(Ri)
            s_up = _fro_upper(Sr) + _fro_upper(Si)
        second = s_up * inv_norm * r_up * (1 + 8 * U)
        return phi_from_enclosure(g_m + 1j * h_m, g_r + h_r, second)


def _fro_upper(M: flint.arb_mat) -> float:
    """Upper bound on the Frobenius norm of a ball matrix."""
    mid, rad = ball_to_numpy(M)
    return float(fro_upper(np.abs(mid) + rad))


#: Refinement steps of ``V^{-1} B`` with exact residuals in :class:`ModalEnclosure`.
_MODAL_SOLVE_STEPS = 4


class ModalEnclosure:
    """``G(j omega)`` for the exact data from eigenpairs refined in ball arithmetic.

    Built once per plant (:func:`refine_eigenpairs` on the balanced ``A``, an exact diagonal
    similarity by powers of two): with the exact ``V = V_hi + V_lo``, ``Lambda`` (double-double
    centres) and ``E = V^{-1} A V - Lambda`` bounded entrywise (``F = I - Z V`` and ``Z W`` in
    ball arithmetic, as in :func:`gershgorin_radii`), ``X = V^{-1} B`` is refined to a
    double-double with exact residuals (``||V^{-1} B - X|| <= ||Z R|| / (1 - ||F||)``). Then,
    with ``K = j omega I - Lambda``, exactly

        ``G = D + (C V) K^{-1} X + (C V) K^{-1} dX + (C V) K^{-1} E (K - E)^{-1} V^{-1} B``.

    The first two terms are enclosed in ball arithmetic (``O(n m^2)`` per frequency, no
    cancellation: 160 bits); the others are bounded in norm,
    ``||(K - E)^{-1}|| <= ||K^{-1}|| / (1 - ||K^{-1}|| ||E||)``. Everything is a proof.

    Parameters
    ----------
    plant : Plant
        The data, taken as exact.

    Raises
    ------
    ValueError
        If the eigenvector matrix is numerically singular or ``||I - Z V|| >= 1/2``.
    """

    def __init__(self, plant: Plant) -> None:
        A, B, C = plant.A, plant.B, plant.C
        n, m = plant.n_states, plant.n_io
        self.n, self.m = n, m
        _s, Bb, Cb, ref = balanced_refinement(A, B, C)
        if ref is None:
            raise ValueError("the eigenvector matrix is numerically singular")
        with precision(PREC):
            Vr, Vi, Wr, Wi = ref.balls
            Z = ref.Z
            Zr, Zi = arb(Z.real), arb(Z.imag)
            Fr, Fi = cmul(Zr, Zi, Vr, Vi)
            f_m, f_r = ball_to_numpy(Fr)
            g_m, g_r = ball_to_numpy(Fi)
            Fb = np.abs(np.eye(n) - (f_m + 1j * g_m)) + f_r + g_r
            rho = float(np.max(np.sum(Fb, axis=1)))
            # ||F||_2 <= sqrt(||F||_1 ||F||_inf), for the 2-norm bound of (I - F)^{-1}
            rho2 = math.sqrt(rho * float(np.max(np.sum(Fb, axis=0)))) * (1 + 4 * U)
            if not (rho < 0.5 and rho2 < 0.5):
                raise ValueError(f"||I - Z V|| = {rho:.3g} is not below 1/2")
            Pr, Pi = cmul(Zr, Zi, Wr, Wi)
            p_m, p_r = ball_to_numpy(Pr)
            q_m, q_r = ball_to_numpy(Pi)
            P = np.abs(p_m + 1j * q_m) + p_r + q_r
            # |E| <= P + rho / (1 - rho) ||P||_inf entrywise; its Frobenius norm bounds ||E||_2
            Eb = P + rho / (1 - rho) * float(np.max(np.sum(P, axis=1))) * (1 + 8 * U)
            self.e_norm = float(fro_upper(Eb)) * (1 + 4 * n * U)
            # X = V^{-1} B as a double-double, refined with exact residuals R = B - V X
            Bball = arb(Bb)
            Xh = Z @ Bb
            Xl = np.zeros_like(Xh)
            for _ in range(_MODAL_SOLVE_STEPS):
                Xr, Xi = acb_pair(Xh, Xl)
                Rr = Bball - (Vr * Xr - Vi * Xi)
                Ri = -(Vr * Xi + Vi * Xr)
                Rm = ball_to_numpy(Rr)[0] + 1j * ball_to_numpy(Ri)[0]
                Xh, Xl = _two_sum(Xh, Xl + Z @ Rm)
            Xr, Xi = acb_pair(Xh, Xl)
            Rr = Bball - (Vr * Xr - Vi * Xi)
            Ri = -(Vr * Xi + Vi * Xr)
            ZRr, ZRi = cmul(Zr, Zi, Rr, Ri)
            self.x_err = (_fro_upper(ZRr) + _fro_upper(ZRi)) / (1 - rho2) * (1 + 8 * U)
            self.x_norm = float(fro_upper(Xh + Xl)) * (1 + 4 * n * U) + self.x_err
            CVr = arb(Cb) * Vr
            CVi = arb(Cb) * Vi
            cv_m = ball_to_numpy(CVr)
            cv_i = ball_to_numpy(CVi)
            # column norms of C V, rounded up: ||(C V) K^{-1}||_F from them per frequency
            self.cv_col = fro_upper(np.concatenate([np.abs(cv_m[0]) + cv_m[1],
                                                    np.abs(cv_i[0]) + cv_i[1]]), axis=0) * (
                                                        1 + 4 * m * U)
            self.lam_hi, self.lam_lo = ref.lam, ref.lam_lo
            # ball entries for the per-frequency sums
            self._cv = [[flint.acb(CVr[i, k], CVi[i, k]) for k in range(n)] for i in range(m)]
            self._x = [[flint.acb(Xr[k, j], Xi[k, j]) for j in range(m)] for k in range(n)]
            self._lam = [flint.acb(flint.arb(float(ref.lam[k].real))
                                   + flint.arb(float(ref.lam_lo[k].real)),
                                   flint.arb(float(ref.lam[k].imag))
                                   + flint.arb(float(ref.lam_lo[k].imag))) for k in range(n)]
            self._D = [[flint.acb(float(plant.D[i, j])) for j in range(m)] for i in range(m)]

    def phi_bounds(self, omega: float) -> tuple[float, float, float] | None:
        """Bounds on ``lambda_min(j(G - G^*))`` at ``omega`` and ``||G||_2`` (see the class).

        ``None`` next to an eigenvalue, where ``||K^{-1}|| ||E|| >= 1/2``.
        """
        n, m = self.n, self.m
        lam = self.lam_hi + self.lam_lo  # rounded: |error| <= u |lambda|
        # |j w - lambda| rounded down (the subtraction and the modulus: 4u relative)
        dist = np.abs(1j * omega - lam) * (1 - 4 * U) - 2 * U * np.abs(lam)
        dmin = float(np.min(dist))
        if not dmin > 0:
            return None
        kinv = 1.0 / dmin
        eta = kinv * self.e_norm
        if not eta < 0.5:
            return None
        cvk = float(fro_upper(self.cv_col / np.maximum(dist, 1e-300))) * (1 + 4 * n * U)
        # (1 + 16 u): the rounding of this float evaluation of the bound itself
        extra = cvk * (self.x_err + self.e_norm * kinv / (1 - eta) * self.x_norm) * (
            1 + 16 * U)
        with precision(PREC):
            jw = flint.acb(0, float(omega))
            t = [1 / (jw - lk) for lk in self._lam]
            g_m = np.empty((m, m), dtype=complex)
            g_r = np.empty((m, m))
            for i in range(m):
                for j in range(m):
                    acc = self._D[i][j]
                    for k in range(n):
                        acc += self._cv[i][k] * t[k] * self._x[k][j]
                    re, im = acc.real, acc.imag
                    g_m[i, j] = complex(float(re.mid()), float(im.mid()))
                    g_r[i, j] = (float(re.rad()) + float(im.rad())
                                 + 2 * U * abs(g_m[i, j])) * (1 + 4 * U)
        if not math.isfinite(extra):
            return None
        return phi_from_enclosure(g_m, g_r, extra)
