"""An exact oracle for the second soundness round: rational arithmetic on the stored floats.

``G(j omega)`` of the float data (every entry and ``omega`` taken as the exact binary
rational it is) is solved exactly with python-flint's ``fmpq_mat`` (the real ``2n`` system
of ``(j omega I - A) X = B``); only the eigenvalues of the small Hermitian ``j(G - G^*)``
are then taken in 60-digit mpmath. Poles come from mpmath's eigensolver at 80 digits. No
numerical error enters below those precisions, however ill-conditioned the coordinates
(``tests/oracle.py``'s 50-digit LU gives up at ``cond(V) ~ 1e24``). Nothing here imports
nicert.
"""

from __future__ import annotations

import math

import flint
import mpmath
import numpy as np


def _q(x: float) -> flint.fmpq:
    return flint.fmpq(*float(x).as_integer_ratio())


def _qmat(M: np.ndarray) -> flint.fmpq_mat:
    M = np.atleast_2d(M)
    return flint.fmpq_mat([[_q(x) for x in row] for row in M])


def _mpf(q: flint.fmpq) -> mpmath.mpf:
    return mpmath.mpf(int(q.p)) / int(q.q)


def exact_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                   omega: float) -> tuple[list[list[flint.fmpq]], list[list[flint.fmpq]]] | None:
    """Real and imaginary parts of ``G(j omega)``, exact rationals; None at a pole."""
    n, m = A.shape[0], B.shape[1]
    w = _q(omega)
    M = flint.fmpq_mat(2 * n, 2 * n)
    for i in range(n):
        for j in range(n):
            a = _q(A[i, j])
            M[i, j] = -a
            M[n + i, n + j] = -a
        M[i, n + i] = -w
        M[n + i, i] = w
    rhs = flint.fmpq_mat(2 * n, m)
    for i in range(n):
        for k in range(m):
            rhs[i, k] = _q(B[i, k])
    try:
        X = M.solve(rhs)
    except ZeroDivisionError:
        return None
    Cq, Dq = _qmat(C), _qmat(D)
    Xr = flint.fmpq_mat([[X[i, k] for k in range(m)] for i in range(n)])
    Xi = flint.fmpq_mat([[X[n + i, k] for k in range(m)] for i in range(n)])
    Gr = Cq * Xr + Dq
    Gi = Cq * Xi
    return ([[Gr[i, k] for k in range(m)] for i in range(m)],
            [[Gi[i, k] for k in range(m)] for i in range(m)])


def relative_phi_min(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                     omega: float, gain_floor: float = 0.0) -> float:
    """``lambda_min(j(G - G^*)) / max(||G(j omega)||_2, gain_floor)``, exact data.

    ``nan`` at a pole. The 2-norm is taken from the eigenvalues of ``G^* G`` at 60 digits.
    """
    enc = exact_response(A, B, C, D, omega)
    if enc is None:
        return math.nan
    Gr, Gi = enc
    m = len(Gr)
    with mpmath.workdps(60):
        G = mpmath.matrix(m, m)
        for i in range(m):
            for k in range(m):
                G[i, k] = mpmath.mpc(_mpf(Gr[i][k]), _mpf(Gi[i][k]))
        GH = G.H
        Phi = (G - GH) * 1j
        if m == 1:
            lam = mpmath.re(Phi[0, 0])
            gn = abs(G[0, 0])
        else:
            lam = min(mpmath.re(e) for e in mpmath.eighe(0.5 * (Phi + Phi.H),
                                                          eigvals_only=True))
            gn = mpmath.sqrt(max(mpmath.re(e) for e in mpmath.eighe(GH * G,
                                                                     eigvals_only=True)))
        return float(lam / max(gn, mpmath.mpf(gain_floor), mpmath.mpf(1e-300)))


def exact_poles(A: np.ndarray, dps: int = 80) -> np.ndarray:
    """Eigenvalues of the float ``A`` taken as exact, at ``dps`` digits (rounded to complex)."""
    with mpmath.workdps(dps):
        M = mpmath.matrix([[mpmath.mpf(float(x)) for x in row] for row in A])
        ev = mpmath.eig(M, left=False, right=False)
        return np.array([complex(e) for e in ev])


