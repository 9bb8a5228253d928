"""Frequency witnesses above the ball limit (``n > 300``): proved by the float a-priori
enclosure alone, never by a first-order rounding estimate."""

from __future__ import annotations

import mpmath
import numpy as np

import nicert
from nicert.ni.check import Witness, check_witness
from nicert.ni.enclosures import WITNESS_BALL_MAX


def _modal(k: int, gains: np.ndarray, w: np.ndarray, zeta: float) -> nicert.Plant:
    """``sum_i c_i / (s^2 + 2 zeta w_i s + w_i^2)`` in exact 2x2 blocks (``n = 2k``)."""
    n = 2 * k
    A, B, C = np.zeros((n, n)), np.zeros((n, 1)), np.zeros((1, n))
    for i in range(k):
        A[2 * i, 2 * i + 1] = 1.0
        A[2 * i + 1, 2 * i] = -w[i] ** 2
        A[2 * i + 1, 2 * i + 1] = -2 * zeta * w[i]
        B[2 * i + 1, 0] = 1.0
        C[0, 2 * i] = gains[i]
    return nicert.Plant(A, B, C)


def _exact_im(p: nicert.Plant, omega: float) -> mpmath.mpf:
    """``Im G(j omega)`` of the stored floats at 50 digits (the blocks are exact)."""
    with mpmath.workdps(50):
        s = mpmath.mpc(0, omega)
        g = mpmath.mpc(0)
        for i in range(p.n_states // 2):
            a0 = -mpmath.mpf(float(p.A[2 * i + 1, 2 * i]))
            a1 = -mpmath.mpf(float(p.A[2 * i + 1, 2 * i + 1]))
            g += mpmath.mpf(float(p.C[0, 2 * i])) / (s * s + a1 * s + a0)
        return g.imag


def _plant(lossless: bool = False) -> nicert.Plant:
    rng = np.random.default_rng(3)
    k = 160
    w = np.sort(rng.uniform(1.0, 100.0, k))
    w[80] = 500.0
    gains = np.ones(k)
    gains[80] = -1.0
    return _modal(k, gains, w, 0.0 if lossless else 1e-2)


def test_a_violation_above_the_ball_limit_is_proved_where_the_exact_data_violate() -> None:
    p = _plant()
    assert p.n_states > WITNESS_BALL_MAX
    omega = 500.0
    # SISO: j(G - G*) = -2 Im G; the oracle judges the stored floats
    assert _exact_im(p, omega) > 0
    assert check_witness(p, Witness("frequency", "probe", omega=omega)).passed
    cert = nicert.certify(p)
    assert cert.status is nicert.Status.NOT_NI
    assert cert.witness is not None and cert.witness.omega is not None
    assert _exact_im(p, cert.witness.omega) > 0


def test_a_probe_where_the_exact_data_are_ni_is_refused_above_the_ball_limit() -> None:
    p = _plant()
    omega = float(np.sort(np.random.default_rng(3).uniform(1.0, 100.0, 160))[10])
    assert _exact_im(p, omega) < 0  # a positive mode's resonance: NI there
    assert not check_witness(p, Witness("frequency", "probe", omega=omega)).passed


def test_a_probe_on_a_lossless_pole_above_the_ball_limit_fails_with_a_reason() -> None:
    p = _plant(lossless=True)
    omega = float(np.sqrt(-p.A[1, 0]))  # next to the first undamped pole
    rep = check_witness(p, Witness("frequency", "probe", omega=omega))
    assert not rep.passed
    assert rep.failures()


def test_the_rayleigh_upper_bound_is_above_the_exact_quotient_of_its_vector() -> None:
    """The bound of :func:`nicert.ni.check.rayleigh_uppers` against the exact quotient of the
    same ``v`` (recomputed as the function does) at 40 digits, m up to 40, entries over
    1e-8..1e8."""
    from nicert.ni.check import rayleigh_uppers

    rng = np.random.default_rng(11)
    checked = 0
    for m in (1, 2, 8, 12, 40):
        for _ in range(6):
            scale = 10.0 ** rng.uniform(-8, 8, (m, m))
            Gm = (rng.standard_normal((m, m)) + 1j * rng.standard_normal((m, m))) * scale
            # nearly Hermitian j(G - G*): the quotient is a small difference of large terms
            Gm = 0.5 * (Gm + Gm.T) + 1e-12 * 1j * np.abs(Gm)
            Gr = np.zeros((m, m))
            upper = float(rayleigh_uppers(Gm[None], Gr[None])[0])
            Pm = 1j * (Gm - Gm.conj().T)
            v = np.linalg.eigh(0.5 * (Pm + Pm.conj().T))[1][:, 0]
            with mpmath.workdps(40):
                vm = [mpmath.mpc(complex(x)) for x in v]
                q = mpmath.mpc(0)
                for i in range(m):
                    for j in range(m):
                        q += mpmath.conj(vm[i]) * mpmath.mpc(complex(Gm[i, j])) * vm[j]
                vv = mpmath.fsum(abs(x) ** 2 for x in vm)
                exact = -2 * q.imag / vv
            assert exact <= upper, (m, float(exact), upper)
            checked += 1
    assert checked == 30
