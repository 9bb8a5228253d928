"""Real modal coordinates with per-mode scaling, and the block-diagonal (structured) route.

A sum of modes with PSD residues, ``G(s) = sum_k R_k / (s^2 + 2 zeta_k w_k s + w_k^2) + ...``,
has a block-diagonal NI-lemma matrix in modal coordinates (``blkdiag(K^-1, M^-1)`` in
physical coordinates). :func:`modal_form` computes real modal coordinates
``x = T z`` with 1x1 blocks for real poles and 2x2 blocks ``[[s, w], [-w, s]]`` for complex
pairs, and scales each block so that ``||B_k|| / ||C_k|| = |lambda_k|``, which makes the
block of ``Y`` of order one for every mode, whatever the spread of frequencies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ModalForm", "modal_form", "modal_forms"]

Array = NDArray[Any]


class ModalFailure(ValueError):
    """The modal form is unavailable (defective or ill-conditioned eigenvectors)."""


@dataclass(frozen=True)
class ModalForm:
    """A realization in scaled real modal coordinates.

    Attributes
    ----------
    T : ndarray, shape (n, n)
        ``x = T z``; ``Am = T^{-1} A T``.
    Am, Bm, Cm : ndarray
        The modal realization (``Am`` block diagonal up to rounding).
    blocks : tuple of (int, int)
        ``(start, size)`` of each block, lossless blocks first.
    n_lossless : int
        Number of states in imaginary-axis blocks (the first ones).
    cond : float
        Condition number of ``T`` (after scaling).
    eigenvalues : ndarray of complex, shape (n,)
        Eigenvalues of ``A``.
    minimal : bool or None
        PBH test in modal coordinates: True when the eigenvalues are distinct and every mode
        is controllable and observable; None when eigenvalues repeat (undecided here).
    """

    T: Array
    Am: Array
    Bm: Array
    Cm: Array
    blocks: tuple[tuple[int, int], ...]
    n_lossless: int
    cond: float
    eigenvalues: NDArray[np.complex128]
    minimal: bool | None


def modal_form(A: Array, B: Array, C: Array, *, axis_rtol: float = 1e-9,
               max_cond: float = 1e10, eigen: tuple[NDArray[np.complex128],
                                                    NDArray[np.complex128]] | None = None
               ) -> ModalForm:
    """Real modal coordinates with per-block scaling (:func:`modal_forms` of one plant).

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    C : ndarray, shape (m, n)
    axis_rtol : float
        Eigenvalues with ``|Re| <= axis_rtol |lambda|`` are lossless (imaginary axis).
    max_cond : float
        Largest accepted condition number of the eigenvector matrix.
    eigen : (ndarray, ndarray), optional
        ``numpy.linalg.eig(A)`` when the caller already has it.

    Returns
    -------
    ModalForm

    Raises
    ------
    ModalFailure
        If the eigenvectors are too ill-conditioned or a mode is not controllable or not
        observable.
    """
    lam, V = np.linalg.eig(A) if eigen is None else eigen
    (out,) = modal_forms(np.asarray(A)[None], np.asarray(B)[None], np.asarray(C)[None],
                         (np.asarray(lam)[None], np.asarray(V)[None]),
                         axis_rtol=axis_rtol, max_cond=max_cond)
    if isinstance(out, ModalFailure):
        raise out
    return out


def modal_forms(A: Array, B: Array, C: Array,
                eigen: tuple[NDArray[np.complex128], NDArray[np.complex128]], *,
                axis_rtol: float = 1e-9, max_cond: float = 1e10
                ) -> list[ModalForm | ModalFailure]:
    """:func:`modal_form` of a stack of realizations of one size, as arrays.

    Every step is a batched LAPACK call or an array expression over the leading stack axis;
    no quantity of one member depends on another (a member whose stacked inverse fails is
    inverted alone), so a member's form is the same in any stack.

    Parameters
    ----------
    A : ndarray, shape (K, n, n)
    B : ndarray, shape (K, n, m)
    C : ndarray, shape (K, m, n)
    eigen : (ndarray, ndarray)
        ``numpy.linalg.eig(A)`` of the stack: eigenvalues ``(K, n)``, eigenvectors
        ``(K, n, n)``.
    axis_rtol, max_cond : float
        As in :func:`modal_form`.

    Returns
    -------
    list of ModalForm or ModalFailure
        One per member: its form, or the failure :func:`modal_form` would raise. The
        eigenvalues must be as LAPACK returns them (each complex pair adjacent, exact
        conjugates, the upper one first); a member whose are not fails ("eigenvalues are
        not in conjugate pairs").
    """
    lam, Vc = eigen
    K, n = lam.shape
    if K == 0:
        return []
    out: list[ModalForm | ModalFailure | None] = [None] * K
    failed = np.zeros(K, dtype=bool)

    def fail(mask: NDArray[np.bool_], why: Any) -> None:
        if mask.any():
            new = mask & ~failed
            for k in np.nonzero(new)[0]:
                out[k] = ModalFailure(why if isinstance(why, str) else why(k))
            failed[:] |= new

    rk = np.arange(K)[:, None]
    ar = np.arange(n)
    with np.errstate(all="ignore"):
        # LAPACK (dgeev) returns real eigenvalues with an exactly zero imaginary part and
        # complex conjugate pairs next to each other, the one with positive imaginary part
        # first (exact conjugates). A block is a real eigenvalue or a pair; its columns of T
        # are the real eigenvector, or the real and imaginary parts of the upper one's.
        im = lam.imag
        real, lower = im == 0, im < 0
        head = np.zeros((K, n), dtype=bool)  # followed by its exact conjugate
        head[:, :-1] = (im[:, :-1] > 0) & (lam[:, 1:] == lam[:, :-1].conj())
        # every position is real, a head or (then) the conjugate after a head
        fail(real.sum(axis=1) + 2 * head.sum(axis=1) != n,
             "eigenvalues are not in conjugate pairs")
        cplx = ~real
        part = np.where(lower, ar - 1, ar)  # the block's first eigenvalue
        mags = np.abs(lam)  # equal for the two of a pair (exact conjugates)
        scale = np.maximum(mags.max(axis=1), 1e-300)
        # a real pole on the axis is at the origin: not modal
        loss = cplx & (np.abs(lam.real) <= axis_rtol * mags)
        # column order: lossless blocks first, then by |lambda|; ties: real poles before
        # pairs, each in LAPACK's order (the stable sort of the real poles followed by the
        # pairs); within a pair the real part first
        perm = np.lexsort((lower, part, cplx, mags, ~loss), axis=-1)
        first = ~lower[rk, perm]  # the column starts a block
        two = cplx[rk, perm] & first  # ... of two columns
        c_mag, c_loss = mags[rk, perm], loss[rk, perm]
        Vg = Vc[rk, :, part[rk, perm]]  # (K, column, row): the block's first eigenvector
        T0 = np.ascontiguousarray(np.where(first[:, :, None], Vg.real, Vg.imag).transpose(
            0, 2, 1))
        singular = np.zeros(K, dtype=bool)
        try:
            Ti0 = np.linalg.inv(T0)
        except np.linalg.LinAlgError:  # one member fails the stack: invert each alone
            Ti0 = np.zeros((K, n, n))
            for k in range(K):
                try:
                    Ti0[k] = np.linalg.inv(T0[k:k + 1])[0]
                except np.linalg.LinAlgError:
                    singular[k] = True
        fail(singular, "eigenvector matrix is singular (defective A)")
        Bm, Cm = Ti0 @ B, C @ T0
        # per-block norms of the rows of Bm and Ti0, the columns of Cm and T0: a block's
        # squares summed in order (as bincount would), then its value on both its columns
        w = np.array([(Bm * Bm).sum(axis=2), (Cm * Cm).sum(axis=1),
                      (Ti0 * Ti0).sum(axis=2), (T0 * T0).sum(axis=1)])  # (4, K, n)
        w[:, :, :-1] += np.where(two[:, :-1], w[:, :, 1:], 0.0)  # first columns
        w[:, :, 1:] = np.where(first[:, 1:], w[:, :, 1:], w[:, :, :-1])  # second ones
        nb, nc, nti, nt = np.sqrt(w)
        nB = np.sqrt((B * B).sum(axis=(1, 2)))[:, None]
        nC = np.sqrt((C * C).sum(axis=(1, 2)))[:, None]
        # PBH in modal coordinates: mode k is controllable iff its rows of T^-1 B are nonzero
        pbh = ((nb > 1e-10 * nti * nB) & (nc > 1e-10 * nt * nC)).all(axis=1)
        fail(((nb <= 1e-300) | (nc <= 1e-300)).any(axis=1),
             "a mode is not controllable or not observable")
        # per-block scaling:  ||B_k|| / ||C_k|| = |lambda_k|
        s = np.sqrt(nb / (nc * np.maximum(c_mag, 1e-300)))
        T = T0 * s[:, None, :]
        Ti = Ti0 / s[:, :, None]
        cond = np.abs(T).sum(axis=1).max(axis=1) * np.abs(Ti).sum(axis=1).max(axis=1)  # 1-norm
        fail(~np.isfinite(cond) | (cond > max_cond),
             lambda k: f"modal coordinates are ill-conditioned (cond {cond[k]:.2e})")
        Am = Ti @ A @ T
        Bm, Cm = Ti @ B, C @ T
        n_loss = c_loss.sum(axis=1)
        if n > 1:
            gaps = np.abs(np.diff(np.sort(lam, axis=1), axis=1))  # as sort_complex
            distinct = (gaps > 1e-8 * scale[:, None]).all(axis=1)
        else:
            distinct = np.ones(K, dtype=bool)
    for k in np.nonzero(~failed)[0].tolist():
        starts = np.nonzero(first[k])[0]
        # repeated eigenvalues: PBH per block is not enough (several blocks share a pole)
        minimal: bool | None = bool(pbh[k]) if (distinct[k] or not pbh[k]) else None
        out[k] = ModalForm(T=T[k], Am=Am[k], Bm=Bm[k], Cm=Cm[k],
                           blocks=tuple(zip(starts.tolist(), (1 + two[k, starts]).tolist(),
                                            strict=True)),
                           n_lossless=int(n_loss[k]), cond=float(cond[k]),
                           eigenvalues=lam[k], minimal=minimal)
    done = [o for o in out if o is not None]
    if len(done) != K:  # pragma: no cover - every member is failed or formed above
        raise AssertionError("modal_forms: a member without an answer")
    return done
