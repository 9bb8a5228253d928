"""A rigorous bound on ``sup_w ||dG(jw)||_2`` for ``dG`` in pole-residue form.

``dG(s) = dD + sum_k R_k / (s - p_k)`` (``Re p_k < 0``; conjugate poles listed with their own
residues). On an interval ``I = [a, b]`` of frequencies, ``w -> ||dG(jw)||`` is Lipschitz
with constant ``L_I = sum_k ||R_k|| / dist(p_k, jI)^2`` (the derivative of
``R / (jw - p)`` is ``-j R / (jw - p)^2``), so for ``w`` in ``I``::

    ||dG(jw)|| <= min(f(a) + (w - a) L_I, f(b) + (b - w) L_I) <= (f(a) + f(b) + (b - a) L_I) / 2

with ``f`` the value at the ends. Beyond the last point ``w_N``,
``||dG(jw)|| <= ||dD|| + sum_k ||R_k|| / dist(p_k, j[w_N, inf))``. The grid is refined by
bisection until every interval's overshoot ``(b - a) L_I / 2`` is below :data:`RTOL` of the
sampled maximum (or :data:`MAX_POINTS` or :data:`MAX_ROUNDS` is reached: the bound stays
rigorous, only looser).

**Rounding.** ``f(w_i)`` is evaluated in floating point: ``K + 1`` terms, each with a relative
error below ``8 u`` (a complex division and a product), summed with a relative error below
``(K + 1) u`` of the sum of their norms, and an SVD (relative error well below 1e-12, see
:data:`nicert.ni.skewfix.ROUND_UP`). :func:`sup_bound` adds ``(K + 16) u`` times
``||dD|| + sum_k ||R_k|| / |jw_i - p_k|`` at every point and multiplies the result by
``1 + 1e-10`` (the bound's own arithmetic: a few hundred roundings at most). Frobenius norms
bound the residues' 2-norms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["MAX_POINTS", "RTOL", "SupBound", "sup_bound"]

Array = NDArray[Any]

#: Refine until each interval's overshoot is below this fraction of the sampled maximum.
RTOL = 0.01
#: Largest number of grid points.
MAX_POINTS = 200_000
#: Largest number of bisection rounds (each halves every interval still too coarse).
MAX_ROUNDS = 60
_U = 2.0**-53


@dataclass(frozen=True)
class SupBound:
    """A rigorous bound on ``sup ||dG(jw)||_2`` over a band, and its sampled maximum.

    Attributes
    ----------
    bound : float
        Proved (module docstring), absolute.
    sampled : float
        Largest sampled ``||dG(jw_i)||_2``.
    band : (float, float)
        The frequencies covered (rad/s; ``inf`` for an open end).
    points : int
        Grid points used.
    """

    bound: float
    sampled: float
    band: tuple[float, float]
    points: int


def _values(w: Array, dD: Array, p: Array, R: Array, rnorm: Array) -> tuple[Array, Array]:
    """``||dG(jw)||_2`` at ``w`` and its rounding allowance."""
    H = 1.0 / (1j * w[:, None] - p[None, :])  # (N, K)
    G = np.einsum("nk,kij->nij", H, R) + dD[None, :, :]
    f = np.linalg.norm(G, 2, axis=(1, 2)) if G.shape[1] > 1 else np.abs(G[:, 0, 0])
    scale = float(np.linalg.norm(dD)) + np.abs(H) @ rnorm
    return np.asarray(f), np.asarray((p.size + 16) * _U * scale)


def _lipschitz(a: Array, b: Array, p: Array, rnorm: Array) -> Array:
    """``sum_k ||R_k|| / dist(p_k, j[a, b])^2`` per interval."""
    y = np.clip(p.imag[None, :], a[:, None], b[:, None])
    d2 = p.real[None, :] ** 2 + (p.imag[None, :] - y) ** 2
    return np.asarray((rnorm[None, :] / d2).sum(axis=1))


def sup_bound(dD: Array, poles: Array, residues: Array, *,
              band: tuple[float, float] | None = None, rtol: float = RTOL,
              max_points: int = MAX_POINTS) -> SupBound:
    """Bound ``sup_{w in band} ||dD + sum_k R_k / (jw - p_k)||_2`` rigorously.

    Parameters
    ----------
    dD : ndarray, shape (m, m)
        The constant part.
    poles : ndarray of complex, shape (K,)
        Poles, every one with ``Re p < 0``.
    residues : ndarray of complex, shape (K, m, m)
        Their residues.
    band : (float, float), optional
        ``(w_lo, w_hi)`` in rad/s (``w_hi`` may be ``inf``); default ``[0, inf)``.
    rtol : float
        Refinement target (:data:`RTOL`).
    max_points : int
        Grid size limit.

    Returns
    -------
    SupBound

    Raises
    ------
    ValueError
        If a pole has ``Re p >= 0``.
    """
    dD = np.asarray(dD, dtype=complex)
    p = np.asarray(poles, dtype=complex).ravel()
    R = np.asarray(residues, dtype=complex).reshape(p.size, *dD.shape)
    if np.any(p.real >= 0):
        raise ValueError("argument 'poles': every pole needs Re p < 0")
    lo, hi = (0.0, np.inf) if band is None else (float(band[0]), float(band[1]))
    rnorm = np.linalg.norm(R, axis=(1, 2)) if p.size else np.zeros(0)
    keep = rnorm > 0
    p, R, rnorm = p[keep], R[keep], rnorm[keep]
    mag = np.abs(p) if p.size else np.ones(1)
    top = hi if np.isfinite(hi) else float(np.max(mag)) * 1e4
    bot = max(lo, float(np.min(mag)) * 1e-4)
    pts: list[Array] = [np.array([lo, top])]
    if bot < top:
        pts.append(np.geomspace(bot, top, 200))
    for q in p[p.imag > 0]:
        pts.append(q.imag + abs(q.real) * np.array([-4.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0,
                                                     2.0, 4.0]))
    w: Array = np.unique(np.clip(np.concatenate(pts), lo, top))
    f, err = _values(w, dD, p, R, rnorm)
    for _ in range(MAX_ROUNDS + 1):
        fu = f + err
        a, b = w[:-1], w[1:]
        over = 0.5 * (b - a) * _lipschitz(a, b, p, rnorm)
        target = rtol * float(np.max(fu))
        split = over > target
        if (not np.any(split) or w.size + int(np.count_nonzero(split)) > max_points
                or _ == MAX_ROUNDS):
            break
        mid = 0.5 * (a[split] + b[split])
        fm, em = _values(mid, dD, p, R, rnorm)
        order = np.argsort(np.concatenate([w, mid]), kind="stable")
        w = np.concatenate([w, mid])[order]
        f = np.concatenate([f, fm])[order]
        err = np.concatenate([err, em])[order]
    fu = f + err
    inner = 0.5 * (fu[:-1] + fu[1:]) + over if w.size > 1 else fu
    bound = float(np.max(inner, initial=float(np.max(fu))))
    if not np.isfinite(hi) or hi > top:
        y = np.maximum(p.imag, top)
        tail = float(np.linalg.norm(dD, 2)) + float(np.sum(
            rnorm / np.sqrt(p.real**2 + (p.imag - y) ** 2)))
        bound = max(bound, tail * (1 + (p.size + 16) * _U))
    return SupBound(bound=bound * (1 + 1e-10), sampled=float(np.max(f)), band=(lo, hi),
                    points=int(w.size))
