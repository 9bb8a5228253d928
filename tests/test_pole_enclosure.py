"""The pole inclusions of the checker against 60-digit eigenvalues (mpmath oracle).

A realization in random coordinates with ``cond(T) = 1e4`` and 4.5 decades of modes has
``||A_b|| ~ 1e11`` against slow poles of size 1: one floating-point eigen-decomposition then
gets the real part of a slow pole wrong in every digit. ``pole_bounds_full`` refines all
eigenpairs together in ball arithmetic; each inclusion it returns must contain an exact
eigenvalue, and it must prove the slow poles strictly stable where the float bound cannot.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from nicert.enclosures import U, pole_bounds_full
from nicert.families import random_ni_plant

sys.path.insert(0, str(Path(__file__).resolve().parent))
import attacks
import oracle


def _first_order(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    Ab, _ = sla.matrix_balance(A, permute=False, separate=True)
    w, vl, vr = sla.eig(Ab, left=True, right=True)
    kappa = np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0) / np.abs(
        np.sum(vl.conj() * vr, axis=0))
    return w, kappa * A.shape[0] * U * np.linalg.norm(Ab) * 2


def _contained(A: np.ndarray, poles: np.ndarray, err: np.ndarray) -> None:
    exact = np.array(oracle.exact_poles(A))
    for p, e in zip(poles, err, strict=True):
        if np.isfinite(e):
            assert np.min(np.abs(exact - p)) <= e, (p, e)


# seeds where the first-order bound of the float eigenvalues does not decide the sign of a
# slow pole's real part (checked in the test itself)
@pytest.mark.parametrize("seed", [0, 1, 4, 6, 8])
def test_slow_poles_of_a_non_normal_realization_are_proved_stable(seed: int) -> None:
    p = random_ni_plant(10, 1, rng=seed, condition=1e4, damping=(1e-4, 1e-1), decades=4.5)
    w, first = _first_order(p.A)
    assert np.any(first > np.abs(w.real))  # the float decomposition does not decide
    poles, err, _ = pole_bounds_full(p.A)
    assert np.all(poles.real + err < 0)
    _contained(p.A, poles, err)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("zeta", [-1e-6, -1e-9])
def test_inclusions_of_slow_unstable_modes_contain_the_exact_poles(seed: int, zeta: float
                                                                    ) -> None:
    p = attacks.slow_unstable(seed, zeta, decades=4.0, cond=1e4, n_fast=5)
    poles, err, _ = pole_bounds_full(p.A)
    _contained(p.A, poles, err)
    # nothing proves the unstable slow pole stable
    slow = int(np.argmin(np.abs(poles)))
    assert not poles[slow].real + err[slow] < 0


def test_arb_enclosures_when_the_float_decomposition_is_wrong_in_structure() -> None:
    # ||A|| = 3.5e12, n = 4: the float eigenvalues are all real, the exact ones are a complex
    # pair -5.6 +- 17399j, -10.4 and +4.23 (60-digit oracle); Arb's certified enclosures
    # replace them, and nothing calls the plant NI
    import nicert

    p = random_ni_plant(4, 1, rng=106507578, condition=1e6, damping=(1e-4, 1e-1),
                        decades=4.0855901937099794, feedthrough=True)
    assert np.all(np.abs(np.linalg.eigvals(p.A).imag) == 0)
    poles, err, _ = pole_bounds_full(p.A)
    _contained(p.A, poles, err)
    assert np.count_nonzero(poles.real - err > 0) == 1  # the pole at +4.23, resolved
    assert np.all(err < 1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert not nicert.certify(p).is_ni
