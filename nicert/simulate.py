"""Event-exact simulation of a SISO plant in positive feedback with a HIGS (Fig. 4).

The loop is ``dx/dt = A x + B (u + d(t))``, ``e = y = C x``, ``u = x_h`` with the HIGS of
equation (1). Each mode's flow is integrated with :func:`scipy.integrate.solve_ivp`; the
switching surfaces are located by the solver's root finding on terminal, *directional* events,
and the mode at every restart is decided from the flow direction there.

Switching conditions (derived from ``F``, ``F1``, ``F2`` of equations (2)-(4))
---------------------------------------------------------------------------
Write ``s = u - k_h e``. In the sector, ``u`` lies between ``0`` and ``k_h e``.

* **Integrator -> gain.** On the boundary ``u = 0`` the integrator pushes inwards
  (``du/dt = omega_h e`` has the sign of ``e``), so the integrator can leave ``F`` only
  through ``u = k_h e``, outwards, i.e. with ``e ds/dt > 0``. Since
  ``e ds/dt = omega_h e^2 - k_h e de/dt``, that is exactly the condition of ``F2``. On an
  integrator segment ``e`` keeps one sign ``sgn`` (it could change sign only through the
  corner ``e = u = 0``), so the event function is ``sgn (k_h e - u)`` (>= 0 on ``F``),
  terminal, direction ``-1``: the switch happens when ``u = k_h e`` is reached *from inside
  the sector*.
* **Gain -> integrator.** The gain mode holds while
  ``g = omega_h e^2 - k_h e de/dt > 0`` (equation (4)) with ``de/dt`` of the gain-mode flow.
  With ``sgn`` the sign of ``e`` on the segment, ``g = |e| sgn (omega_h e - k_h de/dt)``, so
  there are two terminal events with direction ``-1``: ``sgn e`` (the zero crossing of
  ``e``, after which ``e de/dt > 0`` and ``g < 0``: the element returns to the integrator
  with ``x_h = 0``) and ``sgn (omega_h e - k_h de/dt)``.
* All event functions are *linear* in the state. The products ``e (k_h e - u)`` or ``g`` would
  have double roots that a solver step can jump over (e.g. for ``e = sin(w t)`` with
  ``w >> omega_h`` the integrator leaves the sector only on a short interval before the zero
  crossing, and a product event misses it).
* **Mode at a restart (and at ``t = 0``).** Off the line ``u = k_h e`` the point is in
  ``F1``: integrator. On the line, ``F2`` needs ``g > 0`` on an interval to the right, which is
  decided from the Taylor coefficients of ``g`` along the gain-mode flow (the first
  coefficient that is not rounding noise gives the sign; all zero -> integrator). At the
  corner ``e = u = 0`` this gives the integrator whenever the state is not at rest
  (``g^(2r-1) = -k_h binom(2r-1, r) (e^(r))^2 < 0`` for the first non-zero derivative
  ``e^(r)``), so the simulator never chatters there. ``sgn`` is likewise the sign of the first
  significant Taylor coefficient of ``e`` along the new mode's flow. The integrator's event
  function carries a bias of ``1e-300`` so that an exactly-zero value at a restart (the
  corner, or the state at rest) is never read as a crossing.
* Each located event is re-polished with ``brentq`` at relative tolerance ``4 eps`` in ``t``
  (``solve_ivp`` stops at an absolute ``4 eps`` seconds, which is ``1e-12`` of relative error
  in ``u - k_h e`` for a 3.7 kHz resonance).

Zero-length switches are counted; ``zeno_count`` switches inside ``zeno_window`` stop the
simulation with status ``zeno``, and ``max_switches`` bounds the loop, so a call always
returns. The module is pure: no printing, no files.
"""

from __future__ import annotations

import enum
import itertools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nicert.errors import (
    DimensionError,
    FeedthroughError,
    NicertError,
    NonFiniteError,
    NotSISOError,
    ParameterError,
)
from nicert.higs import HIGS, Mode
from nicert.plant import Plant

__all__ = [
    "SimStatus",
    "StorageCheck",
    "Trajectory",
    "describing_function_numerical",
    "simulate",
]

Array = NDArray[np.float64]
Disturbance = Callable[[float], float] | float | None

_EVENT_BIAS = 1e-300  # breaks exact-zero ties of sigma at a restart (see module docstring)
_TAYLOR_RTOL = 1e-8  # Taylor coefficients below this fraction of the local scale are noise
_LINE_RTOL = 1e-10  # |u - k_h e| below this fraction of the local scale: on the line
_NOISE = 64.0 * float(np.finfo(float).eps)  # rounding level of a sum, relative to sum(|terms|)
_NOISE_DECIDE = 4.0 * _NOISE  # the mode decision treats 4x that level as zero