def exact_dc_gain_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> float:
    """``||G(0)||_F`` of the exact data (0 if ``A`` is singular)."""
    try:
        X = _qmat(A).solve(_qmat(B))
    except ZeroDivisionError:
        return 0.0
    G0 = _qmat(D) - _qmat(C) * X
    m = G0.nrows()
    return math.sqrt(sum(float(G0[i, k]) ** 2 for i in range(m) for k in range(m)))


def worst_violation(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                    hints: np.ndarray, span: float = 40.0, points: int = 81
                    ) -> tuple[float, float, float]:
    """Most negative relative ``lambda_min`` found, where, and the spectral abscissa.

    Searched at the float frequencies ``hints`` and on a grid of ``points`` floats over
    ``Im p +- span |Re p|`` around every exact pole with ``Im p > 0`` (down to a spacing of
    one float). The scale is ``max(||G(jw)||_2, ||G(0)||, ||D||)``, the checker's. A violation
    found is a true one of the data; none found proves nothing.
    """
    poles = exact_poles(A)
    floor = max(exact_dc_gain_norm(A, B, C, D), float(np.linalg.norm(D, 2)) if D.size else 0.0)
    ws = [float(w) for w in np.atleast_1d(hints) if np.isfinite(w) and w > 0]
    for p in poles:
        if p.imag <= 0:
            continue
        sig = max(abs(p.real), math.ulp(p.imag))
        grid = p.imag + sig * np.linspace(-span, span, points)
        ws.extend(float(w) for w in np.unique(grid) if w > 0)
        ws.append(float(p.imag))
    best, where = math.inf, math.nan
    for w in sorted(set(ws)):
        r = relative_phi_min(A, B, C, D, w, floor)
        if math.isfinite(r) and r < best:
            best, where = r, w
    return best, where, float(np.max(poles.real))


def laurent_at_origin(A: np.ndarray, B: np.ndarray, C: np.ndarray
                      ) -> list[list[list[flint.fmpq]]]:
    """The principal part of ``G`` at ``s = 0``: ``[R_1, R_2, ...]`` (``R_r`` of ``1/s^r``).

    Independent of nicert's spectral projector: the numerator ``C adj(sI - A) B`` and the
    characteristic polynomial ``s^k q(s)`` by Faddeev-LeVerrier in exact rationals, then the
    power series of each entry divided by ``q`` (``q(0) != 0``). Trailing zero coefficients
    are kept (``R_r`` for ``r <= k``).
    """
    n, m = A.shape[0], B.shape[1]
    Aq, Bq, Cq = _qmat(A), _qmat(B), _qmat(C)
    eye = flint.fmpq_mat(n, n)
    for i in range(n):
        eye[i, i] = 1
    c = [flint.fmpq(0)] * (n + 1)  # chi(s) = sum c_i s^i
    c[n] = flint.fmpq(1)
    Mk = flint.fmpq_mat(n, n)
    adj = []  # adj(sI - A) = sum_k M_k s^(n - k), k = 1..n
    for k in range(1, n + 1):
        Mk = Aq * Mk + eye * c[n - k + 1]
        adj.append(Mk)
        AM = Aq * Mk
        c[n - k] = -sum((AM[i, i] for i in range(n)), flint.fmpq(0)) / k
    mult = next(i for i in range(n + 1) if c[i] != 0)
    q = c[mult:]
    num = [Cq * Mk * Bq for Mk in adj]  # coefficient of s^(n - k)
    out = [[[flint.fmpq(0)] * m for _ in range(m)] for _ in range(mult)]
    for i in range(m):
        for j in range(m):
            N = [flint.fmpq(0)] * (n + 1)
            for k, P in enumerate(num, start=1):
                N[n - k] = P[i, j]
            h: list[flint.fmpq] = []
            for ell in range(mult):
                acc = N[ell] - sum((q[t] * h[ell - t] for t in range(1, min(ell, len(q) - 1) + 1)),
                                   flint.fmpq(0))
                h.append(acc / q[0])
            for r in range(1, mult + 1):
                out[r - 1][i][j] = h[mult - r]
    return out


def min_eig_exact(M: list[list[flint.fmpq]], dps: int = 60) -> float:
    """Smallest eigenvalue of the symmetric part of a rational matrix, at ``dps`` digits."""
    m = len(M)
    with mpmath.workdps(dps):
        S = mpmath.matrix(m, m)
        for i in range(m):
            for k in range(m):
                S[i, k] = (_mpf(M[i][k]) + _mpf(M[k][i])) / 2
        return float(min(mpmath.eigsy(S, eigvals_only=True)))
