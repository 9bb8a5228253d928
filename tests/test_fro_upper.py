"""``fro_upper``: an upper bound on a Euclidean norm in any range of magnitudes.

A float ``sqrt(sum(x^2))`` is 0 for entries below ``1e-162`` (their squares underflow) and
infinite for entries above ``1e154``; the bounds the checker builds from such norms must hold
there too. The exact norm here is taken in ball arithmetic on the stored floats.
"""
from __future__ import annotations

import flint
import numpy as np
import pytest

from nicert.ni.enclosures import U, fro_upper


def _exact(x: np.ndarray) -> flint.arb:
    s = flint.arb(0)
    for v in np.abs(x).ravel():
        s += flint.arb(float(v)) ** 2
    return s.sqrt()


def _holds(bound: float, x: np.ndarray) -> bool:
    ex = _exact(x)
    tight = bound <= float(ex.upper()) * (1 + 64 * U) + 2.0 ** -1070
    return bool(flint.arb(bound) >= ex.upper()) and tight


@pytest.mark.parametrize("exp", [-1074, -1060, -1000, -600, -300, 0, 300, 600, 1000, 1020])
@pytest.mark.parametrize("size", [1, 3, 40])
def test_bound_holds_and_is_tight_at_every_scale(exp: int, size: int) -> None:
    rng = np.random.default_rng(abs(exp) * 7 + size)
    x = np.ldexp(rng.uniform(0.5, 1.0, size), exp) * rng.choice([-1.0, 1.0], size)
    with np.errstate(all="ignore"):
        b = fro_upper(x)
    assert np.isfinite(b) or exp >= 1020
    if np.isfinite(b):
        assert _holds(b, x)


def test_mixed_magnitudes_and_zeros() -> None:
    x = np.array([0.0, 5e-324, 1e-320, 1e-200, 3.0, 1e-17, 0.0])
    assert _holds(fro_upper(x), x)
    assert fro_upper(np.zeros(4)) == 0.0
    assert fro_upper(np.zeros(0)) == 0.0


def test_along_an_axis_each_slice_its_own() -> None:
    rng = np.random.default_rng(5)
    X = np.ldexp(rng.standard_normal((6, 4)), np.array([-1070, -700, 0, 700])[None, :])
    got = fro_upper(X, axis=0)
    assert got.shape == (4,)
    for j in range(4):
        assert _holds(float(got[j]), X[:, j])
    assert fro_upper(X + 1j * X, axis=0).shape == (4,)


def test_not_finite_propagates() -> None:
    assert fro_upper(np.array([1.0, np.inf])) == np.inf
    assert np.isnan(fro_upper(np.array([1.0, np.nan])))