class SimStatus(enum.StrEnum):
    """How a simulation ended."""

    COMPLETED = "completed"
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
        Whether ``W`` is positive definite (``k_h`` admissible), so that ``W`` is a Lyapunov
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
    """One interval of constant mode (internal)."""

    t0: float
    t1: float
    mode: Mode
    sol: Any  # scipy OdeSolution, or None for zero-length segments
    z0: Array  # (x, x_h) at t0
    z1: Array  # (x, x_h) at t1


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled solution of the plant-HIGS loop of Fig. 4.

    Samples are a uniform grid plus every switching instant, which appears twice: as the last
    sample of the old mode and the first sample of the new one (same ``t``, same state).

    Attributes
    ----------
    t : ndarray, shape (k,)
        Sample times in s, non-decreasing.
    x : ndarray, shape (k, n)
        Plant state.
    xh : ndarray, shape (k,)
        HIGS state; ``u = x_h``.
    e : ndarray, shape (k,)
        HIGS input ``e = y = C x``.
    u : ndarray, shape (k,)
        HIGS output (the plant input is ``u + d``).
    d : ndarray, shape (k,)
        Input disturbance.
    mode : ndarray of int8, shape (k,)
        :class:`~nicert.higs.Mode` active at each sample (1 integrator, 2 gain).
    switch_times : ndarray, shape (s,)
        Switching instants in s, including zero-length ones.
    switch_modes : ndarray of int8, shape (s,)
        Mode entered at each switch.
    W : ndarray, shape (k,), or None
        Storage function of Theorem 2 at the samples (None without a certificate).
    status : SimStatus
        ``completed`` when ``t_final`` was reached.
    message : str
        A sentence for people.
    plant : Plant
    higs : HIGS
    storage : StorageMatrix or None
        The matrix ``P`` of ``W`` (from the certificate), if any.
    certified : bool
        Whether a NI certificate with ``k_h`` in the admissible range covers this loop
        (Theorem 2 applies: ``W > 0`` and non-increasing).
    certificate_note : str
        Why the loop is or is not covered.
    n_zero_length : int
        Switches followed by a segment of zero length.
    nfev : int
        Right-hand-side evaluations over all segments.
    t_final : float
        Requested horizon.
    """

    t: Array
    x: Array
    xh: Array
    e: Array
    u: Array
    d: Array
    mode: NDArray[np.int8]
    switch_times: Array
    switch_modes: NDArray[np.int8]
    W: Array | None
    status: SimStatus
    message: str
    plant: Plant
    higs: HIGS
    storage: Any
    certified: bool
    certificate_note: str
    n_zero_length: int
    nfev: int
    t_final: float
    _segments: tuple[_Segment, ...] = field(default=(), repr=False)

    @property
    def n_switches(self) -> int:
        """Number of mode switches (including zero-length ones)."""
        return int(self.switch_times.size)

    @property
    def completed(self) -> bool:
        """Whether ``t_final`` was reached."""
        return self.status is SimStatus.COMPLETED

    def signal_scale(self) -> float:
        """``max(max |u|, k_h max |e|)``: the scale the sector violation is relative to."""
        s = max(float(np.max(np.abs(self.u), initial=0.0)),
                self.higs.k_h * float(np.max(np.abs(self.e), initial=0.0)))
        return s

    def sector_violation(self) -> float:
        """Largest distance of ``u`` from ``[0, k_h e]`` over the samples, relative.

        Returns
        -------
        float
            ``max_t dist(u(t), [min(0, k_h e), max(0, k_h e)]) / signal_scale()`` (0 for a
            trajectory at rest).
        """
        scale = self.signal_scale()
        if scale == 0.0:
            return 0.0
        return float(np.max(self.higs.sector_distance(self.e, self.u)) / scale)

    def xh_jump(self) -> float:
        """Largest jump of ``x_h`` across a switch, relative to ``signal_scale()``."""
        scale = self.signal_scale()
        same = np.nonzero(np.diff(self.t) == 0.0)[0]
        if same.size == 0 or scale == 0.0:
            return 0.0
        return float(np.max(np.abs(self.xh[same + 1] - self.xh[same])) / scale)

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

    def mode_fraction(self) -> float:
        """Fraction of ``[0, t_end]`` spent in the gain mode."""
        total = sum(s.t1 - s.t0 for s in self._segments)
        gain = sum(s.t1 - s.t0 for s in self._segments if s.mode is Mode.GAIN)
        return gain / total if total > 0 else 0.0


# --------------------------------------------------------------------------- helpers
def _check_time(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParameterError(f"argument {name!r}: expected a real number, got {value!r}")
    v = float(value)
    if math.isnan(v) or math.isinf(v):
        raise NonFiniteError(f"argument {name!r}: must be finite, got {v!r}")
    if v <= 0:
        raise ParameterError(f"argument {name!r}: must be > 0, got {v!r}")
    return v


def _check_loop_plant(plant: Plant) -> None:
    if not isinstance(plant, Plant):
        raise ParameterError(f"argument 'plant': expected a nicert.Plant, got "
                             f"{type(plant).__name__}")
    if not plant.is_siso:
        raise NotSISOError(
            f"argument 'plant': the HIGS loop is SISO, this plant has {plant.n_io} inputs "
            "and outputs")
    if np.any(plant.D != 0):
        raise FeedthroughError(
            "argument 'plant': the HIGS loop of Fig. 4 needs D = 0 (Theorem 2 and the algebraic "
            f"gain mode x_h = k_h C x); this plant has D = {float(plant.D[0, 0])!r}")


def _disturbance_fn(disturbance: Disturbance) -> Callable[[float], float] | None:
    if disturbance is None:
        return None
    if callable(disturbance):
        fn = disturbance
        try:
            v0 = float(fn(0.0))
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"argument 'disturbance': d(0) is not a real number ({exc})"
                                 ) from None
        if not math.isfinite(v0):
            raise NonFiniteError("argument 'disturbance': d(0) is not finite")
        return lambda t: float(fn(t))
    if isinstance(disturbance, bool) or not isinstance(disturbance, int | float | np.floating
                                                       | np.integer):
        raise ParameterError("argument 'disturbance': expected None, a number (a step) or a "
                             f"callable d(t), got {type(disturbance).__name__}")
    c = float(disturbance)
    if not math.isfinite(c):
        raise NonFiniteError("argument 'disturbance': must be finite")
    if c == 0.0:
        return None
    return lambda t: c


class _Loop:
    """Matrices, flows, events and the mode decision of one plant-HIGS loop (internal)."""

    def __init__(self, plant: Plant, higs: HIGS, dfn: Callable[[float], float] | None):
        self.A = np.ascontiguousarray(plant.A)
        self.b = np.ascontiguousarray(plant.B[:, 0])
        self.c = np.ascontiguousarray(plant.C[0, :])
        self.k_h = higs.k_h
        self.w_h = higs.omega_h
        self.Ag = self.A + self.k_h * np.outer(self.b, self.c)
        self.dfn = dfn
        self.n = self.A.shape[0]
        nrm = max(float(np.linalg.norm(self.A, 2)), float(np.linalg.norm(self.Ag, 2)),
                  self.w_h / self.k_h, 1e-300)
        self.tau = 1.0 / nrm
        self.order = 2 * self.n + 3
        n = self.n
        # integrator mode: d/dt [x; x_h] = M [x; x_h] + [b; 0] d
        self.M = np.zeros((n + 1, n + 1))
        self.M[:n, :n] = self.A
        self.M[:n, n] = self.b
        self.M[n, :n] = self.w_h * self.c
        self.bz = np.concatenate([self.b, [0.0]])
        self.cAg = self.c @ self.Ag
        self.cb = float(self.c @ self.b)
        if dfn is None:
            self.f_int = self._f_int_free
            self.f_gain = self._f_gain_free
        else:
            self.f_int = self._f_int_forced
            self.f_gain = self._f_gain_forced

    def d(self, t: float) -> float:
        return 0.0 if self.dfn is None else self.dfn(t)

    # flows ----------------------------------------------------------------
    def _f_int_free(self, t: float, z: Array) -> Array:
        return self.M @ z

    def _f_int_forced(self, t: float, z: Array) -> Array:
        return self.M @ z + self.bz * self.d(t)

    def _f_gain_free(self, t: float, x: Array) -> Array:
        return self.Ag @ x

    def _f_gain_forced(self, t: float, x: Array) -> Array:
        return self.Ag @ x + self.b * self.d(t)

    # events ---------------------------------------------------------------
    # events (linear in the state; the sign of e is fixed on a segment) ----
    def events_int(self, sgn: float) -> list[Callable[[float, Array], float]]:
        """Integrator mode: ``u = k_h e`` reached from inside the sector.

        On a segment ``e`` keeps the sign ``sgn`` (it can only change sign through the corner
        ``e = u = 0``, where the event fires and the mode is re-decided), so the sector is
        ``sgn (k_h e - u) >= 0`` and the exit is a downward zero crossing of that function.
        The function is shifted up by the rounding level of its terms (``_NOISE`` times the sum
        of their absolute values), so rounding noise at a restart on the surface is never read
        as a crossing; the switch happens that far past the surface (~1e-14 relative).
        """
        c, k_h, n = self.c, self.k_h, self.n
        absc = np.abs(c)

        def line(t: float, z: Array) -> float:
            x = z[:n]
            u = float(z[n])
            beta = _NOISE * (k_h * float(absc @ np.abs(x)) + abs(u)) + _EVENT_BIAS
            return sgn * (k_h * float(c @ x) - u) + beta

        return [_terminal(line)]

    def events_gain(self, sgn: float) -> list[Callable[[float, Array], float]]:
        """Gain mode: ``g = omega_h e^2 - k_h e de/dt`` turning non-positive.

        With ``e`` of sign ``sgn`` on the segment, ``g = |e| sgn (omega_h e - k_h de/dt)``, so
        the exits are the downward zero crossings of ``sgn e`` (``e = 0``) and of
        ``sgn (omega_h e - k_h de/dt)``. Both are linear in the state, so no exit can hide
        between two solver steps as a double root of the product ``g``. Both carry the same
        rounding-level shift as :meth:`events_int`.
        """
        c, cAg, cb, k_h, w_h, dfn = self.c, self.cAg, self.cb, self.k_h, self.w_h, self.dfn
        absc, abscAg = np.abs(c), np.abs(cAg)

        def zero(t: float, x: Array) -> float:
            return sgn * float(c @ x) + _NOISE * float(absc @ np.abs(x)) + _EVENT_BIAS

        def slope(t: float, x: Array) -> float:
            ax = np.abs(x)
            dd = cb * dfn(t) if dfn is not None else 0.0
            edot = float(cAg @ x) + dd
            beta = _NOISE * (w_h * float(absc @ ax) + k_h * (float(abscAg @ ax) + abs(dd)))
            return sgn * (w_h * float(c @ x) - k_h * edot) + beta + _EVENT_BIAS

        return [_terminal(zero), _terminal(slope)]

    def _taylor_e(self, t: float, z: Array, mode: Mode) -> Array:
        """Scaled derivatives ``e^(k) tau^k`` along a mode's flow, ``d`` frozen at ``d(t)``.

        A derivative within the rounding level of its terms (``_NOISE_DECIDE`` times the sum
        of their absolute values) is set to exactly zero.
        """
        tau = self.tau
        dval = self.d(t)
        E = np.empty(self.order + 2)
        absc = np.abs(self.c)
        n = self.n
        if mode is Mode.GAIN:
            v = np.array(z[:n], dtype=float)
            G, g0 = self.Ag, self.b * dval
        else:
            v = np.array(z, dtype=float)
            G, g0 = self.M, self.bz * dval
        for k in range(E.size):
            if k == 1:
                v = tau * (G @ v + g0)
            elif k > 1:
                v = tau * (G @ v)
            val = float(self.c @ v[:n])
            E[k] = 0.0 if abs(val) <= _NOISE_DECIDE * float(absc @ np.abs(v[:n])) else val
        return E

    def sign_e(self, t: float, z: Array, mode: Mode) -> float:
        """Sign of ``e`` just after ``t`` along ``mode``'s flow (first significant derivative)."""
        E = self._taylor_e(t, z, mode)
        local = float(np.max(np.abs(E)))
        for v in E:
            if abs(v) > _TAYLOR_RTOL * local:
                return 1.0 if v > 0 else -1.0
        return 1.0  # at rest: any sign

    # mode decision --------------------------------------------------------
    def decide(self, t: float, x: Array, xh: float) -> Mode:
        """Mode at ``(t, x, x_h)`` from the flow direction there (see the module docstring)."""
        tau = self.tau
        E = self._taylor_e(t, np.concatenate([x, [xh]]), Mode.GAIN)
        e = E[0]
        local = float(np.max(np.abs(E)))
        line_scale = max(abs(xh), self.k_h * local)
        if line_scale == 0.0:
            return Mode.INTEGRATOR  # at rest
        floor = _NOISE_DECIDE * (self.k_h * float(np.abs(self.c) @ np.abs(x)) + abs(xh))
        if abs(xh - self.k_h * e) > max(_LINE_RTOL * line_scale, floor):
            return Mode.INTEGRATOR
        # Taylor coefficients of g = w_h e^2 - k_h e e' along the gain flow (scaled by tau)
        wt = self.w_h * tau
        noise = _TAYLOR_RTOL * (self.k_h + wt) * local * local
        for m in range(self.order + 1):
            s1 = sum(math.comb(m, j) * E[j] * E[m - j] for j in range(m + 1))
            s2 = sum(math.comb(m, j) * E[j] * E[m - j + 1] for j in range(m + 1))
            coef = wt * s1 - self.k_h * s2
            if abs(coef) > noise:
                return Mode.GAIN if coef > 0 else Mode.INTEGRATOR
        return Mode.INTEGRATOR


