"""Closed-form flow of one linear mode, ``z(t0 + s) = expm(M s) z(t0)``, with its events.

Without a disturbance every mode combination of a HIGS loop is a linear time-invariant flow
``dz/dt = M z`` (:mod:`nicert.higs.simulation`), so it needs no numerical integrator: the
state after a step ``h`` is ``expm(M h) z``, and inside a step it is the Taylor polynomial

    ``z(t_j + s h) = sum_k s^k (h M)^k z(t_j) / k!``,  ``0 <= s <= 1``.

The step is chosen with ``|h B|_inf <= THETA = 1/4`` where ``B = T^-1 M T`` is ``M`` balanced
by a diagonal ``T`` of powers of two (:func:`scipy.linalg.matrix_balance`; the similarity is
exact in floating point and leaves every product of the series unchanged but for the scaling).
Truncated after degree ``DEGREE``, the series has a relative error (in the balanced norm) of at
most ``THETA^(DEGREE+1) / (DEGREE+1)! / (1 - THETA)``, below ``1e-3 eps``: the flow is exact to
rounding, and one polynomial serves the step ends (``s = 1``, the matrix ``expm(M h)`` of the
sum), the root finding inside a step and the dense output.

Events are the simulator's: terminal, direction ``-1``, detected like
:func:`scipy.integrate.solve_ivp` detects them -- a step end where an event function goes from
``>= 0`` to ``<= 0`` -- on the grid ``t0 + j h``, whose phase per step is at most
``THETA`` radians of the fastest mode (``rho(M) <= |B|``), and the root is then found with
``brentq`` on the exact polynomial at relative tolerance ``4 eps`` in ``t`` (:func:`root`),
the tolerance the simulator states for every located event. Steps are taken ``BLOCK`` at a
time as one stacked matrix product.

The module is pure: no printing, no files.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["BLOCK", "DEGREE", "THETA", "ExactFlow", "ExactSolution", "advance", "exact_flow",
           "natural_step", "root"]

Array = NDArray[np.float64]
Event = Callable[[Any, Array], Any]

_EPS = float(np.finfo(float).eps)
THETA = 0.25  # |h B|_inf, B the balanced M
BLOCK = 32  # steps per stacked product


def _degree(theta: float, target: float) -> int:
    """Smallest ``K`` whose Taylor remainder bound ``theta^(K+1)/(K+1)!/(1-theta)`` <= target."""
    k = 0
    while theta ** (k + 1) / math.factorial(k + 1) / (1.0 - theta) > target:
        k += 1
    return k


DEGREE = _degree(THETA, 1e-3 * _EPS)


def root(f: Callable[[float], float], a: float, b: float) -> float:
    """Root of ``f`` in ``[a, b]`` (``f(a) >= 0 >= f(b)``) at relative tolerance ``4 eps`` in t.

    The one root finder of the simulator's events: :func:`scipy.optimize.brentq` with no
    absolute tolerance (``1e-300``), so a fast plant late in the horizon is still located to
    the resolution of ``t`` itself.
    """
    from scipy.optimize import brentq

    return float(brentq(f, a, b, xtol=1e-300, rtol=4.0 * _EPS, maxiter=200))


@dataclass(frozen=True, eq=False)
class ExactFlow:
    """Step data of ``dz/dt = M z`` (internal).

    Attributes
    ----------
    h : float
        The step in s.
    taylor : ndarray, shape (DEGREE + 1, N, N)
        ``(h M)^k / k!``.
    powers : ndarray, shape (BLOCK, N, N)
        ``Phi^j``, ``j = 1 .. BLOCK``, with ``Phi = sum_k (h M)^k / k!``, i.e. ``expm(M h)``.
    """

    h: float
    taylor: Array
    powers: Array


def natural_step(M: Array) -> float:
    """``THETA / |B|_inf`` for ``B`` the balanced ``M`` (``inf`` for ``M = 0``): the step."""
    from scipy.linalg import matrix_balance

    Bal, _ = matrix_balance(M, permute=False)
    nb = float(np.linalg.norm(Bal, np.inf))
    return THETA / nb if nb > 0 else math.inf


def exact_flow(M: Array, h_max: float) -> ExactFlow:
    """The step data of ``dz/dt = M z`` with a step of at most ``h_max`` (finite, > 0)."""
    N = M.shape[0]
    h = min(h_max, natural_step(M))
    hM = h * M
    taylor = np.empty((DEGREE + 1, N, N))
    taylor[0] = np.eye(N)
    for k in range(1, DEGREE + 1):
        taylor[k] = (hM @ taylor[k - 1]) / k
    phi = taylor.sum(axis=0)
    powers = np.empty((BLOCK, N, N))
    powers[0] = phi
    for j in range(1, BLOCK):
        powers[j] = phi @ powers[j - 1]
    return ExactFlow(h, taylor, powers)


class ExactSolution:
    """Dense output of one segment of an exact flow: callable like an ``OdeSolution``.

    Parameters
    ----------
    t0 : float
        Start of the segment.
    flow : ExactFlow
    Z : ndarray, shape (j + 1, N)
        States at ``t0 + i h``, ``i = 0 .. j``; the segment ends within one step of the last.
    """

    def __init__(self, t0: float, flow: ExactFlow, Z: Array):
        self.t0 = t0
        self.flow = flow
        self.Z = Z

    def __call__(self, t: Any) -> Array:
        """States at ``t`` (scalar: shape ``(N,)``; array of ``k`` times: ``(N, k)``)."""
        ta = np.asarray(t, dtype=float)
        tv = ta.reshape(-1)
        h = self.flow.h
        j = np.clip(np.floor((tv - self.t0) / h), 0, self.Z.shape[0] - 1).astype(np.intp)
        s = (tv - (self.t0 + j * h)) / h
        V = np.einsum("kab,jb->jka", self.flow.taylor, self.Z[j])
        S = s[:, None] ** np.arange(DEGREE + 1)
        out = np.einsum("jk,jka->aj", S, V)
        return np.asarray(out[:, 0] if ta.ndim == 0 else out, dtype=float)


def _first_down(G0: Array, G: Array) -> tuple[int, NDArray[np.intp]]:
    """First step (column of ``G``) where an event goes from ``>= 0`` to ``<= 0``, and which."""
    prev = np.concatenate([G0[:, None], G[:, :-1]], axis=1)
    down = (prev >= 0.0) & (G <= 0.0)
    cols = np.nonzero(np.any(down, axis=0))[0]
    if cols.size == 0:
        return -1, np.zeros(0, dtype=np.intp)
    c = int(cols[0])
    return c, np.nonzero(down[:, c])[0]


def _in_step(flow: ExactFlow, ta: float, za: Array) -> Callable[[float], Array]:
    """The exact state at ``t`` in the step that starts at ``(ta, za)``."""
    V = flow.taylor @ za  # (DEGREE + 1, N)
    ks = np.arange(DEGREE + 1)
    h = flow.h

    def state(t: float) -> Array:
        return np.asarray(((t - ta) / h) ** ks @ V, dtype=float)

    return state


def _locate(ev: Event, state: Callable[[float], Array], ta: float, tb: float) -> float:
    """Root of ``ev`` on the exact flow in ``[ta, tb]`` (its grid values bracket one)."""

    def f(t: float) -> float:
        return float(ev(t, state(t)))

    fa, fb = f(ta), f(tb)
    if fa < 0.0:  # the polynomial and the stepped state differ by rounding at ta
        return ta
    if fb > 0.0:  # ... or at tb: the crossing is within rounding of tb
        return tb
    return root(f, ta, tb)


def advance(flow: ExactFlow, t0: float, z0: Array, t_final: float, events: Sequence[Event]
            ) -> tuple[float, Array, int, ExactSolution, int]:
    """Run the flow from ``(t0, z0)`` to the first event or to ``t_final``.

    Parameters
    ----------
    flow : ExactFlow
    t0 : float
    z0 : ndarray, shape (N,)
    t_final : float
    events : sequence of callables
        ``ev(t, Z)`` for states ``Z`` of shape ``(N,)`` or ``(k, N)`` (vectorized over the
        leading axis); terminal, direction ``-1``.

    Returns
    -------
    t_end : float
    z_end : ndarray, shape (N,)
    i_event : int
        The event that ended the segment, ``-1`` at ``t_final``.
    solution : ExactSolution
        Dense output on ``[t0, t_end]``.
    steps : int
        Steps taken (the work of the segment).
    """
    h = flow.h
    chunks: list[Array] = [np.asarray(z0, dtype=float)[None, :]]
    z = chunks[0][0]
    j0 = 0
    G0 = np.array([float(ev(t0, z)) for ev in events], dtype=float)
    while True:
        idx = j0 + 1 + np.arange(BLOCK)
        tb = t0 + idx * h
        Zb = flow.powers @ z  # (BLOCK, N)
        keep = int(np.searchsorted(tb, t_final, side="left"))  # steps strictly before t_final
        at_end = keep < BLOCK
        if at_end:
            last = chunks[-1][-1] if keep == 0 else Zb[keep - 1]
            t_last = t0 + (j0 + keep) * h
            z_tf = _in_step(flow, t_last, last)(t_final)
            Zb = np.vstack([Zb[:keep], z_tf[None, :]])
            tb = np.concatenate([tb[:keep], [t_final]])
        G = np.stack([np.broadcast_to(np.asarray(ev(tb, Zb), dtype=float), tb.shape)
                      for ev in events]) if events else np.zeros((0, tb.size))
        col, fired = _first_down(G0, G)
        if col >= 0:
            ja = j0 + col  # grid index of the step start
            za = chunks[-1][-1] if col == 0 else Zb[col - 1]
            ta = t0 + ja * h
            tend = float(tb[col])
            state = _in_step(flow, ta, za)
            roots = [(_locate(events[i], state, ta, tend), int(i)) for i in fired]
            t_ev, i_ev = min(roots)
            chunks.append(Zb[:col])
            sol = ExactSolution(t0, flow, np.vstack(chunks))
            return t_ev, state(t_ev), i_ev, sol, ja + 1
        if at_end:
            chunks.append(Zb[:keep])
            sol = ExactSolution(t0, flow, np.vstack(chunks))
            return t_final, Zb[-1].copy(), -1, sol, j0 + keep + 1
        chunks.append(Zb)
        z = Zb[-1]
        G0 = G[:, -1]
        j0 += BLOCK
