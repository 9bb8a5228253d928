"""The modal form of a strictly stable plant, its realization and the change between two.

``G(s) = D + sum_k (N1_k s + N0_k) / ((s - p_k)(s - conj p_k)) + sum_l Q_l / (s - a_l)``
from the eigen-decomposition (``Re p < 0`` for every pole; axis poles, defective or
ill-conditioned eigenvectors are refused with the reason). Used by :mod:`nicert.ni.repair`
(projection) and :mod:`nicert.ni.refit` (re-fit with the poles fixed).

Two modal forms on the same poles differ by ``dG = dD + sum (dN1 s + dN0) / d_k + sum dQ /
(s - a)``. :func:`theory_bound` is the bound of the theory note (§5)::

    ||dG||_inf <= ||dD|| + sum ||dN1_k|| / (2 sigma_k) + ||dN0_k|| s_k + sum ||dQ_l|| / |a_l|

with ``s_k = sup_w 1 / |d_k(jw)| = 1 / (2 sigma_k w_k)`` when ``|p_k|^2 > 2 sigma_k^2`` (else
``1 / |p_k|^2``) and ``sup_w w / |d_k(jw)| = 1 / (2 sigma_k)``; :func:`residue_form` gives
``dG`` as poles and residues for the tighter grid bound of :mod:`nicert.ni.supbound`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.models.plant import Plant

__all__ = ["MAX_EIG_COND", "PREFER_STRUCTURE", "ModalTerms", "OutsideMethod", "blend",
           "modal_terms", "project", "realize", "realize_general", "residue_form",
           "smallest_theta", "theory_bound"]

Array = NDArray[Any]

#: Rounds the float evaluation of :func:`theory_bound` up: a few roundings per term and the
#: backward-stable 2-norms (relative error far below 1e-12 for the matrix sizes here).
ROUND_UP = 1.0 + 1e-12
#: A pair's term keeps no ``s`` part (option (a) of :func:`project`) unless that costs more
#: than this factor times the change of keeping its PSD part: a term without it is realized
#: by one state pair per rank in the mechanical pattern, which the routes certify best.
PREFER_STRUCTURE = 2.0
#: Largest condition number of the eigenvector matrix accepted for the modal form.
MAX_EIG_COND = 1e10


class OutsideMethod(Exception):
    """The plant is outside the modal method (the message says why)."""


@dataclass
class ModalTerms:
    """Modal terms of ``G`` (original units).

    Attributes
    ----------
    D : ndarray, shape (m, m)
    pairs : list of (complex, ndarray, ndarray)
        ``(p, N1, N0)`` with ``Im p > 0``.
    reals : list of (float, ndarray)
        ``(a, Q)``: the real pole and its residue.
    """

    D: Array
    pairs: list[tuple[complex, Array, Array]]
    reals: list[tuple[float, Array]]

    def response(self, w: Array) -> NDArray[np.complex128]:
        """``G(jw)``, shape ``(k, m, m)``.

        Parameters
        ----------
        w : ndarray, shape (k,)
            Frequencies in rad/s.

        Returns
        -------
        ndarray of complex
        """
        s = 1j * w[:, None, None]
        G = np.broadcast_to(self.D.astype(complex), (w.size, *self.D.shape)).copy()
        for p, N1, N0 in self.pairs:
            G += (N1 * s + N0) / ((s - p) * (s - np.conj(p)))
        for a, Q in self.reals:
            G += Q / (s - a)
        return G


def modal_terms(plant: Plant) -> ModalTerms:
    """The modal form of a strictly stable plant.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    ModalTerms

    Raises
    ------
    OutsideMethod
        If a pole has ``Re p >= 0`` or the eigenvectors are ill-conditioned.
    """
    ps, sc = plant.scaled()
    lam, V = np.linalg.eig(ps.A)
    if np.any(lam.real >= 0):
        raise OutsideMethod("a pole with Re p >= 0 (axis, origin or unstable): the modal "
                            "repair handles strictly stable plants only")
    cond = float(np.linalg.cond(V))
    if not np.isfinite(cond) or cond > MAX_EIG_COND:
        raise OutsideMethod(f"the eigenvectors are ill-conditioned (condition {cond:.2g} > "
                            f"{MAX_EIG_COND:.0e}): no reliable modal form")
    W = np.linalg.solve(V, ps.B.astype(complex))  # rows: left factors of the residues
    CV = ps.C @ V
    k = sc.alpha * sc.beta * sc.gamma  # G(s) = beta gamma G_s(s / alpha)
    pairs: list[tuple[complex, Array, Array]] = []
    reals: list[tuple[float, Array]] = []
    for i, li in enumerate(lam):
        R = k * np.outer(CV[:, i], W[i])
        p = complex(li) * sc.alpha
        if li.imag > 0:
            pairs.append((p, 2 * R.real, -2 * (R * np.conj(p)).real))
        elif li.imag == 0:
            reals.append((p.real, R.real))
    return ModalTerms(D=np.array(plant.D), pairs=pairs, reals=reals)


def sym(X: Array) -> Array:
    """``(X + X^T) / 2``."""
    return np.asarray(0.5 * (X + X.T))


def psd(X: Array, drop: float) -> tuple[Array, Array, Array]:
    """Nearest PSD matrix to ``sym(X)`` with eigenvalues below ``drop`` removed: (P, e, U)."""
    e, U = np.linalg.eigh(sym(X))
    keep = e > drop
    e, U = e[keep], U[:, keep]
    return (U * e) @ U.T, e, U


def sup_inv(p: complex) -> tuple[float, float]:
    """``sup_w 1 / |d(jw)|`` and ``sup_w w / |d(jw)|`` for ``d(s) = (s - p)(s - conj p)``."""
    sigma, wd = -p.real, p.imag
    w0sq = sigma * sigma + wd * wd
    s0 = 1.0 / (2 * sigma * wd) if w0sq > 2 * sigma * sigma else 1.0 / w0sq
    return s0, 1.0 / (2 * sigma)


def realize(t: ModalTerms, drop: float, name: str = "", rel_drop: float = 0.0
            ) -> tuple[Plant, ModalTerms]:
    """Realize NI modal terms (symmetric PSD ``N1``, ``N0 - c N1``, ``Q``) in pairs of states.

    Parameters
    ----------
    t : ModalTerms
        Terms of the NI class (``N1 >= 0``, ``2 sigma N0 >= |p|^2 N1``, ``Q >= 0``).
    drop : float
        Absolute gain below which a residue direction is dropped (its eigenvalue times the
        term's peak factor).
    name : str
        Plant label.
    rel_drop : float
        Directions below this fraction of the term's largest are dropped too.

    Returns
    -------
    plant : Plant
        Block-diagonal: per pair ``r`` state pairs ``(q, q')`` with ``q'' = -w0^2 q -
        2 sigma q' + U^T u``, ``y = U A0 q + U A1 q'``; per real pole ``a I`` with ``L L^T =
        Q``.
    realized : ModalTerms
        The terms the realization has (after the drop), on the same poles in the same order.

    Raises
    ------
    OutsideMethod
        If nothing is left to realize.
    """
    m = t.D.shape[0]
    Dn = sym(t.D)
    blocks: list[tuple[Array, Array, Array]] = []
    pairs: list[tuple[complex, Array, Array]] = []
    reals: list[tuple[float, Array]] = []
    for p, N1, N0 in t.pairs:
        sigma, w0sq = -p.real, abs(p) ** 2
        s0, s1 = sup_inv(p)
        # the range of both (PSD), without the rounding noise of the reconstruction
        e = np.linalg.eigvalsh(sym(N0 + N1))
        top = float(e[-1]) if e.size else 0.0
        _, _, U = psd(N0 + N1, max(drop / max(s0, s1), rel_drop * top))
        r = U.shape[1]
        A0, A1 = sym(U.T @ N0 @ U), sym(U.T @ N1 @ U)
        C0, C1 = U @ A0, U @ A1
        pairs.append((p, C1 @ U.T, C0 @ U.T))
        if r == 0:
            continue
        Ab = np.block([[np.zeros((r, r)), np.eye(r)], [-w0sq * np.eye(r), -2 * sigma * np.eye(r)]])
        blocks.append((Ab, np.vstack([np.zeros((r, m)), U.T]), np.hstack([C0, C1])))
    for a, Q in t.reals:
        eq = np.linalg.eigvalsh(sym(Q))
        _, e, U = psd(Q, max(drop * abs(a), rel_drop * float(eq[-1])))
        L = U * np.sqrt(e)
        reals.append((a, L @ L.T))
        if U.shape[1]:
            blocks.append((a * np.eye(U.shape[1]), L.T, L))
    if not blocks:
        raise OutsideMethod("no dynamics are left after the projection (every residue was "
                            "negative): the nearest model in the class is constant")
    return _assemble(blocks, m, Dn, name), ModalTerms(D=Dn, pairs=pairs, reals=reals)


def realize_general(t: ModalTerms, drop: float, name: str = "") -> tuple[Plant, ModalTerms]:
    """Realize modal terms with any real residues (not only NI ones), state pairs per rank.

    Per pair, ``V`` spans the row space of ``[N0; N1]`` (right singular vectors above
    ``drop`` over the term's peak factor): ``z'' = -w0^2 z - 2 sigma z' + V^T u``,
    ``y = N0 V z + N1 V z'``; per real pole ``V`` of ``Q``: ``x' = a x + V^T u``, ``y = Q V x``.

    Parameters
    ----------
    t : ModalTerms
    drop : float
        Absolute gain below which a direction is dropped.
    name : str
        Plant label.

    Returns
    -------
    plant : Plant
    realized : ModalTerms
        The terms of the realization (``N V V^T``), same poles and order.

    Raises
    ------
    OutsideMethod
        If nothing is left to realize.
    """
    m = t.D.shape[0]
    blocks: list[tuple[Array, Array, Array]] = []
    pairs: list[tuple[complex, Array, Array]] = []
    reals: list[tuple[float, Array]] = []

    def rows(M: Array, tol: float) -> Array:
        _, sv, Vt = np.linalg.svd(M, full_matrices=False)
        return np.asarray(Vt[sv > tol].T)

    for p, N1, N0 in t.pairs:
        sigma, w0sq = -p.real, abs(p) ** 2
        s0, s1 = sup_inv(p)
        V = rows(np.vstack([N0, N1]), drop / max(s0, s1))
        r = V.shape[1]
        C0, C1 = N0 @ V, N1 @ V
        pairs.append((p, C1 @ V.T, C0 @ V.T))
        if r:
            Ab = np.block([[np.zeros((r, r)), np.eye(r)],
                           [-w0sq * np.eye(r), -2 * sigma * np.eye(r)]])
            blocks.append((Ab, np.vstack([np.zeros((r, m)), V.T]), np.hstack([C0, C1])))
    for a, Q in t.reals:
        V = rows(Q, drop * abs(a))
        reals.append((a, (Q @ V) @ V.T))
        if V.shape[1]:
            blocks.append((a * np.eye(V.shape[1]), V.T, Q @ V))
    if not blocks:
        raise OutsideMethod("no dynamics are left: every residue is below the drop level")
    return _assemble(blocks, m, t.D, name), ModalTerms(D=np.array(t.D), pairs=pairs,
                                                       reals=reals)


def _assemble(blocks: list[tuple[Array, Array, Array]], m: int, D: Array, name: str) -> Plant:
    n = sum(b[0].shape[0] for b in blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((m, n))
    i = 0
    for Ab, Bb, Cb in blocks:
        k = Ab.shape[0]
        A[i:i + k, i:i + k], B[i:i + k], C[:, i:i + k] = Ab, Bb, Cb
        i += k
    return Plant(A, B, C, D, name=name)


def theory_bound(old: ModalTerms, new: ModalTerms) -> float:
    """The theory note's bound on ``||G_new - G_old||_inf`` (same poles, module docstring).

    Parameters
    ----------
    old, new : ModalTerms

    Returns
    -------
    float
    """
    bound = float(np.linalg.norm(new.D - old.D, 2))
    for (p, N1, N0), (_, M1, M0) in zip(old.pairs, new.pairs, strict=True):
        s0, s1 = sup_inv(p)
        bound += float(np.linalg.norm(M1 - N1, 2)) * s1 + float(np.linalg.norm(M0 - N0, 2)) * s0
    for (a, Q), (_, P) in zip(old.reals, new.reals, strict=True):
        bound += float(np.linalg.norm(P - Q, 2)) / abs(a)
    return bound * ROUND_UP


def blend(old: ModalTerms, new: ModalTerms, theta: float) -> ModalTerms:
    """``old + theta (new - old)`` term by term, with ``D`` symmetric for every ``theta``.

    Parameters
    ----------
    old, new : ModalTerms
        On the same poles.
    theta : float
        In ``[0, 1]``.

    Returns
    -------
    ModalTerms
    """
    Ds = sym(old.D)
    pairs = [(p, N1 + theta * (M1 - N1), N0 + theta * (M0 - N0))
             for (p, N1, N0), (_, M1, M0) in zip(old.pairs, new.pairs, strict=True)]
    reals = [(a, Q + theta * (P - Q)) for (a, Q), (_, P) in zip(old.reals, new.reals,
                                                                   strict=True)]
    return ModalTerms(D=np.asarray(Ds + theta * (new.D - Ds)), pairs=pairs, reals=reals)


def project(t: ModalTerms, drop: float) -> ModalTerms:
    """Each term onto the NI class, the nearest term by term (:mod:`nicert.ni.repair`).

    ``D -> sym(D)``; ``Q -> psd(Q)``; a pair keeps no ``s`` part (``N0 -> psd(N0)``) unless
    that costs more than :data:`PREFER_STRUCTURE` times keeping its PSD part ``N1' =
    psd(N1)``, ``N0' = c N1' + psd(sym(N0) - c N1')``, ``c = |p|^2 / (2 sigma)``.

    Parameters
    ----------
    t : ModalTerms
    drop : float
        Absolute gain below which an eigen-direction is dropped (eigenvalue times the term's
        peak factor).

    Returns
    -------
    ModalTerms
    """
    pairs: list[tuple[complex, Array, Array]] = []
    for p, N1, N0 in t.pairs:
        sigma, w0sq = -p.real, abs(p) ** 2
        s0, s1 = sup_inv(p)
        # (a) drop the s-term (the class of proportionally damped collocated structures:
        # one state pair per rank, the mechanical route's pattern); (b) keep its PSD part
        N0a, _, _ = psd(N0, drop / s0)
        cost_a = float(np.linalg.norm(N1, 2)) * s1 + float(np.linalg.norm(N0a - N0, 2)) * s0
        N1n, _, _ = psd(N1, drop / s1)
        c = w0sq / (2 * sigma)
        R0, _, _ = psd(N0 - c * N1n, drop / s0)
        N0n = c * N1n + R0
        cost_b = (float(np.linalg.norm(N1n - N1, 2)) * s1
                  + float(np.linalg.norm(N0n - N0, 2)) * s0)
        if cost_a <= PREFER_STRUCTURE * cost_b:
            N1n, N0n = np.zeros_like(N1), N0a
        pairs.append((p, N1n, N0n))
    reals = [(a, psd(Q, drop * abs(a))[0]) for a, Q in t.reals]
    return ModalTerms(D=sym(t.D), pairs=pairs, reals=reals)


def smallest_theta(terms: ModalTerms, target: ModalTerms, w: Array,
                   lam_min: Callable[[NDArray[np.complex128]], Array], rtol: float
                   ) -> float | None:
    """Smallest ``theta`` with ``j(G_theta - G_theta^*) >= 0`` at every ``w`` (bisection).

    ``G_theta = blend(terms, target, theta)`` is affine in ``theta``, so ``lambda_min`` at
    each frequency is concave in it, and so is its minimum over ``w``: the ``theta`` where it
    is ``>= 0`` form an interval, ending at 1 when the target is NI on the grid (else None).

    Parameters
    ----------
    terms, target : ModalTerms
        On the same poles.
    w : ndarray, shape (N,)
        Frequencies (rad/s).
    lam_min : callable
        ``lambda_min(j(G_i - G_i^*))`` per point of a ``(N, m, m)`` response.
    rtol : float
        Values above ``-rtol max ||G||`` count as ``>= 0``.

    Returns
    -------
    float or None
    """
    G0 = blend(terms, target, 0.0).response(w)
    dG = target.response(w) - G0
    # lambda_min of a float j(G - G^*) where the exact one is 0 comes out near
    # -1e-16 ||G||: such values count as >= 0 (a choice of theta only: certify decides)
    tol = rtol * float(np.max(np.linalg.norm(G0, 2, axis=(1, 2))))

    def ok(theta: float) -> bool:
        return float(np.min(lam_min(G0 + theta * dG))) >= -tol

    if not ok(1.0):
        return None
    lo, hi = 0.0, 1.0
    if ok(0.0):
        return 0.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def residue_form(old: ModalTerms, new: ModalTerms) -> tuple[Array, Array, Array]:
    """``G_new - G_old`` as ``dD + sum R_k / (s - p_k)`` (conjugate poles listed).

    Parameters
    ----------
    old, new : ModalTerms
        On the same poles.

    Returns
    -------
    dD : ndarray, shape (m, m)
    poles : ndarray of complex, shape (K,)
    residues : ndarray of complex, shape (K, m, m)
    """
    m = old.D.shape[0]
    poles: list[complex] = []
    res: list[Array] = []
    for (p, N1, N0), (_, M1, M0) in zip(old.pairs, new.pairs, strict=True):
        # (N1 s + N0) / ((s - p)(s - conj p)) = R / (s - p) + conj(R) / (s - conj p)
        R = ((M1 - N1) * p + (M0 - N0)) / (p - np.conj(p))
        poles += [p, np.conj(p)]
        res += [R, np.conj(R)]
    for (a, Q), (_, P) in zip(old.reals, new.reals, strict=True):
        poles.append(complex(a))
        res.append((P - Q).astype(complex))
    return (np.asarray(new.D - old.D), np.asarray(poles, dtype=complex),
            np.asarray(res, dtype=complex).reshape(len(poles), m, m))