def _disturbance_scale(loop: _Loop, t_final: float) -> float:
    """Magnitude of the static state responses to the disturbance (0 without one)."""
    s = 0.0
    if loop.dfn is not None:
        ts = np.linspace(0.0, t_final, 33)
        dmax = max(abs(loop.d(float(ti))) for ti in ts)
        for M in (loop.A, loop.Ag):
            try:
                xs = np.linalg.solve(M, loop.b) * dmax
            except np.linalg.LinAlgError:
                continue
            s = max(s, float(np.max(np.abs(xs))), loop.k_h * abs(float(loop.c @ xs)))
    return s


@dataclass
class _RunResult:
    segments: list[_Segment]
    switch_times: list[float]
    switch_modes: list[int]
    status: SimStatus
    message: str
    n_zero_length: int
    nfev: int


def _run(loop: _Loop, z0: Array, t_final: float, *, rtol: float, atol: float | None,
         dscale: float, method: str, max_switches: int, zeno_count: int, zeno_window: float,
         max_step: float) -> _RunResult:
    """The event loop (internal): integrate mode by mode until ``t_final``."""
    from scipy.integrate import solve_ivp  # used only here: keeps `import nicert` light
    n = loop.n
    t = 0.0
    x = z0[:n].copy()
    xh = float(z0[n])
    mode = loop.decide(t, x, xh)
    if mode is Mode.GAIN:
        xh = loop.k_h * float(loop.c @ x)
    segments: list[_Segment] = []
    sw_t: list[float] = []
    sw_m: list[int] = []
    recent: deque[float] = deque(maxlen=max(zeno_count, 1))
    n_zero = 0
    nfev = 0
    status, message = SimStatus.COMPLETED, ""
    while True:
        zs = np.concatenate([x, [xh]])
        # absolute tolerance relative to the current signal level, so that accuracy stays
        # relative while the state decays by orders of magnitude
        if atol is None:
            atol_s = 1e-3 * rtol * max(float(np.max(np.abs(zs))), dscale, 1e-290)
        else:
            atol_s = atol
        sgn = loop.sign_e(t, zs, mode)
        if mode is Mode.INTEGRATOR:
            events = loop.events_int(sgn)
            sol = solve_ivp(loop.f_int, (t, t_final), zs, method=method, rtol=rtol,
                            atol=atol_s, events=events, dense_output=True, max_step=max_step)
        else:
            events = loop.events_gain(sgn)
            sol = solve_ivp(loop.f_gain, (t, t_final), x, method=method, rtol=rtol,
                            atol=atol_s, events=events, dense_output=True, max_step=max_step)
        nfev += int(sol.nfev)
        if sol.status == -1:
            status = SimStatus.SOLVER_FAILED
            message = f"solve_ivp failed at t={t:.6g}: {sol.message}"
            break
        t_end = float(sol.t[-1])
        if sol.status == 1:
            fired = [i for i, te in enumerate(sol.t_events) if te.size]
            i_ev = min(fired, key=lambda i: float(sol.t_events[i][-1]))
            t_end = _polish(events[i_ev], sol.sol, t, float(sol.t_events[i_ev][-1]))
            y_end = np.asarray(sol.sol.interpolants[-1](t_end), dtype=float)
        else:
            y_end = np.asarray(sol.y[:, -1], dtype=float)
        if mode is Mode.INTEGRATOR:
            x_end, xh_end = y_end[:n].copy(), float(y_end[n])
        else:
            x_end = y_end.copy()
            xh_end = loop.k_h * float(loop.c @ x_end)
        z_end = np.concatenate([x_end, [xh_end]])
        segments.append(_Segment(t, t_end, mode, sol.sol if t_end > t else None, zs, z_end))
        t, x, xh = t_end, x_end, xh_end
        if sol.status != 1:
            break  # reached t_final
        new_mode = loop.decide(t, x, xh)
        if new_mode is Mode.GAIN:
            xh = loop.k_h * float(loop.c @ x)
        else:
            # the event fires a rounding level past u = k_h e; never restart the integrator
            # outside the sector (that jump of x_h is what Trajectory.xh_jump() reports)
            e_now = float(loop.c @ x)
            sg = loop.sign_e(t, np.concatenate([x, [xh]]), Mode.INTEGRATOR)
            if sg * (loop.k_h * e_now - xh) < 0.0:
                xh = loop.k_h * e_now
        if segments[-1].t1 == segments[-1].t0:
            n_zero += 1
        if new_mode is not mode:
            sw_t.append(t)
            sw_m.append(int(new_mode))
            recent.append(t)
            mode = new_mode
        else:
            # the event fired but the flow continues in the same mode (a touch): count it
            # as zero progress for the accumulation guard
            recent.append(t)
        if len(sw_t) >= max_switches:
            status = SimStatus.MAX_SWITCHES
            message = f"stopped after max_switches={max_switches} switches at t={t:.9g} s"
            break
        if len(recent) == recent.maxlen and recent[-1] - recent[0] <= zeno_window:
            status = SimStatus.ZENO
            message = (f"Zeno-like accumulation: {len(recent)} switching events within "
                       f"{recent[-1] - recent[0]:.3g} s at t={t:.9g} s; stopped")
            break
        if t >= t_final:
            break
    if status is SimStatus.COMPLETED:
        message = f"reached t_final={t_final:.6g} s with {len(sw_t)} switches"
    return _RunResult(segments, sw_t, sw_m, status, message, n_zero, nfev)


