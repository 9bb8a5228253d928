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

import numpy as np
from numpy.typing import NDArray

__all__ = ["ModalForm", "modal_form"]

Array = NDArray[np.float64]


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
    """

    T: Array
    Am: Array
    Bm: Array
    Cm: Array
    blocks: tuple[tuple[int, int], ...]
    n_lossless: int
    cond: float


def modal_form(A: Array, B: Array, C: Array, *, axis_rtol: float = 1e-9,
               max_cond: float = 1e10) -> ModalForm:
    """Real modal coordinates with per-block scaling.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    C : ndarray, shape (m, n)
    axis_rtol : float
        Eigenvalues with ``|Re| <= axis_rtol |lambda|`` are lossless (imaginary axis).
    max_cond : float
        Largest accepted condition number of the eigenvector matrix.

    Raises
    ------
    ModalFailure
        If the eigenvectors are too ill-conditioned or a mode is not controllable or not
        observable.
    """
    n = A.shape[0]
    lam, Vc = np.linalg.eig(A)
    order = np.argsort(np.abs(lam.imag) + 0.0)  # stable ordering helper
    lam, Vc = lam[order], Vc[:, order]
    scale = max(float(np.max(np.abs(lam))), 1e-300)
    used = np.zeros(n, dtype=bool)
    cols: list[Array] = []
    kinds: list[tuple[int, bool, float]] = []  # (size, lossless, |lambda|)
    for i in range(n):
        if used[i]:
            continue
        li = lam[i]
        if abs(li.imag) <= 1e-12 * scale + 1e-10 * abs(li):
            used[i] = True
            cols.append(np.real(Vc[:, i]).reshape(n, 1))
            kinds.append((1, abs(li.real) <= axis_rtol * abs(li), abs(li)))
            continue
        # find the conjugate partner
        cand = np.where(~used)[0]
        cand = cand[cand != i]
        j = int(cand[np.argmin(np.abs(lam[cand] - np.conj(li)))])
        used[i] = used[j] = True
        k = i if li.imag > 0 else j
        v = Vc[:, k]
        cols.append(np.column_stack([v.real, v.imag]))
        kinds.append((2, abs(lam[k].real) <= axis_rtol * abs(lam[k]), abs(lam[k])))
    # lossless blocks first
    idx = sorted(range(len(cols)), key=lambda q: (not kinds[q][1], kinds[q][2]))
    cols = [cols[q] for q in idx]
    kinds = [kinds[q] for q in idx]
    T = np.hstack(cols)
    try:
        Ti = np.linalg.inv(T)
    except np.linalg.LinAlgError:
        raise ModalFailure("eigenvector matrix is singular (defective A)") from None
    Bm, Cm = Ti @ B, C @ T
    # per-block scaling:  ||B_k|| / ||C_k|| = |lambda_k|
    s = np.ones(n)
    blocks = []
    start = 0
    for size, _loss, mag in kinds:
        sl = slice(start, start + size)
        nb = float(np.linalg.norm(Bm[sl]))
        nc = float(np.linalg.norm(Cm[:, sl]))
        if nb <= 1e-13 * max(float(np.linalg.norm(Bm)), 1e-300) or nc <= 1e-13 * max(
                float(np.linalg.norm(Cm)), 1e-300):
            raise ModalFailure("a mode is not controllable or not observable")
        s[sl] = np.sqrt(nb / (nc * max(mag, 1e-300)))
        blocks.append((start, size))
        start += size
    T = T * s[None, :]
    Ti = Ti / s[:, None]
    cond = float(np.linalg.norm(T, 2) * np.linalg.norm(Ti, 2))
    if not np.isfinite(cond) or cond > max_cond:
        raise ModalFailure(f"modal coordinates are ill-conditioned (cond {cond:.2e})")
    Am = Ti @ A @ T
    n_loss = sum(size for size, loss, _ in kinds if loss)
    return ModalForm(T=T, Am=Am, Bm=Ti @ B, Cm=C @ T, blocks=tuple(blocks), n_lossless=n_loss,
                     cond=cond)
