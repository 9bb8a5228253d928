"""``equality_bound`` in extended precision: an upper bound on the exact ``||B + A Y C^T||``.

Above ``EQUALITY_BALL_MAX`` (where ``longdouble`` is wider than double) and above ``BALL_MAX``
(everywhere) the residual is evaluated in ``numpy.longdouble`` with Higham's bound for that
precision. It must contain the exact value (computed here in ball arithmetic, which
``equality_bound`` uses at small orders) and, where ``longdouble`` is wider than double,
resolve a residual far below the double rounding level of ``A Y C^T``.
"""

from __future__ import annotations

import flint
import numpy as np
import pytest

from nicert.ni.enclosures import (
    BALL_MAX,
    EQUALITY_BALL_MAX,
    PREC,
    U,
    arb,
    ball_to_numpy,
    equality_bound,
    equality_enclosure,
    gamma,
)


def _exact_upper(A: np.ndarray, B: np.ndarray, C: np.ndarray, Y: np.ndarray) -> float:
    old = flint.ctx.prec
    flint.ctx.prec = PREC
    try:
        mid, rad = ball_to_numpy(arb(B) + arb(A) * (arb(Y) * arb(C.T)))
    finally:
        flint.ctx.prec = old
    return float(np.sqrt(np.sum((np.abs(mid) + rad) ** 2)))


@pytest.mark.parametrize("n", [EQUALITY_BALL_MAX + 8, BALL_MAX + 20])
@pytest.mark.parametrize("m", [1, 3])
def test_bound_contains_the_exact_residual_and_resolves_it(m: int, n: int) -> None:
    rng = np.random.default_rng(11 + m + n)
    A = rng.standard_normal((n, n)) * np.exp2(rng.integers(-8, 8, (n, n)))
    Y = rng.standard_normal((n, n))
    Y = Y @ Y.T
    C = rng.standard_normal((m, n))
    B = -(A @ (Y @ C.T))  # rounded: the exact residual is at the rounding level
    exact = _exact_upper(A, B, C, Y)
    bound = equality_bound(A, B, C, Y)
    assert bound >= exact
    level = 2.0 * gamma(2 * n + 2) * float(np.linalg.norm(np.abs(A) @ (np.abs(Y) @ np.abs(C).T)))
    if np.finfo(np.longdouble).eps < 2 * U:  # extended precision available
        assert bound < exact + level / 100


def _contains(A: np.ndarray, B: np.ndarray, C: np.ndarray, Y: np.ndarray, mid: np.ndarray,
              rad: np.ndarray) -> bool:
    """Whether ``|B + A Y C^T - mid| <= rad`` entrywise, decided in ball arithmetic."""
    old = flint.ctx.prec
    flint.ctx.prec = PREC
    try:
        R = arb(B) + arb(A) * (arb(Y) * arb(C.T))
        return all((R[i, j] - flint.arb(float(mid[i, j]))).abs_upper()
                   <= flint.arb(float(rad[i, j]))
                   for i in range(R.nrows()) for j in range(R.ncols()))
    finally:
        flint.ctx.prec = old


@pytest.mark.parametrize("n", [2, 5, 12])
def test_enclosure_contains_the_exact_residual_below_the_normal_range(n: int) -> None:
    """A residual of subnormal size (``A Y C^T`` near ``1e-318``): the extended-precision
    midpoint rounds to double by up to half a subnormal unit, not ``2u |mid|``; the radius
    covers it."""
    rng = np.random.default_rng(90 + n)
    for trial in range(20):
        A = rng.standard_normal((n, n)) * 2.0 ** -540
        Y = rng.standard_normal((n, n))
        Y = Y @ Y.T
        C = rng.standard_normal((1, n)) * 2.0 ** -520
        B = -(A @ (Y @ C.T)) * (1 + (trial % 3) * 2.0 ** -30)
        mid, rad = equality_enclosure(A, B, C, Y)
        assert _contains(A, B, C, Y, mid, rad)


@pytest.mark.parametrize("n", [2, 5, 12])
def test_bound_of_a_subnormal_residual_is_not_zero(n: int) -> None:
    """The squares of subnormal entries underflow to 0 in double: the Frobenius norm of the
    enclosure is taken without them (a bound of 0 for a non-zero residual is not a bound)."""
    import math

    rng = np.random.default_rng(190 + n)
    A = rng.standard_normal((n, n)) * 2.0 ** -540
    Y = rng.standard_normal((n, n))
    Y = Y @ Y.T
    C = rng.standard_normal((1, n)) * 2.0 ** -520
    B = -(A @ (Y @ C.T)) * (1 + 2.0 ** -30)
    old = flint.ctx.prec
    flint.ctx.prec = PREC
    try:
        R = arb(B) + arb(A) * (arb(Y) * arb(C.T))
        scale = flint.arb(2) ** 1000  # the exact residual scaled into the normal range
        low = [abs(float(R[i, 0].mid() * scale)) - float(R[i, 0].rad() * scale)
               for i in range(n)]
    finally:
        flint.ctx.prec = old
    exact_scaled = math.hypot(*(max(v, 0.0) for v in low)) * (1 - 4 * U)  # a lower bound
    assert exact_scaled > 0
    assert math.ldexp(equality_bound(A, B, C, Y), 1000) >= exact_scaled