def _polish(ev: Callable[[float, Array], float], dense: Any, t_start: float,
            t_ev: float) -> float:
    """Re-locate an event root to the resolution of ``t`` itself.

    ``solve_ivp`` stops ``brentq`` at an absolute ``4 eps`` in time, which is coarse for fast
    plants (a MEMS resonance at 3.7 kHz turns ``1e-15`` s into ``1e-12`` of relative error in
    ``u - k_h e``). The root is re-bracketed on the same step interpolant and solved with
    relative tolerance ``4 eps`` only.
    """
    from scipy.optimize import brentq

    # the last step's interpolant (valid on the whole step, also just past t_ev)
    last = dense.interpolants[-1] if hasattr(dense, "interpolants") else dense

    def f(tt: float) -> float:
        return ev(tt, last(tt))

    delta = 8.0 * np.finfo(float).eps * max(abs(t_ev), 1e-300) + 1e-300
    fe = f(t_ev)
    if fe == 0.0:
        return t_ev
    for _ in range(40):
        a, b = max(t_ev - delta, t_start), t_ev + delta
        fa, fb = f(a), f(b)
        if fa > 0.0 >= fb:
            break
        if a == t_start and fa <= 0.0:
            return t_ev
        delta *= 4.0
    else:
        return t_ev
    root = brentq(f, a, b, xtol=1e-300, rtol=4.0 * np.finfo(float).eps, maxiter=200)
    return float(root)


