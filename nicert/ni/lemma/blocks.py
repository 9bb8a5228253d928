"""Closed-form NI-lemma blocks for single modes, vectorised over all modes of a plant.

For a mode in real modal coordinates (2x2 block ``A_k``, outputs ``C_k`` of shape ``(m, 2)``,
``b_k = -A_k^{-1} B_k``) the lemma ``Y_k C_k^T = b_k``, ``A_k Y_k + Y_k A_k^T <= 0`` is solved
in closed form:

* ``rank C_k = 2``: ``Y_k = b_k (C_k^T)^+`` is the only candidate;
* ``rank C_k = 1`` (every SISO mode): with ``C_k^T = u sigma w^T`` the known part is
  ``Y_k u = phi = b_k w / sigma`` and one scalar ``z = u_perp^T Y_k u_perp`` is free. In the
  basis ``[u, u_perp]`` the Lyapunov matrix is ``[[M, p + q z], [p + q z, r + s z]]`` with a
  fixed ``M``. If ``M = 0`` (relative degree two: a forced face) the off-diagonal must vanish,
  ``z = -p / q``; otherwise ``z`` maximises the determinant, ``z = (M s - 2 p q) / (2 q^2)``,
  the most interior point. An ``M`` positive beyond the rounding slack (the modal data of a
  weak mode) is moved exactly onto the face by the smallest change of ``b_k``, within a
  caller's reach.

First-order blocks have ``y_k = b_k . C_k / |C_k|^2``. Blocks the formulas do not cover are
reported back for the general per-block solver.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["first_order_blocks", "mode_blocks"]

Array = NDArray[Any]

#: A slightly positive ``M`` (up to this fraction of the block's scale) is taken as the forced
#: face ``M = 0``: modal data of ill-conditioned plants carry rounding far above ``eps``, and
#: the assembled ``Y`` is verified independently, so this can cost a fall-through, never a
#: wrong certificate.
_FACE_SLACK = 1e-3


def first_order_blocks(a: Array, C: Array, b: Array, *, rtol: float = 1e-6
                       ) -> tuple[Array, NDArray[np.bool_]]:
    """Closed-form ``y_k`` for 1x1 blocks.

    Parameters
    ----------
    a : ndarray, shape (K,)
        The real poles (negative).
    C : ndarray, shape (K, m)
        Output columns of the blocks.
    b : ndarray, shape (K, m)
        Rows of ``-A^{-1} B`` of the blocks.
    rtol : float
        Relative consistency tolerance of ``y_k C_k = b_k``.

    Returns
    -------
    y : ndarray, shape (K,)
    ok : ndarray of bool, shape (K,)
        Whether the block's equations are consistent with ``y_k > 0`` and ``a_k < 0``.
    """
    cc = np.einsum("km,km->k", C, C)
    y = np.einsum("km,km->k", b, C) / np.where(cc > 0, cc, 1.0)
    res = np.linalg.norm(y[:, None] * C - b, axis=1)
    ok = (cc > 0) & (y > 0) & (a < 0) & (res <= rtol * np.linalg.norm(b, axis=1) + 1e-300)
    return y, ok


def mode_blocks(A: Array, C: Array, b: Array, *, rtol: float = 1e-6, reach: float | Array = 0.0
                ) -> tuple[Array, NDArray[np.bool_], NDArray[np.bool_]]:
    """Closed-form ``Y_k`` for 2x2 mode blocks.

    Parameters
    ----------
    A : ndarray, shape (K, 2, 2)
        Mode blocks (complex pole pairs in the open left half plane).
    C : ndarray, shape (K, m, 2)
        Output matrices of the blocks.
    b : ndarray, shape (K, 2, m)
        Blocks of ``-A^{-1} B``.
    rtol : float
        Relative tolerance for ranks, the forced face ``M = 0`` and consistency.
    reach : float or ndarray of shape (K,)
        Largest relative change of the known part ``phi = Y_k u`` allowed to move a rank-one
        block whose ``M`` is beyond the slack exactly onto its face ``M = 0`` (see
        :func:`_onto_face`), one for all blocks or one per block; 0 (the default) moves none.

    Returns
    -------
    Y : ndarray, shape (K, 2, 2)
    ok : ndarray of bool, shape (K,)
        Whether the block was solved (symmetric known part, consistent, ``L_k <= 0`` to
        ``rtol``); the caller solves the others with the general method.
    infeasible : ndarray of bool, shape (K,)
        Blocks whose fixed part ``M`` is positive beyond ``rtol``: the mode alone is not NI
        (its residue has a real part of the wrong sign), so no block-diagonal ``Y`` exists.
    """
    K, m = C.shape[0], C.shape[1]
    if m == 1:
        return _mode_blocks_siso(A, C[:, 0, :], b[:, :, 0], rtol=rtol, reach=reach)
    Ct = np.swapaxes(C, 1, 2)  # (K, 2, m)
    U, s, Vt = np.linalg.svd(Ct, full_matrices=False)
    s1 = s[:, 0]
    rank2 = (s.shape[1] > 1) & (s[:, -1] > rtol * s1) if m > 1 else np.zeros(K, dtype=bool)
    Y = np.zeros((K, 2, 2))
    ok = s1 > 0
    # rank one: Y u = phi
    u = U[:, :, 0]
    w = Vt[:, 0, :]
    phi = np.einsum("kim,km->ki", b, w) / np.where(s1 > 0, s1, 1.0)[:, None]
    # consistency b (I - w w^T) = 0
    resid = b - np.einsum("ki,km->kim", phi * s1[:, None], w)
    bn = np.linalg.norm(b.reshape(K, -1), axis=1) + 1e-300
    cons = np.linalg.norm(resid.reshape(K, -1), axis=1) <= 1e2 * rtol * bn
    up = np.stack([-u[:, 1], u[:, 0]], axis=1)
    P = np.stack([u, up], axis=2)  # (K, 2, 2) columns u, u_perp
    At = np.einsum("kji,kjl,klm->kim", P, A, P)  # P^T A P
    y11 = np.einsum("ki,ki->k", u, phi)
    y12 = np.einsum("ki,ki->k", up, phi)
    a11, a12, a21, a22 = At[:, 0, 0], At[:, 0, 1], At[:, 1, 0], At[:, 1, 1]
    M = 2.0 * (a11 * y11 + a12 * y12)
    lam = np.sqrt(np.abs(A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]))  # |lambda|
    scale = lam * (np.abs(y11) + np.abs(y12)) + 1e-300
    y11, y12, M, proj, beyond = _onto_face(a11, a12, y11, y12, M, scale, reach)
    p = a11 * y12 + y11 * a21 + y12 * a22
    q = a12
    sc = 2.0 * a22
    # M >= 0 up to the rounding of the modal data: a forced face (see _FACE_SLACK)
    face = proj | ((M >= -rtol * scale) & (M <= _FACE_SLACK * scale))
    qsafe = np.where(np.abs(q) > 1e-300, q, 1.0)
    z_face = -p / qsafe
    z_int = (M * sc - 2.0 * p * q) / (2.0 * qsafe**2)
    z = np.where(face, z_face, z_int)
    good_q = np.abs(q) > rtol * lam
    Yt = np.empty((K, 2, 2))
    Yt[:, 0, 0] = y11
    Yt[:, 0, 1] = Yt[:, 1, 0] = y12
    Yt[:, 1, 1] = z
    Y1 = np.einsum("kij,kjl,kml->kim", P, Yt, P)  # P Yt P^T
    ok1 = cons & good_q & (y11 > 0) & (face | (M < 0))
    if np.any(rank2):
        # (C^T)^+ = V diag(1/s) U^T
        pinv = np.einsum("kji,kj,klj->kil", Vt, 1.0 / np.where(s > 0, s, 1.0), U)
        Y2 = b @ pinv
        asym = np.linalg.norm((Y2 - np.swapaxes(Y2, 1, 2)).reshape(K, -1), axis=1)
        Y2 = 0.5 * (Y2 + np.swapaxes(Y2, 1, 2))
        res2 = np.linalg.norm((Y2 @ Ct - b).reshape(K, -1), axis=1)
        yn = np.linalg.norm(Y2.reshape(K, -1), axis=1) + 1e-300
        ok2 = (asym <= 1e2 * rtol * yn) & (res2 <= 1e2 * rtol * bn)
        Y = np.where(rank2[:, None, None], Y2, Y1)
        ok = ok & np.where(rank2, ok2, ok1)
    else:
        Y = Y1
        ok = ok & ok1
    # the block's own Lyapunov matrix must be <= 0 and Y_k > 0 (within rtol)
    L = A @ Y + Y @ np.swapaxes(A, 1, 2)
    L = 0.5 * (L + np.swapaxes(L, 1, 2))
    tr = L[:, 0, 0] + L[:, 1, 1]
    det = L[:, 0, 0] * L[:, 1, 1] - L[:, 0, 1] ** 2
    lnorm = lam * np.linalg.norm(Y.reshape(K, -1), axis=1) + 1e-300
    lmax = 0.5 * tr + np.sqrt(np.maximum(0.25 * tr**2 - det, 0.0))
    ydet = Y[:, 0, 0] * Y[:, 1, 1] - Y[:, 0, 1] ** 2
    ok = ok & (lmax <= rtol * lnorm) & (Y[:, 0, 0] > 0) & (ydet > 0) & np.all(
        np.isfinite(Y.reshape(K, -1)), axis=1)
    infeasible = ~rank2 & cons & beyond
    return Y, ok, infeasible


def _mode_blocks_siso(A: Array, c: Array, b: Array, *, rtol: float, reach: float | Array
                      ) -> tuple[Array, NDArray[np.bool_], NDArray[np.bool_]]:
    """:func:`mode_blocks` for one input and output, written out component by component.

    ``c`` and ``b`` have shape ``(K, 2)``; the formulas are those of the module docstring
    with ``w = 1`` (always consistent).
    """
    a00, a01, a10, a11 = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
    sig = np.hypot(c[:, 0], c[:, 1])
    sg = np.where(sig > 0, sig, 1.0)
    u0, u1 = c[:, 0] / sg, c[:, 1] / sg
    p0, p1 = b[:, 0] / sg, b[:, 1] / sg  # phi = Y u
    # u_perp = (-u1, u0); At = P^T A P with P = [u, u_perp]
    Au0, Au1 = a00 * u0 + a01 * u1, a10 * u0 + a11 * u1
    Av0, Av1 = -a00 * u1 + a01 * u0, -a10 * u1 + a11 * u0
    t11 = u0 * Au0 + u1 * Au1
    t12 = u0 * Av0 + u1 * Av1
    t21 = -u1 * Au0 + u0 * Au1
    t22 = -u1 * Av0 + u0 * Av1
    y11 = u0 * p0 + u1 * p1
    y12 = -u1 * p0 + u0 * p1
    M = 2.0 * (t11 * y11 + t12 * y12)
    lam = np.sqrt(np.abs(a00 * a11 - a01 * a10))
    scale = lam * (np.abs(y11) + np.abs(y12)) + 1e-300
    y11, y12, M, proj, beyond = _onto_face(t11, t12, y11, y12, M, scale, reach)
    p = t11 * y12 + y11 * t21 + y12 * t22
    q = t12
    sc = 2.0 * t22
    # M >= 0 up to the rounding of the modal data: a forced face (see _FACE_SLACK)
    face = proj | ((M >= -rtol * scale) & (M <= _FACE_SLACK * scale))
    qs = np.where(np.abs(q) > 1e-300, q, 1.0)
    z = np.where(face, -p / qs, (M * sc - 2.0 * p * q) / (2.0 * qs**2))
    # Y = y11 u u^T + y12 (u v^T + v u^T) + z v v^T,  v = u_perp
    Y = np.empty((A.shape[0], 2, 2))
    Y[:, 0, 0] = y11 * u0 * u0 - 2.0 * y12 * u0 * u1 + z * u1 * u1
    Y[:, 1, 1] = y11 * u1 * u1 + 2.0 * y12 * u0 * u1 + z * u0 * u0
    Y[:, 0, 1] = Y[:, 1, 0] = y11 * u0 * u1 + y12 * (u0 * u0 - u1 * u1) - z * u0 * u1
    y00, y01, y10, y11b = Y[:, 0, 0], Y[:, 0, 1], Y[:, 1, 0], Y[:, 1, 1]
    l00 = 2.0 * (a00 * y00 + a01 * y10)
    l11 = 2.0 * (a10 * y01 + a11 * y11b)
    l01 = a00 * y01 + a01 * y11b + y00 * a10 + y01 * a11
    tr = l00 + l11
    det = l00 * l11 - l01**2
    lmax = 0.5 * tr + np.sqrt(np.maximum(0.25 * tr**2 - det, 0.0))
    ynorm = np.sqrt(y00**2 + 2.0 * y01**2 + y11b**2)
    ydet = y00 * y11b - y01**2
    ok = ((sig > 0) & (np.abs(q) > rtol * lam) & (y11 > 0) & (face | (M < 0))
          & (lmax <= rtol * (lam * ynorm + 1e-300)) & (y00 > 0) & (ydet > 0)
          & np.isfinite(z))
    infeasible = (sig > 0) & beyond
    return Y, ok, infeasible


def _onto_face(t11: Array, t12: Array, y11: Array, y12: Array, M: Array, scale: Array,
               reach: float | Array
               ) -> tuple[Array, Array, Array, NDArray[np.bool_], NDArray[np.bool_]]:
    """Move ``phi = Y_k u`` onto the face ``M = 0`` when ``M`` is beyond ``_FACE_SLACK``.

    ``M = 2 (t11 y11 + t12 y12)`` is zero in exact arithmetic for a mode of relative degree
    two. The modal data of a weak mode in ill-conditioned coordinates carry rounding far
    above its own scale, and can leave ``M`` positive beyond the slack: the mode then looks
    not NI on its own. The smallest change of ``phi`` that makes ``M`` vanish is
    ``-(M / 2) (t11, t12) / (t11^2 + t12^2)``; it is taken when it is at most ``reach`` times
    ``|phi|``. It changes ``b_k`` by as much, which the checker's equality test judges in the
    assembled ``Y`` (as it judges everything else).

    Returns
    -------
    y11, y12, M : ndarray
        The (moved) known part and its ``M``.
    moved : ndarray of bool
        The modes moved onto the face.
    beyond : ndarray of bool
        The modes with ``M`` positive beyond ``_FACE_SLACK`` that were not moved (not NI on
        their own within ``reach``).
    """
    tt = t11 * t11 + t12 * t12
    tts = np.where(tt > 0, tt, 1.0)
    over = _FACE_SLACK * scale < M
    step = 0.5 * np.abs(M) / np.sqrt(tts)
    moved = over & (tt > 0) & (step <= reach * np.hypot(y11, y12))
    k = np.where(moved, 0.5 * M / tts, 0.0)
    return (y11 - k * t11, y12 - k * t12, np.where(moved, 0.0, M), moved, over & ~moved)
