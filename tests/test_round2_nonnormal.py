"""Issue 21, defects 2 and 5: float poles off in non-normal coordinates; no tracebacks.

In coordinates ``T = I + t1 e_i e_j^T - t2 e_j e_k^T`` the stored ``T A T^{-1}`` has poles
far from the float eigenvalues (by more than the half-bandwidth of a lightly damped mode).
The truth is :mod:`oracle_exact`'s (exact rational arithmetic on the stored floats): where it
proves a violation or a right-half-plane pole, nicert must not say ``ni``; nothing may raise.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from attacks_round2 import _lag, _mode, _siso, nonnormal
from oracle_exact import exact_poles, relative_phi_min, worst_violation

import nicert
from nicert import Plant, Status, check_witness
from nicert.ni.definition import definition_test
from nicert.ni.frequency import _frequency_witness, _Modal

BAD = -1e-8


def _certify(p: Plant) -> nicert.NICertificate:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return nicert.certify(p)


def _transformed(t1: float, t2: float) -> Plant:
    """The issue's modal sum (pole at 2j, damping 1e-9; a lag; a mode at 7) moved by T."""
    p = _siso([_mode(2e-9, 2.0, 1.0), _lag(1.0, 1.0), _mode(0.7, 7.0, 1.0)])
    T = np.eye(p.n_states)
    T[0, 1] = t1
    T[1, 2] = -t2
    Ti = np.linalg.inv(T)
    return Plant(T @ p.A @ Ti, T @ p.B, p.C @ Ti)


def _judge(p: Plant, hints: np.ndarray) -> None:
    best, _w, absc = worst_violation(p.A, p.B, p.C, p.D, hints)
    cert = _certify(p)  # must not raise
    res = definition_test(p)
    if not (best < BAD or absc > 0):
        # NI as far as the oracle sees: only the witnesses are judged
        for wit in (cert.witness, res.witness):
            if wit is not None and wit.kind == "frequency":
                assert wit.omega is not None
                assert relative_phi_min(p.A, p.B, p.C, p.D, wit.omega) < 0
        return
    assert cert.status is not Status.NI, cert.message
    assert res.is_ni is not True, res.message
    for wit in (cert.witness, res.witness):
        if wit is not None:
            assert check_witness(p, wit).passed


@pytest.mark.parametrize(("t1", "t2"), [(1e6, 1e3), (1e8, 1e4)], ids=["1e6", "1e8"])
def test_issue_coordinates_are_never_ni_and_never_raise(t1: float, t2: float) -> None:
    _judge(_transformed(t1, t2), np.array([2.0]))


def test_issue_coordinates_move_the_pole_by_many_half_bandwidths() -> None:
    # the premise of the attack, by the oracle: the float eigenvalue is off by far more than
    # the half-bandwidth of the exact pole
    p = _transformed(1e6, 1e3)
    ex = exact_poles(p.A)
    k = int(np.argmin(np.abs(ex - 2j)))
    fl = np.linalg.eigvals(p.A)
    off = float(np.min(np.abs(fl - ex[k])))
    assert off > 100 * abs(ex[k].real)


# fresh seeds (the mechanism was written against the 777 and 4242 streams)
@pytest.mark.parametrize("log_t", [4.0, 6.0, 7.0, 8.0])
@pytest.mark.parametrize("seed", [11, 12, 13, 14, 15, 16])
def test_nonnormal_coordinates_are_never_ni(seed: int, log_t: float) -> None:
    p, hints = nonnormal(seed, log_t)
    _judge(p, hints)


# ------------------------------------------------------------------- the mechanism's edges
def test_frequency_witness_at_a_float_singular_frequency_does_not_raise() -> None:
    # j I - A is exactly singular in floating point at w = 1 (an undamped mode)
    p = Plant(np.array([[0.0, 1.0], [-1.0, 0.0]]), np.array([[0.0], [1.0]]),
              np.array([[1.0, 0.0]]))
    with pytest.raises(np.linalg.LinAlgError):
        p.freqresp([1.0])
    w = _frequency_witness(p, 1.0, -1.0)
    assert w.kind == "frequency" and w.omega == 1.0 and w.eigenvalue is None
    assert not check_witness(p, w).passed  # the checker rejects it; nothing raised


def test_modal_response_proves_nothing_next_to_a_float_eigenvalue() -> None:
    # ||K^{-1}|| ||V^{-1} R|| > 1/2 at the float eigenvalue itself: the bound is infinite
    p = _siso([_mode(1e-3, 2.0, 1.0), _lag(1.0, 1.0)])
    ps = p.scaled()[0]
    fast = _Modal(ps)
    assert fast.ok
    lam = fast.lam[np.argmax(fast.lam.imag)]
    _G, bound = fast(np.array([lam.imag, 10 * lam.imag]))
    if fast.e_r > 0:  # a float eigen-decomposition with a nonzero residual
        d = abs(1j * lam.imag - lam)
        assert (bound[0] == np.inf) is (fast.e_r / d > 0.5)
    assert np.isfinite(bound[1])
