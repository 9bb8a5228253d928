"""The result of a simulation of a plant in feedback with a HIGS: :class:`Trajectory`.

Shared by the continuous-time simulator (:mod:`nicert.higs.simulation`) and the sampled-data one
(:mod:`nicert.digital.loop`), with the status enum, the storage check and the choice of the storage
matrix ``W`` for a loop (:func:`_storage_for`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nicert.errors import DimensionError, NonFiniteError, ParameterError
from nicert.higs.closedloop import _storage, admissible_gains
from nicert.higs.element import HIGS
from nicert.models.plant import Plant
from nicert.ni.check import check_lemma

__all__ = ["SimStatus", "StorageCheck", "Trajectory"]

Array = NDArray[np.float64]
_EPS = float(np.finfo(float).eps)


class SimStatus(enum.StrEnum):
    """How a simulation ended.

    ``completed`` and ``converged`` reach ``t_final``; ``diverged``, ``zeno``,
    ``max_switches`` and ``solver_failed`` stop early.
    """

    COMPLETED = "completed"
    CONVERGED = "converged"
    DIVERGED = "diverged"
    ZENO = "zeno"
    MAX_SWITCHES = "max_switches"
    SOLVER_FAILED = "solver_failed"


@dataclass(frozen=True)
class StorageCheck:
    """Monotonicity of ``W`` along a trajectory (Theorem 2: ``dW/dt <= 0``).

    Attributes
    ----------
    W0, W_final : float
        ``W`` at the first and last sample.
    max_increase : float
        Largest increase ``W[i+1] - W[i]`` between consecutive samples (0 if none).
    max_increase_rel : float
        ``max_increase / W0`` (``max_increase / max W`` when ``W0 = 0``).
    index : int
        Sample ``i`` where the largest increase starts (``-1`` when ``W`` never increases).
    tol : float
        Accepted relative increase.
    nonincreasing : bool
        ``max_increase_rel <= tol``.
    positive_definite : bool
        Whether ``W`` is positive definite (gains admissible), so that ``W`` is a Lyapunov
        function and not only a non-increasing quadratic form.
    """

    W0: float
    W_final: float
    max_increase: float
    max_increase_rel: float
    index: int
    tol: float
    nonincreasing: bool
    positive_definite: bool


@dataclass(frozen=True, eq=False)
class _Segment:
    """One interval of constant modes (internal). States are ``scale * (solver state)``."""

    t0: float
    t1: float
    modes: tuple[int, ...]
    sol: Any  # ExactSolution or scipy OdeSolution (dense output); None: zero-length / rest
    z0: Array  # solver state (x, x_h) at t0
    z1: Array  # solver state at t1
    scale: float = 1.0


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled solution of a plant in feedback with a HIGS (or a bank of them).

    The type is shared by the continuous-time simulator and sampled-data simulations: a time
    grid, the plant state, the HIGS state, input and output per channel, the mode of each
    channel, the switches, ``W`` and the status. In the continuous simulator the samples are
    a uniform grid plus every restart instant, which appears twice: as the last sample of the
    old modes and the first sample of the new ones (same ``t``, same state).

    Attributes
    ----------
    t : ndarray, shape (k,)
        Sample times in s, non-decreasing.
    x : ndarray, shape (k, n)
        Plant state.
    xh : ndarray, shape (k, m)
        HIGS state per channel; ``u = x_h``.
    e : ndarray, shape (k, m)
        HIGS input ``e = y = C x``.
    u : ndarray, shape (k, m)
        HIGS output (the plant input is ``u + d``).
    d : ndarray, shape (k, m)
        Input disturbance.
    mode : ndarray of int8, shape (k, m)
        :class:`~nicert.higs.element.Mode` of each channel at each sample (1 integrator, 2 gain).
    switch_times : ndarray, shape (s,)
        Switching instants in s, one entry per channel that switched (several channels
        switching at one instant give several entries with the same time).
    switch_channels : ndarray of int, shape (s,)
        Channel of each switch.
    switch_modes : ndarray of int8, shape (s,)
        Mode entered at each switch.
    W : ndarray, shape (k,) or (k_W,), or None
        Storage function at the samples (at ``W_t`` when that is given); None without a
        certificate.
    status : SimStatus
    message : str
        A sentence for people.
    plant : Plant
    higs : object
        The controller (a :class:`~nicert.higs.element.HIGS` here).
    storage : StorageMatrix or None
        The matrix ``P`` of ``W``, if any.
    certified : bool
        Whether a NI certificate with admissible gains covers this loop (``W > 0`` and
        non-increasing by Theorem 2).
    certificate_note : str
        Why the loop is or is not covered.
    n_zero_length : int
        Restarts followed by a segment of zero length.
    n_events : int
        Events located (switches and touches that did not change a mode).
    nfev : int
        Work of the run: closed-form steps ``expm(M h)`` of a loop without a disturbance,
        right-hand-side evaluations of ``solve_ivp`` with one (0 for sampled-data loops).
    t_final : float
        Requested horizon.
    t_end : float
        Time the integration stopped (``t_final`` unless stopped early).
    t_converged : float or None
        Time at which the run was declared ``converged`` (None otherwise).
    growth : float
        Largest ``|z(t)|_inf / |z(0)|_inf`` at the restarts (``z = (x, x_h)``; NaN from rest).
    gain_time : ndarray, shape (m,)
        Seconds each channel spent in the gain mode.
    W_t : ndarray or None
        Times of ``W`` when they differ from ``t`` (sampled-data loops); None: ``W`` is at ``t``.
    """

    t: Array
    x: Array
    xh: Array
    e: Array
    u: Array
    d: Array
    mode: NDArray[np.int8]
    switch_times: Array
    switch_channels: NDArray[np.int64]
    switch_modes: NDArray[np.int8]
    W: Array | None
    status: SimStatus
    message: str
    plant: Plant
    higs: Any
    storage: Any
    certified: bool
    certificate_note: str
    n_zero_length: int
    n_events: int
    nfev: int
    t_final: float
    t_end: float
    t_converged: float | None
    growth: float
    gain_time: Array
    W_t: Array | None = None
    _segments: tuple[_Segment, ...] = field(default=(), repr=False)

    @property
    def n_channels(self) -> int:
        """Number of HIGS channels ``m``."""
        return int(self.xh.shape[1])

    def __repr__(self) -> str:
        return (f"Trajectory(status={self.status.value!r}, t_end={self.t_end!r}, "
                f"samples={self.t.size}, switches={self.n_switches}, plant={self.plant!r})")

    def __str__(self) -> str:
        lines = [f"Trajectory of {self.plant!r} with {type(self.higs).__name__}: "
                 f"{self.status.value}, {self.t.size} samples, t_end = {self.t_end:.6g} s "
                 f"of {self.t_final:.6g} s",
                 f"  {self.message}",
                 f"  {self.n_switches} switches; gain mode {100 * self.mode_fraction():.1f} % "
                 "of the time"]
        if self.W is not None and self.W.size:
            judge = ("nicert.check_sampled_storage(traj)" if self.W_t is not None
                     else "traj.check_storage()")
            lines.append(f"  W: {float(self.W[0]):.6g} -> {float(self.W[-1]):.6g} ({judge} "
                         "judges every step)")
        lines.append(f"  {'certified' if self.certified else 'not certified'}: "
                     f"{self.certificate_note}")
        return "\n".join(lines)

    @property
    def n_switches(self) -> int:
        """Number of mode switches over all channels."""
        return int(self.switch_times.size)

    @property
    def completed(self) -> bool:
        """Whether ``t_final`` was reached (status ``completed`` or ``converged``)."""
        return self.status in (SimStatus.COMPLETED, SimStatus.CONVERGED)

    def switches_of(self, channel: int) -> Array:
        """Switching instants of one channel.

        Parameters
        ----------
        channel : int
            Channel index.

        Returns
        -------
        ndarray, shape (s_i,)
            Times in s.
        """
        return np.asarray(self.switch_times[self.switch_channels == channel])

    def _gains(self) -> Array:
        g = getattr(self.higs, "gains", None)
        return np.ones(self.n_channels) if g is None else np.asarray(g, dtype=float)

    def signal_scale(self) -> Array:
        """``max(max |u_i|, k_i max |e_i|)`` per channel, shape ``(m,)``."""
        k = self._gains()
        return np.asarray(np.maximum(np.max(np.abs(self.u), axis=0, initial=0.0),
                                     k * np.max(np.abs(self.e), axis=0, initial=0.0)))

    def sector_violation(self) -> float:
        """Largest distance of ``u_i`` from ``[0, k_i e_i]`` over samples and channels, relative.

        Returns
        -------
        float
            ``max dist(u_i, [min(0, k_i e_i), max(0, k_i e_i)]) / signal_scale()[i]``
            (0 for a trajectory at rest).
        """
        k = self._gains()
        lo = np.minimum(0.0, k * self.e)
        hi = np.maximum(0.0, k * self.e)
        dist = np.maximum(lo - self.u, 0.0) + np.maximum(self.u - hi, 0.0)
        scale = self.signal_scale()
        ok = scale > 0
        if not np.any(ok) or dist.size == 0:
            return 0.0
        return float(np.max(np.max(dist, axis=0)[ok] / scale[ok]))

    def xh_jump(self) -> float:
        """Largest jump of ``x_h`` across a restart, relative to ``signal_scale()``."""
        scale = self.signal_scale()
        same = np.nonzero(np.diff(self.t) == 0.0)[0]
        ok = scale > 0
        if same.size == 0 or not np.any(ok):
            return 0.0
        jump = np.max(np.abs(self.xh[same + 1] - self.xh[same]), axis=0)
        return float(np.max(jump[ok] / scale[ok]))

    def check_storage(self, *, tol: float = 1e-9) -> StorageCheck:
        """Whether ``W`` is non-increasing along the samples, within ``tol`` of ``W(0)``.

        Parameters
        ----------
        tol : float, optional
            Accepted increase between consecutive samples, relative to ``W(0)``.

        Returns
        -------
        StorageCheck

        Raises
        ------
        ParameterError
            If the trajectory carries no ``W`` (no certificate was available).
        """
        if self.W is None:
            raise ParameterError(
                "this trajectory has no W: simulate with a NI certificate of the plant "
                f"({self.certificate_note})")
        W = self.W
        dW = np.diff(W)
        if dW.size and float(np.max(dW)) > 0.0:
            idx = int(np.argmax(dW))
            inc = float(dW[idx])
        else:
            idx, inc = -1, 0.0
        ref = float(W[0]) if W[0] > 0 else float(np.max(np.abs(W), initial=0.0))
        rel = inc / ref if ref > 0 else (0.0 if inc == 0.0 else math.inf)
        pd = bool(getattr(self.storage, "is_pd", False))
        return StorageCheck(W0=float(W[0]), W_final=float(W[-1]), max_increase=inc,
                            max_increase_rel=rel, index=idx, tol=tol,
                            nonincreasing=bool(rel <= tol), positive_definite=pd)

    def mode_fraction(self, channel: int | None = None) -> float:
        """Fraction of ``[0, t_end]`` spent in the gain mode.

        Parameters
        ----------
        channel : int, optional
            One channel; default the mean over the channels.

        Returns
        -------
        float
        """
        if self.t_end <= 0:
            return 0.0
        g = self.gain_time if channel is None else self.gain_time[channel:channel + 1]
        return float(np.mean(g) / self.t_end)


