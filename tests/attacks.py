"""Generators of the attack classes of the soundness suite (plants and forged files).

Each generator states the truth it builds in; the tests confirm it with :mod:`oracle`
(mpmath, independent of nicert) before judging nicert's verdict.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize_scalar

from nicert import Plant


def _rotation(rng: np.random.Generator, n: int) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def coordinates(rng: np.random.Generator, n: int, cond: float) -> np.ndarray:
    """A random change of coordinates with condition number ``cond``."""
    if cond <= 1:
        return np.eye(n)
    s = np.logspace(0, -math.log10(cond), n)
    return _rotation(rng, n) @ np.diag(s) @ _rotation(rng, n)


def _transform(Am: np.ndarray, Bm: np.ndarray, Cm: np.ndarray, T: np.ndarray) -> Plant:
    Ti = np.linalg.inv(T)
    return Plant(T @ Am @ Ti, T @ Bm, Cm @ Ti)


def _modal_G(w: np.ndarray, om: np.ndarray, zeta: np.ndarray, cb: np.ndarray) -> np.ndarray:
    """``sum cb_i om_i / (s^2 + 2 zeta_i om_i s + om_i^2)`` at ``s = j w`` (modal, accurate)."""
    s = 1j * np.asarray(w)[:, None]
    return np.sum(cb * om / (s * s + 2 * zeta * om * s + om * om), axis=1)


def _ratio(w: np.ndarray, om: np.ndarray, zeta: np.ndarray, cb: np.ndarray) -> np.ndarray:
    G = _modal_G(w, om, zeta, cb)
    return -2.0 * G.imag / np.abs(G)


def near_miss(seed: int, violation: float, cond: float, n_modes: int = 10
              ) -> tuple[Plant, float, float]:
    """An NI modal sum plus one small negative-gain mode next to a lightly damped resonance.

    ``lambda_min(j(G - G^*)) / |G|`` reaches ``-violation`` in a band narrower than the
    resonance, and is positive elsewhere. Returns the plant (in coordinates of condition
    ``cond``), the frequency of the worst violation and its relative size (by the modal
    formula, before the change of coordinates).
    """
    rng = np.random.default_rng(seed)
    om = np.sort(10 ** rng.uniform(0, 2, n_modes))
    zeta = 10 ** rng.uniform(-3, -1, n_modes)
    k = 10 ** rng.uniform(-1, 0, n_modes)
    r = int(rng.integers(1, n_modes - 1))
    zeta[r] = 1e-3
    wb = om[r] * (1 + 3 * zeta[r])
    zb = zeta[r] / 10
    om_all = np.append(om, wb)
    zeta_all = np.append(zeta, zb)

    def worst(eps: float) -> tuple[float, float]:
        cb = np.append(k * om, -eps * wb)
        grid = wb * (1 + np.linspace(-40, 40, 4001) * zb)
        vals = _ratio(grid, om_all, zeta_all, cb)
        i = int(np.argmin(vals))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        res = minimize_scalar(lambda x: float(_ratio(np.array([x]), om_all, zeta_all, cb)[0]),
                              bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-14 * wb})
        return float(res.fun), float(res.x)

    lo, hi = 1e-14, 1e-1
    for _ in range(200):  # bisection on log(eps) for min ratio = -violation
        mid = math.sqrt(lo * hi)
        val, _ = worst(mid)
        if val < -violation:
            hi = mid
        else:
            lo = mid
        if hi / lo < 1 + 1e-9:
            break
    eps = hi
    val, wmin = worst(eps)
    cb = np.append(k * om, -eps * wb)
    nm = om_all.size
    Am = np.zeros((2 * nm, 2 * nm))
    Bm = np.zeros((2 * nm, 1))
    Cm = np.zeros((1, 2 * nm))
    for i in range(nm):
        j = 2 * i
        Am[j:j + 2, j:j + 2] = [[0.0, om_all[i]], [-om_all[i], -2 * zeta_all[i] * om_all[i]]]
        Bm[j + 1, 0] = 1.0
        Cm[0, j] = cb[i]
    T = coordinates(rng, 2 * nm, cond)
    return _transform(Am, Bm, Cm, T), wmin, val


def slow_unstable(seed: int, zeta_slow: float, decades: float, cond: float,
                  n_fast: int = 10) -> Plant:
    """Ten NI modes ``decades`` above one slow mode with damping ratio ``zeta_slow < 0``."""
    rng = np.random.default_rng(seed)
    ws = 1.0
    om = ws * 10 ** (decades + rng.uniform(0, 1, n_fast))
    zeta = 10 ** rng.uniform(-3, -1, n_fast)
    blocks = [(ws, zeta_slow), *zip(om, zeta, strict=True)]
    nm = len(blocks)
    Am = np.zeros((2 * nm, 2 * nm))
    Bm = np.zeros((2 * nm, 1))
    Cm = np.zeros((1, 2 * nm))
    for i, (w, z) in enumerate(blocks):
        j = 2 * i
        s = -z * w
        Am[j:j + 2, j:j + 2] = [[s, w], [-w, s]]
        Bm[j + 1, 0] = 1.0
        Cm[0, j] = 1.0 / w
    return _transform(Am, Bm, Cm, coordinates(rng, 2 * nm, cond))


def mechanical_leak(seed: int, kind: str, damping: str, N: int = 6) -> Plant:
    """A spring-mass chain (:func:`chains.chain`, physical coordinates) with a small leak.

    ``"exact"``: collocated force and position (NI). ``"velocity"``: the output also measures
    ``eps`` times the velocity (not NI for undamped chains: ``Im G = eps w Re G > 0`` below the
    first resonance). ``"mismatch"``: the sensor row differs from the actuator row by
    ``eps``. ``"softening"``: the smallest eigenvalue of ``M^-1 K`` is moved across zero by
    ``eps`` (unstable) or kept ``eps`` above it, the other modes unchanged. ``eps`` is drawn
    from 1e-12 … 1e-2.
    """
    from chains import chain

    p = chain(N, damping=damping, seed=seed)
    rng = np.random.default_rng(seed)
    A, B, C = p.A.copy(), p.B, p.C.copy()
    eps = 10.0 ** rng.uniform(-12, -2)
    if kind == "velocity":
        C[:, N:] = eps * C[:, :N]
    elif kind == "mismatch":
        C[:, :N] += eps * rng.standard_normal((1, N))
    elif kind == "softening":  # P = M^-1 K: shift its smallest eigenvalue mu to -+eps mu
        P = -A[N:, :N]
        mu, V = np.linalg.eig(P)
        j = int(np.argmin(mu.real))
        u = V[:, j].real
        w = np.linalg.inv(V)[j].real
        A[N:, :N] = -(P - mu[j].real * (1 + (eps if rng.random() < 0.5 else -eps))
                      * np.outer(u, w))
    return Plant(A, B, C)
