"""The pole screen: condition 1 of Definition 1, searched in floating point.

:func:`pole_witness` looks for a pole that Definition 1 forbids and proposes a witness; the
witness counts only after :func:`nicert.check.check_witness` has proved it (an inertia
argument for a right-half-plane pole, exact rational arithmetic for a pole at the origin).
Each computed eigenvalue is judged against its own first-order error bound
(:func:`nicert.enclosures.pole_bounds`), never against the largest pole: a slow mode under fast
ones is resolved or left undecided, and ``A = diag(1e-8, -1e6)`` has a pole at ``+1e-8``, not
at the origin.
"""

from __future__ import annotations

import numpy as np

from nicert.check import Witness
from nicert.enclosures import pole_bounds_full
from nicert.plant import Plant

__all__ = ["PoleScreen", "pole_screen", "pole_witness"]


class PoleScreen:
    """Poles of a realization sorted into what floating point can and cannot decide.

    Parameters
    ----------
    plant : Plant
        A realization; its eigenvalues are the candidate poles.

    Attributes
    ----------
    poles : ndarray of complex, shape (n,)
    err : ndarray, shape (n,)
        First-order error bound of each computed pole.
    rhp : ndarray of bool
        ``Re p > err``: resolved in the open right half plane.
    origin : ndarray of bool
        ``|p| <= err``: not resolved away from the origin.
    unresolved : ndarray of bool
        ``|Re p| <= err`` but away from the origin: on the imaginary axis within precision.
    axis : ndarray of bool
        Proved to lie exactly on the imaginary axis (an inclusion of a block with
        ``S A S = -A``, see :func:`nicert.enclosures.pole_bounds_full`).
    """

    def __init__(self, plant: Plant) -> None:
        self.poles, self.err, self.axis = pole_bounds_full(plant.A)
        self.rhp = self.poles.real > self.err
        self.origin = np.abs(self.poles) <= self.err
        self.unresolved = (np.abs(self.poles.real) <= self.err) & ~self.origin


def pole_screen(plant: Plant) -> PoleScreen:
    """Classify the poles of ``plant`` (see :class:`PoleScreen`), once per plant.

    The screen is memoized in :attr:`Plant.memo` (a plant is immutable), so the pole screen
    of :func:`nicert.certify` and that of the frequency test share one computation.

    Parameters
    ----------
    plant : Plant
    """
    done = plant.memo.get("pole_screen")
    if not isinstance(done, PoleScreen):
        done = PoleScreen(plant)
        plant.memo["pole_screen"] = done
    return done


def pole_witness(plant: Plant, screen: PoleScreen | None = None) -> Witness | None:
    """Propose a witness for a forbidden pole (right half plane or origin), if any.

    Parameters
    ----------
    plant : Plant
        A minimal realization.
    screen : PoleScreen, optional
        The classification, when the caller already has it.

    Returns
    -------
    Witness or None
        A ``pole`` witness (not yet verified), or ``None``.

    References
    ----------
    Definition 1, condition 1 of the paper.
    """
    sc = screen or pole_screen(plant)
    if np.any(sc.rhp):
        k = int(np.argmax(np.where(sc.rhp, sc.poles.real - sc.err, -np.inf)))
        p = complex(sc.poles[k])
        return Witness("pole", f"a pole in the right half plane at {p:.6g} (error bound "
                       f"{sc.err[k]:.2g})", pole_real=p.real, pole_imag=p.imag)
    if np.any(sc.origin):
        return Witness("pole", "a pole at the origin (A is singular)", pole_real=0.0,
                       pole_imag=0.0)
    # SISO: near-axis poles closer to each other than their error bounds are a repeated axis
    # pole (a minimal SISO realization has one Jordan block per eigenvalue); a MIMO plant
    # may repeat a semisimple axis pole legitimately (a residue of rank > 1)
    if plant.n_io != 1:
        return None
    idx = np.flatnonzero(sc.unresolved & (sc.poles.imag > 0))
    for a in idx:
        for b in idx:
            if b > a and abs(sc.poles[a] - sc.poles[b]) <= sc.err[a] + sc.err[b]:
                w = float(0.5 * (sc.poles[a].imag + sc.poles[b].imag))
                return Witness("pole", f"a repeated pole (order > 1) on the imaginary axis "
                               f"at {w:.6g}j", pole_real=0.0, pole_imag=w)
    return None