# --------------------------------------------------------------------------- helpers


def _same_realization(a: Plant, b: Plant) -> bool:
    return (a.A.shape == b.A.shape and np.array_equal(a.A, b.A) and np.array_equal(a.B, b.B)
            and np.array_equal(a.C, b.C))


def _gain_note(plant: Plant, higs: HIGS, sm: Any) -> str:
    try:
        adm = admissible_gains(plant, higs.gains)
    except ZeroDivisionError:
        return "no verdict on the gains: G(0) is undefined"
    lam = adm.lambda_max
    if higs.n_channels == 1:
        kmax = adm.scale_sup * float(higs.gains[0])
        if sm.is_pd:
            return (f"covered by Theorem 2: plant certified NI and k_h = {higs.gains[0]:.6g} "
                    f"< 1/G(0) = {kmax:.6g}")
        return (f"no certificate covers this loop: k_h = {higs.gains[0]:.6g} is outside the "
                f"admissible range (0, {kmax:.6g}), so W is not positive definite")
    ks = ", ".join(f"{v:.6g}" for v in higs.gains)
    if sm.is_pd:
        return (f"covered by Theorem 2 (bank form, derived): plant certified NI and "
                f"lambda_max(K^1/2 G(0) K^1/2) = {lam:.6g} < 1 for k = ({ks})")
    return (f"no certificate covers this loop: lambda_max(K^1/2 G(0) K^1/2) = {lam:.6g} >= 1 "
            f"for k = ({ks}), so W is not positive definite")


