"""The modal route on stacks of same-size plants.

For many small plants the cost of :func:`nicert.certify` is Python overhead, not arithmetic.
:func:`modal_candidates` runs the whole *modal* route — diagonal balancing, eigenvalues,
scaled real modal coordinates, the closed-form mode blocks of :mod:`nicert.lemma.blocks` —
on ``(N, n, n)`` arrays at once. Its candidates, like every route's, are judged only by the
trusted checker :func:`nicert.check.check_lemma`, one plant at a time.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.lemma.blocks import first_order_blocks, mode_blocks
from nicert.lemma.riccati import THETAS

__all__ = ["coupled_candidates", "modal_candidates"]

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


def modal_candidates(A: Array, B: Array, C: Array, *, coupled: bool = True,
                     t: Array | None = None,
                     eigen: tuple[Array, Array] | None = None
                     ) -> tuple[Array, NDArray[np.bool_], NDArray[np.complex128],
                                NDArray[np.bool_]]:
    """Modal-coordinate candidates ``Y`` for a stack of plants.

    Block-diagonal ``Y`` (closed form per mode) where every mode is NI on its own; with
    ``coupled``, the coupled Riccati candidate (:func:`coupled_candidates`) for the others.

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
    riccati : ndarray of bool, shape (N,)
        Whether the candidate is the coupled (Riccati) one.
    coupled : bool
        Also try the coupled route on plants whose modes are not NI one by one.
    t : ndarray, shape (N, n), optional
        Diagonal state scalings to use instead of this module's balancing (e.g. those of
        :meth:`nicert.Plant.scaling`).
    eigen : (ndarray, ndarray), shapes (N, n) and (N, n, n), optional
        Eigenvalues and eigenvectors of the balanced, normalised ``A`` (``A_t / ||A_t||_F``),
        when the caller already has them.
    """
    N, n, _ = A.shape
    if t is None:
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
    lam, V = np.linalg.eig(As) if eigen is None else eigen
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
    T = np.where(upper[:, None, :], V.real, T)
    pair_second = np.roll(upper, 1, axis=1) & ~real
    T = np.where(pair_second[:, None, :], np.roll(V, 1, axis=2).imag, T)
    valid = np.all(real | upper | pair_second, axis=1)
    ok &= valid
    # slogdet, not det: |det T| of an n ~ 400 basis underflows to 0 (log10 |det| ~ -400)
    sign_T, logdet_T = np.linalg.slogdet(T)
    ok &= (sign_T != 0) & np.isfinite(logdet_T)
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
    modal_ok = ok.copy()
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
    riccati = np.zeros(N, dtype=bool)
    todo = np.nonzero(modal_ok & ~ok)[0] if coupled else np.zeros(0, dtype=int)
    if todo.size:
        Yc, okc = coupled_candidates(Am[todo], Cm[todo], bz[todo])
        Yz[todo] = Yc
        ok[todo] = okc
        riccati[todo] = okc
    Ys = T @ Yz @ np.swapaxes(T, 1, 2)
    # unscale: Y = (beta / gamma) T_bal Ys T_bal^T
    Y = (beta / gamma)[:, None, None] * (t[:, :, None] * Ys * t[:, None, :])
    Y = 0.5 * (Y + np.swapaxes(Y, 1, 2))
    ok &= np.all(np.isfinite(Y.reshape(N, -1)), axis=1)
    return Y, ok, poles, riccati & ok


def _T(X: Array) -> Array:
    return np.swapaxes(X, 1, 2)


def _sym(X: Array) -> Array:
    return 0.5 * (X + _T(X))


def _fro(X: Array) -> Array:
    return np.sqrt(np.sum(X * X, axis=(1, 2)))


def coupled_candidates(A: Array, C: Array, b: Array, *, rtol: float = _BLOCK_RTOL
                       ) -> tuple[Array, NDArray[np.bool_]]:
    """The *modal-riccati* route of :mod:`nicert.lemma.routes`, vectorised over plants.

    The structure algorithm of :func:`nicert.lemma.structure.reduce_problem` is run for the
    two patterns that cover almost all plants: the known block ``M`` of ``A Y + Y A^T`` on
    ``range C^T`` is negative definite (stop at once), or it vanishes (relative degree two:
    add ``A^T C^T`` with ``Y A^T C^T = B``, after which the new block must be negative
    definite). The remaining Riccati inequality is solved by the midpoint of its extremal
    solutions, from one batched eigen-decomposition of the Hamiltonians. Plants that fit
    neither pattern, or whose Hamiltonian has eigenvalues on the axis, are reported not ok.

    Parameters
    ----------
    A : ndarray, shape (N, n, n)
        Modal-coordinate state matrices (stable).
    C : ndarray, shape (N, m, n)
    b : ndarray, shape (N, n, m)
        ``-A^{-1} B``.
    rtol : float
        Relative tolerance for the face test.

    Returns
    -------
    Y : ndarray, shape (N, n, n)
    ok : ndarray of bool, shape (N,)
    """
    N, n, _ = A.shape
    m = C.shape[1]
    Y = np.zeros((N, n, n))
    ok = np.zeros(N, dtype=bool)
    if 2 * m > n:
        return Y, ok
    Q, R = np.linalg.qr(_T(C))  # C^T = Q R
    rd = np.abs(np.diagonal(R, axis1=1, axis2=2))
    full = np.all(rd > 1e-10 * rd.max(axis=1, keepdims=True), axis=1)
    Rs = np.where(full[:, None, None], R, np.eye(m))
    Phi0 = _T(np.linalg.solve(_T(Rs), _T(b)))  # Y Q = b R^-1
    scale = np.sqrt(np.sum(A * A, axis=(1, 2))) * np.maximum(_fro(Phi0), 1e-300)
    M0 = _sym(2.0 * (_T(Q) @ A @ Phi0))
    ev0 = np.linalg.eigvalsh(M0)
    regular = full & (ev0[:, -1] < -rtol * scale)
    face = full & (np.max(np.abs(ev0), axis=1) <= rtol * scale)
    for mask, two in ((regular, False), (face, True)):
        idx = np.nonzero(mask)[0]
        if idx.size == 0:
            continue
        Ai, Qi, Pi = A[idx], Q[idx], Phi0[idx]
        if two:
            D = _T(Ai) @ Qi
            rhs = -(Ai @ Pi)
            inside = _T(Qi) @ D
            rhs = rhs - Pi @ inside
            Dp = D - Qi @ inside
            Q1, R1 = np.linalg.qr(Dp)
            r1 = np.abs(np.diagonal(R1, axis1=1, axis2=2))
            good = np.all(r1 > 1e-6 * _fro(D)[:, None], axis=1)
            R1 = np.where(good[:, None, None], R1, np.eye(m))
            P1 = _T(np.linalg.solve(_T(R1), _T(rhs)))
            V = np.concatenate([Qi, Q1], axis=2)
            Ph = np.concatenate([Pi, P1], axis=2)
        else:
            good = np.ones(idx.size, dtype=bool)
            V, Ph = Qi, Pi
        Yi, oki = _riccati_stack(Ai, V, Ph, m, rtol)
        Y[idx] = Yi
        ok[idx] = oki & good
    return Y, ok


def _riccati_stack(A: Array, V: Array, Phi: Array, r: int, rtol: float
                   ) -> tuple[Array, NDArray[np.bool_]]:
    """Central Riccati solution for stacked reductions ``Y V = Phi`` (see riccati.py)."""
    N, n, k = V.shape
    p = n - k
    S11 = _sym(_T(V) @ Phi)
    M = _sym(2.0 * (_T(V) @ A @ Phi))
    lam, Ev = np.linalg.eigh(M)
    mscale = np.maximum(np.max(np.abs(lam), axis=1), 1e-300)
    # exactly r negative eigenvalues, the rest a forced face
    ok = (lam[:, r - 1] < -rtol * mscale) if r <= k else np.zeros(N, dtype=bool)
    if k > r:
        ok &= np.max(np.abs(lam[:, r:]), axis=1) <= 1e-3 * mscale
    Qf, _ = np.linalg.qr(V, mode="complete")
    U = Qf[:, :, k:]
    Y21 = _T(U) @ Phi
    Y0 = V @ S11 @ _T(V) + U @ Y21 @ _T(V) + V @ _T(Y21) @ _T(U)
    Y0 = _sym(Y0)
    if p == 0:
        return Y0, ok
    Y12 = _T(Y21)
    AV, AU = A @ V, A @ U
    A11, A12 = _T(V) @ AV, _T(V) @ AU
    A21, A22 = _T(U) @ AV, _T(U) @ AU
    E = A11 @ Y12 + S11 @ _T(A21) + Y12 @ _T(A22)
    F = _sym(2.0 * (A21 @ Y12))
    neg = np.where(ok[:, None], lam[:, :r], -1.0)
    Rs = Ev[:, :, :r] / np.sqrt(-neg)[:, None, :]
    RE = _T(Rs) @ E
    RA = _T(Rs) @ A12
    Abar = A22 + _T(RE) @ RA
    Qm = _sym(F + _T(RE) @ RE)
    G = _sym(_T(RA) @ RA)
    c = 1.0 / np.maximum(np.linalg.norm(G, ord=2, axis=(1, 2)), 1e-300)
    H = np.concatenate([np.concatenate([_T(Abar), c[:, None, None] * G], axis=2),
                        np.concatenate([-Qm / c[:, None, None], -Abar], axis=2)], axis=1)
    H = np.where(ok[:, None, None], H, np.diag(np.r_[-np.ones(p), np.ones(p)]))
    hl, hv = np.linalg.eig(H)
    order = np.argsort(hl.real, axis=1)
    hl = np.take_along_axis(hl, order, axis=1)
    hv = np.take_along_axis(hv, order[:, None, :], axis=2)
    hs = np.maximum(np.max(np.abs(hl), axis=1), 1e-300)
    ok &= (hl[:, p - 1].real < -1e-10 * hs) & (hl[:, p].real > 1e-10 * hs)
    Zs = []
    for cols in (slice(0, p), slice(p, 2 * p)):
        U1, U2 = hv[:, :p, cols], hv[:, p:, cols]
        sign_U, logdet_U = np.linalg.slogdet(U1)
        det_ok = (sign_U != 0) & np.isfinite(logdet_U)
        ok &= det_ok
        U1 = np.where(det_ok[:, None, None], U1, np.eye(p))
        Zc = _T(np.linalg.solve(_T(U1), _T(U2)))
        zr = np.sqrt(np.sum(np.abs(Zc.real) ** 2, axis=(1, 2)))
        zi = np.sqrt(np.sum(np.abs(Zc.imag) ** 2, axis=(1, 2)))
        ok &= zi <= 1e-6 * np.maximum(zr, 1e-300)
        Zs.append(Zc.real)
    za, zb = _sym(Zs[0]) * c[:, None, None], _sym(Zs[1]) * c[:, None, None]
    swap = np.trace(za, axis1=1, axis2=2) > np.trace(zb, axis1=1, axis2=2)
    zmin = np.where(swap[:, None, None], zb, za)
    zmax = np.where(swap[:, None, None], za, zb)
    # the best-conditioned Y among the points THETAS between the extremal solutions
    best = np.full(N, -np.inf)
    Yz = Y0.copy()
    for th in THETAS:
        Yt = _sym(Y0 + U @ (zmin + th * (zmax - zmin)) @ _T(U))
        d = np.sqrt(np.abs(np.diagonal(Yt, axis1=1, axis2=2))) + 1e-300
        ev = np.linalg.eigvalsh(np.where(ok[:, None, None], Yt / d[:, :, None] / d[:, None, :],
                                         np.eye(n)))
        score = ev[:, 0] / np.maximum(ev[:, -1], 1e-300)
        take = score > best
        Yz = np.where(take[:, None, None], Yt, Yz)
        best = np.maximum(best, score)
    ok &= np.all(np.isfinite(Yz.reshape(N, -1)), axis=1)
    return Yz, ok
