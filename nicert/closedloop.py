"""The HIGS loop of Theorem 2: the admissible gain range and the storage matrix of ``W``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.plant import Plant

__all__ = ["StorageMatrix", "admissible_kh", "storage_matrix"]

Array = NDArray[Any]


def admissible_kh(plant: Plant) -> float:
    """Supremum of the HIGS gains with ``k_h * lambda_max(G(0)) < 1``.

    Parameters
    ----------
    plant : Plant
        An NI plant (the function does not check the NI property; use :func:`certify`).

    Returns
    -------
    float
        ``1 / lambda_max(G(0))`` (SISO: ``1 / G(0)``), or ``inf`` when
        ``lambda_max(G(0)) <= 0``. Every ``0 < k_h`` below it satisfies Theorem 2.

    Raises
    ------
    ZeroDivisionError
        If the plant has a pole at the origin (``G(0)`` undefined).

    References
    ----------
    Theorem 2 of the paper: ``W > 0`` iff ``k_h G(0) < 1``.
    """
    g0 = plant.dc_gain()
    lam = float(np.max(np.linalg.eigvalsh(0.5 * (g0 + g0.T))))
    return math.inf if lam <= 0.0 else 1.0 / lam


@dataclass(frozen=True)
class StorageMatrix:
    """``W(x, x_h) = 1/2 [x; x_h]^T P [x; x_h]`` of Theorem 2.

    Attributes
    ----------
    P : ndarray, shape (n + m, n + m)
        ``[[Y^{-1}, -C^T], [-C, I / k_h]]``.
    k_h : float
        The HIGS gain.
    is_pd : bool
        Whether ``P > 0``, decided by the Schur complement ``I/k_h - C Y C^T > 0`` together
        with ``Y > 0`` (better conditioned than the eigenvalues of ``P`` itself).
    schur_min_eig : float
        Smallest eigenvalue of ``I/k_h - C Y C^T``.
    min_eig_rel : float
        Smallest eigenvalue of ``P`` divided by its largest (informative).
    """

    P: Array
    k_h: float
    is_pd: bool
    schur_min_eig: float
    min_eig_rel: float

    def W(self, x: NDArray[np.float64], xh: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Evaluate ``W(x, x_h)``.

        Parameters
        ----------
        x : ndarray, shape (n,) or (k, n)
            Plant states.
        xh : float or ndarray, shape (k,) or (k, m)
            HIGS states.

        Returns
        -------
        ndarray, shape (k,)
        """
        xa = np.atleast_2d(np.asarray(x, dtype=float))
        xha = np.asarray(xh, dtype=float).reshape(xa.shape[0], -1)
        z = np.hstack([xa, xha])
        return np.asarray(0.5 * np.einsum("ki,ij,kj->k", z, self.P, z))


def storage_matrix(cert: object, k_h: float) -> StorageMatrix:
    """Build the closed-loop storage matrix ``P`` from a NI certificate.

    Parameters
    ----------
    cert : NICertificate
        A certificate with status ``ni`` (its ``Y`` and plant are used).
    k_h : float
        HIGS gain, positive and finite.

    Returns
    -------
    StorageMatrix

    Raises
    ------
    ValueError
        If ``k_h`` is not positive and finite, the certificate holds no ``Y``, or the plant
        has a feedthrough (Theorem 2 assumes ``D = 0``).

    References
    ----------
    Theorem 2, equation for ``W(x, x_h)``.
    """
    if not (isinstance(k_h, (int, float)) and math.isfinite(k_h) and k_h > 0):
        raise ValueError(f"argument 'k_h': must be positive and finite, got {k_h!r}")
    Y = getattr(cert, "Y", None)
    plant = getattr(cert, "plant", None)
    if Y is None or not isinstance(plant, Plant):
        raise ValueError("argument 'cert': needs a certificate with status 'ni' (it has no Y)")
    if np.any(plant.D != 0):
        raise ValueError("argument 'cert': Theorem 2 needs D = 0; this plant has a feedthrough")
    C = plant.C
    m = plant.n_io
    L = np.linalg.cholesky(Y)  # Y > 0 is part of the certificate
    Linv = np.linalg.inv(L)
    Yinv = Linv.T @ Linv
    P = np.block([[Yinv, -C.T], [-C, np.eye(m) / k_h]])
    P = 0.5 * (P + P.T)
    schur = np.eye(m) / k_h - C @ Y @ C.T
    schur_min = float(np.min(np.linalg.eigvalsh(0.5 * (schur + schur.T))))
    ev = np.linalg.eigvalsh(P)
    tol = 1e-12 / k_h
    return StorageMatrix(P=P, k_h=float(k_h), is_pd=bool(schur_min > tol),
                         schur_min_eig=schur_min, min_eig_rel=float(ev[0] / ev[-1]))
