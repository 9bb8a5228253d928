"""Named example plants: the MEMS nanopositioner of the paper and small reference models."""

from __future__ import annotations

import numpy as np

from nicert.plant import Plant

__all__ = [
    "first_order_lag",
    "mems_nanopositioner",
    "mems_nanopositioner_tf",
    "mode_sum",
    "single_mode",
]


def mems_nanopositioner() -> Plant:
    """X-axis MEMS nanopositioner, state-space model exactly as printed in Section IV.

    ``A = [[-547.571, -1.6676e4], [32768, 0]]``, ``B = [128, 0]^T``, ``C = [0, 130.9727]``,
    ``D = 0``. Its DC gain is ``G(0) = 1.00531`` (so ``sup k_h = 0.99472``).

    References
    ----------
    Shi, Nikooienejad, Petersen, Moheimani, "A negative imaginary approach to hybrid
    integrator-gain system control", Section IV.
    """
    A = np.array([[-547.571, -1.6676e4], [32768.0, 0.0]])
    B = np.array([[128.0], [0.0]])
    C = np.array([[0.0, 130.9727]])
    return Plant(A, B, C, np.zeros((1, 1)), name="mems-nanopositioner")


def mems_nanopositioner_tf() -> Plant:
    """The fitted transfer function of Section IV, ``5.493e8 / (s^2 + 541.6 s + 5.465e8)``.

    The printed coefficients are rounded differently from the printed state-space model:
    this form has ``G(0) = 1.00512`` (``sup k_h = 0.99490``).
    """
    return Plant.from_tf([5.493e8], [1.0, 541.6, 5.465e8], name="mems-nanopositioner-tf")


def single_mode(omega: float = 1.0, zeta: float = 0.01, gain: float = 1.0) -> Plant:
    """``gain / (s^2 + 2 zeta omega s + omega^2)`` in physical coordinates ``[q, dq/dt]``.

    Parameters
    ----------
    omega : float
        Natural frequency in rad/s (positive).
    zeta : float
        Damping ratio (``zeta = 0`` gives a lossless mode).
    gain : float
        Numerator; the mode is NI for ``gain >= 0``.
    """
    A = np.array([[0.0, 1.0], [-omega**2, -2.0 * zeta * omega]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[gain, 0.0]])
    return Plant(A, B, C, name=f"mode(w={omega:g},z={zeta:g})")


def mode_sum(omegas: list[float], zetas: list[float], gains: list[float]) -> Plant:
    """Block-diagonal sum of :func:`single_mode` terms (SISO)."""
    if not (len(omegas) == len(zetas) == len(gains)) or not omegas:
        raise ValueError("arguments 'omegas', 'zetas', 'gains': need equal, non-zero lengths")
    n = 2 * len(omegas)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    C = np.zeros((1, n))
    for i, (w, z, g) in enumerate(zip(omegas, zetas, gains, strict=True)):
        p = single_mode(w, z, g)
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = p.A
        B[2 * i : 2 * i + 2] = p.B
        C[:, 2 * i : 2 * i + 2] = p.C
    return Plant(A, B, C, name="mode-sum")


def first_order_lag(a: float = 1.0, gain: float = 1.0) -> Plant:
    """``gain / (s + a)``: NI for ``a > 0`` and ``gain >= 0``."""
    return Plant([[-a]], [[gain]], [[1.0]], name=f"lag(a={a:g})")
