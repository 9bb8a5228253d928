"""The HIGS loop of Theorem 2: admissible gains and the storage matrix of ``W``.

For a bank of HIGS on a square NI plant (channel ``i`` with gain ``k_i``, ``K = diag(k_i)``)
the storage function is ``W = 1/2 x^T Y^{-1} x + 1/2 x_h^T K^{-1} x_h - x_h^T C x``; it is
positive definite iff ``K^{-1} - C Y C^T > 0``, and ``C Y C^T = G(0)`` for a certificate of
the NI lemma, so the condition is ``lambda_max(K^{1/2} G(0) K^{1/2}) < 1``. That bank
statement is *derived* for this project (``mimo-and-digital-higs.md``, section 1), not taken
from a paper; the tests check it numerically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nicert.errors import (
    DimensionError,
    FeedthroughError,
    NonFiniteError,
    NotSquareError,
    OriginPoleError,
    ParameterError,
)
from nicert.models.plant import Plant

__all__ = ["AdmissibleGains", "StorageMatrix", "admissible_gains", "admissible_kh",
           "storage_matrix"]

Array = NDArray[Any]
_EPS = float(np.finfo(float).eps)


def _dc_gain_sym(plant: Plant) -> Array:
    """Symmetric part of ``G(0)``; a named error when ``G(0)`` is undefined."""
    try:
        g0 = plant.dc_gain()
    except ZeroDivisionError:
        raise OriginPoleError("argument 'plant': G(0) is undefined (a pole at the origin, "
                              "A singular); Theorem 2 needs det A != 0, so there is no "
                              "admissible gain range. Not covered: HIGS stability for "
                              "free-body plants (NI under free_body=True only certifies the "
                              "plant); see docs/soundness.md, 'Free-body NI'") from None
    return np.asarray(0.5 * (g0 + g0.T))


def _dc_gain_rounding(plant: Plant) -> float:
    """A bound on the rounding error of ``lambda_max(G(0))`` for ``D = 0``.

    ``G(0) = -C A^{-1} B`` is formed in the balanced coordinates of :meth:`Plant.scaling`
    (``G(0)`` does not depend on them): the solve errs by at most about
    ``n eps cond_1(A) ||A^{-1} B||`` and the product by ``n eps ||C|| ||A^{-1} B||``, so
    ``8 (n + m) eps (1 + cond_1(A)) ||C||_F ||A^{-1} B||_F`` (with a factor 8 of headroom)
    bounds the error of every entry, hence of the eigenvalue.
    """
    t = plant.scaling().t
    An = plant.A / t[:, None] * t[None, :]
    Bn = plant.B / t[:, None]
    Cn = plant.C * t[None, :]
    try:
        cond = float(np.linalg.cond(An, 1))
        X = np.linalg.solve(An, Bn)
    except np.linalg.LinAlgError:
        return math.inf
    n, m = plant.n_states, plant.B.shape[1]
    return (8.0 * (n + m) * _EPS * (1.0 + cond)
            * float(np.linalg.norm(Cn)) * float(np.linalg.norm(X)))


def admissible_kh(plant: Plant) -> float:
    """Supremum of the equal HIGS gains with ``k_h * lambda_max(G(0)) < 1``.

    Parameters
    ----------
    plant : Plant
        An NI plant (the function does not check the NI property; use :func:`certify`).

    Returns
    -------
    float
        ``1 / lambda_max(G(0))`` (SISO: ``1 / G(0)``). Every ``0 < k_h`` below it satisfies
        Theorem 2. ``inf`` only where every gain is admissible: ``C = 0`` (``G = D``), or a
        feedthrough ``D != 0`` with ``lambda_max(G(0)) <= 0`` (Theorem 2 itself assumes
        ``D = 0``; :func:`storage_matrix` refuses a feedthrough).

    Raises
    ------
    OriginPoleError
        If the plant has a pole at the origin (``G(0)`` undefined); also a
        ``ZeroDivisionError``.
    ParameterError
        If ``D = 0``, ``C != 0`` and ``lambda_max(G(0))`` is not above its rounding bound
        ``8 (n + m) eps (1 + cond_1(A)) ||C||_F ||A^{-1} B||_F`` (balanced coordinates of
        :meth:`Plant.scaling`). An NI plant with ``D = 0`` has ``G(0) = C Y C^T`` with
        ``Y > 0``, positive semidefinite and non-zero, so such a plant is not NI (e.g. a
        velocity output, ``G(0) = 0``) or its ``G(0)`` is below double precision: Theorem 2
        gives no gain bound, and ``inf`` would be a false promise.

    References
    ----------
    Theorem 2 of the paper: ``W > 0`` iff ``k_h G(0) < 1``.
    """
    gs = _dc_gain_sym(plant)
    lam = float(np.max(np.linalg.eigvalsh(gs)))
    if np.any(plant.D) or not np.any(plant.C):  # G = D, or outside Theorem 2's D = 0
        return math.inf if lam <= 0.0 else 1.0 / lam
    tol = _dc_gain_rounding(plant) if lam > 0.0 else math.inf
    if not lam > tol:
        bound = "" if math.isinf(tol) else f" (rounding bound {tol:.3g})"
        raise ParameterError(
            f"argument 'plant': lambda_max(G(0)) = {lam:.3g} is not positive{bound}, so "
            "Theorem 2 gives no gain bound: with D = 0 an NI plant has G(0) = C Y C^T, "
            "positive semidefinite and non-zero for C != 0, so this plant is not NI (e.g. a "
            "velocity output, G(0) = 0) or its G(0) is below double precision")
    return 1.0 / lam


def _gain_vector(name: str, k_h: object, m: int) -> Array:
    """``k_h`` as a float array of shape ``(m,)``: a positive finite scalar or ``m`` of them."""
    if isinstance(k_h, bool | str | bytes):
        raise ParameterError(f"argument {name!r}: expected a number or {m} numbers, "
                             f"got {k_h!r}")
    try:
        k = np.asarray(k_h, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"argument {name!r}: expected a number or {m} numbers, "
                             f"got {k_h!r}") from None
    if np.asarray(k_h).dtype == bool or (np.asarray(k_h).dtype == object and any(
            isinstance(v, bool) for v in np.asarray(k_h, dtype=object).reshape(-1))):
        raise ParameterError(f"argument {name!r}: booleans are not gains")
    if k.ndim == 0:
        k = np.full(m, float(k))
    if k.ndim != 1 or k.size != m:
        raise DimensionError(f"argument {name!r}: expected a number or {m} gains (one per "
                             f"channel), got shape {k.shape}")
    if not np.all(np.isfinite(k)):
        raise NonFiniteError(f"argument {name!r}: gains must be finite, got {k.tolist()}")
    if not np.all(k > 0):
        raise ParameterError(f"argument {name!r}: gains must be > 0, got {k.tolist()}")
    return k


@dataclass(frozen=True)
class AdmissibleGains:
    """Whether a vector of HIGS gains keeps ``W`` positive definite (derived condition).

    Attributes
    ----------
    k : ndarray, shape (m,)
        The gains ``k_i``.
    lambda_max : float
        ``lambda_max(K^{1/2} G(0) K^{1/2})`` (symmetric part of ``G(0)``).
    admissible : bool
        ``lambda_max < 1 - tol``: the bank is inside the region.
    margin : float
        ``1 - lambda_max`` (positive inside the region).
    scale_sup : float
        ``1 / lambda_max``: every ``c k`` with ``0 < c < scale_sup`` is admissible
        (``inf`` when ``lambda_max <= 0``).
    tol : float
        Rounding bound of ``lambda_max``: ``8 m eps (1 + |lambda_max|)``; a value within it
        of 1 is not called admissible.
    """

    k: Array
    lambda_max: float
    admissible: bool
    margin: float
    scale_sup: float
    tol: float


def admissible_gains(plant: Plant, k: ArrayLike) -> AdmissibleGains:
    """Decide a vector of HIGS gains: ``lambda_max(K^{1/2} G(0) K^{1/2}) < 1``.

    Parameters
    ----------
    plant : Plant
        A square NI plant with ``m`` inputs (the NI property is not checked here).
    k : float or array_like, shape (m,)
        Channel gains, positive and finite (a scalar means equal gains).

    Returns
    -------
    AdmissibleGains
        The verdict, the margin ``1 - lambda_max`` and the largest common scaling.

    Raises
    ------
    NotSquareError
        If the plant is not square.
    ParameterError, DimensionError, NonFiniteError
        If ``k`` is not ``m`` positive finite numbers.
    OriginPoleError
        If the plant has a pole at the origin (``G(0)`` undefined); also a
        ``ZeroDivisionError``.

    Notes
    -----
    ``lambda_max <= 0`` gives ``scale_sup = inf`` and ``admissible = True``: the algebraic
    condition holds for every scaling. With ``D = 0`` and ``C != 0`` that cannot happen for
    an NI plant (``G(0) = C Y C^T``), so the answer then says nothing about the loop;
    :func:`admissible_kh` refuses that case with a :class:`ParameterError`.

    Derived for this project (``mimo-and-digital-higs.md``, section 1): with ``Y`` from the
    NI lemma, ``C Y C^T = G(0)``, so the Schur complement ``K^{-1} - C Y C^T`` of ``P`` is
    positive definite iff ``lambda_max(K^{1/2} G(0) K^{1/2}) < 1``. Equal gains reduce to
    :func:`admissible_kh`. The same form as the Lanzon-Petersen DC condition with
    ``R(0) = K``.
    """
    if not isinstance(plant, Plant):
        raise ParameterError(f"argument 'plant': expected a nicert.Plant, got "
                             f"{type(plant).__name__}")
    if plant.B.shape[1] != plant.C.shape[0]:
        raise NotSquareError(f"argument 'plant': needs as many inputs as outputs, got "
                             f"{plant.B.shape[1]} inputs and {plant.C.shape[0]} outputs")
    m = plant.B.shape[1]
    kv = _gain_vector("k", k, m)
    gs = _dc_gain_sym(plant)
    sk = np.sqrt(kv)
    lam = float(np.max(np.linalg.eigvalsh(sk[:, None] * gs * sk[None, :])))
    tol = 8.0 * m * _EPS * (1.0 + abs(lam))
    return AdmissibleGains(k=kv, lambda_max=lam, admissible=bool(lam < 1.0 - tol),
                           margin=1.0 - lam, scale_sup=math.inf if lam <= 0 else 1.0 / lam,
                           tol=tol)


@dataclass(frozen=True)
class StorageMatrix:
    """``W(x, x_h) = 1/2 [x; x_h]^T P [x; x_h]`` of Theorem 2 (and its bank form).

    Attributes
    ----------
    P : ndarray, shape (n + m, n + m)
        ``[[Y^{-1}, -C^T], [-C, K^{-1}]]`` with ``K = diag(k_i)``.
    k_h : float or ndarray of shape (m,)
        The HIGS gain (scalar for equal gains given as a number, else the vector).
    is_pd : bool
        Whether ``P > 0``, decided by the Schur complement ``K^{-1} - C Y C^T > 0``
        together with ``Y > 0`` (better conditioned than the eigenvalues of ``P`` itself):
        its smallest eigenvalue must exceed the rounding bound ``schur_tol``.
    schur_min_eig : float
        Smallest eigenvalue of ``K^{-1} - C Y C^T``.
    schur_tol : float
        ``8 (n + m) eps (||K^{-1}|| + || |C| |Y| |C|^T ||)``: rounding bound of that
        eigenvalue (componentwise, so badly scaled states that ``C`` does not see do not
        inflate it).
    min_eig_rel : float
        Smallest eigenvalue of ``P`` divided by its largest (informative).
    """

    P: Array
    k_h: float | Array
    is_pd: bool
    schur_min_eig: float
    schur_tol: float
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


def _storage(plant: Plant, Y: Array, k_h: object) -> StorageMatrix:
    """``P`` for a plant, a ``Y`` of the NI lemma and the gains (internal, validated)."""
    if np.any(plant.D != 0):
        raise FeedthroughError("argument 'cert': Theorem 2 needs D = 0; this plant has a "
                               "feedthrough")
    C = plant.C
    m = C.shape[0]
    if plant.B.shape[1] != m:
        raise NotSquareError(f"argument 'cert': the HIGS loop needs a square plant, got "
                             f"{plant.B.shape[1]} inputs and {m} outputs")
    scalar = isinstance(k_h, int | float | np.floating | np.integer)
    kv = _gain_vector("k_h", k_h, m)
    L = np.linalg.cholesky(Y)  # Y > 0 is part of the certificate
    Linv = np.linalg.inv(L)
    Yinv = Linv.T @ Linv
    P = np.block([[Yinv, -C.T], [-C, np.diag(1.0 / kv)]])
    P = 0.5 * (P + P.T)
    cyc = C @ Y @ C.T
    schur = np.diag(1.0 / kv) - cyc
    schur_min = float(np.min(np.linalg.eigvalsh(0.5 * (schur + schur.T))))
    n = Y.shape[0]
    # rounding bound of the smallest eigenvalue: forming C Y C^T errs by at most
    # ~n eps |C| |Y| |C|^T entrywise, and eigvalsh adds ~m eps ||S||
    absprod = np.abs(C) @ np.abs(Y) @ np.abs(C).T
    tol = 8.0 * (n + m) * _EPS * (float(np.max(1.0 / kv)) + float(np.linalg.norm(absprod, 2)))
    ev = np.linalg.eigvalsh(P)
    return StorageMatrix(P=P, k_h=float(kv[0]) if scalar else kv, is_pd=bool(schur_min > tol),
                         schur_min_eig=schur_min, schur_tol=tol,
                         min_eig_rel=float(ev[0] / ev[-1]))


def storage_matrix(cert: object, k_h: float | ArrayLike) -> StorageMatrix:
    """Build the closed-loop storage matrix ``P`` from a NI certificate.

    Parameters
    ----------
    cert : NICertificate
        A certificate with status ``ni`` (its ``Y`` and plant are used).
    k_h : float or array_like, shape (m,)
        HIGS gain(s), positive and finite: a number (equal gains) or one per channel.

    Returns
    -------
    StorageMatrix

    Raises
    ------
    ParameterError
        If ``k_h`` is not positive and finite, or the certificate holds no ``Y``.
    DimensionError
        If ``k_h`` has the wrong number of entries.
    FeedthroughError
        If the plant has a feedthrough (Theorem 2 assumes ``D = 0``).

    References
    ----------
    Theorem 2, equation for ``W(x, x_h)``; the bank form is derived
    (``mimo-and-digital-higs.md``, section 1).
    """
    Y = getattr(cert, "Y", None)
    plant = getattr(cert, "plant", None)
    if getattr(cert, "free_body", None) is not None:
        raise ParameterError("argument 'cert': a free-body NI certificate (extended "
                             "definition) has no NI-lemma Y; the storage function of W "
                             "(Theorem 2) is not covered for it")
    if Y is None or not isinstance(plant, Plant):
        raise ParameterError("argument 'cert': needs a certificate with status 'ni' (it has "
                             "no Y)")
    if isinstance(k_h, bool) or (np.ndim(k_h) == 0 and not (
            isinstance(k_h, int | float | np.floating | np.integer)
            and math.isfinite(float(k_h)) and float(k_h) > 0)):
        raise ParameterError(f"argument 'k_h': must be positive and finite, got {k_h!r}")
    return _storage(plant, np.asarray(Y, dtype=float), k_h)
