"""Exact simulation of the sampled-data loop: a continuous plant, a ZOH and a discrete HIGS.

At each sample ``t_k = k T`` the controller measures ``e_k = y(t_k) = C x_k``, updates the
:class:`~nicert.dhigs.DiscreteHIGS` to ``x_{h,k}`` and holds ``u_k = x_{h,k}`` until
``t_{k+1}``; the plant is propagated exactly over the hold interval,
``x_{k+1} = A_d x_k + B_d u_k`` (``A_d``, ``B_d`` from one matrix exponential), and the
intersample state ``x(t_k + j T / r)`` for plotting from the exponentials at ``j T / r``.

Storage [derived]: with ``P = Y^{-1}`` of the NI certificate,
``W_k = x_k^T P x_k / 2 + sum_i x_{h,i,k}^2 / (2 k_i) - x_{h,k}^T C x_k`` is non-increasing
along the loop (the ZOH-NI supply ``u_k^T (y_{k+1} - y_k)`` and the step-advanced supply
``e_{k+1}^T (u_{k+1} - u_k)`` cancel), and ``W > 0`` iff ``lambda_max(K^1/2 G(0) K^1/2) < 1``.
:func:`simulate_sampled` checks every step against the rounding bound
``dW_k <= 16 (n + m) eps (1 + ||An T||_1) (w_k + w_{k+1})`` with
``w_k = |z_k|^T |Pw| |z_k| / 2`` (``z = (x, x_h)``, ``Pw`` the matrix of ``W``, ``An`` the
balanced ``A``), which is invariant under diagonal scaling of the state. The module is pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nicert.dhigs import DiscreteHIGS
from nicert.errors import (
    DimensionError,
    FeedthroughError,
    NonFiniteError,
    NotSquareError,
    ParameterError,
)
from nicert.plant import Plant
from nicert.zoh import zoh_matrices

__all__ = ["DigitalStorageCheck", "SampledTrajectory", "digital_storage", "simulate_sampled"]

Array = NDArray[np.float64]
_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class DigitalStorageCheck:
    """Monotonicity of ``W_k`` at the samples.

    Attributes
    ----------
    W0, W_final : float
        ``W`` at the first and last sample.
    max_increase : float
        Largest ``W_{k+1} - W_k`` (0 if ``W`` never increases).
    max_increase_rel : float
        ``max_increase / W0``.
    index : int
        ``k`` of the largest increase (``-1`` if none).
    max_bound_ratio : float
        Largest ``max(0, W_{k+1} - W_k) / bound_k`` over the steps (``<= 1``: every increase is
        explained by rounding; see the module docstring).
    nonincreasing : bool
        ``max_bound_ratio <= 1``.
    positive_definite : bool
        Whether ``W`` is positive definite (``k_h`` admissible).
    """

    W0: float
    W_final: float
    max_increase: float
    max_increase_rel: float
    index: int
    max_bound_ratio: float
    nonincreasing: bool
    positive_definite: bool


@dataclass(frozen=True, eq=False)
class SampledTrajectory:
    """A run of the sampled-data loop.

    Attributes
    ----------
    t : ndarray, shape (N + 1,)
        Sample times ``k T``.
    x : ndarray, shape (N + 1, n)
        Plant state at the samples.
    xh : ndarray, shape (N + 1, m)
        HIGS state ``x_{h,k}`` (= ``u_k``, held on ``[t_k, t_{k+1})``).
    e : ndarray, shape (N + 1, m)
        ``e_k = C x_k``.
    mode : ndarray of int8, shape (N + 1, m)
        :class:`~nicert.dhigs.DiscreteMode` of each channel at each sample.
    switch_times : ndarray, shape (s,)
        Samples at which some channel changed mode.
    switch_channels : ndarray of int, shape (s,)
        Channel of each switch (a sample where two channels switch appears twice).
    W : ndarray, shape (N + 1,), or None
        ``W_k`` (None without a certificate).
    storage_check : DigitalStorageCheck or None
        The monotonicity check of ``W``.
    t_fine : ndarray, shape (N r + 1,)
        Intersample grid, ``r`` points per hold interval.
    x_fine : ndarray, shape (N r + 1, n)
        Continuous plant state on ``t_fine`` (exact).
    u_fine : ndarray, shape (N r + 1, m)
        Held input on ``t_fine``.
    higs : DiscreteHIGS
    plant : Plant
    certified : bool
        Whether a certificate covers the loop (``W`` positive definite).
    certificate_note : str
        Why or why not.
    t_final : float
        Requested horizon (the run ends at ``N T <= t_final``).
    """

    t: Array
    x: Array
    xh: Array
    e: Array
    mode: NDArray[np.int8]
    switch_times: Array
    switch_channels: NDArray[np.int64]
    W: Array | None
    storage_check: DigitalStorageCheck | None
    t_fine: Array
    x_fine: Array
    u_fine: Array
    higs: DiscreteHIGS
    plant: Plant
    certified: bool
    certificate_note: str
    t_final: float

    @property
    def n_switches(self) -> int:
        """Number of channel switches."""
        return int(self.switch_times.size)

    @property
    def u(self) -> Array:
        """The held input ``u_k = x_{h,k}``."""
        return self.xh


def digital_storage(Y: ArrayLike, plant: Plant, higs: DiscreteHIGS) -> tuple[Array, bool, float]:
    """The matrix ``Pw`` of ``W = z^T Pw z / 2`` and whether it is positive definite.

    Parameters
    ----------
    Y : array_like, shape (n, n)
        NI-lemma matrix of ``plant`` (``P = Y^{-1}``).
    plant : Plant
        The plant (its ``C``).
    higs : DiscreteHIGS
        The element (its gains ``K``).

    Returns
    -------
    (ndarray, bool, float)
        ``Pw = [[Y^-1, -C^T], [-C, K^-1]]``, whether ``K^-1 - C Y C^T > 0`` (with a margin of
        ``1e-12 / min k``) and its smallest eigenvalue.
    """
    Ya = np.asarray(Y, dtype=float)
    d = np.sqrt(np.diag(Ya))
    L = np.linalg.cholesky(Ya / d[:, None] / d[None, :])
    Li = np.linalg.inv(L)
    P = (Li.T @ Li) / d[:, None] / d[None, :]
    C = plant.C
    k = higs.gains
    Pw = np.block([[0.5 * (P + P.T), -C.T], [-C, np.diag(1.0 / k)]])
    S = np.diag(1.0 / k) - C @ Ya @ C.T
    smin = float(np.min(np.linalg.eigvalsh(0.5 * (S + S.T))))
    return Pw, bool(smin > 1e-12 / float(np.min(k))), smin


def _storage_from(certificate: Any, plant: Plant, higs: DiscreteHIGS
                  ) -> tuple[Array | None, bool, str]:
    if certificate is None:
        return None, False, "no certificate given: W not evaluated"
    Y = getattr(certificate, "Y", None)
    cp = getattr(certificate, "plant", None)
    if Y is None or str(getattr(certificate, "status", "")) != "ni":
        return None, False, "the certificate is not a NI certificate with Y: W not evaluated"
    if not (isinstance(cp, Plant) and cp.A.shape == plant.A.shape
            and np.array_equal(cp.A, plant.A) and np.array_equal(cp.B, plant.B)
            and np.array_equal(cp.C, plant.C)):
        raise ParameterError("argument 'certificate': it refers to a different realization "
                             "of the plant (Y must be in the simulated coordinates)")
    Pw, pd, smin = digital_storage(Y, plant, higs)
    if pd:
        note = ("covered: plant certified NI (so its ZOH sampling is ZOH-NI with P = Y^-1) "
                f"and lambda_min(K^-1 - G(0)) = {smin:.6g} > 0")
    else:
        note = (f"not covered: lambda_min(K^-1 - G(0)) = {smin:.6g} <= 0, so W is not "
                "positive definite")
    return Pw, pd, note


def simulate_sampled(plant: Plant, higs: DiscreteHIGS, x0: ArrayLike, t_final: float, *,
                     xh0: ArrayLike | float = 0.0, certificate: Any = None,
                     substeps: int = 8) -> SampledTrajectory:
    """Simulate a continuous plant with a digital HIGS (sample, update, hold) exactly.

    Parameters
    ----------
    plant : Plant
        Square plant with ``D = 0``; ``m`` inputs matching the HIGS channels.
    higs : DiscreteHIGS
        The controller; its ``ts`` is the sample time.
    x0 : array_like, shape (n,)
        Plant state at ``t = 0``.
    t_final : float
        Horizon in s; ``N = floor(t_final / ts)`` hold intervals are simulated.
    xh0 : float or array_like, shape (m,), optional
        ``x_{h,-1}``, the HIGS state before the first sample (default 0). ``e_{-1} = e_0``.
    certificate : NICertificate, optional
        A NI certificate of ``plant`` (same realization); gives ``W``. Without one, ``W``
        is not evaluated (this function never calls :func:`nicert.certify`).
    substeps : int, optional
        Points per hold interval of the intersample grid (default 8).

    Returns
    -------
    SampledTrajectory

    Raises
    ------
    FeedthroughError
        If ``D != 0``.
    DimensionError
        If ``x0`` or ``xh0`` has the wrong size.
    NotSquareError
        If the plant's inputs do not match the HIGS channels.
    NonFiniteError
        If ``x0``, ``xh0`` or ``t_final`` is not finite.
    ParameterError
        If ``t_final < ts``, ``substeps < 1``, or the certificate is for another
        realization.

    References
    ----------
    Shi and Petersen (ECC 2024) and Shi, Dadkhah, Petersen, Moheimani (arXiv 2604.10176):
    the loop; the storage ``W`` and its monotonicity are derived for this project.
    """
    if not isinstance(plant, Plant):
        raise ParameterError(f"argument 'plant': expected a nicert.Plant, got "
                             f"{type(plant).__name__}")
    if not isinstance(higs, DiscreteHIGS):
        raise ParameterError(f"argument 'higs': expected a nicert.DiscreteHIGS, got "
                             f"{type(higs).__name__}")
    if np.any(plant.D != 0):
        raise FeedthroughError("argument 'plant': the sampled HIGS loop needs D = 0")
    n, m = plant.n_states, plant.n_io
    if higs.n_channels != m:
        raise NotSquareError(f"arguments 'plant', 'higs': the plant has {m} inputs, the "
                             f"HIGS {higs.n_channels} channels")
    if isinstance(t_final, bool) or not isinstance(t_final, int | float | np.floating):
        raise ParameterError(f"argument 't_final': expected a real number, got {t_final!r}")
    tf = float(t_final)
    if not math.isfinite(tf):
        raise NonFiniteError("argument 't_final': must be finite")
    T = higs.ts
    N = math.floor(tf / T * (1.0 + 1e-12))
    if N < 1:
        raise ParameterError(f"argument 't_final': must be at least one sample time "
                             f"({T:g} s), got {tf!r}")
    if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
        raise ParameterError(f"argument 'substeps': must be a positive integer, got "
                             f"{substeps!r}")
    xa = np.array(x0, dtype=float).reshape(-1)
    if xa.size != n:
        raise DimensionError(f"argument 'x0': expected {n} entries, got {xa.size}")
    xh = np.broadcast_to(np.asarray(xh0, dtype=float), (m,)).copy() if np.ndim(xh0) == 0 \
        else np.asarray(xh0, dtype=float).reshape(-1)
    if xh.size != m:
        raise DimensionError(f"argument 'xh0': expected {m} entries, got {xh.size}")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(xh))):
        raise NonFiniteError("arguments 'x0', 'xh0': entries must be finite")
    Pw, pd, note = _storage_from(certificate, plant, higs)

    Ad, Bd = zoh_matrices(plant.A, plant.B, T)
    C = plant.C
    X = np.empty((N + 1, n))
    XH = np.empty((N + 1, m))
    E = np.empty((N + 1, m))
    MODE = np.empty((N + 1, m), dtype=np.int8)
    x = xa
    ep = C @ x
    for k in range(N + 1):
        ek = C @ x
        xh, md = higs.update(xh, ek, ep)
        X[k], XH[k], E[k], MODE[k] = x, xh, ek, md
        ep = ek
        if k < N:
            x = Ad @ x + Bd @ xh
    t = np.arange(N + 1, dtype=np.float64) * T
    # switches: a channel's mode differs from the previous sample's
    ch_k, ch_i = np.nonzero(MODE[1:] != MODE[:-1])
    switch_times = np.asarray(t[ch_k + 1], dtype=np.float64)
    # intersample state
    r = substeps
    mats = [zoh_matrices(plant.A, plant.B, j * T / r) if j else (np.eye(n), np.zeros((n, m)))
            for j in range(r)]
    xf = np.empty((N * r + 1, n))
    uf = np.empty((N * r + 1, m))
    for j, (Aj, Bj) in enumerate(mats):
        xf[j:N * r:r] = X[:N] @ Aj.T + XH[:N] @ Bj.T
        uf[j:N * r:r] = XH[:N]
    xf[-1] = X[N]
    uf[-1] = XH[N]
    tf_grid = np.asarray(np.arange(N * r + 1) * (T / r), dtype=np.float64)
    W = None
    chk = None
    if Pw is not None:
        Z = np.hstack([X, XH])
        W = 0.5 * np.einsum("ki,ij,kj->k", Z, Pw, Z)
        chk = _check_w(W, Z, Pw, plant, T, pd)
    for arr in (t, X, XH, E, MODE, tf_grid, xf, uf):
        arr.setflags(write=False)
    return SampledTrajectory(
        t=t, x=X, xh=XH, e=E, mode=MODE, switch_times=switch_times,
        switch_channels=np.asarray(ch_i, dtype=np.int64), W=W, storage_check=chk,
        t_fine=tf_grid, x_fine=xf, u_fine=uf, higs=higs, plant=plant, certified=pd,
        certificate_note=note, t_final=tf)


def _check_w(W: Array, Z: Array, Pw: Array, plant: Plant, T: float, pd: bool
             ) -> DigitalStorageCheck:
    """Every increase of ``W`` against its rounding bound (module docstring)."""
    n, m = plant.n_states, plant.n_io
    t = plant.scaling().t
    An = plant.A / t[:, None] * t[None, :]
    nT = float(np.abs(An).sum(axis=0).max()) * T
    absZ = np.abs(Z)
    w = 0.5 * np.einsum("ki,ij,kj->k", absZ, np.abs(Pw), absZ)
    dW = np.diff(W)
    bound = 16 * (n + m) * _EPS * (1.0 + nT) * (w[:-1] + w[1:])
    ratio = np.where(bound > 0, dW / np.where(bound > 0, bound, 1.0),
                     np.where(dW > 0, math.inf, 0.0))
    if dW.size and float(np.max(dW)) > 0.0:
        idx = int(np.argmax(dW))
        inc = float(dW[idx])
    else:
        idx, inc = -1, 0.0
    W0 = float(W[0])
    rel = inc / W0 if W0 > 0 else (0.0 if inc == 0.0 else math.inf)
    mr = max(float(np.max(ratio)), 0.0) if ratio.size else 0.0
    return DigitalStorageCheck(W0=W0, W_final=float(W[-1]), max_increase=inc,
                               max_increase_rel=rel, index=idx, max_bound_ratio=mr,
                               nonincreasing=bool(mr <= 1.0), positive_definite=pd)
