"""Weighted least-squares re-fit of NI residues with the poles fixed (repair, step 4).

After the projection of :mod:`nicert.ni.repair` the poles stay; the residues are fitted
again to the given modal form on a dense grid, in the NI class ``D = D^T``,
``R_k / ((s - p_k)(s - conj p_k))`` with ``R_k >= 0`` and ``Q_l / (s - a_l)`` with
``Q_l >= 0`` (theory note §1): a convex problem, solved by
:func:`nicert.ni.psdfit.fit_psd_residues` (BVLS for SISO, cvxpy + Clarabel for MIMO), the
same fit :func:`nicert.fit_ni` uses. A projection changes each term alone; the re-fit lets
the other terms take up what a dropped or clipped residue leaves, where the weights say.

**Grid**: :func:`fit_grid`, log-spaced over the poles' range and refined around every
resonance (points within ``8 |Re p|`` of ``Im p``). **Weights**: 1, or with a ``band``
1 inside it and :data:`OUTSIDE_WEIGHT` outside (the band where the model must stay closest).
The target is the modal form itself, so the fit's error is the change of the modal form (the
bound of :mod:`nicert.ni.supbound` is taken on it afterwards).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.ni.modalform import ModalTerms
from nicert.ni.psdfit import fit_psd_residues, ni_basis

__all__ = ["OUTSIDE_WEIGHT", "fit_grid", "refit_residues"]

Array = NDArray[Any]

#: Weight of the points outside ``band`` (inside: 1).
OUTSIDE_WEIGHT = 1e-2
#: Log-spaced points of the re-fit grid, and points around each resonance.
LOG_POINTS = 400
PER_POLE = 17


def fit_grid(t: ModalTerms, band: tuple[float, float] | None = None) -> Array:
    """The re-fit grid: log-spaced from ``min |p| / 100`` to ``max |p| * 100``, dense at poles.

    Parameters
    ----------
    t : ModalTerms
    band : (float, float), optional
        Its points are added (log-spaced, :data:`LOG_POINTS`).

    Returns
    -------
    ndarray, shape (N,)
    """
    poles = [p for p, _, _ in t.pairs] + [complex(a) for a, _ in t.reals]
    mag = np.abs(np.asarray(poles))
    parts = [np.geomspace(float(mag.min()) / 100, float(mag.max()) * 100, LOG_POINTS)]
    for p, _, _ in t.pairs:
        parts.append(p.imag + abs(p.real) * np.linspace(-8.0, 8.0, PER_POLE))
    if band is not None:
        parts.append(np.geomspace(band[0], band[1], LOG_POINTS))
    w = np.concatenate(parts)
    return np.unique(w[w > 0])


def refit_residues(t: ModalTerms, w: Array, weights: Array, *, feedthrough: bool
                   ) -> ModalTerms:
    """Fit PSD residues on the poles of ``t`` to ``t``'s own response at ``w``.

    Parameters
    ----------
    t : ModalTerms
        The given modal form (any residues).
    w : ndarray, shape (N,)
        Frequencies (rad/s).
    weights : ndarray, shape (N,)
        Non-negative weights of the squared errors' square roots (``w_i`` of
        :func:`~nicert.ni.psdfit.fit_psd_residues`).
    feedthrough : bool
        Fit a symmetric ``D`` (else ``D = 0``).

    Returns
    -------
    ModalTerms
        On the same poles in the same order: ``N1 = 0``, ``N0 = R_k >= 0``, ``Q_l >= 0``.
    """
    m = t.D.shape[0]
    poles = np.array([p for p, _, _ in t.pairs] + [complex(a) for a, _ in t.reals])
    w0 = float(np.max(np.abs(poles)))
    G = t.response(w)
    gscale = float(np.max(np.linalg.norm(G, axis=(1, 2))))
    Phi, _ = ni_basis(1j * w / w0, poles / w0)
    Xs, D = fit_psd_residues(Phi, G.reshape(w.size, m * m) / gscale, weights, m, feedthrough)
    k = len(t.pairs)
    pairs = [(p, np.zeros((m, m)), np.asarray(X) * gscale * w0**2)
             for (p, _, _), X in zip(t.pairs, Xs[:k], strict=True)]
    reals = [(a, np.asarray(X) * gscale * w0) for (a, _), X in zip(t.reals, Xs[k:], strict=True)]
    Dn = np.asarray(D) * gscale if feedthrough else np.zeros((m, m))
    return ModalTerms(D=Dn, pairs=pairs, reals=reals)
