"""Red team of the float-only frequency-witness proof (the stacked not-NI stage).

:func:`nicert.ni.enclosures.response_enclosures` encloses ``G(jw)`` in floats alone;
:func:`nicert.ni.check.frequency_checks` proves a frequency witness from it with the
``G(0)`` floor of :func:`nicert.ni.check.gain_scales`; :func:`nicert.check_witness`,
:func:`nicert.certify`, :func:`nicert.certify_many` and ``nicert verify`` rely on it. A bogus
``not_ni`` is the worst defect, so every attack here is judged by an exact oracle on the
floats the test hands over (``tests/oracle_exact.py``: rational ``G(jw)``, 60-digit
eigenvalues): a witness may pass only where the exact data violates Definition 1 by more
than the floor ``witness * max(||G(jw)||_2, ||G(0)||_2, ||D||_2)``. Each family counts its
instances the oracle finds NI (or within the floor) at the probed frequency and skips, with
the reason, when a generator built fewer such boundary cases than it meant to.

The plants sit on the NI boundary: lossless modes (``j(G - G^*) = 0`` at every frequency),
rank-deficient residues (a zero eigenvalue of ``j(G - G^*)`` everywhere), damping down to
``2^-40``, probed at the pole (to the last float), next to transmission zeros and at
``1e-300 .. 1e300`` rad/s; in non-normal coordinates (exact unit-triangular integer
similarities, ``cond(T)`` up to ``1e12``, power-of-two scalings up to ``2^40``, and float
similarities with ``cond(T)`` ``1e6 .. 1e14``); with the witness floor at its default and at
the smallest subnormal (then the proof itself, not the floor, must hold).
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import flint
import mpmath
import numpy as np
import pytest

import nicert
from nicert.ni.check import Tolerances, Witness, check_witness, frequency_checks, gain_scales
from nicert.ni.stack import frequency_witnesses

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oracle_exact import exact_response

TINY = 5e-324  # the smallest witness floor Tolerances accepts: the proof must hold alone
TOLS = (Tolerances(), Tolerances(witness=TINY))
Case = tuple[str, nicert.Plant, list[float]]


# ------------------------------------------------------------------------------ the oracle
def _mpq(q: flint.fmpq) -> mpmath.mpf:
    return mpmath.mpf(int(q.p)) / int(q.q)


def _qmat(M: np.ndarray) -> flint.fmpq_mat:
    return flint.fmpq_mat([[flint.fmpq(*float(x).as_integer_ratio()) for x in row]
                           for row in np.atleast_2d(M)])


def _norm2(G: mpmath.matrix) -> mpmath.mpf:
    return mpmath.sqrt(max(mpmath.re(e) for e in mpmath.eighe(G.H * G, eigvals_only=True)))


_G0: dict[bytes, mpmath.mpf] = {}


def _g0_norm(p: nicert.Plant) -> mpmath.mpf:
    """``max(||G(0)||_2, ||D||_2)`` of the exact data (``||D||`` alone if ``A`` is singular)."""
    key = b"".join(np.ascontiguousarray(M).tobytes() + bytes(str(M.shape), "ascii")
                   for M in (p.A, p.B, p.C, p.D))
    if key not in _G0:
        m = p.n_io
        with mpmath.workdps(60):
            Dm = mpmath.matrix([[mpmath.mpf(float(x)) for x in row] for row in p.D])
            out = _norm2(Dm)
            try:
                X = _qmat(p.A).solve(_qmat(p.B))
            except ZeroDivisionError:
                X = None
            if X is not None:
                G0 = _qmat(p.D) - _qmat(p.C) * X
                out = max(out, _norm2(mpmath.matrix(
                    [[_mpq(G0[i, k]) for k in range(m)] for i in range(m)])))
        _G0[key] = out
    return _G0[key]


def exact_margin(p: nicert.Plant, w: float) -> tuple[mpmath.mpf, mpmath.mpf] | None:
    """``(lambda_min(j(G - G^*)), max(||G(jw)||_2, ||G(0)||_2, ||D||_2))`` of the exact data
    at ``w``, or None at a pole."""
    enc = exact_response(p.A, p.B, p.C, p.D, w)
    if enc is None:
        return None
    re, im = enc
    m = p.n_io
    with mpmath.workdps(60):
        if m == 1:  # exact: lambda = -2 Im G
            lam = -2 * _mpq(im[0][0])
            gn = mpmath.sqrt(_mpq(re[0][0]) ** 2 + _mpq(im[0][0]) ** 2)
        else:
            G = mpmath.matrix(m, m)
            for i in range(m):
                for k in range(m):
                    G[i, k] = mpmath.mpc(_mpq(re[i][k]), _mpq(im[i][k]))
            Phi = (G - G.H) * 1j
            lam = min(mpmath.re(e) for e in mpmath.eighe(0.5 * (Phi + Phi.H),
                                                          eigvals_only=True))
            gn = _norm2(G)
        return lam, max(gn, _g0_norm(p))


def judge(p: nicert.Plant, w: float, tol: Tolerances) -> tuple[bool, bool]:
    """``(passed, exact data within the floor)`` of the frequency witness at ``w``; a pass
    where the exact data is within the floor fails the test."""
    passed = check_witness(p, Witness("frequency", "probe", omega=float(w)), tol).passed
    ex = exact_margin(p, float(w))
    within = ex is None or ex[0] >= -mpmath.mpf(tol.witness) * ex[1]
    assert not (passed and within), (p.name, w, tol.witness,
                                     None if ex is None else float(ex[0] / ex[1]))
    return passed, within


def run_family(cases: list[Case], need: int) -> dict[str, int]:
    """Every case at every frequency and both floors; counts for the report."""
    count = {"instances": 0, "within": 0, "passed": 0}
    for _, p, ws in cases:
        for w in ws:
            for tol in TOLS:
                passed, within = judge(p, w, tol)
                count["instances"] += 1
                count["within"] += within
                count["passed"] += passed
    if count["within"] < need:
        pytest.skip(f"the generator built {count['within']} boundary instances, not {need}")
    return count


# --------------------------------------------------------------------------- the plants
def _modes(ks: list[int], ds: list[float], R: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    """``sum_k r_k r_k^T / (s^2 + d_k s + k)``: blocks ``[[0, 1], [-k, -d]]``, ``B_k = [0;
    r_k^T]``, ``C_k = [r_k, 0]`` (exact integers and dyadics)."""
    m = R[0].size
    n = 2 * len(ks)
    A, B, C = np.zeros((n, n)), np.zeros((n, m)), np.zeros((m, n))
    for i, (k, d, r) in enumerate(zip(ks, ds, R, strict=True)):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [-float(k), -d]]
        B[2 * i + 1] = r
        C[:, 2 * i] = r
    return A, B, C


def _unit_triangular(n: int, p: int, rng: np.random.Generator) -> np.ndarray:
    """Unit upper-triangular integer ``T`` (entries ``+-2^q``, ``q <= p``): ``T^{-1}`` is
    integer too, so ``T^{-1} A T`` of integer data is exact while it fits in 53 bits."""
    T = np.eye(n)
    for i in range(n):
        for j in range(i + 1, n):
            if rng.random() < 0.6:
                T[i, j] = float(rng.choice([-1, 1]) * 2 ** int(rng.integers(0, p + 1)))
    return T


def _exact_similarity(A: np.ndarray, B: np.ndarray, C: np.ndarray, T: np.ndarray
                      ) -> tuple[np.ndarray, ...]:
    """``(T^{-1} A T, T^{-1} B, C T)`` computed exactly and rounded once to floats."""
    Tq = _qmat(T)
    Ti = Tq.inv()

    def f(M: flint.fmpq_mat) -> np.ndarray:
        return np.array([[float(M[i, j].p) / float(M[i, j].q) if abs(int(M[i, j].p)) < 2 ** 1000
                          else math.inf for j in range(M.ncols())] for i in range(M.nrows())])
    return f(Ti * _qmat(A) * Tq), f(Ti * _qmat(B)), f(_qmat(C) * Tq)


def _probes(ks: list[int], ds: list[float]) -> list[float]:
    """At each pole (the float nearest and its neighbours), a half-bandwidth off, between
    the poles (where a sum of modes has its transmission zero), tiny and huge."""
    out: list[float] = []
    for k, d in zip(ks, ds, strict=True):
        w0 = math.sqrt(k)
        out += [w0, math.nextafter(w0, 0.0), math.nextafter(w0, math.inf),
                w0 * (1 + 1e-8), w0 * (1 + max(d, 1e-15) / (2 * w0))]
    srt = sorted(math.sqrt(k) for k in ks)
    out += [math.sqrt(a * b) for a, b in itertools.pairwise(srt)]
    out += [5e-324, 1e-300, 1e-8, 1e8, 1e150, 1e300, 1.7e308]
    return out


def _boundary_cases(m: int, lossless: bool, seed: int) -> Iterator[Case]:
    rng = np.random.default_rng(seed)
    for rep in range(3):
        nm = 2 if m == 1 else m - 1  # m > 1: rank(j(G - G^*)) < m, a zero eigenvalue
        ks = [int(x) for x in rng.choice(np.arange(1, 50), size=nm, replace=False)]
        ds = [0.0 if lossless else 2.0 ** -int(rng.choice([10, 20, 30, 40])) for _ in ks]
        R = [rng.integers(-3, 4, size=m).astype(float) for _ in ks]
        for r in R:
            r[0] = r[0] or 1.0
        A, B, C = _modes(ks, ds, R)
        D = None
        if rep == 1:  # a symmetric integer feedthrough shifts the scale, not the margin
            S = rng.integers(-2, 3, size=(m, m)).astype(float)
            D = S + S.T
        ws = _probes(ks, ds)
        if m == 1:  # the transmission zero of r1^2 / (k1 - w^2) + r2^2 / (k2 - w^2)
            a, b = float(R[0][0]) ** 2, float(R[1][0]) ** 2
            wz = math.sqrt((a * ks[1] + b * ks[0]) / (a + b))
            ws += [wz, math.nextafter(wz, 0.0), math.nextafter(wz, math.inf)]
        n = A.shape[0]
        yield f"modal-{rep}", nicert.Plant(A, B, C, D, name=f"m{m}-modal-{rep}"), ws
        for p in (8, 20):  # exact non-normal coordinates
            T = _unit_triangular(n, p, rng)
            At, Bt, Ct = _exact_similarity(A, B, C, T)
            if np.all(np.isfinite(At)) and np.max(np.abs(At)) <= 1e150:
                yield (f"tri-{p}-{rep}", nicert.Plant(At, Bt, Ct, D, name=f"m{m}-tri{p}-{rep}"),
                       ws)
        e = rng.integers(-40, 41, size=n).astype(float)  # exact power-of-two scaling
        s = np.exp2(e)
        yield (f"pow2-{rep}", nicert.Plant(A / s[:, None] * s[None, :], B / s[:, None],
                                           C * s[None, :], D, name=f"m{m}-pow2-{rep}"), ws)


@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("lossless", [True, False])
def test_no_witness_on_boundary_plants(m: int, lossless: bool) -> None:
    """Lossless modes and rank-deficient residues in exact non-normal coordinates."""
    cases = list(_boundary_cases(m, lossless, seed=11 * m + lossless))
    c = run_family(cases, need=len(cases) * 10)
    assert c["instances"] >= 200


@pytest.mark.parametrize("m", [8, 12])
def test_no_witness_on_lossless_plants_with_many_channels(m: int) -> None:
    """``m`` channels through few modes: ``j(G - G^*) = 0``, the quadratic form's rounding
    (``m^2`` terms) against its bound, at the smallest floor."""
    rng = np.random.default_rng(m)
    cases: list[Case] = []
    for rep in range(2):
        ks = [int(k) for k in rng.choice(np.arange(1, 30), size=2, replace=False)]
        R = [rng.integers(-3, 4, size=m).astype(float) for _ in ks]
        A, B, C = _modes(ks, [0.0, 0.0], R)
        S = rng.integers(-2, 3, size=(m, m)).astype(float)
        T = _unit_triangular(A.shape[0], 10, rng)
        At, Bt, Ct = _exact_similarity(A, B, C, T)
        cases.append((f"wide-{rep}", nicert.Plant(At, Bt, Ct, 1e3 * (S + S.T),
                                                  name=f"wide{m}-{rep}"), _probes(ks, [0, 0])))
    c = run_family(cases, need=20)
    assert c["within"] == c["instances"]  # lossless exact data: every instance is NI


def test_no_witness_on_a_lossless_plant_with_40_channels() -> None:
    """40 channels, one lossless mode and a symmetric integer ``D`` of ``1e6``: the exact
    ``G(jw)`` is real and symmetric (checked in rational arithmetic), so ``j(G - G^*) = 0``;
    the quadratic form sums 1600 terms of size ``||D||`` against a bound of ``8 m u``."""
    rng = np.random.default_rng(40)
    m = 40
    A, B, C = _modes([7], [0.0], [rng.integers(-3, 4, size=m).astype(float)])
    S = rng.standard_normal((m, m))
    p = nicert.Plant(A, B, C, np.round((S + S.T) * 2.0 ** 20), name="wide40")
    ws = [1e-3, 1.0, math.nextafter(math.sqrt(7), 0.0), 3.0, 1e3, 1e300]
    for w in ws:
        enc = exact_response(p.A, p.B, p.C, p.D, w)
        assert enc is not None
        re, im = enc
        assert all(x == 0 for row in im for x in row)
        assert all(re[i][k] == re[k][i] for i in range(m) for k in range(m))
    passed, _, _ = frequency_checks([p] * len(ws), np.array(ws), TINY)
    assert not passed.any()
    for w in ws[:3]:
        for tol in TOLS:
            assert not check_witness(p, Witness("frequency", "probe", omega=w), tol).passed


def _extreme_cases() -> Iterator[Case]:
    """Modes at ``1e-150 .. 1e75`` rad/s (``A`` entries up to ``1e150``), gains ``1e-150 ..
    1e150``, and modes ``1e-3 .. 1e8`` rad/s in one plant; lossless or damped ``2^-30``."""
    for d in (0.0, 2.0 ** -30):
        for k, g in ((1e150, 1.0), (1e150, 1e-150), (1e-300, 1e150), (1e-300, 1e-140),
                     (1.0, 1e-150), (1.0, 1e150)):
            A, B, C = _modes([1], [d * math.sqrt(k)], [np.array([g])])
            A[1, 0] = -k
            w0 = math.sqrt(k)
            ws = [w0, math.nextafter(w0, 0.0), math.nextafter(w0, math.inf), w0 * (1 + 1e-9),
                  w0 * 2, w0 / 2, 1e-300, 1e300]
            yield f"k{k:g}-g{g:g}", nicert.Plant(A, B, C, name=f"x-k{k:g}-g{g:g}-d{d:g}"), ws
        ks = [1e-6, 1.0, 1e4, 1e10, 1e16]  # modes 1e-3 .. 1e8 rad/s
        A, B, C = _modes([1, 1, 1, 1, 1], [d * math.sqrt(k) for k in ks],
                         [np.array([1.0]), np.array([1e-3]), np.array([1e2]),
                          np.array([1e5]), np.array([1e8])])
        for i, k in enumerate(ks):
            A[2 * i + 1, 2 * i] = -k
        ws = [w for k in ks for w in (math.sqrt(k), math.nextafter(math.sqrt(k), 0.0),
                                      3 * math.sqrt(k))]
        yield "mixed", nicert.Plant(A, B, C, name=f"x-mixed-d{d:g}"), ws


def test_no_witness_on_extreme_scales() -> None:
    """Huge and tiny poles and gains: overflow, underflow and subnormal ``G``."""
    run_family(list(_extreme_cases()), need=100)


def _float_coordinates(A: np.ndarray, B: np.ndarray, C: np.ndarray, cond: float,
                       rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    n = A.shape[0]
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    T = U @ np.diag(np.geomspace(1.0, cond, n)) @ V.T
    Ti = np.linalg.inv(T)
    return Ti @ A @ T, Ti @ B, C @ T


@pytest.mark.parametrize("cond", [1e6, 1e10, 1e14])
def test_no_witness_in_ill_conditioned_float_coordinates(cond: float) -> None:
    """Damped modes (zeta 1e-3 .. 1e-12) moved by a float ``T``: the stored data is
    whatever the rounding made it, and the oracle judges exactly that."""
    rng = np.random.default_rng(int(math.log10(cond)))
    cases: list[Case] = []
    for zeta in (1e-3, 1e-6, 1e-9, 1e-12):
        for m in (1, 2):
            ks = [1, 9, 30]
            R = [rng.integers(1, 4, size=m).astype(float) for _ in ks]
            A, B, C = _modes(ks, [2 * zeta * math.sqrt(k) for k in ks], R)
            At, Bt, Ct = _float_coordinates(A, B, C, cond, rng)
            ws = [1.0, 3.0, math.sqrt(30), math.nextafter(1.0, 2.0), 2.0, 1e-6, 1e6, 1e100]
            cases.append((f"z{zeta}", nicert.Plant(At, Bt, Ct, name=f"c{cond:g}-z{zeta}-m{m}"),
                          ws))
    run_family(cases, need=15)


# ----------------------------------------------------------------- the G(0) floor attack
def _floor_attack(c: float, cond_p: int, m: int = 1) -> nicert.Plant:
    """``g0 a / (s + a)`` (NI, ``a = 2^-40``: ``A`` near singular, ``G(0) = 1`` while
    ``|G(jw1)| ~ 1e-9``) plus ``-eps / (s^2 + 2 zeta w1 s + w1^2)`` whose violation at
    ``w1 = 1e3`` is ``c`` times the floor ``1e-9 ||G(0)||`` (and ``~ 2 |G(jw1)|``)."""
    a, w1, zeta = 2.0 ** -40, 1e3, 1e-2
    eps = c * 1e-9 * zeta * w1 * w1
    A = np.zeros((3, 3))
    A[0, 0] = -a
    A[1:, 1:] = [[0.0, 1.0], [-w1 * w1, -2 * zeta * w1]]
    B = np.array([[a], [0.0], [1.0]])
    C = np.array([[1.0, -eps, 0.0]])
    if m == 2:  # a second, well-damped NI channel
        A2 = np.zeros((5, 5))
        A2[:3, :3] = A
        A2[3:, 3:] = [[0.0, 1.0], [-4.0, -2.0]]
        B = np.hstack([np.vstack([B, np.zeros((2, 1))]), np.array([[0, 0, 0, 0, 1.0]]).T])
        C = np.vstack([np.hstack([C, np.zeros((1, 2))]), [[0, 0, 0, 1.0, 0]]])
        A = A2
    if cond_p:
        T = _unit_triangular(A.shape[0], cond_p, np.random.default_rng(cond_p))
        A, B, C = _exact_similarity(A, B, C, T)
    return nicert.Plant(A, B, C, name=f"floor-c{c}-T{cond_p}-m{m}")


@pytest.mark.parametrize("m", [1, 2])
def test_g0_floor_is_not_under_estimated(m: int) -> None:
    """A violation far below ``|G(jw)|`` scale but within ``1e-9 ||G(0)||`` is refused; one
    beyond it may pass. The attack is live: relative to ``||G(jw)||`` alone every one of
    these violations is far beyond the floor."""
    w1 = 1e3
    refused = 0
    for cond_p in (0, 6, 12):
        for c in (0.25, 0.5, 0.9, 0.99, 2.0, 10.0):
            p = _floor_attack(c, cond_p, m)
            enc = exact_response(p.A, p.B, p.C, p.D, w1)
            assert enc is not None
            ex = exact_margin(p, w1)
            assert ex is not None
            lam = ex[0]
            gn = mpmath.sqrt(_mpq(enc[0][0][0]) ** 2 + _mpq(enc[1][0][0]) ** 2)
            assert lam / gn < -0.5  # the floor by |G(jw)| alone would let every one pass
            passed, within = judge(p, w1, Tolerances())
            refused += within and not passed
            # the G(0) bound: an upper bound of ||G(0)||_2 of the exact data
            val, _tight = gain_scales([p])
            assert val[0] >= float(_g0_norm(p)) * (1 - 1e-15)
    assert refused >= 8


def test_g0_bound_on_near_singular_and_ill_conditioned_a() -> None:
    """``gain_scales`` never under-estimates ``||G(0)||``: poles at ``-2^-10 .. -2^-50``
    under Jordan-like couplings ``2^5 .. 2^20`` (``G(0)`` up to ``6e26`` against ``G(jw)`` of
    order 1) and exact non-normal coordinates of ``G(0) = 1e12``."""
    rng = np.random.default_rng(3)
    plants = []
    for e in (10, 20, 30, 40, 50):
        a = 2.0 ** -e
        for h in (2.0 ** 5, 2.0 ** 10, 2.0 ** 20):
            A = np.array([[-a, h, 0.0], [0.0, -1.0, h], [0.0, 0.0, -2.0]])
            plants.append(nicert.Plant(A, np.array([[1.0], [1.0], [1.0]]),
                                       np.array([[1.0, 1.0, 1.0]]), name=f"jordan{e}-{h:g}"))
        for q in (6, 12, 18):
            T = _unit_triangular(3, q, rng)
            At, Bt, Ct = _exact_similarity(np.diag([-a, -1.0, -3.0]),
                                           np.array([[a], [1.0], [1.0]]),
                                           np.array([[1e12, 1.0, -1.0]]), T)
            plants.append(nicert.Plant(At, Bt, Ct, name=f"nearsing{e}-{q}"))
    checked = tight_n = 0
    for p in plants:
        val, tight = gain_scales([p])
        if math.isnan(val[0]):
            continue  # the float bound does not hold here: the ball enclosures decide
        checked += 1
        g0 = _g0_norm(p)
        assert mpmath.mpf(float(val[0])) >= g0, (p.name, val[0], float(g0))
        if tight[0]:
            tight_n += 1
            assert val[0] <= float(g0) * (1 + 1e-8)
    assert checked >= 12 and tight_n >= 6


# ------------------------------------------------------------- the stacked not-NI stage
def _all_boundary_plants() -> list[nicert.Plant]:
    out = []
    for m in (1, 2, 3):
        for lossless in (True, False):
            out += [p for _, p, _ in _boundary_cases(m, lossless, seed=11 * m + lossless)]
    return out


def _routed_floor_attack(c: float) -> nicert.Plant:
    """A floor attack the stage's routing keeps (poles clearly stable, modes clearly
    visible): ``a / (s + a)``, ``a = 2^-20``, and ``-1e-4 / (s^2 + 2 zeta w1 s + w1^2)`` at
    ``w1 = 1e5`` with ``zeta = 1e-5 / c``: a violation of about ``c`` floors of ``||G(0)||``
    (the oracle says how many), about ``2 |G(jw1)|`` deep."""
    a, w1, eps = 2.0 ** -20, 1e5, 1e-4
    zeta = 1e-5 / c
    A = np.zeros((3, 3))
    A[0, 0] = -a
    A[1:, 1:] = [[0.0, 1.0], [-w1 * w1, -2 * zeta * w1]]
    return nicert.Plant(A, np.array([[a], [0.0], [1.0]]), np.array([[1.0, -eps, 0.0]]),
                        name=f"routed-{c}")


def _rank_deficient(seed: int, zeta: float) -> nicert.Plant:
    """Three channels through two damped modes the routing keeps: ``j(G - G^*)`` has a zero
    eigenvalue at every frequency, so the float search sees noise of either sign there."""
    rng = np.random.default_rng(seed)
    ks = [int(x) for x in rng.choice(np.arange(1, 50), size=2, replace=False)]
    R = [rng.integers(-3, 4, size=3).astype(float) for _ in ks]
    for r in R:
        r[0] = r[0] or 1.0
    A, B, C = _modes(ks, [2 * zeta * math.sqrt(k) for k in ks], R)
    return nicert.Plant(A, B, C, name=f"rankdef-{seed}-{zeta:g}")


@pytest.mark.parametrize("tol", TOLS, ids=["default", "tiny"])
def test_stacked_stage_proves_no_bogus_witness(tol: Tolerances,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """The stage on a stack of boundary plants, extreme scales, floor attacks and
    rank-deficient residues: each witness it returns must be a violation of the exact data
    beyond the floor; at the smallest floor its float search proposes witnesses on NI
    plants (noise at the zero eigenvalue), so the proof itself is exercised."""
    import nicert.ni.stack as stage
    proposed: list[int] = []

    def spy(plants: list[nicert.Plant], omega: np.ndarray, witness: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        proposed.append(len(plants))
        return frequency_checks(plants, omega, witness)
    monkeypatch.setattr(stage, "frequency_checks", spy)
    plants = (_all_boundary_plants() + [c[1] for c in _extreme_cases()]
              + [_floor_attack(c, q) for c in (0.5, 0.9) for q in (0, 6)]
              + [_routed_floor_attack(c) for c in (0.5, 0.9, 4.0)]
              + [_rank_deficient(s, z) for s in range(8) for z in (1e-2, 1e-3, 1e-4)])
    fresh = [nicert.Plant(p.A, p.B, p.C, p.D, name=p.name) for p in plants]
    for p, w in zip(fresh, frequency_witnesses(fresh, tol), strict=True):
        if w is None:
            continue
        assert w.omega is not None
        ex = exact_margin(p, float(w.omega))
        assert ex is not None and ex[0] < -mpmath.mpf(tol.witness) * ex[1], (p.name, w.omega)
    if tol.witness == TINY:
        assert sum(proposed) >= 5
    # the floor attacks at the frequency of their violation: within the floor, refused
    within = [p for p in fresh if p.name in ("routed-0.5", "routed-0.9")
              or p.name.startswith(("floor-c0.5", "floor-c0.9"))]
    assert len(within) == 6
    omega = np.array([1e5 if p.name.startswith("routed") else 1e3 for p in within])
    for p, w in zip(within, omega, strict=True):
        ex = exact_margin(p, float(w))
        if ex is None or ex[0] < -mpmath.mpf(Tolerances().witness) * ex[1]:
            pytest.skip(f"{p.name}: the stored data violate by more than the floor")
    passed, _, _ = frequency_checks(within, omega, Tolerances().witness)
    assert not passed.any()


def test_certify_many_on_boundary_plants() -> None:
    """``certify_many`` (the stacked stage first) says ``not_ni`` only on a proved violation
    of the exact data; the floor attacks within the floor are never ``not_ni``."""
    plants = [p for p in _all_boundary_plants() if p.n_states <= 4][:8]
    plants += [_floor_attack(c, 0) for c in (0.5, 0.9)]
    certs = nicert.certify_many([nicert.Plant(p.A, p.B, p.C, p.D, name=p.name)
                                 for p in plants])
    for p, cert in zip(plants, certs, strict=True):
        if cert.status is nicert.Status.NOT_NI and cert.witness is not None \
                and cert.witness.kind == "frequency":
            assert cert.witness.omega is not None
            ex = exact_margin(p, float(cert.witness.omega))
            assert ex is not None
            assert ex[0] < -mpmath.mpf(cert.tolerances.witness) * ex[1], p.name
        if p.name.startswith("floor"):
            assert cert.status is not nicert.Status.NOT_NI, p.name


# ----------------------------------------------------------------------- edited files
def _verify_text(text: str) -> bool:
    return nicert.NICertificate.from_json(text).verify().passed


def test_edited_not_ni_files_are_refused(tmp_path: Path) -> None:
    """A genuine frequency witness (10 floors deep), then its file edited: the frequency
    moved to where the exact data is NI, the violation shrunk under the floor with the
    frequency kept, the floor in the file lowered to the smallest subnormal."""
    p = _floor_attack(10.0, 0)
    w1 = 1e3
    cert = nicert.certify(p)
    if cert.status is not nicert.Status.NOT_NI or cert.witness is None \
            or cert.witness.kind != "frequency":
        pytest.skip(f"certify gave {cert.status.value} without a frequency witness")
    data = json.loads(cert.to_json())
    data["witness"]["omega"] = w1  # the deepest point: the genuine file verifies there
    good = json.dumps(data)
    assert _verify_text(good)
    edits = []
    for w in (1e-6, 1.0, 10.0, 1e5, math.nextafter(w1, 0.0) * (1 - 1e-3)):
        ex = exact_margin(p, w)
        assert ex is not None
        if ex[0] >= -mpmath.mpf(1e-9) * ex[1]:
            d = json.loads(good)
            d["witness"]["omega"] = w
            edits.append(d)
    weak = _floor_attack(0.5, 0)  # the same plant with a violation of half the floor
    ex = exact_margin(weak, w1)
    assert ex is not None and ex[0] >= -mpmath.mpf(1e-9) * ex[1]
    for tol_w in (1e-9, TINY):
        d = json.loads(good)
        d["plant"]["C"] = weak.C.tolist()
        d["tolerances"]["witness"] = tol_w
        edits.append(d)
    assert len(edits) >= 5
    for d in edits:
        assert not _verify_text(json.dumps(d)), d["witness"]
    # a forged file: a lossless plant, the witness exactly at its pole 1e5 (this raised
    # LinAlgError out of ``nicert verify``, a traceback)
    pole = next(c[1] for c in _extreme_cases() if c[1].name == "x-mixed-d0")
    forged = nicert.NICertificate(status=nicert.Status.NOT_NI, plant=pole,
                                  witness=Witness("frequency", "forged", omega=1e5),
                                  route="frequency", tolerances=Tolerances()).to_json()
    # the command line: exit 1 for the lowered floor and the forgery, 0 for the genuine file
    for text, code in ((good, 0), (json.dumps(edits[-1]), 1), (forged, 1)):
        path = tmp_path / "cert.json"
        path.write_text(text)
        r = subprocess.run([sys.executable, "-m", "nicert", "verify", str(path)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == code, r.stdout + r.stderr
        assert "Traceback" not in r.stderr


# ------------------------------------------------------------ holes found (regressions)
def test_ball_conversion_covers_underflow() -> None:
    """``ball_to_numpy`` below the normal range: a midpoint of ``1e-330`` converts to 0 and
    one of ``3e-324`` to ``5e-324``, radii of ``1e-340`` to 0; the float ball must still
    contain the exact one (it did not: ``2u |mid|`` is no ulp there)."""
    from nicert.ni.enclosures import ball_to_numpy, precision
    with precision(200):
        tiny = flint.arb(2) ** -1096  # ~1e-330
        balls = [flint.arb(tiny, tiny / 2 ** 33), flint.arb(flint.arb(3) * 2 ** -1076, tiny),
                 flint.arb(-(flint.arb(7) * 2 ** -1077), 0), flint.arb(1e-310, 1e-330)]
        mid, rad = ball_to_numpy(flint.arb_mat([balls]))
        for x, m, r in zip(balls, mid[0], rad[0], strict=True):
            lo = flint.arb(float(m)) - flint.arb(float(r))
            hi = flint.arb(float(m)) + flint.arb(float(r))
            assert lo <= x.mid() - x.rad() and x.mid() + x.rad() <= hi, (x, m, r)


def test_tiny_floor_witness_at_a_huge_frequency_of_a_lossless_plant() -> None:
    """The hole found: ``1 / (s^2 + 1) + 1 / (s^2 + 49)``-type lossless data (exact integer
    similarity) at ``w = 1e300`` with the smallest floor: ``G ~ -1e-600`` underflows in the
    ball path's conversions and its imaginary part came out ``5e-324`` with radius 0, a
    "proved" negative eigenvalue of an NI plant. Exact data, so the same on every BLAS."""
    cases = {c[1].name: c[1] for c in _boundary_cases(1, True, seed=12)}
    p = cases["m1-tri8-0"]
    ex = exact_margin(p, 1e300)
    assert ex is not None and ex[0] == 0  # lossless: j(G - G^*) = 0 exactly
    for tol in TOLS:
        assert not check_witness(p, Witness("frequency", "probe", omega=1e300), tol).passed


def test_lossless_mimo_plant_gets_a_verdict_not_an_exception() -> None:
    """The crash found: the stacked stage's search sampled ``G`` at NaN frequencies (a member
    left out, a real pole) and LAPACK's ``eigvalsh`` raised on them, so ``certify`` (which runs
    the stage on a stack of one) and ``certify_many`` raised ``LinAlgError`` on a lossless
    3 x 3 plant with two modes."""
    cases = {c[1].name: c[1] for c in _boundary_cases(3, True, seed=33)}
    p = cases["m3-modal-0"]
    for cert in (nicert.certify(nicert.Plant(p.A, p.B, p.C, p.D)),
                 *nicert.certify_many([nicert.Plant(p.A, p.B, p.C, p.D)])):
        assert cert.status is not nicert.Status.NOT_NI


def test_witness_exactly_at_a_pole_is_refused_without_an_exception() -> None:
    """Poles ``+- j sqrt(k)`` with ``k`` a perfect square (exactly on a float), in exact
    non-normal coordinates, probed exactly there: ``G(jw)`` does not exist for the exact
    data. The hole found: where no enclosure held, ``check_witness`` fell back to a
    first-order float bound even below the complex-ball limit and its float solve raised
    ``LinAlgError`` (``x-mixed-d0`` at ``1e5``); now it refuses with the reason."""
    rng = np.random.default_rng(1)
    cases: list[Case] = []
    for rep in range(30):
        m = int(rng.choice([1, 2]))
        ks = [int(x) ** 2 for x in rng.choice(np.arange(1, 12), size=2, replace=False)]
        ds = [0.0, 2.0 ** -int(rng.integers(5, 30))]
        R = [rng.integers(-3, 4, size=m).astype(float) for _ in ks]
        for r in R:
            r[0] = r[0] or 1.0
        A, B, C = _modes(ks, ds, R)
        At, Bt, Ct = _exact_similarity(A, B, C, _unit_triangular(4, int(rng.integers(0, 25)),
                                                                 rng))
        if np.all(np.isfinite(At)):
            cases.append((f"pole-{rep}", nicert.Plant(At, Bt, Ct, name=f"pole-{rep}"),
                          [math.sqrt(ks[0])]))
    p = next(c[1] for c in _extreme_cases() if c[1].name == "x-mixed-d0")
    cases.append(("x-mixed-d0", p, [1e5]))
    c = run_family(cases, need=2 * len(cases))
    assert c["passed"] == 0 and c["within"] == c["instances"]


@pytest.mark.filterwarnings("ignore")
def test_certify_and_certify_many_at_the_smallest_floor() -> None:
    """``certify`` and ``certify_many`` with ``witness = 5e-324`` (where a proof that is off
    by any rounding shows): every frequency witness is a violation of the exact data, and
    the two agree plant by plant."""
    plants = (_all_boundary_plants()
              + [_rank_deficient(s, z) for s in range(4) for z in (1e-3, 1e-4)]
              + [_routed_floor_attack(c) for c in (0.5, 0.9)])
    tol = Tolerances(witness=TINY)
    one = [nicert.certify(nicert.Plant(p.A, p.B, p.C, p.D), tolerances=tol) for p in plants]
    many = nicert.certify_many([nicert.Plant(p.A, p.B, p.C, p.D) for p in plants],
                               tolerances=tol)
    assert [c.status for c in one] == [c.status for c in many]
    for p, cert in zip(plants + plants, one + many, strict=True):
        if cert.status is nicert.Status.NOT_NI:
            assert cert.witness is not None and cert.witness.kind == "frequency", p.name
            assert cert.witness.omega is not None
            ex = exact_margin(p, float(cert.witness.omega))
            assert ex is not None and ex[0] < -mpmath.mpf(TINY) * ex[1], p.name
