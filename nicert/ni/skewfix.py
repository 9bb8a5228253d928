"""The smallest repair of a skew ``G(0)`` (and ``D``): a skew correction term, bound proved.

Any NI plant has ``D = D^T`` and ``G(0) = G(0)^T`` (``j(G - G^*)`` is ``>= 0`` for ``w > 0``,
``<= 0`` for ``w < 0`` by ``G(-jw) = conj G(jw)``, and continuous at ``0``). So every NI
model ``G'`` has ``||G' - G||_inf >= ||skew G(0)||_2`` (``skew X = (X - X^T) / 2``; for any
symmetric ``S``, ``||X - S|| >= ||skew(X - S)|| = ||skew X||``). This is the size the
violation report gives a ``dc_gain`` witness (:mod:`nicert.ni.violation`).

Symmetrising every residue (:mod:`nicert.ni.repair`'s projection) costs far more on lightly
damped plants: the skew part of a resonant residue is amplified by the resonance. Instead
[derived], keep ``G`` and subtract a skew term that decays at both ends::

    G'(s) = G(s) - skew D - K(s),   K(s) = (X1 s + X0) / (s^2 + beta s + gamma)

with ``X0 = gamma S0`` (``S0 = skew(G(0) - D)``: ``K(0) = S0``, so ``G'(0)`` is symmetric)
and ``X1 = (X0 - S2) / beta`` (``S2 = skew(C A B)``: the ``1/s^2`` Markov coefficient of
``K`` is ``X0 - beta X1 = S2``, so that of ``G'`` is symmetric). Why those two: with
``G = sum_k M_k / s^k`` at high frequency, a skew coefficient at an *odd* power contributes
nothing to ``j(G - G^*)`` (``j(X/(jw)^k - X^T/(-jw)^k) = 0`` for skew ``X``, odd ``k``) and
one at an even power contributes ``+-||X|| / w^k``, which must not dominate the ``1/w^3``
decay of the NI part; at low frequency the same holds with ``G(0)``. The rest of the
response moves by ``O(||S0||)``, far below the positive part of ``j(G - G^*)`` away from the
two ends: :func:`nicert.certify` decides whether that suffices (the candidate is only a
proposal).

**Bound** (rigorous for the realized term): with ``beta^2 >= 2 gamma`` (damping ratio
``>= 1/sqrt 2``), ``|d(jw)|^2 = w^4 + (beta^2 - 2 gamma) w^2 + gamma^2 >= gamma^2`` and
``>= beta^2 w^2``, so ``||K(jw)|| <= ||X0|| / gamma + ||X1|| / beta`` and::

    ||G' - G||_inf <= ||skew D|| + ||X0|| / gamma + ||X1|| / beta
                    = ||skew D|| + ||S0|| + ||S0 - S2 / gamma|| gamma / beta^2,

so the ratio to the floor ``||skew G(0)||`` tends to 1 as ``beta^2 / gamma`` grows (2-norms,
rounded up by :data:`ROUND_UP`; ``||skew D||`` is that of the stored ``D - (D + D^T) / 2``
plus its rounding, see :func:`_dd_bound`).
``gamma = w_c^2`` is chosen to make ``S0 - S2 / gamma`` small; ``beta = 2 zeta w_c``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.models.plant import Plant

__all__ = ["ROUND_UP", "SkewFix", "skew_candidates"]

Array = NDArray[Any]

#: Factor rounding a float 2-norm up to a bound of the exact one: LAPACK's SVD is backward
#: stable, its largest singular value is that of ``X + E`` with ``||E|| <= p(m) u ||X||`` for a
#: modest polynomial ``p`` (Demmel, *Applied Numerical Linear Algebra*, 5.4); 1e-12 is
#: ``p(m) u`` for ``p(m) = 4500``, which covers ``m`` up to a few dozen with a wide margin.
ROUND_UP = 1.0 + 1e-12
#: Damping ratios tried for the correction (``>= 1/sqrt 2`` is needed by the bound).
ZETAS = (2.0, 1.0)


@dataclass(frozen=True)
class SkewFix:
    """A repaired plant ``G - skew D - K`` and the proved bound on the change.

    Attributes
    ----------
    plant : Plant
        The repaired realization (the given states, then ``2 m`` correction states).
    bound : float
        Proved bound on ``||G' - G||_inf`` (absolute), from the module docstring.
    floor : float
        ``max(||skew G(0)||_2, ||skew D||_2)`` (floats): no NI model is closer.
    detail : str
        The parameters, for the report.
    d_feed : ndarray, shape (m, m)
        ``(D + D^T) / 2 - D`` as stored.
    K : Plant or None
        The correction term (``None`` when only ``D`` is changed): ``G' - G = d_feed - K``.
    """

    plant: Plant
    bound: float
    floor: float
    detail: str
    d_feed: Array
    K: Plant | None

    def change(self, omega: Array) -> NDArray[np.complex128]:
        """``G'(j omega) - G(j omega)``, shape ``(k, m, m)`` (from the correction alone).

        Parameters
        ----------
        omega : ndarray, shape (k,)
            Frequencies in rad/s.

        Returns
        -------
        ndarray of complex
        """
        out = np.broadcast_to(self.d_feed.astype(complex), (omega.size, *self.d_feed.shape)).copy()
        if self.K is not None:  # K = (X1 s + X0) / (s^2 + beta s + gamma), its stored floats
            m = self.d_feed.shape[0]
            gamma, beta = -self.K.A[m, 0], -self.K.A[m, m]
            s = 1j * omega[:, None, None]
            out -= (self.K.C[:, m:] * s + self.K.C[:, :m]) / (s * s + beta * s + gamma)
        return out


def _skew(X: Array) -> Array:
    return np.asarray(0.5 * (X - X.T))


def _norm_up(X: Array) -> float:
    return float(np.linalg.norm(X, 2)) * ROUND_UP


def _dd_bound(D: Array, Dsym: Array) -> float:
    """A bound on ``||Dsym - D||_2`` for the stored ``Dsym = fl((D + D^T) / 2)``.

    Entry by entry ``Dsym_ij = (D_ij + D_ji)(1 + d) / 2`` with ``|d| <= u``, so
    ``|Dsym_ij - D_ij| <= |D_ji - D_ij| / 2 + u |Dsym_ij|`` (to first order) and the 2-norm is
    at most ``||skew D||_2 + u ||Dsym||_F``, with ``skew D`` exact in floats (a rounded
    difference, halved).
    """
    u = 2.0**-53
    return (_norm_up(_skew(D)) + 2 * u * float(np.linalg.norm(Dsym))) * ROUND_UP


def _build(plant: Plant, S0: Array, S2: Array, Dsym: Array, wc: float, zeta: float,
           name: str) -> tuple[Plant, Plant, float]:
    m, n = plant.n_io, plant.n_states
    gamma = wc * wc
    beta = 2.0 * zeta * wc
    if not beta * beta >= 2.0 * gamma:  # the bound needs it (holds for zeta >= 1/sqrt 2)
        raise ValueError("damping ratio below 1/sqrt(2)")
    X0 = gamma * S0
    X1 = (X0 - S2) / beta
    eye = np.eye(m)
    Z = np.zeros((m, m))
    Ac = np.block([[Z, eye], [-gamma * eye, -beta * eye]])
    A = np.block([[plant.A, np.zeros((n, 2 * m))], [np.zeros((2 * m, n)), Ac]])
    B = np.vstack([plant.B, Z, eye])
    C = np.hstack([plant.C, -X0, -X1])
    new = Plant(A, B, C, Dsym, name=name)
    K = Plant(Ac, np.vstack([Z, eye]), np.hstack([X0, X1]))
    # X0, X1, gamma and beta are the stored floats: the realized K is exactly
    # (X1 s + X0) / (s^2 + beta s + gamma), so the bound is about the stored plant
    return new, K, _norm_up(X0) / gamma + _norm_up(X1) / beta


def skew_candidates(plant: Plant, *, max_tries: int = 6, name: str = "") -> list[SkewFix]:
    """Skew corrections of a strictly stable plant, best bound first.

    Parameters
    ----------
    plant : Plant
        A plant with every pole in ``Re s < 0`` (``G(0)`` exists).
    max_tries : int
        How many corner frequencies ``w_c`` (times the damping ratios of :data:`ZETAS`): the
        least-squares one, then 5 log-spaced over the poles' magnitudes.
    name : str
        Label of the repaired plants.

    Returns
    -------
    list of SkewFix
        Empty when ``G(0)`` and ``D`` are symmetric (nothing to correct) or ``G(0)`` is not
        finite.
    """
    D = plant.D
    skD = _skew(D)
    try:
        G0 = plant.dc_gain()
    except ZeroDivisionError:
        return []
    if not np.all(np.isfinite(G0)):
        return []
    S0 = _skew(G0 - D)
    S2 = _skew(plant.C @ plant.A @ plant.B)
    floor = max(float(np.linalg.norm(_skew(G0), 2)), float(np.linalg.norm(skD, 2)))
    if not np.any(S0) and not np.any(skD):
        return []
    mag = np.abs(plant.poles())
    lo, hi = float(np.min(mag)), float(np.max(mag))
    wcs = [float(x) for x in np.geomspace(lo, hi, 5)] if hi > lo else [lo]
    # gamma making S0 - S2 / gamma smallest (least squares in 1 / gamma), if positive
    s2 = float(np.sum(S2 * S2))
    t = float(np.sum(S0 * S2)) / s2 if s2 > 0 else 0.0
    if t > 0:
        wcs.insert(0, float(np.clip(1.0 / np.sqrt(t), lo / 10, hi * 10)))
    Dsym = np.asarray(0.5 * (D + D.T))  # exactly symmetric in floats
    dd = _dd_bound(D, Dsym) if np.any(skD) else 0.0
    if not np.any(S0) and not np.any(S2):  # only D is skew: symmetrise it, nothing else
        return [SkewFix(plant=Plant(plant.A, plant.B, plant.C, Dsym, name=name), bound=dd,
                        floor=floor, detail="D symmetrised", d_feed=Dsym - D, K=None)]
    out = []
    for wc in wcs[:max_tries]:
        for zeta in ZETAS:
            new, K, kb = _build(plant, S0, S2, Dsym, wc, zeta, name)
            out.append(SkewFix(plant=new, bound=dd + kb, floor=floor, d_feed=Dsym - D, K=K,
                               detail=f"skew correction (X1 s + X0) / (s^2 + 2 zeta w_c s + "
                                      f"w_c^2), w_c = {wc:.4g} rad/s, zeta = {zeta:g}"))
    out.sort(key=lambda f: f.bound)
    return out