def _terminal(fn: Callable[[float, Array], float]) -> Callable[[float, Array], float]:
    def event(t: float, y: Array) -> float:
        return fn(t, y)

    event.terminal = True  # type: ignore[attr-defined]
    event.direction = -1.0  # type: ignore[attr-defined]
    return event


def _segment_states(loop: _Loop, seg: _Segment, times: Array) -> Array:
    """``(x, x_h)`` of a segment at ``times`` (shape ``(k, n + 1)``)."""
    if seg.sol is None or times.size == 0:
        return np.tile(seg.z1, (times.size, 1))
    Y = np.asarray(seg.sol(times), dtype=float).T
    if seg.mode is Mode.GAIN:
        xh = loop.k_h * (Y @ loop.c)
        Y = np.column_stack([Y, xh])
    # exact end points
    Y[times == seg.t0] = seg.z0
    Y[times == seg.t1] = seg.z1
    return Y


def _sample(loop: _Loop, segments: list[_Segment], grid: Array
            ) -> tuple[Array, Array, NDArray[np.int8]]:
    ts: list[Array] = []
    zs: list[Array] = []
    ms: list[NDArray[np.int8]] = []
    for seg in segments:
        if seg.t1 <= seg.t0:
            continue
        inner = grid[(grid > seg.t0) & (grid < seg.t1)]
        times = np.concatenate([[seg.t0], inner, [seg.t1]])
        ts.append(times)
        zs.append(_segment_states(loop, seg, times))
        ms.append(np.full(times.size, int(seg.mode), dtype=np.int8))
    if not ts:
        seg = segments[0]
        return (np.array([seg.t0]), seg.z0[None, :], np.array([int(seg.mode)], dtype=np.int8))
    return np.concatenate(ts), np.vstack(zs), np.concatenate(ms)