def _storage_for(plant: Plant, higs: HIGS, certificate: Any, Y: ArrayLike | None,
                 want: bool) -> tuple[Any, str]:
    """The storage matrix of ``W`` and a note on whether Theorem 2 covers the loop."""
    if not want:
        return None, "W not requested"
    if certificate is not None and Y is not None:
        raise ParameterError("arguments 'certificate', 'Y': give one of them, not both")
    if Y is not None:
        try:
            Ya = np.array(Y, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"argument 'Y': cannot be read as a real matrix ({exc})"
                                 ) from None
        n = plant.n_states
        if Ya.shape != (n, n):
            raise DimensionError(f"argument 'Y': expected shape ({n}, {n}), got {Ya.shape}")
        if not np.all(np.isfinite(Ya)):
            raise NonFiniteError("argument 'Y': entries must be finite")
        chk = check_lemma(plant, Ya)
        if not chk.report.passed:
            raise ParameterError("argument 'Y': it does not satisfy the NI lemma for this "
                                 "plant (nicert.check_lemma failed), so W would prove nothing")
        sm = _storage(plant, Ya, higs.gains if higs.is_bank else float(higs.gains[0]))
        return sm, _gain_note(plant, higs, sm) + " (Y given and checked)"
    cert = certificate
    if cert is None:
        return None, ("no W: no certificate given (pass certificate=nicert.certify(plant) "
                      "or Y=...)")
    status = getattr(cert, "status", None)
    if str(status) != "ni" or getattr(cert, "Y", None) is None:
        return None, f"no certificate covers this loop: the plant's certificate says {status}"
    cplant = getattr(cert, "plant", None)
    if not isinstance(cplant, Plant) or not _same_realization(cplant, plant):
        raise ParameterError("argument 'certificate': it refers to a different realization "
                             "of the plant (Y must be in the simulated coordinates; certify "
                             "the simulated realization, e.g. with reduce=False)")
    sm = _storage(plant, np.asarray(cert.Y, dtype=float),
                  higs.gains if higs.is_bank else float(higs.gains[0]))
    return sm, _gain_note(plant, higs, sm)
