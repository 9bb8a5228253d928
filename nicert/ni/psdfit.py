"""PSD residue fit with the poles fixed: the convex core of the NI fit and of the repair.

With the poles fixed the residues of the NI modal class enter linearly
(``frd-fit-and-repair.md`` section 1): ``G(s) = D + sum_k R_k / ((s - a_k)(s - conj a_k)) +
sum_l Q_l / (s - a_l)`` with ``R_k, Q_l >= 0`` and ``D = D^T``. :func:`fit_psd_residues`
solves the weighted least-squares problem in that class; :func:`nicert.fit_ni` (measured data)
and :func:`nicert.enforce_ni` (the re-fit of a repair) both call it.
"""

from __future__ import annotations

import contextlib
import warnings

import numpy as np
from numpy.typing import NDArray

__all__ = ["PROJECT_TOL", "fit_psd_residues", "ni_basis"]

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

#: An unconstrained residue with ``lambda_min >= -PROJECT_TOL ||X||`` is projected onto the
#: PSD cone instead of solving the SDP (it moves by at most that fraction of its norm).
PROJECT_TOL = 1e-10


def ni_basis(s: CArray, poles: CArray) -> tuple[CArray, list[tuple[str, float, float]]]:
    """The NI modal basis: ``1/((s-a)(s-conj a))`` per pair and ``1/(s-a)`` per real pole.

    Parameters
    ----------
    s : ndarray of complex, shape (N,)
        The points (``j omega``, possibly normalised).
    poles : ndarray of complex, shape (P,)
        One pole per term: ``Im a > 0`` for a pair, ``Im a == 0`` (``a < 0``) for a lag.

    Returns
    -------
    Phi : ndarray of complex, shape (N, P)
        The basis columns.
    terms : list of (str, float, float)
        ``("mode", omega, zeta)`` or ``("lag", -a, 0.0)`` per column.
    """
    cols = []
    terms: list[tuple[str, float, float]] = []
    for a in poles:
        if a.imag > 0:
            w = abs(a)
            z = -a.real / w
            cols.append(1.0 / (s * s + 2 * z * w * s + w * w))
            terms.append(("mode", w, z))
        else:
            cols.append(1.0 / (s - a.real))
            terms.append(("lag", -a.real, 0.0))
    return np.asarray(np.column_stack(cols), dtype=complex), terms


def fit_psd_residues(Phi: CArray, Y: CArray, w: Array, m: int, feedthrough: bool
                     ) -> tuple[list[Array], Array]:
    """Least squares ``min sum_i w_i^2 ||sum_p Phi_ip X_p + D - Y_i||_F^2`` with ``X_p >= 0``.

    The residue fit with the poles fixed (``frd-fit-and-repair.md`` section 1): BVLS for
    SISO; for MIMO the unconstrained symmetric solution when it is PSD up to
    :data:`PROJECT_TOL`, else an SDP in cvxpy + Clarabel. Used by :func:`fit_ni` and by the
    re-fit of :func:`nicert.enforce_ni`.

    Parameters
    ----------
    Phi : ndarray of complex, shape (N, P)
        Basis columns (:func:`ni_basis`).
    Y : ndarray of complex, shape (N, m*m)
        The target responses, one flattened matrix per row.
    w : ndarray, shape (N,)
        Non-negative weights.
    m : int
        Matrix size.
    feedthrough : bool
        Fit a symmetric ``D`` (else ``D = 0``).

    Returns
    -------
    X : list of ndarray, shape (m, m)
        The PSD residues, one per column of ``Phi``.
    D : ndarray, shape (m, m)
        The symmetric feedthrough (zero unless ``feedthrough``).
    """
    N, P = Phi.shape
    cols: list[CArray] = [Phi]
    if feedthrough:
        cols.append(np.ones((N, 1), dtype=complex))
    M = np.hstack(cols) * w[:, None]
    Mr = np.vstack([M.real, M.imag])
    Yw = Y * w[:, None]
    Yr = np.vstack([Yw.real, Yw.imag])
    Q, R = np.linalg.qr(Mr)
    Z = Q.T @ Yr  # (P', m*m): the problem is min ||R X - Z||_F^2
    nvar = R.shape[1]
    if m == 1:
        from scipy.optimize import lsq_linear

        lb = np.zeros(nvar)
        if feedthrough:
            lb[-1] = -np.inf
        x = lsq_linear(R, Z[:, 0], bounds=(lb, np.full(nvar, np.inf)), method="bvls",
                       tol=1e-14, lsmr_tol=None).x
        x = np.asarray(x)
        Xs = [np.array([[max(float(v), 0.0)]]) for v in x[:P]]
        D = np.array([[float(x[P])]]) if feedthrough else np.zeros((1, 1))
        return Xs, D
    # unconstrained symmetric solution first: if every X_p is PSD up to PROJECT_TOL of its
    # norm, its projection onto the PSD cone is taken (within that margin of the optimum)
    Xu = np.linalg.lstsq(R, Z, rcond=None)[0]
    mats = [0.5 * (X.reshape(m, m) + X.reshape(m, m).T) for X in Xu]
    if all(float(np.linalg.eigvalsh(X)[0]) >= -PROJECT_TOL * float(np.linalg.norm(X, 2))
           for X in mats[:P]):
        D = mats[P] if feedthrough else np.zeros((m, m))
        return [_psd(X) for X in mats[:P]], np.asarray(D)
    import cvxpy as cp

    Xv = [cp.Variable((m, m), PSD=True) for _ in range(P)]
    Dv = cp.Variable((m, m), symmetric=True) if feedthrough else None
    allv = Xv + ([Dv] if Dv is not None else [])
    rows = cp.vstack([cp.reshape(X, (1, m * m), order="F") for X in allv])
    Zf = np.stack([Y_.reshape(m, m).reshape(-1, order="F") for Y_ in Z])
    scale = max(float(np.max(np.abs(Zf))), 1e-300)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(R @ rows - Zf / scale)))
    with contextlib.suppress(cp.error.SolverError), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "inaccurate" is judged by the checker afterwards
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                   tol_feas=1e-12, max_iter=400)
    if prob.status not in ("optimal", "optimal_inaccurate") or Xv[0].value is None:
        out = [_psd(X) for X in mats[:P]]
        return out, np.asarray(mats[P] if feedthrough else np.zeros((m, m)))
    out = [_psd(np.asarray(X.value) * scale) for X in Xv]
    D = np.asarray(Dv.value) * scale if Dv is not None else np.zeros((m, m))
    return out, np.asarray(0.5 * (D + D.T))


def _psd(X: Array) -> Array:
    lam, U = np.linalg.eigh(0.5 * (X + X.T))
    return np.asarray((U * np.clip(lam, 0, None)) @ U.T)