# --------------------------------------------------------------------------- public API
def simulate(plant: Plant, higs: HIGS, x0: ArrayLike, t_final: float, *,
             xh0: float = 0.0, disturbance: Disturbance = None,
             certificate: Any = None, storage: bool = True, n_samples: int = 3001,
             rtol: float = 1e-10, atol: float | None = None, method: str = "DOP853",
             max_step: float = math.inf, max_switches: int = 100_000, zeno_count: int = 100,
             zeno_window: float | None = None) -> Trajectory:
    """Simulate a SISO plant in positive feedback with a HIGS, exactly as the DAE (1).

    The loop of Fig. 4: ``dx/dt = A x + B (u + d(t))``, ``e = y = C x``, ``u = x_h``, with
    ``dx_h/dt = omega_h e`` in the integrator mode and ``x_h = k_h e`` in the gain mode
    (there ``dx/dt = (A + k_h B C) x + B d``). Switches are located by event root finding
    with directions (see the module docstring for the exact conditions).

    Parameters
    ----------
    plant : Plant
        SISO, ``D = 0``.
    higs : HIGS
        The element.
    x0 : array_like, shape (n,)
        Initial plant state.
    t_final : float
        Horizon in s (positive, finite).
    xh0 : float, optional
        Initial HIGS state; ``(C x0, xh0)`` must lie in the sector ``F``. Default 0.
    disturbance : float or callable, optional
        Input disturbance ``d(t)`` added to ``u``: a number ``c`` is the step ``c`` for
        ``t >= 0``; a callable ``d(t) -> float`` must be continuous on ``[0, t_final]`` (the
        mode is re-decided only at events, with ``d`` frozen there).
    certificate : NICertificate, optional
        A NI certificate of ``plant`` (same realization); its ``Y`` gives ``W``. When omitted
        and ``storage`` is true, :func:`nicert.certify` is called.
    storage : bool, optional
        Whether to evaluate ``W`` along the trajectory (default True).
    n_samples : int, optional
        Points of the uniform output grid (switching instants are added). Default 3001.
    rtol : float, optional
        Relative tolerance of :func:`scipy.integrate.solve_ivp` (default ``1e-10``).
    atol : float, optional
        Fixed absolute tolerance. By default each segment uses ``1e-3 * rtol`` times the
        larger of the state's magnitude at the segment's start and the static responses to the
        disturbance, so the accuracy stays relative while the state decays.
    method : str, optional
        ``solve_ivp`` method with dense output (default ``"DOP853"``).
    max_step : float, optional
        Largest solver step in s (default unbounded).
    max_switches : int, optional
        Stop with status ``max_switches`` after this many switches (default 100000).
    zeno_count : int, optional
        Number of consecutive switching events that, inside ``zeno_window``, stop the
        simulation with status ``zeno`` (default 100).
    zeno_window : float, optional
        Default ``1e-9 * t_final``.

    Returns
    -------
    Trajectory
        Samples, switches, ``W`` and the status. ``trajectory.certified`` says whether
        Theorem 2 covers the loop; a ``k_h`` outside ``(0, 1/G(0))`` is simulated all the
        same, with ``certified = False``.

    Raises
    ------
    NotSISOError
        If the plant is not SISO.
    FeedthroughError
        If ``D != 0``.
    DimensionError
        If ``x0`` does not have ``n`` entries.
    NonFiniteError
        If ``x0``, ``xh0`` or ``t_final`` is NaN or infinite.
    ParameterError
        If ``t_final <= 0``, an option is out of range, the initial point is outside the
        sector, or the certificate refers to another realization.

    References
    ----------
    Equations (1)-(4), Fig. 4 and Theorem 2 of the paper.
    """
    _check_loop_plant(plant)
    if not isinstance(higs, HIGS):
        raise ParameterError(f"argument 'higs': expected a nicert.HIGS, got "
                             f"{type(higs).__name__}")
    tf = _check_time("t_final", t_final)
    try:
        x0a = np.array(x0, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"argument 'x0': cannot be read as a real vector ({exc})"
                             ) from None
    n = plant.n_states
    if x0a.size != n:
        raise DimensionError(f"argument 'x0': expected {n} entries, got {x0a.size}")
    if not np.all(np.isfinite(x0a)):
        raise NonFiniteError("argument 'x0': entries must be finite")
    if isinstance(xh0, bool) or not isinstance(xh0, int | float | np.floating | np.integer):
        raise ParameterError(f"argument 'xh0': expected a real number, got {xh0!r}")
    xh0f = float(xh0)
    if not math.isfinite(xh0f):
        raise NonFiniteError("argument 'xh0': must be finite")
    if not isinstance(n_samples, int) or n_samples < 2:
        raise ParameterError(f"argument 'n_samples': must be an integer >= 2, got {n_samples!r}")
    if not (math.isfinite(rtol) and 0 < rtol < 1):
        raise ParameterError(f"argument 'rtol': must be in (0, 1), got {rtol!r}")
    if not isinstance(max_switches, int) or max_switches < 1:
        raise ParameterError("argument 'max_switches': must be a positive integer")
    if not isinstance(zeno_count, int) or zeno_count < 2:
        raise ParameterError("argument 'zeno_count': must be an integer >= 2")
    if not max_step > 0:
        raise ParameterError("argument 'max_step': must be > 0")
    e0 = float(plant.C[0] @ x0a)
    if not higs.in_sector(e0, xh0f, rtol=1e-12):
        raise ParameterError(
            f"arguments 'x0', 'xh0': the initial point (e, u) = ({e0:.6g}, {xh0f:.6g}) is "
            f"outside the sector [0, k_h] of the HIGS (need e*u >= u^2/k_h)")
    dfn = _disturbance_fn(disturbance)
    loop = _Loop(plant, higs, dfn)
    z0 = np.concatenate([x0a, [xh0f]])
    if atol is not None and not (math.isfinite(atol) and atol > 0):
        raise ParameterError(f"argument 'atol': must be positive and finite, got {atol!r}")
    dscale = _disturbance_scale(loop, tf)
    zw = 1e-9 * tf if zeno_window is None else float(zeno_window)

    storage_m, note = _storage_for(plant, higs, certificate, storage)

    res = _run(loop, z0, tf, rtol=rtol, atol=atol, dscale=dscale, method=method,
               max_switches=max_switches, zeno_count=zeno_count, zeno_window=zw,
               max_step=max_step)
    return _assemble(loop, plant, higs, res, tf, n_samples, storage_m, note)


