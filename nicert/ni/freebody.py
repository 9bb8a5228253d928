"""Poles at the origin: the states a realization integrates but that ``G`` does not.

Engineers integrate a velocity output to position by appending integrator states,
``A = [[A_xx, 0], [A_zx, 0]]``, ``B = [B_x; 0]``, ``C = [C_x, C_z]`` (the states ``z`` have a
zero column of ``A`` and a zero row of ``B``). ``A`` is singular, but when the velocity output
has ``G_v(0) = 0`` the origin is not a pole of ``G``: the integrator is an uncontrollable
mode. :func:`remove_integrators` proves that **exactly** and returns a realization of the same
transfer function without those states, which the usual pipeline then certifies.

The argument ([derived]; every step below is checked in exact rational arithmetic on the
float data, so no rounding enters the claim):

- Let ``y`` (a float matrix) satisfy ``y A_xx + A_zx = 0`` and ``y B_x = 0`` exactly.
- In the coordinates ``w = z + y x`` (an exact, invertible change of coordinates:
  ``T = [[I, 0], [y, I]]``), ``w' = A_zx x + y (A_xx x + B_x u) = 0``: ``w`` is constant,
  and zero from a zero initial state.
- The output is ``C_x x + C_z z = (C_x - C_z y) x + C_z w``, so
  ``G(s) = (C_x - C_z y) (sI - A_xx)^{-1} B_x + D`` exactly.
- The new output matrix ``C_x - C_z y`` is computed in floating point and accepted only if it
  equals the exact rational value.

A ``y`` is proposed from a float solve (then small entries snapped to zero), and, for up to
:data:`EXACT_SOLVE_MAX` states, from the exact rational solve when its entries are floats.
When no proposal passes the exact checks, nothing is claimed and the pipeline reports the
pole at the origin as before.

Free-body modes proper (poles of ``G`` at the origin, e.g. a rigid-body mode) are not NI under
Definition 1 of the seed paper (the witness is the exact Hankel-rank test of
:mod:`nicert.ni.check`). Under the extended definition of Mabrok, Kallapur, Petersen and
Lanzon (IEEE TAC 59(10), 2014), stated in docs/soundness.md,
:func:`nicert.ni.extended.certify_free_body` (``nicert.certify(plant, free_body=True)``) decides
them with the exact proofs and
witnesses of :mod:`nicert.ni.origin`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import flint
import numpy as np
from numpy.typing import NDArray

from nicert.models.plant import Plant
from nicert.ni.enclosures import exact

__all__ = ["EXACT_SOLVE_MAX", "IntegratorRemoval", "integrator_states", "origin_note",
           "remove_integrators"]

Array = NDArray[Any]

#: Largest number of remaining states for the exact rational solve of ``y A_xx = -A_zx``
#: (its cost grows quickly with the bit length of the entries).
EXACT_SOLVE_MAX = 60
#: Entries of the float ``y`` below this fraction of its largest entry are proposed as zero
#: (a proposal only: the exact check decides).
_SNAP_RTOL = 1e-12


@dataclass(frozen=True)
class IntegratorRemoval:
    """An exact realization of the same ``G`` without uncontrollable integrator states.

    Attributes
    ----------
    plant : Plant
        ``(A_xx, B_x, C_x - C_z y, D)``: exactly the transfer function of the given plant.
    removed : tuple of int
        Indices of the removed states in the given realization.
    detail : str
        A sentence for people.
    """

    plant: Plant
    removed: tuple[int, ...]
    detail: str


def integrator_states(plant: Plant) -> NDArray[np.intp]:
    """States with an exactly zero column of ``A`` and an exactly zero row of ``B``.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    ndarray of int
        Their indices (empty when there are none).
    """
    zero_col = ~np.any(plant.A != 0, axis=0)
    zero_row = ~np.any(plant.B != 0, axis=1)
    return np.nonzero(zero_col & zero_row)[0]


def _is_zero(M: flint.fmpq_mat) -> bool:
    return all(M[i, j] == 0 for i in range(M.nrows()) for j in range(M.ncols()))


def _proposals(Axx: Array, Azx: Array) -> list[Array]:
    out: list[Array] = []
    try:
        y = -np.linalg.solve(Axx.T, Azx.T).T
    except np.linalg.LinAlgError:
        y = None
    if y is not None and np.all(np.isfinite(y)):
        out.append(y)
        snapped = np.where(np.abs(y) <= _SNAP_RTOL * float(np.max(np.abs(y), initial=0.0)),
                           0.0, y)
        out.append(snapped)
    if Axx.shape[0] <= EXACT_SOLVE_MAX:
        try:
            ye = (exact(Axx).transpose().solve(-exact(Azx).transpose())).transpose()
        except ZeroDivisionError:  # A_xx singular: the origin is a pole of the rest too
            ye = None
        if ye is not None:
            yf = np.array([[float(ye[i, j]) for j in range(ye.ncols())]
                           for i in range(ye.nrows())])
            out.append(yf)
    return out


def remove_integrators(plant: Plant) -> IntegratorRemoval | None:
    """Remove appended integrator states that ``G`` does not see, with an exact proof.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    IntegratorRemoval or None
        The equivalent realization, or ``None`` when the plant has no integrator states (see
        :func:`integrator_states`) or no proposal passed the exact checks of the module
        docstring (then the origin may well be a pole of ``G``).
    """
    Z = integrator_states(plant)
    if Z.size == 0 or Z.size == plant.n_states:
        return None
    X = np.setdiff1d(np.arange(plant.n_states), Z)
    A, B, C = plant.A, plant.B, plant.C
    Axx, Azx, Bx = A[np.ix_(X, X)], A[np.ix_(Z, X)], B[X]
    Cx, Cz = C[:, X], C[:, Z]
    eAxx, eAzx, eBx = exact(Axx), exact(Azx), exact(Bx)
    for y in _proposals(Axx, Azx):
        ey = exact(y)
        if not (_is_zero(ey * eAxx + eAzx) and _is_zero(ey * eBx)):
            continue
        Cn = Cx - Cz @ y
        if not _is_zero(exact(Cn) - (exact(Cx) - exact(Cz) * ey)):
            continue
        try:
            new = Plant(Axx, Bx, Cn, plant.D, name=plant.name)
        except ValueError:  # pragma: no cover - an entry beyond the accepted range
            continue
        return IntegratorRemoval(
            plant=new, removed=tuple(int(i) for i in Z),
            detail=f"{Z.size} integrator state(s) {', '.join(str(int(i)) for i in Z)} are "
                   "uncontrollable (proved in exact rational arithmetic: w = z + y x is "
                   "constant); the realization without them has exactly the same G")
    return None


def origin_note() -> str:
    """What nicert says about a plant whose transfer function has a pole at the origin.

    Returns
    -------
    str
        One sentence: not NI under Definition 1; the extended (free-body) definition is not
        certified.
    """
    return ("under Definition 1 (the seed paper's) a pole of G at the origin is not allowed; "
            "the extended free-body definition (Mabrok, Kallapur, Petersen, Lanzon, IEEE TAC "
            "2014) admits double poles at 0 with a PSD s^2 G(s) limit: certify with "
            "free_body=True (CLI: --free-body); the HIGS results need a finite G(0) either way")

