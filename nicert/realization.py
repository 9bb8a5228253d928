"""Minimality of a realization: orthogonal staircase (block Arnoldi) reduction.

The NI lemma (Lemma 1 of the paper) needs a minimal realization. :func:`controllable_basis`
computes an orthonormal basis of the controllable subspace with the orthogonal staircase
algorithm, which is numerically stable and costs ``O(n^3)``; :func:`minimal_part` applies it
twice (controllability, then observability of the result).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from nicert.errors import NicertError, NotMinimalError
from nicert.plant import Plant

__all__ = ["MinimalityReport", "controllable_basis", "minimal_part"]

Array = NDArray[Any]


def controllable_basis(A: Array, B: Array, *, rtol: float = 1e-10) -> Array:
    """Orthonormal basis of the controllable subspace of ``(A, B)``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    rtol : float
        A new Krylov direction counts when its norm exceeds ``rtol * max(||A||, ||B||)``
        (after the data are balanced by the caller).

    Returns
    -------
    ndarray, shape (n, r)
        Columns spanning the controllable subspace (``r = n`` when controllable).
    """
    n = A.shape[0]
    scale = max(float(np.linalg.norm(A)), float(np.linalg.norm(B)), 1e-300)
    tol = rtol * scale
    basis = np.zeros((n, 0))
    block = B.copy()
    for _ in range(n):
        # orthogonalise twice against the basis (classical Gram-Schmidt, repeated)
        for _rep in range(2):
            if basis.shape[1]:
                block = block - basis @ (basis.T @ block)
        if block.size == 0:
            break
        U, s, _ = sla.svd(block, full_matrices=False, check_finite=False)
        r = int(np.count_nonzero(s > tol))
        if r == 0:
            break
        new = U[:, :r]
        basis = np.hstack([basis, new])
        if basis.shape[1] >= n:
            break
        block = A @ new
    return basis


@dataclass(frozen=True)
class MinimalityReport:
    """How far a realization is from minimal.

    Attributes
    ----------
    n_states : int
        States of the given realization.
    n_controllable : int
        Dimension of the controllable subspace.
    n_minimal : int
        Order of the minimal realization.
    """

    n_states: int
    n_controllable: int
    n_minimal: int

    @property
    def is_minimal(self) -> bool:
        """Whether no state can be removed."""
        return self.n_minimal == self.n_states


def _markov_zero(A: Array, B: Array, C: Array) -> bool:
    """Whether every Markov parameter ``C A^k B`` (``k < n``) is zero in floating point.

    A nonzero one proves nothing small, but a zero test is all that is needed before saying
    that ``G`` is constant (each power is rescaled by its largest entry against overflow).
    """
    v = np.array(B, dtype=float)
    for _ in range(A.shape[0]):
        if np.any(C @ v != 0):
            return False
        v = A @ v
        top = float(np.max(np.abs(v))) if v.size else 0.0
        if top == 0.0:
            return True
        if not math.isfinite(top):
            return False
        v /= top
    return True


def minimal_part(plant: Plant, *, rtol: float = 1e-10) -> tuple[Plant, MinimalityReport]:
    """Return a minimal realization of ``plant`` and a report.

    When the plant is already minimal the *same object* is returned, so callers keep their
    coordinates (and their certificates stay in those coordinates).

    Parameters
    ----------
    plant : Plant
    rtol : float
        Rank tolerance relative to the balanced data.

    Raises
    ------
    NotMinimalError
        If no state is both controllable and observable (``G`` is constant).
    """
    scaled, sc = plant.scaled()
    A, B, C = scaled.A, scaled.B, scaled.C
    n = plant.n_states
    Vc = controllable_basis(A, B, rtol=rtol)
    nc = Vc.shape[1]
    Ac, Cc = Vc.T @ A @ Vc, C @ Vc
    Vo = controllable_basis(Ac.T, Cc.T, rtol=rtol)
    no = Vo.shape[1]
    report = MinimalityReport(n_states=n, n_controllable=nc, n_minimal=no)
    if no == n:
        return plant, report
    if no == 0 and not _markov_zero(A, B, C):
        # the rank decisions found no state both controllable and observable, but a Markov
        # parameter C A^k B is not zero: G is not constant (data too badly scaled for the
        # rank tolerance); keep the given realization rather than claim otherwise
        return plant, MinimalityReport(n_states=n, n_controllable=nc, n_minimal=n)
    if no == 0:
        raise NotMinimalError(
            "argument 'plant': no state is both controllable and observable, so "
            "G(s) = D is constant; there is no NI-lemma matrix Y to certify (a constant G is "
            "NI exactly when D = D^T)")
    # map back to the original scale: the scaled plant is G(alpha s)/(beta gamma)
    T = Vc @ Vo  # scaled-state basis of the minimal part
    Am = (T.T @ A @ T) * sc.alpha
    Bm = (T.T @ B) * (sc.alpha * sc.beta)
    Cm = (C @ T) * sc.gamma
    try:
        return Plant(Am, Bm, Cm, plant.D, name=plant.name), report
    except NicertError:  # the reduced data leave the accepted range (entries up to ||A||_2)
        return plant, MinimalityReport(n_states=n, n_controllable=nc, n_minimal=n)