def _assemble(loop: _Loop, plant: Plant, higs: HIGS, res: _RunResult, tf: float,
              n_samples: int, storage_m: Any, note: str) -> Trajectory:
    grid = np.linspace(0.0, tf, n_samples)
    t, Z, modes = _sample(loop, res.segments, grid)
    x = np.ascontiguousarray(Z[:, :-1])
    xh = np.ascontiguousarray(Z[:, -1])
    e = x @ loop.c
    d = np.array([loop.d(float(ti)) for ti in t]) if loop.dfn is not None else np.zeros_like(t)
    W = None if storage_m is None else np.asarray(storage_m.W(x, xh), dtype=float)
    certified = bool(storage_m is not None and storage_m.is_pd)
    for arr in (t, x, xh, e, d, modes):
        arr.setflags(write=False)
    if W is not None:
        W.setflags(write=False)
    return Trajectory(
        t=t, x=x, xh=xh, e=e, u=xh, d=d, mode=modes,
        switch_times=np.asarray(res.switch_times, dtype=float),
        switch_modes=np.asarray(res.switch_modes, dtype=np.int8), W=W,
        status=res.status, message=res.message, plant=plant, higs=higs, storage=storage_m,
        certified=certified, certificate_note=note, n_zero_length=res.n_zero_length,
        nfev=res.nfev, t_final=tf, _segments=tuple(res.segments))


def _same_realization(a: Plant, b: Plant) -> bool:
    return (a.A.shape == b.A.shape and np.array_equal(a.A, b.A) and np.array_equal(a.B, b.B)
            and np.array_equal(a.C, b.C))


