"""The modal route and the independent check on stacks of same-size plants.

For many small plants the cost of :func:`nicert.certify` is Python overhead, not arithmetic.
:func:`modal_candidates` runs the whole *modal* route — diagonal balancing, eigenvalues,
scaled real modal coordinates, the closed-form mode blocks of :mod:`nicert.lemma.blocks` —
on ``(N, n, n)`` arrays at once, and :func:`check_lemma_stack` evaluates exactly the checks
of :func:`nicert.check_lemma` on the stack. Plants the stacked path cannot settle (lossless
or repeated poles, coupled modes, a failed check) are returned for the one-plant path.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.certificate import Tolerances
from nicert.lemma.blocks import first_order_blocks, mode_blocks

__all__ = ["check_lemma_stack", "modal_candidates"]

Array = NDArray[Any]
_BLOCK_RTOL = 1e-6


def _balance(A: Array, B: Array, C: Array, iters: int = 6) -> Array:
    """Diagonal scalings ``t`` (powers of two) balancing ``[[A, B], [C, 0]]`` row/column norms.

    A simultaneous (Jacobi-style) variant of Osborne's iteration, vectorised over the stack;
    only the state part is scaled, as in :meth:`nicert.Plant.scaling`.
    """
    N, n, _ = A.shape
    t = np.ones((N, n))
    absA = np.abs(A)
    absB = np.abs(B).sum(axis=2)
    absC = np.abs(C).sum(axis=1)
    diag = np.abs(np.diagonal(A, axis1=1, axis2=2))
    for _ in range(iters):
        # M_t = T^-1 A T : entry (i, j) scaled by t_j / t_i
        At = absA * t[:, None, :] / t[:, :, None]
        col = At.sum(axis=1) - diag + absC * t
        row = At.sum(axis=2) - diag + absB / t
        f = np.sqrt(np.where((col > 0) & (row > 0), row / np.where(col > 0, col, 1.0), 1.0))
        f = np.exp2(np.round(np.log2(f)))
        if np.all(f == 1.0):
            break
        t = t * f
    return t


def modal_candidates(A: Array, B: Array, C: Array) -> tuple[Array, NDArray[np.bool_],
                                                            NDArray[np.complex128]]:
    """Block-diagonal-in-modal-coordinates candidates ``Y`` for a stack of plants.

    Parameters
    ----------
    A : ndarray, shape (N, n, n)
    B : ndarray, shape (N, n, m)
    C : ndarray, shape (N, m, n)

    Returns
    -------
    Y : ndarray, shape (N, n, n)
        Candidates in the plants' own coordinates (meaningful where ``ok``).
    ok : ndarray of bool, shape (N,)
        Whether the stacked route produced a candidate (still to be checked).
    poles : ndarray of complex, shape (N, n)
        Eigenvalues of each ``A``.
    """
    N, n, _ = A.shape
    t = _balance(A, B, C)
    As = A * t[:, None, :] / t[:, :, None]
    Bs = B / t[:, :, None]
    Cs = C * t[:, None, :]
    alpha = np.sqrt(np.sum(As * As, axis=(1, 2)))
    alpha = np.where(alpha > 0, alpha, 1.0)
    As = As / alpha[:, None, None]
    Bs = Bs / alpha[:, None, None]
    beta = np.sqrt(np.sum(Bs * Bs, axis=(1, 2)))
    gamma = np.sqrt(np.sum(Cs * Cs, axis=(1, 2)))
    beta = np.where(beta > 0, beta, 1.0)
    gamma = np.where(gamma > 0, gamma, 1.0)
    Bs = Bs / beta[:, None, None]
    Cs = Cs / gamma[:, None, None]
    lam, V = np.linalg.eig(As)
    poles = lam * alpha[:, None]
    ok = np.ones(N, dtype=bool)
    absl = np.abs(lam)
    lmax = absl.max(axis=1)
    # stable, away from the axis and the origin (others go to the one-plant path)
    ok &= np.all(lam.real < -1e-9 * absl, axis=1) & np.all(absl > 1e-13 * lmax[:, None], axis=1)
    # LAPACK order: conjugate pairs adjacent, positive imaginary part first
    upper = lam.imag > 0
    real = lam.imag == 0
    # build T: the column of a real eigenvalue is its vector; a pair gives [Re v, Im v]
    T = np.where(real[:, None, :], V.real, 0.0)
    nxt = np.roll(V, -1, axis=2)
    T = np.where(upper[:, None, :], V.real, T)
    pair_second = np.roll(upper, 1, axis=1) & ~real
    T = np.where(pair_second[:, None, :], np.roll(V, 1, axis=2).imag, T)
    del nxt
    valid = np.all(real | upper | pair_second, axis=1)
    ok &= valid
    det_ok = np.abs(np.linalg.det(T)) > 0
    ok &= det_ok
    T = np.where(ok[:, None, None], T, np.eye(n))
    Ti = np.linalg.inv(T)
    Bm = Ti @ Bs
    Cm = Cs @ T
    # per-block scaling ||B_k|| / ||C_k|| = |lambda_k|; a pair's two columns share a scale
    nb2 = np.sum(Bm * Bm, axis=2)
    nc2 = np.sum(Cm * Cm, axis=1)
    nb2 = nb2 + np.where(upper, np.roll(nb2, -1, axis=1), 0.0) + np.where(
        pair_second, np.roll(nb2, 1, axis=1), 0.0)
    nc2 = nc2 + np.where(upper, np.roll(nc2, -1, axis=1), 0.0) + np.where(
        pair_second, np.roll(nc2, 1, axis=1), 0.0)
    nti2 = np.sum(Ti * Ti, axis=2)
    nt2 = np.sum(T * T, axis=1)
    nB = np.sqrt(np.sum(Bs * Bs, axis=(1, 2)))
    nC = np.sqrt(np.sum(Cs * Cs, axis=(1, 2)))
    # PBH (distinct eigenvalues are required for it to prove minimality)
    ok &= np.all(np.sqrt(nb2) > 1e-10 * np.sqrt(nti2) * nB[:, None], axis=1)
    ok &= np.all(np.sqrt(nc2) > 1e-10 * np.sqrt(nt2) * nC[:, None], axis=1)
    srt = np.sort_complex(lam)
    if n > 1:
        ok &= np.all(np.abs(np.diff(srt, axis=1)) > 1e-8 * lmax[:, None], axis=1)
    s = np.sqrt(np.sqrt(nb2) / (np.sqrt(nc2) * np.maximum(absl, 1e-300) + 1e-300))
    s = np.where(ok[:, None], s, 1.0)
    T = T * s[:, None, :]
    Ti = Ti / s[:, :, None]
    cond = np.abs(T).sum(axis=1).max(axis=1) * np.abs(Ti).sum(axis=1).max(axis=1)
    ok &= np.isfinite(cond) & (cond < 1e10)
    Am = Ti @ As @ T
    Bm = Ti @ Bs
    Cm = Cs @ T
    bz = -np.linalg.solve(np.where(ok[:, None, None], Am, np.eye(n)), Bm)
    Yz = np.zeros((N, n, n))
    # first-order blocks
    pr, pc = np.nonzero(real & ok[:, None])
    if pr.size:
        y, good = first_order_blocks(Am[pr, pc, pc], Cm[pr, :, pc], bz[pr, pc, :],
                                     rtol=_BLOCK_RTOL)
        Yz[pr, pc, pc] = y
        bad = np.zeros(N, dtype=bool)
        np.logical_or.at(bad, pr[~good], True)
        ok &= ~bad
    qr_, qc = np.nonzero(upper & ok[:, None])
    if qr_.size:
        i0, i1 = qc, qc + 1
        Ak = np.stack([np.stack([Am[qr_, i0, i0], Am[qr_, i0, i1]], axis=1),
                       np.stack([Am[qr_, i1, i0], Am[qr_, i1, i1]], axis=1)], axis=1)
        Ck = np.stack([Cm[qr_, :, i0], Cm[qr_, :, i1]], axis=2)
        bk = np.stack([bz[qr_, i0, :], bz[qr_, i1, :]], axis=1)
        Yk, good, _inf = mode_blocks(Ak, Ck, bk, rtol=_BLOCK_RTOL)
        Yz[qr_, i0, i0] = Yk[:, 0, 0]
        Yz[qr_, i0, i1] = Yk[:, 0, 1]
        Yz[qr_, i1, i0] = Yk[:, 1, 0]
        Yz[qr_, i1, i1] = Yk[:, 1, 1]
        bad = np.zeros(N, dtype=bool)
        np.logical_or.at(bad, qr_[~good], True)
        ok &= ~bad
    Ys = T @ Yz @ np.swapaxes(T, 1, 2)
    # unscale: Y = (beta / gamma) T_bal Ys T_bal^T
    Y = (beta / gamma)[:, None, None] * (t[:, :, None] * Ys * t[:, None, :])
    Y = 0.5 * (Y + np.swapaxes(Y, 1, 2))
    ok &= np.all(np.isfinite(Y.reshape(N, -1)), axis=1)
    return Y, ok, poles


def check_lemma_stack(A: Array, B: Array, C: Array, D: Array, Y: Array,
                      tol: Tolerances | None = None) -> tuple[NDArray[np.bool_],
                                                              dict[str, Array],
                                                              dict[str, Array]]:
    """The checks of :func:`nicert.check_lemma`, evaluated on a stack of plants.

    Parameters
    ----------
    A, B, C, D : ndarray, shapes (N, n, n), (N, n, m), (N, m, n), (N, m, m)
    Y : ndarray, shape (N, n, n)
    tol : Tolerances, optional

    Returns
    -------
    passed : ndarray of bool, shape (N,)
    margins : dict of ndarray, shape (N,)
        ``y_min_eig``, ``lyapunov_max_eig``, ``a_rcond`` (here the exact reciprocal 1-norm
        condition number, which the one-plant check estimates with LAPACK).
    residuals : dict of ndarray, shape (N,)
        ``equality``, ``symmetry_Y``, ``symmetry_D``.
    """
    tol = tol or Tolerances()
    n = A.shape[1]
    eps = float(np.finfo(float).eps)
    Yt = np.swapaxes(Y, 1, 2)
    ny = np.sqrt(np.sum(Y * Y, axis=(1, 2)))
    asym = np.sqrt(np.sum((Y - Yt) ** 2, axis=(1, 2))) / np.maximum(ny, 1e-300)
    Ys = 0.5 * (Y + Yt)
    d = np.diagonal(Ys, axis1=1, axis2=2)
    dpos = np.all(d > 0, axis=1)
    s = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
    Yn = s[:, :, None] * Ys * s[:, None, :]
    Yn = 0.5 * (Yn + np.swapaxes(Yn, 1, 2))
    An = s[:, :, None] * A / s[:, None, :]
    Bn = s[:, :, None] * B
    Cn = C / s[:, None, :]
    absA = np.abs(An)
    nA = np.sqrt(absA.sum(axis=1).max(axis=1) * absA.sum(axis=2).max(axis=1))
    ev_y = np.linalg.eigvalsh(Yn)
    nY = np.maximum(np.max(np.abs(ev_y), axis=1), 1e-300)
    ymin = ev_y[:, 0] / nY
    Ln = An @ Yn
    Ln = Ln + np.swapaxes(Ln, 1, 2)
    lmax = np.linalg.eigvalsh(Ln)[:, -1] / np.maximum(nA * nY, 1e-300)
    R = Bn + An @ Yn @ np.swapaxes(Cn, 1, 2)
    denom = np.sqrt(np.sum(Bn * Bn, axis=(1, 2))) + nA * nY * np.sqrt(
        np.sum(Cn * Cn, axis=(1, 2)))
    eq = np.sqrt(np.sum(R * R, axis=(1, 2))) / np.maximum(denom, 1e-300)
    # exact reciprocal 1-norm condition number (what LAPACK's gecon estimates)
    Ainv = np.linalg.inv(np.where(np.isfinite(An), An, 0.0))
    arc = 1.0 / (np.abs(An).sum(axis=1).max(axis=1) * np.abs(Ainv).sum(axis=1).max(axis=1))
    Dt = np.swapaxes(D, 1, 2)
    CYC = Cn @ Yn @ np.swapaxes(Cn, 1, 2)
    dscale = np.maximum(np.maximum(np.sqrt(np.sum(D * D, axis=(1, 2))),
                                   np.sqrt(np.sum(CYC * CYC, axis=(1, 2)))), 1e-300)
    dasym = np.sqrt(np.sum((D - Dt) ** 2, axis=(1, 2))) / dscale
    pd_tol = max(tol.pd, 20 * n * eps)
    # decide with a small safety factor so that the one-plant check agrees on every pass
    passed = (dpos & (asym <= 1e-12) & (ymin > 2 * pd_tol) & (lmax <= 0.5 * tol.psd)
              & (eq <= 0.5 * tol.equality) & (arc > 100 * n * eps)
              & (dasym <= 0.5 * tol.symmetry))
    margins = {"y_min_eig": ymin, "lyapunov_max_eig": lmax, "a_rcond": arc}
    residuals = {"equality": eq, "symmetry_Y": asym, "symmetry_D": dasym}
    return passed, margins, residuals
