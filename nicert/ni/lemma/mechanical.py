"""Second-order (mechanical) structure: the NI-lemma matrix ``blkdiag(K^-1, M^-1)`` directly.

A structure with mass ``M > 0``, damping ``D >= 0`` (proportional or not, possibly zero) and
stiffness ``K > 0``, force input and collocated position output,
``G(s) = F^T (M s^2 + D s + K)^{-1} F``, has in the coordinates ``x = [q; dq/dt]``::

    A = [[0, I], [-M^-1 K, -M^-1 D]],   B = [0; M^-1 F],   C = [F^T, 0],

and ``Y = blkdiag(K^-1, M^-1)`` satisfies Lemma 1: ``A Y + Y A^T = blkdiag(0, -2 M^-1 D M^-1)``
and ``B + A Y C^T = 0``. :func:`mechanical_Y` recognizes this pattern — also after a
block-diagonal change of coordinates ``blkdiag(T1, T2)`` (e.g. the diagonal balancing of
:meth:`nicert.Plant.scaling`, or momenta instead of velocities), with the velocity block
first or the states in pairs ``(q_i, v_i)`` — without knowing ``M``, ``K`` or ``D``:

with ``E = A12``, the coordinates ``[q; v] = [q; E x2]`` give ``A = [[0, I], [-P, -Q]]``,
``B = [0; B2]``, ``C = [C1, 0]``. Every ``Y = blkdiag(Y1, W)`` with ``P W = W P^T``,
``Y1 = P^-1 W`` and ``W C1^T = B2`` satisfies the equality and leaves
``A Y + Y A^T = blkdiag(0, -(Q W + W Q^T))``. With ``P = Phi diag(mu) Phi^-1`` (real, positive
``mu = omega^2``), the symmetrizers of ``P`` are ``W = Phi diag(lam) Phi^T``, and
``W C1^T = B2`` fixes ``lam_i = <b_i, c_i> / |c_i|^2`` (``c_i``, ``b_i`` the rows of
``Phi^T C1^T`` and ``Phi^-1 B2``); then ``Y1 = Phi diag(lam / mu) Phi^T``. For a mechanical
plant this is ``blkdiag(K^-1, M^-1)``. Damping never enters: whether ``Q W + W Q^T >= 0`` is
left to the independent check :func:`nicert.check_lemma`, like everything else here.

Cost: one eigen-decomposition of size ``n / 2`` (about 1/8 of ``eig(A)``) and two products.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["MechanicalFailure", "diagonal_mass_Y", "mechanical_Y", "second_order_Y"]

Array = NDArray[Any]

#: Entries of the zero blocks up to this fraction of the largest entry count as zero: the
#: pattern only selects the formula; the resulting ``Y`` is checked independently.
ZERO_RTOL = 1e-14
#: A mode whose squared sensor amplitude ``|c_i|^2`` is below this fraction of the largest
#: one has an unreliable ``lam_i`` (see :func:`_unobserved_modes`).
_NODE_RTOL = 1e-12


class MechanicalFailure(ValueError):
    """The realization does not have the second-order structure (reason in the message)."""


_PATTERN = "A, B, C do not have the pattern [[0, E], [*, *]], [0; *], [*, 0]"


def _zero(X: Array, ref: float) -> bool:
    return X.size == 0 or float(np.max(np.abs(X))) <= ZERO_RTOL * ref


def _standard(A: Array, B: Array, C: Array) -> Array:
    """``Y`` for ``[q; v]`` ordering (``A11 = 0``, ``B1 = 0``, ``C2 = 0``); raises otherwise."""
    n = A.shape[0]
    p = n // 2
    amax = float(np.max(np.abs(A))) or 1.0
    if not (_zero(A[:p, :p], amax) and _zero(B[:p], float(np.max(np.abs(B))) or 1.0)
            and _zero(C[:, p:], float(np.max(np.abs(C))) or 1.0)):
        raise MechanicalFailure(_PATTERN)
    E = A[:p, p:]  # dq/dt = E x2: the velocity is v = E x2
    P = -(E @ A[p:, :p])
    B2 = E @ B[p:]
    mu, Phi = np.linalg.eig(P)
    if np.iscomplexobj(mu):
        if float(np.max(np.abs(mu.imag))) > 1e-8 * float(np.max(np.abs(mu))):
            raise MechanicalFailure("M^-1 K has complex eigenvalues: not a symmetric structure")
        mu, Phi = mu.real, Phi.real
    mmax = float(np.max(np.abs(mu))) if mu.size else 1.0
    if np.any(mu <= 1e-13 * mmax):
        raise MechanicalFailure("M^-1 K is not positive definite (rigid-body mode or unstable)")
    srt = np.sort(mu)
    if p > 1 and float(np.min(np.diff(srt))) <= 1e-8 * mmax:
        raise MechanicalFailure("repeated natural frequencies: the symmetrizer is not unique")
    C1 = C[:, :p]
    c = Phi.T @ C1.T  # (p, m): row i is the mode shape at the sensors
    try:
        b = np.linalg.solve(Phi, B2)  # (p, m)
    except np.linalg.LinAlgError:
        raise MechanicalFailure("the mode shapes are linearly dependent") from None
    cc = np.einsum("im,im->i", c, c)
    lam = np.einsum("im,im->i", b, c) / np.where(cc > 0, cc, 1.0)
    reliable = (cc > _NODE_RTOL * float(np.max(cc))) & (lam > 0)
    if not np.any(reliable):
        raise MechanicalFailure("no mode is observable at the sensors")
    if not np.all(reliable):
        lam = _unobserved_modes(lam, reliable, Phi, -(E @ A[p:, p:] @ np.linalg.inv(E)))
    Y = np.zeros((n, n))
    Y1 = (Phi * (lam / mu)[None, :]) @ Phi.T
    W = (Phi * lam[None, :]) @ Phi.T
    # back to the given coordinates: x2 = E^-1 v, so the velocity block of Y is E^-1 W E^-T
    try:
        W = np.linalg.solve(E, np.linalg.solve(E, W).T).T
    except np.linalg.LinAlgError:
        raise MechanicalFailure("the block A12 is singular") from None
    Y[:p, :p] = 0.5 * (Y1 + Y1.T)
    Y[p:, p:] = 0.5 * (W + W.T)
    return Y


def _unobserved_modes(lam: Array, reliable: NDArray[np.bool_], Phi: Array, Q: Array) -> Array:
    """Fix ``lam_i`` of modes (nearly) at a node of every sensor.

    Their ``lam_i = <b_i, c_i> / |c_i|^2`` is lost in rounding. ``W = M^-1`` also symmetrizes
    ``Q = M^-1 D`` (``D = D^T``): in modal coordinates ``Qm = Phi^-1 Q Phi`` this reads
    ``Qm_ij lam_j = lam_i Qm_ji``, so a mode coupled by damping to a well-observed mode ``j``
    takes ``lam_i = lam_j Qm_ij / Qm_ji``. A mode without damping coupling does not enter
    ``A Y + Y A^T`` with any other mode, and any positive ``lam_i`` is as good as the data
    tell: it keeps its estimate if positive, else the median of the others.
    """
    lam = lam.copy()
    bad = np.nonzero(~reliable)[0]
    good = np.nonzero(reliable)[0]
    Qm = np.linalg.solve(Phi, Q @ Phi)
    qscale = float(np.max(np.abs(Qm))) if Qm.size else 0.0
    fallback = float(np.median(lam[good]))
    for i in bad:
        w = np.abs(Qm[i, good] * Qm[good, i])
        j = int(np.argmax(w)) if w.size else -1
        if j >= 0 and np.sqrt(w[j]) > 1e-6 * qscale:
            ratio = Qm[i, good[j]] / Qm[good[j], i]
            if ratio > 0:
                lam[i] = lam[good[j]] * ratio
                continue
        if lam[i] <= 0:
            lam[i] = fallback
    return lam


def _pattern_possible(A: Array, B: Array, C: Array) -> bool:
    """Whether some ordering could pass the pattern test of :func:`_standard`.

    Every ordering needs ``n / 2`` states (its positions) with a zero diagonal entry of
    ``A``, a zero row of ``B`` and a zero column of ``C`` (zero as :func:`_zero` judges it,
    against the largest entry of the whole matrix, which no permutation changes). A general
    realization (e.g. random coordinates) fails this at once instead of in each ordering.
    """
    p = A.shape[0] // 2
    amax = float(np.abs(A).max()) or 1.0
    bmax = float(np.abs(B).max()) if B.size else 0.0
    cmax = float(np.abs(C).max()) if C.size else 0.0
    return (int(np.count_nonzero(np.abs(np.diagonal(A)) <= ZERO_RTOL * amax)) >= p
            and int(np.count_nonzero(np.max(np.abs(B), axis=1, initial=0.0)
                                     <= ZERO_RTOL * (bmax or 1.0))) >= p
            and int(np.count_nonzero(np.max(np.abs(C), axis=0, initial=0.0)
                                     <= ZERO_RTOL * (cmax or 1.0))) >= p)


def _partitions(A: Array, B: Array, C: Array) -> list[Array]:
    """Orderings ``[positions, velocities]`` of the states worth trying, cheapest first."""
    n = A.shape[0]
    p = n // 2
    ar = np.arange(n)
    cat = np.concatenate
    orders = [ar, cat([ar[p:], ar[:p]]), cat([ar[0::2], ar[1::2]]), cat([ar[1::2], ar[0::2]])]
    # positions: no input, no self-coupling (dq/dt depends on velocities only)
    quiet = np.all(B == 0, axis=1) & (np.diagonal(A) == 0)
    if int(np.count_nonzero(quiet)) == p:
        orders.append(cat([ar[quiet], ar[~quiet]]))
    return orders


def mechanical_Y(A: Array, B: Array, C: Array) -> Array:
    """The NI-lemma matrix of a realization with second-order (mechanical) structure.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix, ``n`` even, in coordinates ``[q; v]``, ``[v; q]`` or pairs
        ``(q_i, v_i)``, up to a block-diagonal change of coordinates.
    B : ndarray, shape (n, m)
        Input matrix (zero in the position block).
    C : ndarray, shape (m, n)
        Output matrix (zero in the velocity block: collocated position output).

    Returns
    -------
    ndarray, shape (n, n)
        ``Y`` (``blkdiag(K^-1, M^-1)`` in physical coordinates), unverified.

    Raises
    ------
    MechanicalFailure
        If the pattern does not match, ``M^-1 K`` is not diagonalizable with distinct positive
        eigenvalues, or no mode is observable.

    References
    ----------
    Lemma 1 (NI lemma) of the paper; the module docstring derives ``Y``.
    """
    n = A.shape[0]
    if n % 2 or n == 0:
        raise MechanicalFailure(f"odd number of states ({n})")
    if not _pattern_possible(A, B, C):
        raise MechanicalFailure(_PATTERN)
    first: MechanicalFailure | None = None
    tried: set[bytes] = set()
    for perm in _partitions(A, B, C):
        key = perm.tobytes()
        if key in tried:
            continue
        tried.add(key)
        try:
            Yp = _standard(A[np.ix_(perm, perm)], B[perm], C[:, perm])
        except MechanicalFailure as exc:
            # a pattern mismatch is the usual reason; a matched pattern's reason is the news
            if first is None or "pattern" in str(first):
                first = exc
            continue
        inv = np.argsort(perm)
        return np.asarray(Yp[np.ix_(inv, inv)])
    assert first is not None
    try:
        raise first
    finally:
        first = None  # no frame -> exception -> frame cycle


def second_order_Y(M: Array, K: Array, *, velocity_output: bool = False) -> Array:
    """``Y = blkdiag(K^-1, M^-1)`` from the mass and stiffness of a second-order model.

    For the realization of :func:`nicert.models.second_order.realize` (coordinates
    ``[q; q']``, position output): ``A Y + Y A^T = blkdiag(0, -M^-1 (D + D^T) M^-1)`` and
    ``B + A Y C^T = M^-1 (B - C_pos^T)`` stacked under zeros, so ``Y`` satisfies Lemma 1 when
    ``M = M^T > 0``, ``K = K^T > 0``, ``D + D^T >= 0`` and ``C_pos = B^T`` (collocated). The
    conditions are left to the independent check :func:`nicert.check_lemma`, like everything
    here; this function only refuses what cannot work.

    Parameters
    ----------
    M, K : ndarray, shape (p, p)
        Mass and stiffness matrices as given.
    velocity_output : bool
        Whether the model has a velocity output map (then ``B + A Y C^T != 0`` in general:
        no ``Y`` of this form exists).

    Returns
    -------
    ndarray, shape (2p, 2p)
        The candidate, unverified.

    Raises
    ------
    MechanicalFailure
        If the model has a velocity output, or ``M`` or ``K`` is not symmetric positive
        definite (e.g. a rigid-body mode: ``K`` singular).
    """
    import scipy.linalg as sla

    if velocity_output:
        raise MechanicalFailure("the model has a velocity output: Y = blkdiag(K^-1, M^-1) "
                                "needs collocated position output")
    p = M.shape[0]
    blocks = []
    for label, X in (("K", K), ("M", M)):
        if not np.array_equal(X, X.T):
            raise MechanicalFailure(f"{label} is not symmetric")
        try:
            Xi = sla.cho_solve(sla.cho_factor(X, check_finite=False), np.eye(p),
                               check_finite=False)
        except np.linalg.LinAlgError:
            raise MechanicalFailure(f"{label} is not positive definite"
                                    + (" (a rigid-body mode?)" if label == "K" else "")) from None
        blocks.append(0.5 * (Xi + Xi.T))
    Y = np.zeros((2 * p, 2 * p))
    Y[:p, :p] = blocks[0]
    Y[p:, p:] = blocks[1]
    return Y


def diagonal_mass_Y(A: Array, B: Array, C: Array) -> Array:
    """``Y = blkdiag(K^-1, M^-1)`` of a lumped model with a diagonal mass matrix, from A alone.

    For ``A = [[0, I], [-P, -Q]]`` (the identity exactly), ``B = [0; B2]``, ``C = [C1, 0]``
    with ``P = M^-1 K``, ``M`` diagonal and ``K`` symmetric, the symmetrizer ``W = M^-1`` of
    ``P`` (``P W = W P^T``) is diagonal: ``P_ij w_j = w_i P_ji`` fixes the ratios
    ``w_j / w_i = P_ji / P_ij`` along every coupling, and ``W C1^T = B2`` fixes the scale of
    each connected group of masses. Then ``Y1 = P^-1 W`` (``= K^-1``) by one solve. No
    eigen-decomposition is needed, so lightly damped chains with proportional damping, whose
    eigenvector-based candidate fails ``Y > 0`` by rounding, get a candidate too. The
    independent check decides.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    C : ndarray, shape (m, n)

    Returns
    -------
    ndarray, shape (n, n)
        The candidate, unverified.

    Raises
    ------
    MechanicalFailure
        If the pattern is not exact, the couplings are one-sided or of mixed sign (no
        positive diagonal symmetrizer), or ``P`` is singular.
    """
    n = A.shape[0]
    p = n // 2
    if n % 2 or n == 0:
        raise MechanicalFailure(f"odd number of states ({n})")
    if (np.any(A[:p, :p]) or not np.array_equal(A[:p, p:], np.eye(p)) or np.any(B[:p])
            or np.any(C[:, p:])):
        raise MechanicalFailure("A, B, C do not have the exact pattern [[0, I], [*, *]], "
                                "[0; *], [*, 0]")
    P = -A[p:, :p]
    B2, C1 = B[p:], C[:, :p]
    off = (P != 0) & ~np.eye(p, dtype=bool)
    if not np.array_equal(off, off.T):
        raise MechanicalFailure("one-sided couplings: M^-1 K has no diagonal symmetrizer")
    w = np.zeros(p)
    for root in range(p):
        if w[root]:
            continue
        w[root] = 1.0
        group, stack = [root], [root]
        while stack:
            i = stack.pop()
            for j in np.nonzero(off[i])[0]:
                r = P[j, i] / P[i, j]
                if not r > 0:
                    raise MechanicalFailure("couplings of mixed sign: no positive diagonal "
                                            "symmetrizer")
                if not w[j]:
                    w[j] = w[i] * r
                    group.append(int(j))
                    stack.append(int(j))
        g = np.array(group)
        if np.any(C1[:, g]):  # W C1^T = B2 on the group fixes its scale
            wc = w[g, None] * C1[:, g].T  # least squares for scale * wc = B2[g]
            scale = float(np.sum(wc * B2[g])) / float(np.sum(wc * wc))
            if not scale > 0:
                raise MechanicalFailure("the sensors read the actuators with the wrong sign")
            w[g] *= scale
    try:
        Y1 = np.linalg.solve(P, np.diag(w))
    except np.linalg.LinAlgError:
        raise MechanicalFailure("M^-1 K is singular (a rigid-body mode)") from None
    Y = np.zeros((n, n))
    Y[:p, :p] = 0.5 * (Y1 + Y1.T)
    Y[p:, p:] = np.diag(w)
    return Y