def _storage_for(plant: Plant, higs: HIGS, certificate: Any, want: bool) -> tuple[Any, str]:
    """The storage matrix of ``W`` and a note on whether Theorem 2 covers the loop."""
    from nicert.closedloop import admissible_kh, storage_matrix

    if not want:
        return None, "W not requested"
    cert = certificate
    if cert is None:
        from nicert.certify import certify

        try:
            cert = certify(plant)
        except NicertError as exc:
            return None, f"no certificate: certify() raised {type(exc).__name__}: {exc}"
    status = getattr(cert, "status", None)
    if str(status) != "ni" or getattr(cert, "Y", None) is None:
        return None, f"no certificate covers this loop: the plant's certificate says {status}"
    cplant = getattr(cert, "plant", None)
    if not isinstance(cplant, Plant) or not _same_realization(cplant, plant):
        if certificate is not None:
            raise ParameterError("argument 'certificate': it refers to a different realization "
                                 "of the plant (Y must be in the simulated coordinates)")
        return None, ("no W: the certificate refers to a reduced realization, not the "
                      "simulated coordinates")
    sm = storage_matrix(cert, higs.k_h)
    try:
        kmax = admissible_kh(plant)
    except ZeroDivisionError:
        kmax = math.nan
    if sm.is_pd:
        note = (f"covered by Theorem 2: plant certified NI and k_h = {higs.k_h:.6g} < "
                f"1/G(0) = {kmax:.6g}")
    else:
        note = (f"no certificate covers this loop: k_h = {higs.k_h:.6g} is outside the "
                f"admissible range (0, {kmax:.6g}), so W is not positive definite")
    return sm, note


# --------------------------------------------------------------------------- DF from simulation
def _harmonic(loop: _Loop, segments: list[_Segment], omega: float, ta: float, tb: float,
              nodes: int = 24) -> complex:
    """``(2/T) int_ta^tb u(t) (sin(w t) + j cos(w t)) dt`` by Gauss-Legendre on each segment."""
    xg, wg = np.polynomial.legendre.leggauss(nodes)
    acc = 0.0 + 0.0j
    for seg in segments:
        a, b = max(seg.t0, ta), min(seg.t1, tb)
        if b <= a or seg.sol is None:
            continue
        m = max(1, math.ceil((b - a) * omega / (2 * math.pi) * 32))
        edges = np.linspace(a, b, m + 1)
        for lo, hi in itertools.pairwise(edges):
            tq = 0.5 * (hi - lo) * xg + 0.5 * (hi + lo)
            Z = _segment_states(loop, seg, tq)
            u = Z[:, -1]
            acc += 0.5 * (hi - lo) * np.sum(wg * u * (np.sin(omega * tq)
                                                       + 1j * np.cos(omega * tq)))
    return complex(acc * 2.0 / (tb - ta))


def describing_function_numerical(higs: HIGS, omega: ArrayLike, *, periods: int = 3,
                                  rtol: float = 1e-11) -> NDArray[np.complex128]:
    """Describing function of a HIGS measured by simulation.

    The HIGS is driven by ``e(t) = sin(w t)`` (generated by an undamped oscillator integrated
    with the same event-exact simulator, so the zero crossings of ``e`` exercise the corner
    ``e = u = 0``), and the first harmonic ``b1 + j a1`` of the output over the last period
    is returned, ``u ~ b1 sin(w t) + a1 cos(w t)``.

    Parameters
    ----------
    higs : HIGS
    omega : array_like, shape (k,)
        Positive frequencies in rad/s.
    periods : int, optional
        Periods simulated; the last one is analysed (default 3).
    rtol : float, optional
        Solver tolerance (default ``1e-11``).

    Returns
    -------
    ndarray of complex, shape (k,)

    Raises
    ------
    ParameterError
        If a frequency is not positive or ``periods < 1``.
    NonFiniteError
        If a frequency is NaN or infinite.

    See Also
    --------
    nicert.describing_function : the closed form, equation (5).
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if not np.all(np.isfinite(w)):
        raise NonFiniteError("argument 'omega': frequencies must be finite")
    if np.any(w <= 0):
        raise ParameterError("argument 'omega': frequencies must be positive")
    if not isinstance(periods, int) or periods < 1:
        raise ParameterError("argument 'periods': must be a positive integer")
    out = np.empty(w.size, dtype=complex)
    for i, wi in enumerate(w):
        osc = Plant(np.array([[0.0, wi], [-wi, 0.0]]), np.zeros((2, 1)), np.array([[1.0, 0.0]]),
                    name="sine")
        loop = _Loop(osc, higs, None)
        T = 2 * math.pi / wi
        tf = periods * T
        res = _run(loop, np.array([0.0, 1.0, 0.0]), tf, rtol=rtol, atol=None,
                   dscale=0.0, method="DOP853", max_switches=100 * periods + 10, zeno_count=100,
                   zeno_window=1e-9 * tf, max_step=T / 8)
        if res.status is not SimStatus.COMPLETED:
            out[i] = complex(math.nan, math.nan)
            continue
        out[i] = _harmonic(loop, res.segments, float(wi), tf - T, tf)
    return out
