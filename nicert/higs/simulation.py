"""Event-exact simulation of a square plant in positive feedback with a HIGS or a HIGS bank.

The loop is ``dx/dt = A x + B (u + d(t))``, ``e = y = C x``, ``u = x_h`` (Fig. 4 of the paper);
with ``m`` inputs, channel ``i`` of a :class:`~nicert.higs.element.HIGS` bank acts on ``e_i``
and switches on its own, so the loop has ``2^m`` mode combinations. Each combination's flow is
linear, ``dz/dt = M z`` on ``z = (x, x_h)``; without a disturbance it is advanced in closed
form, exact to rounding (:mod:`nicert.higs.exact`: ``expm(M h)`` steps, the Taylor polynomial
of the exact solution inside a step), with a disturbance ``d(t)`` it is integrated with
:func:`scipy.integrate.solve_ivp` (``rtol``, ``atol``, ``method`` apply there only). Every
channel's switching surfaces are *events of their own*, terminal and directional, and at every
restart the modes of all channels are decided from the flow direction there (so several
channels may switch at the same instant).

Switching conditions (derived from ``F``, ``F1``, ``F2`` of equations (2)-(4), per channel)
------------------------------------------------------------------------------------------
Write ``s_i = u_i - k_i e_i``. In the sector, ``u_i`` lies between ``0`` and ``k_i e_i``.

* **Integrator -> gain.** On the boundary ``u_i = 0`` the integrator pushes inwards, so the
  integrator can leave ``F`` only through ``u_i = k_i e_i``, outwards, i.e. with
  ``e_i ds_i/dt > 0``, which is exactly the condition of ``F2``. On an integrator segment
  ``e_i`` keeps one sign ``sgn_i`` (it could change sign only through the corner
  ``e_i = u_i = 0``), so the event function is ``sgn_i (k_i e_i - u_i)``, terminal,
  direction ``-1``.
* **Gain -> integrator.** The gain mode holds while ``g_i = omega_i e_i^2 - k_i e_i de_i/dt
  > 0`` (equation (4)); ``g_i = |e_i| sgn_i (omega_i e_i - k_i de_i/dt)`` gives two terminal
  events with direction ``-1``: ``sgn_i e_i`` and ``sgn_i (omega_i e_i - k_i de_i/dt)``, with
  ``de_i/dt = C_i dx/dt`` of the current flow (with ``D = 0`` it does not depend on the
  modes, only on ``u``).
* All event functions are *linear* in the state; products such as ``e (k e - u)`` have double
  roots that a solver step can jump over.
* **Modes at a restart (and at ``t = 0``).** Off the line ``u_i = k_i e_i`` a channel is in
  ``F1``. On the line, ``F2`` needs ``g_i > 0`` on an interval to the right, decided from the
  Taylor coefficients of ``g_i`` along the flow with channel ``i`` in the gain mode and the
  other channels in their candidate modes (iterated to a fixed point: the first-order term
  does not depend on the other channels' modes, so this settles at once in practice). At the
  corner ``e_i = u_i = 0`` this gives the integrator unless the state is at rest.
* Each event is located with ``brentq`` at relative tolerance ``4 eps`` in ``t``: on the
  exact solution (closed form), or re-polished on the solver's last step (``solve_ivp``). An
  event at ``t_final`` itself ends the horizon and is not a switch.

Scale
-----
Without a disturbance the loop is homogeneous of degree one: ``lambda z(t)`` is a solution
whenever ``z(t)`` is. The simulator therefore advances a *normalized* state (largest entry 1
at every restart) and keeps the scale apart (unless ``atol`` is given); nothing underflows
however far the state decays, and every decision (mode, Zeno, convergence) is made on a scale
that does not collapse with the state.

* **Converged.** Once ``|z(t)| <= converge_floor |z(0)|`` (default ``1e-14``, 2-norms of
  ``z = (x, x_h)``; checked at every restart and by a terminal event inside a mode) and, when
  ``W`` is positive definite (a certificate covers the loop, Theorem 2), also
  ``W(t) <= converge_floor^2 W(0)``, the run reports ``converged`` with that time. With ``W``
  the horizon is finished at the equilibrium ``x = 0, x_h = 0`` at no further cost: ``W`` is
  non-increasing, so ``|z|`` stays below ``sqrt(cond P)`` times the floor. Without ``W`` the
  trajectory ends at that time and the message says that nothing covers the rest. With
  ``converge_floor=0`` the older rule applies: ``converged`` when ``W(t) / W(0)`` falls below
  the smallest normal float64 (``2.2e-308``).
* **Diverged.** When the state has grown to ``1/eps`` times its initial size (the initial
  condition is below rounding of the current state), the run stops with ``diverged``.
* **Zeno.** ``zeno_count`` switching events inside ``zeno_window`` stop the run with status
  ``zeno``; ``max_switches`` bounds the loop, so a call always returns.

The module is pure: no printing, no files.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nicert.errors import (
    DimensionError,
    FeedthroughError,
    NonFiniteError,
    NotSISOError,
    ParameterError,
)
from nicert.higs.element import HIGS, Mode
from nicert.higs.exact import THETA, ExactFlow, advance, exact_flow, natural_step, root
from nicert.higs.trajectory import SimStatus, StorageCheck, Trajectory, _Segment, _storage_for
from nicert.models.plant import Plant
from nicert.validate import positive_frequencies, positive_int

__all__ = [
    "SimStatus",
    "StorageCheck",
    "Trajectory",
    "describing_function_numerical",
    "simulate_continuous",
]

Array = NDArray[np.float64]
Disturbance = Callable[[float], Any] | float | ArrayLike | None
_Event = Callable[[Any, Array], Any]

_EPS = float(np.finfo(float).eps)
_EVENT_BIAS = 1e-300  # breaks exact-zero ties of an event function at a restart
_TAYLOR_RTOL = 1e-8  # Taylor coefficients below this fraction of the local scale are noise
_LINE_RTOL = 1e-10  # |u - k e| below this fraction of the local scale: on the line
_NOISE = 64.0 * _EPS  # rounding level of a sum, relative to sum(|terms|)
_NOISE_DECIDE = 4.0 * _NOISE  # the mode decision treats 4x that level as zero
_CONVERGED_W = float(np.finfo(float).tiny)  # W / W(0) below this: converged
_DIVERGED_GROWTH = 1.0 / _EPS  # |z| / |z(0)| above this: diverged
_MAX_WORK = 1e9  # (fastest rate) * t_final above this is refused (too stiff to simulate)


def _check_time(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParameterError(f"argument {name!r}: expected a real number, got {value!r}")
    v = float(value)
    if math.isnan(v) or math.isinf(v):
        raise NonFiniteError(f"argument {name!r}: must be finite, got {v!r}")
    if v <= 0:
        raise ParameterError(f"argument {name!r}: must be > 0, got {v!r}")
    return v


def _check_loop_plant(plant: Plant, *, siso: bool = False) -> None:
    if not isinstance(plant, Plant):
        raise ParameterError(f"argument 'plant': expected a nicert.Plant, got "
                             f"{type(plant).__name__}")
    if siso and not plant.is_siso:
        raise NotSISOError(
            f"argument 'plant': this function is SISO, the plant has {plant.n_io} inputs "
            "and outputs")
    if np.any(plant.D != 0):
        raise FeedthroughError(
            "argument 'plant': the HIGS loop of Fig. 4 needs D = 0 (Theorem 2 and the algebraic "
            f"gain mode x_h = k_h C x); this plant has D = {plant.D.tolist()!r}")


_METHODS = ("DOP853", "RK45", "RK23", "Radau", "BDF", "LSODA")


def _is_real(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float | np.floating
                                                      | np.integer)


def _vector(name: str, value: object, m: int, *, default: float | None = None) -> Array:
    """A real vector of ``m`` entries (a scalar is repeated), finite, or a named error."""
    if value is None and default is not None:
        return np.full(m, default)
    if isinstance(value, bool | str | bytes):
        raise ParameterError(f"argument {name!r}: expected a real number or {m} of them, "
                             f"got {value!r}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"argument {name!r}: cannot be read as real numbers ({exc})"
                             ) from None
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    arr = arr.reshape(-1)
    if arr.size != m:
        raise DimensionError(f"argument {name!r}: expected {m} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"argument {name!r}: entries must be finite")
    return arr


def _disturbance_fn(disturbance: Disturbance, m: int) -> Callable[[float], Array] | None:
    if disturbance is None:
        return None
    if callable(disturbance):
        fn = disturbance
        try:
            v0 = np.array(fn(0.0), dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"argument 'disturbance': d(0) is not a real number or "
                                 f"vector ({exc})") from None
        if v0.size not in (1, m):
            raise DimensionError(f"argument 'disturbance': d(0) has {v0.size} entries, the "
                                 f"plant has {m} inputs")
        if not np.all(np.isfinite(v0)):
            raise NonFiniteError("argument 'disturbance': d(0) is not finite")

        def dvec(t: float) -> Array:
            try:
                v = np.broadcast_to(np.asarray(fn(t), dtype=float).reshape(-1), (m,))
            except (TypeError, ValueError) as exc:
                raise ParameterError(f"argument 'disturbance': d({t:.6g}) is not a real number "
                                     f"or {m}-vector ({exc})") from None
            if not np.all(np.isfinite(v)):
                raise NonFiniteError(f"argument 'disturbance': d({t:.6g}) is not finite")
            return v

        return dvec
    if isinstance(disturbance, bool | str | bytes):
        raise ParameterError("argument 'disturbance': expected None, a number or a vector (a "
                             f"step) or a callable d(t), got {type(disturbance).__name__}")
    try:
        c = _vector("disturbance", disturbance, m)
    except (ParameterError, DimensionError):
        raise
    if np.all(c == 0.0):
        return None
    c.setflags(write=False)
    return lambda t: c


@dataclass(frozen=True, eq=False)
class _Flow:
    """One mode combination: ``dz/dt = M z + bz d`` on ``z = (x, x_h)`` (internal).

    Gain channels' ``x_h`` rows carry ``k_i C_i dx/dt`` (so Taylor series stay consistent);
    their values are reset to ``k_i e_i`` at every restart and sample.
    """

    modes: tuple[int, ...]
    gain: NDArray[np.bool_]
    M: Array
    bz: Array
    Cx: Array  # C @ M[:n]: de/dt = Cx z + CB d


class _Loop:
    """Matrices, flows, events and the mode decision of one plant-HIGS-bank loop (internal)."""

    def __init__(self, plant: Plant, higs: HIGS, dfn: Callable[[float], Array] | None):
        self.A = np.ascontiguousarray(plant.A)
        self.B = np.ascontiguousarray(plant.B)
        self.C = np.ascontiguousarray(plant.C)
        self.absC = np.abs(self.C)
        self.n, self.m = self.B.shape
        self.k = higs.gains
        self.w = higs.omegas
        self.CB = self.C @ self.B
        self.dfn = dfn
        self._flows: dict[tuple[int, ...], _Flow] = {}
        self._pw: dict[tuple[int, ...], Array] = {}
        self._exact: dict[tuple[tuple[int, ...], float], ExactFlow] = {}
        m = self.m
        with np.errstate(over="ignore", invalid="ignore"):
            f_int = self.flow((int(Mode.INTEGRATOR),) * m)
            f_gain = self.flow((int(Mode.GAIN),) * m)
        if not (np.all(np.isfinite(f_int.M)) and np.all(np.isfinite(f_gain.M))):
            raise ParameterError("argument 'higs': omega_h * C (or k_h * B C) overflows "
                                 "float64; omega_h or k_h is far too large for this plant")
        # time scale of the Taylor series: the fastest natural rate of the flows (the norm of
        # badly scaled coordinates, e.g. positions in µm and velocities in µm/s, overstates
        # it by orders of magnitude); the norm only when the spectrum is degenerate
        rho = max(float(np.max(np.abs(np.linalg.eigvals(fl.M)))) for fl in (f_int, f_gain))
        nrm = max(float(np.linalg.norm(fl.M, 2)) for fl in (f_int, f_gain))
        rate = rho if rho > 1e-6 * nrm else nrm
        self.tau = 1.0 / max(rate, float(np.max(self.w / self.k)), 1e-300)
        self.order = 2 * (self.n + m) + 3

    def d(self, t: float) -> Array:
        return np.zeros(self.m) if self.dfn is None else self.dfn(t)

    def flow(self, modes: tuple[int, ...]) -> _Flow:
        fl = self._flows.get(modes)
        if fl is not None:
            return fl
        n, m = self.n, self.m
        gain = np.array([md == Mode.GAIN for md in modes], dtype=bool)
        integ = ~gain
        M = np.zeros((n + m, n + m))
        M[:n, :n] = self.A + self.B[:, gain] @ (self.k[gain, None] * self.C[gain])
        M[:n, n:][:, integ] = self.B[:, integ]
        M[n:, :][integ, :n] = self.w[integ, None] * self.C[integ]
        bz = np.zeros((n + m, m))
        bz[:n] = self.B
        Cx = self.C @ M[:n]
        rows = np.nonzero(gain)[0]
        for i in rows:
            M[n + i] = self.k[i] * Cx[i]
            bz[n + i] = self.k[i] * self.CB[i]
        fl = _Flow(modes, gain, M, bz, Cx)
        self._flows[modes] = fl
        return fl

    def exact(self, fl: _Flow, h_max: float) -> ExactFlow:
        """The closed-form step data of a flow (no disturbance), steps of at most ``h_max``."""
        key = (fl.modes, h_max)
        ex = self._exact.get(key)
        if ex is None:
            ex = exact_flow(fl.M, h_max)
            self._exact[key] = ex
        return ex

    def rhs(self, fl: _Flow) -> Callable[[float, Array], Array]:
        M, bz = fl.M, fl.bz
        if self.dfn is None:
            return lambda t, z: M @ z
        d = self.dfn
        return lambda t, z: M @ z + bz @ d(t)

    def consistent(self, z: Array, fl: _Flow) -> Array:
        """``z`` with ``x_h,i = k_i e_i`` on the gain channels."""
        z = np.array(z, dtype=float)
        n = self.n
        if np.any(fl.gain):
            z[n:][fl.gain] = self.k[fl.gain] * (self.C[fl.gain] @ z[:n])
        return z

    # events ---------------------------------------------------------------
    def events(self, fl: _Flow, sgn: Array) -> list[_Event]:
        """Terminal, directional (-1) events of every channel in the flow ``fl``.

        Integrator channel: ``sgn_i (k_i e_i - u_i)`` (``u_i = k_i e_i`` reached from inside
        the sector). Gain channel: ``sgn_i e_i`` and ``sgn_i (omega_i e_i - k_i de_i/dt)``.
        Each is shifted up by the rounding level of its terms (``_NOISE`` times the sum of
        their absolute values), so rounding noise at a restart on the surface is never read
        as a crossing; the switch happens that far past the surface (~1e-14 relative).
        """
        evs: list[_Event] = []
        n = self.n
        for i in range(self.m):
            s = float(sgn[i])
            c, ac, k, w = self.C[i], self.absC[i], float(self.k[i]), float(self.w[i])
            if not fl.gain[i]:
                evs.append(_terminal(_line_event(n, i, s, c, ac, k)))
            else:
                evs.append(_terminal(_zero_event(n, s, c, ac)))
                cx, acx = fl.Cx[i], np.abs(fl.Cx[i])
                cb = self.CB[i] if self.dfn is not None else None
                evs.append(_terminal(_slope_event(n, s, c, ac, cx, acx, k, w, cb, self.dfn)))
        return evs

    def _taylor_e(self, t: float, z: Array, fl: _Flow) -> Array:
        """Scaled derivatives ``e^(k) tau^k`` (shape ``(order + 2, m)``) along a flow.

        ``d`` is frozen at ``d(t)``. A derivative within the rounding level of its terms is
        set to exactly zero, and so is ``e`` itself when it is within the change of ``e``
        over the rounding of ``t`` (``8 eps |t| |de/dt|``).
        """
        tau, n = self.tau, self.n
        dval = self.d(t)
        V = np.empty((self.order + 2, n + self.m))
        V[0] = z
        v1 = tau * (fl.M @ V[0] + fl.bz @ dval)
        V[1:] = self._powers(fl) @ v1  # (tau M)^j v1, j = 0..order
        Vx = V[:, :n]
        val = Vx @ self.C.T
        noise = _NOISE_DECIDE * (np.abs(Vx) @ self.absC.T)
        E = np.where(np.abs(val) <= noise, 0.0, val)
        # e(t) itself is known only to the resolution of t: a restart time rounded by
        # 8 eps |t| moves e by that much times de/dt (E[1] / tau)
        t_noise = 8.0 * _EPS * abs(t) / tau
        E[0] = np.where(np.abs(E[0]) <= t_noise * np.abs(E[1]), 0.0, E[0])
        return E

    def _powers(self, fl: _Flow) -> Array:
        """``(tau M)^j`` for ``j = 0..order`` of a flow, shape ``(order + 1, n + m, n + m)``."""
        pw = self._pw.get(fl.modes)
        if pw is None:
            tm = self.tau * fl.M
            pw = np.empty((self.order + 1, *tm.shape))
            pw[0] = np.eye(tm.shape[0])
            for j in range(1, self.order + 1):
                pw[j] = tm @ pw[j - 1]
            self._pw[fl.modes] = pw
        return pw

    def sign_e(self, t: float, z: Array, fl: _Flow) -> Array:
        """Sign of each ``e_i`` just after ``t`` along the flow (first significant derivative)."""
        E = self._taylor_e(t, z, fl)
        out = np.ones(self.m)
        for i in range(self.m):
            col = E[:, i]
            local = float(np.max(np.abs(col)))
            for v in col:
                if abs(v) > _TAYLOR_RTOL * local:
                    out[i] = 1.0 if v > 0 else -1.0
                    break
        return out

    # mode decision --------------------------------------------------------
    def _decide_channel(self, i: int, t: float, z: Array, fl: _Flow) -> int:
        """Mode of channel ``i`` at ``z``; ``fl`` has channel ``i`` in the gain mode.

        The line test uses ``z`` as given; the Taylor series of ``g_i`` use ``z`` made
        consistent with ``fl`` (``x_h,j = k_j e_j`` on its gain channels).
        """
        n = self.n
        k, w = float(self.k[i]), float(self.w[i])
        x = z[:n]
        xh = float(z[n + i])
        local_x = float(self.absC[i] @ np.abs(x))
        E = self._taylor_e(t, self.consistent(z, fl), fl)[:, i]
        e = float(E[0])
        local = float(np.max(np.abs(E)))
        line_scale = max(abs(xh), k * local)
        if line_scale == 0.0:
            return int(Mode.INTEGRATOR)  # at rest
        floor = _NOISE_DECIDE * (k * local_x + abs(xh))
        if abs(xh - k * e) > max(_LINE_RTOL * line_scale, floor):
            return int(Mode.INTEGRATOR)
        if local == 0.0:
            return int(Mode.INTEGRATOR)
        En = E / local  # scale-free: the products below never underflow
        wt = w * self.tau
        noise = _TAYLOR_RTOL * (k + wt)
        for mm in range(self.order + 1):
            s1 = sum(math.comb(mm, j) * En[j] * En[mm - j] for j in range(mm + 1))
            s2 = sum(math.comb(mm, j) * En[j] * En[mm - j + 1] for j in range(mm + 1))
            coef = wt * s1 - k * s2
            if abs(coef) > noise:
                return int(Mode.GAIN) if coef > 0 else int(Mode.INTEGRATOR)
        return int(Mode.INTEGRATOR)

    def decide(self, t: float, z: Array, prev: tuple[int, ...]) -> tuple[int, ...]:
        """Modes of all channels at ``(t, z)`` from the flow direction there."""
        cand = tuple(prev)
        for _ in range(self.m + 2):
            new = []
            for i in range(self.m):
                trial = tuple(int(Mode.GAIN) if j == i else cand[j] for j in range(self.m))
                new.append(self._decide_channel(i, t, z, self.flow(trial)))
            nt = tuple(new)
            if nt == cand:
                break
            cand = nt
        return cand


# Event functions take a state of shape (N,) (solve_ivp) or a stack (k, N) of them (the exact
# flow evaluates a block of steps at once); ``t`` is a float, or the k times of the stack where
# no disturbance is present (the only event reading ``t`` is the slope event, through ``d``).
def _line_event(n: int, i: int, s: float, c: Array, ac: Array, k: float) -> _Event:
    def line(t: Any, z: Array) -> Any:
        x = z[..., :n]
        u = z[..., n + i]
        beta = _NOISE * (k * (np.abs(x) @ ac) + np.abs(u)) + _EVENT_BIAS
        return s * (k * (x @ c) - u) + beta

    return line


def _zero_event(n: int, s: float, c: Array, ac: Array) -> _Event:
    def zero(t: Any, z: Array) -> Any:
        x = z[..., :n]
        return s * (x @ c) + _NOISE * (np.abs(x) @ ac) + _EVENT_BIAS

    return zero


def _slope_event(n: int, s: float, c: Array, ac: Array, cx: Array, acx: Array, k: float,
                 w: float, cb: Array | None, dfn: Callable[[float], Array] | None) -> _Event:
    def slope(t: Any, z: Array) -> Any:
        x = z[..., :n]
        az = np.abs(z)
        dd = float(cb @ dfn(t)) if (cb is not None and dfn is not None) else 0.0
        edot = z @ cx + dd
        beta = _NOISE * (w * (az[..., :n] @ ac) + k * (az @ acx + abs(dd)))
        return s * (w * (x @ c) - k * edot) + beta + _EVENT_BIAS

    return slope


def _growth_event(limit: float) -> _Event:
    def grow(t: Any, z: Array) -> Any:
        return limit - np.max(np.abs(z), axis=-1)

    return grow


def _disturbance_scale(loop: _Loop, t_final: float) -> float:
    """Magnitude of the static state responses to the disturbance (0 without one)."""
    s = 0.0
    if loop.dfn is not None:
        ts = np.linspace(0.0, t_final, 33)
        dmax = np.max(np.abs(np.array([loop.d(float(ti)) for ti in ts])), axis=0)
        for modes in ((int(Mode.INTEGRATOR),) * loop.m, (int(Mode.GAIN),) * loop.m):
            Mx = loop.flow(modes).M[:loop.n, :loop.n]
            try:
                xs = np.linalg.solve(Mx, loop.B @ dmax)
            except np.linalg.LinAlgError:
                continue
            s = max(s, float(np.max(np.abs(xs))),
                    float(np.max(loop.k * np.abs(loop.C @ xs))))
    return s


@dataclass
class _RunResult:
    segments: list[_Segment]
    switch_times: list[float]
    switch_channels: list[int]
    switch_modes: list[int]
    status: SimStatus
    message: str
    n_zero_length: int
    n_events: int
    nfev: int
    t_converged: float | None
    growth: float


def _run(loop: _Loop, z0: Array, t_final: float, *, rtol: float, atol: float | None,
         dscale: float, method: str, max_switches: int, zeno_count: int, zeno_window: float,
         max_step: float, P: Array | None = None, floor: float = 0.0) -> _RunResult:
    """The event loop (internal): integrate mode combination by combination until ``t_final``.

    ``P`` (positive definite) enables the ``converged`` test on ``W = z^T P z / 2``; ``floor``
    (relative to ``|z(0)|``, 0 for none) stops the run once the state is below it.
    """
    from scipy.integrate import solve_ivp  # used only here: keeps `import nicert` light
    n, m = loop.n, loop.m
    h_max = min(max_step, t_final)
    normalize = loop.dfn is None and atol is None
    t = 0.0
    ref0 = float(np.max(np.abs(z0), initial=0.0))
    log_s = 0.0
    zt = np.array(z0, dtype=float)
    if normalize and ref0 > 0:
        log_s = math.log(ref0)
        zt = zt / ref0
    modes = loop.decide(t, zt, (int(Mode.INTEGRATOR),) * m)
    zt = loop.consistent(zt, loop.flow(modes))
    # solve_ivp runs only with a disturbance, on the unnormalized state
    atol_s = atol if atol is not None else 1e-3 * rtol * max(ref0, dscale, 1e-290)
    growth_ref = max(ref0, dscale)
    logW0 = None
    if P is not None and normalize and ref0 > 0:
        w0 = 0.5 * float(zt @ P @ zt)
        if w0 > 0:
            logW0 = math.log(w0) + 2.0 * log_s
    segments: list[_Segment] = []
    sw_t: list[float] = []
    sw_c: list[int] = []
    sw_m: list[int] = []
    recent: deque[float] = deque(maxlen=max(zeno_count, 1))
    n_zero = 0
    n_events = 0
    nfev = 0
    growth = 1.0 if growth_ref > 0 else math.nan
    t_conv: float | None = None
    status, message = SimStatus.COMPLETED, ""
    ref2 = float(np.linalg.norm(z0))
    use_floor = normalize and floor > 0 and ref2 > 0
    log_floor = math.log(floor) if use_floor else -math.inf
    i_floor = -1
    floor_armed = use_floor
    while True:
        fl = loop.flow(modes)
        sgn = loop.sign_e(t, zt, fl)
        events = loop.events(fl, sgn)
        scale = math.exp(log_s) if normalize else 1.0
        if growth_ref > 0:
            limit = _DIVERGED_GROWTH * growth_ref / scale if scale > 0 else math.inf
            events.append(_terminal(_growth_event(min(limit, 1e300))))
        i_growth = len(events) - 1
        i_floor = -1
        if floor_armed:
            events.append(_terminal(_floor_event(floor * ref2 / scale)))
            i_floor = len(events) - 1
        if loop.dfn is None:  # a linear flow: closed form (nicert.higs.exact)
            t_end, y_end, i_ev, dense, work = advance(loop.exact(fl, h_max), t, zt, t_final,
                                                      events)
        else:
            sol = solve_ivp(loop.rhs(fl), (t, t_final), zt, method=method, rtol=rtol,
                            atol=atol_s, events=events, dense_output=True, max_step=max_step)
            if sol.status == -1:
                status = SimStatus.SOLVER_FAILED
                message = f"solve_ivp failed at t={t:.6g}: {sol.message}"
                break
            t_end, y_end, i_ev, dense, work = _ivp_end(sol, events, t)
        nfev += work
        if t_end >= t_final:
            i_ev = -1  # an event at t_final ends the horizon, not the segment: no switch there
        y_end = loop.consistent(y_end, fl)
        segments.append(_Segment(t, t_end, modes, dense if t_end > t else None, zt, y_end,
                                 scale))
        t, zt = t_end, y_end
        if growth_ref > 0:
            growth = max(growth, scale * float(np.max(np.abs(zt))) / growth_ref)
        if i_ev < 0:
            break  # reached t_final
        if growth_ref > 0 and i_ev == i_growth:
            status = SimStatus.DIVERGED
            message = (f"the state grew to {growth:.3g} times its initial size "
                       f"(1/eps, beyond float64 resolution of the initial condition) by "
                       f"t={t:.6g} s; stopped")
            break
        if i_ev == i_floor:
            # the state reached the floor inside a segment (no switch happens here): end the
            # run if W is below its floor too, else go on without the floor event
            floor_armed = False
            nr = float(np.max(np.abs(zt)))
            if nr > 0:
                log_s += math.log(nr)
                zt = zt / nr
            if _below_floor(zt, log_s, ref2, log_floor, P, logW0):
                t_conv, status = t, SimStatus.CONVERGED
                message = _converge(segments, t, t_final, n, m, floor, len(sw_t), P)
                break
            continue
        n_events += 1
        new_modes = loop.decide(t, zt, modes)
        nfl = loop.flow(new_modes)
        zt = loop.consistent(zt, nfl)
        # the event fires a rounding level past u = k e; never restart an integrator channel
        # outside its sector (that jump of x_h is what Trajectory.xh_jump() reports)
        sg = loop.sign_e(t, zt, nfl)
        for i in range(m):
            if not nfl.gain[i]:
                e_now = float(loop.C[i] @ zt[:n])
                if sg[i] * (loop.k[i] * e_now - zt[n + i]) < 0.0:
                    zt[n + i] = loop.k[i] * e_now
        if segments[-1].t1 == segments[-1].t0:
            n_zero += 1
        for i in range(m):
            if new_modes[i] != modes[i]:
                sw_t.append(t)
                sw_c.append(i)
                sw_m.append(int(new_modes[i]))
        recent.append(t)
        modes = new_modes
        if len(sw_t) >= max_switches:
            status = SimStatus.MAX_SWITCHES
            message = f"stopped after max_switches={max_switches} switches at t={t:.9g} s"
            break
        if len(recent) == recent.maxlen and recent[-1] - recent[0] <= zeno_window:
            status = SimStatus.ZENO
            message = (f"Zeno-like accumulation: {len(recent)} switching events within "
                       f"{recent[-1] - recent[0]:.3g} s at t={t:.9g} s; stopped")
            break
        if normalize:
            nr = float(np.max(np.abs(zt)))
            if nr > 0:
                log_s += math.log(nr)
                zt = zt / nr
            if use_floor and _below_floor(zt, log_s, ref2, log_floor, P, logW0):
                t_conv, status = t, SimStatus.CONVERGED
                message = _converge(segments, t, t_final, n, m, floor, len(sw_t), P)
                break
            if logW0 is not None and P is not None:
                wt = 0.5 * float(zt @ P @ zt)
                if wt <= 0 or math.log(wt) + 2.0 * log_s - logW0 < math.log(_CONVERGED_W):
                    t_conv = t
                    rest = (int(Mode.INTEGRATOR),) * m
                    zero = np.zeros(n + m)
                    segments.append(_Segment(t, t_final, rest, None, zero, zero, 0.0))
                    status = SimStatus.CONVERGED
                    message = (f"W fell below {_CONVERGED_W:.3g} W(0) (the float64 "
                               f"range) at t={t:.9g} s after {len(sw_t)} switches; the rest "
                               f"of the horizon is the equilibrium x = 0, x_h = 0")
                    break
        if t >= t_final:
            break
    if status is SimStatus.COMPLETED:
        message = f"reached t_final={t_final:.6g} s with {len(sw_t)} switches"
    return _RunResult(segments, sw_t, sw_c, sw_m, status, message, n_zero, n_events, nfev,
                      t_conv, growth)


def _ivp_end(sol: Any, events: list[_Event], t: float
             ) -> tuple[float, Array, int, Any, int]:
    """End time, state, event index (-1: none), dense output and nfev of a ``solve_ivp`` run."""
    if sol.status != 1:
        return float(sol.t[-1]), np.asarray(sol.y[:, -1], dtype=float), -1, sol.sol, int(sol.nfev)
    fired = [i for i, te in enumerate(sol.t_events) if te.size]
    i_ev = min(fired, key=lambda i: float(sol.t_events[i][-1]))
    t_end = _polish(events[i_ev], sol.sol, t, float(sol.t_events[i_ev][-1]))
    y_end = np.asarray(sol.sol.interpolants[-1](t_end), dtype=float)
    return t_end, y_end, i_ev, sol.sol, int(sol.nfev)


def _floor_event(level: float) -> _Event:
    """Event: the (normalized) state's 2-norm falls to ``level``."""
    lv2 = level * level

    def floor(t: Any, z: Array) -> Any:
        return np.einsum("...i,...i->...", z, z) - lv2

    return floor


def _below_floor(zt: Array, log_s: float, ref2: float, log_floor: float, P: Array | None,
                 logW0: float | None) -> bool:
    """Whether ``|z| <= floor |z(0)|`` (2-norms) and, with ``P``, ``W <= floor^2 W(0)``."""
    nz = float(np.linalg.norm(zt))
    if nz > 0 and math.log(nz) + log_s - math.log(ref2) > log_floor:
        return False
    if P is None or logW0 is None:
        return True
    wt = 0.5 * float(zt @ P @ zt)
    return wt <= 0 or math.log(wt) + 2.0 * log_s - logW0 <= 2.0 * log_floor


def _converge(segments: list[_Segment], t: float, t_final: float, n: int, m: int,
              floor: float, switches: int, P: Array | None) -> str:
    """End a run whose state fell below the floor; the message says what that means.

    With ``P`` (a certificate covers the loop) the rest of the horizon is the equilibrium,
    appended as one segment; without, the trajectory ends at ``t``.
    """
    if P is None:
        return (f"|z| fell below {floor:.3g} |z(0)| at t={t:.9g} s after {switches} "
                "switches; stopped there: no certificate covers the loop, so nothing shows "
                "that the state stays there, and the trajectory ends at that time")
    rest = (int(Mode.INTEGRATOR),) * m
    zero = np.zeros(n + m)
    segments.append(_Segment(t, t_final, rest, None, zero, zero, 0.0))
    return (f"|z| fell below {floor:.3g} |z(0)| and W below {floor:.3g}^2 W(0) at "
            f"t={t:.9g} s after {switches} switches; W is non-increasing (Theorem 2), so |z| "
            f"stays below sqrt(cond P) {floor:.3g} |z(0)|: the rest of the horizon is taken "
            "as the equilibrium x = 0, x_h = 0")


def _polish(ev: _Event, dense: Any, t_start: float, t_ev: float) -> float:
    """Re-locate an event root to the resolution of ``t`` itself.

    ``solve_ivp`` stops ``brentq`` at an absolute ``4 eps`` in time, which is coarse for fast
    plants (a MEMS resonance at 3.7 kHz turns ``1e-15`` s into ``1e-12`` of relative error in
    ``u - k_h e``). The root is re-bracketed on the same step interpolant and solved with
    relative tolerance ``4 eps`` only (:func:`nicert.higs.exact.root`).
    """
    # the last step's interpolant (valid on the whole step, also just past t_ev)
    last = dense.interpolants[-1] if hasattr(dense, "interpolants") else dense

    def f(tt: float) -> float:
        return float(ev(tt, last(tt)))

    delta = 8.0 * _EPS * max(abs(t_ev), 1e-300) + 1e-300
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
    return root(f, a, b)


def _terminal(fn: _Event) -> _Event:
    def event(t: Any, y: Array) -> Any:
        return fn(t, y)

    event.terminal = True  # type: ignore[attr-defined]
    event.direction = -1.0  # type: ignore[attr-defined]
    return event


def _segment_states(loop: _Loop, seg: _Segment, times: Array) -> Array:
    """``(x, x_h)`` of a segment at ``times`` (shape ``(k, n + m)``), true scale."""
    if seg.sol is None or times.size == 0:
        return np.tile(seg.scale * seg.z1, (times.size, 1))
    Y = np.asarray(seg.sol(times), dtype=float).T
    Y[times == seg.t0] = seg.z0
    Y[times == seg.t1] = seg.z1
    gain = np.array([md == Mode.GAIN for md in seg.modes], dtype=bool)
    n = loop.n
    if np.any(gain):
        Y[:, n:][:, gain] = (Y[:, :n] @ loop.C[gain].T) * loop.k[gain]
    return seg.scale * Y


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
        ms.append(np.tile(np.array(seg.modes, dtype=np.int8), (times.size, 1)))
    if not ts:
        seg = segments[0]
        return (np.array([seg.t0]), (seg.scale * seg.z0)[None, :],
                np.array([seg.modes], dtype=np.int8))
    return np.concatenate(ts), np.vstack(zs), np.concatenate(ms)


# --------------------------------------------------------------------------- public API
def simulate_continuous(plant: Plant, higs: HIGS, x0: ArrayLike, t_final: float, *,
             certificate: Any = None, Y: ArrayLike | None = None,
             xh0: float | ArrayLike = 0.0, disturbance: Disturbance = None,
             storage: bool = True, n_samples: int = 3001, rtol: float = 1e-10,
             atol: float | None = None, method: str = "DOP853", max_step: float = math.inf,
             max_switches: int = 100_000, zeno_count: int = 100,
             zeno_window: float | None = None, converge_floor: float = 1e-14) -> Trajectory:
    """The continuous loop of :func:`nicert.simulate` (a :class:`HIGS` or a bank).

    Parameters and result as for :func:`nicert.simulate`, which sends a
    :class:`~nicert.digital.dhigs.DiscreteHIGS` to the sampled-data loop instead.
    """
    _check_loop_plant(plant)
    if not isinstance(higs, HIGS):
        raise ParameterError(f"argument 'higs': expected a nicert.HIGS, got "
                             f"{type(higs).__name__}")
    n, m = plant.n_states, plant.n_io
    if higs.n_channels != m:
        raise DimensionError(
            f"argument 'higs': {higs.n_channels} channel(s) for a plant with {m} inputs; pass "
            f"k_h and omega_h as sequences of length {m} (a decentralized bank)")
    tf = _check_time("t_final", t_final)
    try:
        x0a = np.array(x0, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"argument 'x0': cannot be read as a real vector ({exc})"
                             ) from None
    if x0a.size != n:
        raise DimensionError(f"argument 'x0': expected {n} entries, got {x0a.size}")
    if not np.all(np.isfinite(x0a)):
        raise NonFiniteError("argument 'x0': entries must be finite")
    xh0a = _vector("xh0", xh0, m)
    if not isinstance(n_samples, int) or isinstance(n_samples, bool) or n_samples < 2:
        raise ParameterError(f"argument 'n_samples': must be an integer >= 2, got {n_samples!r}")
    if not (_is_real(rtol) and math.isfinite(rtol) and 0 < rtol < 1):
        raise ParameterError(f"argument 'rtol': must be in (0, 1), got {rtol!r}")
    if isinstance(max_switches, bool) or not isinstance(max_switches, int) or max_switches < 1:
        raise ParameterError("argument 'max_switches': must be a positive integer")
    if isinstance(zeno_count, bool) or not isinstance(zeno_count, int) or zeno_count < 2:
        raise ParameterError("argument 'zeno_count': must be an integer >= 2")
    if not (_is_real(max_step) and max_step > 0):
        raise ParameterError(f"argument 'max_step': must be > 0, got {max_step!r}")
    if atol is not None and not (_is_real(atol) and math.isfinite(atol) and atol > 0):
        raise ParameterError(f"argument 'atol': must be positive and finite, got {atol!r}")
    if zeno_window is not None and not (_is_real(zeno_window) and math.isfinite(zeno_window)
                                        and zeno_window >= 0):
        raise ParameterError(f"argument 'zeno_window': must be >= 0 and finite, got "
                             f"{zeno_window!r}")
    if method not in _METHODS:
        raise ParameterError(f"argument 'method': one of {', '.join(_METHODS)}, got {method!r}")
    if not (_is_real(converge_floor) and 0 <= converge_floor < 1):
        raise ParameterError(f"argument 'converge_floor': must be in [0, 1), got "
                             f"{converge_floor!r}")
    e0 = plant.C @ x0a
    ok = higs.in_sector(e0 if higs.is_bank else float(e0[0]),
                        xh0a if higs.is_bank else float(xh0a[0]), rtol=1e-12)
    if not np.all(ok):
        bad = int(np.nonzero(~np.atleast_1d(ok))[0][0])
        raise ParameterError(
            f"arguments 'x0', 'xh0': the initial point of channel {bad}, (e, u) = "
            f"({e0[bad]:.6g}, {xh0a[bad]:.6g}), is outside the sector [0, k_h] of the HIGS "
            "(need e*u >= u^2/k_h)")
    dfn = _disturbance_fn(disturbance, m)
    loop = _Loop(plant, higs, dfn)
    _check_stiffness(loop, tf)
    z0 = np.concatenate([x0a, xh0a])
    dscale = _disturbance_scale(loop, tf)
    zw = 1e-9 * tf if zeno_window is None else float(zeno_window)
    storage_m, note = _storage_for(plant, higs, certificate, Y, storage)
    P = storage_m.P if (storage_m is not None and storage_m.is_pd) else None
    res = _run(loop, z0, tf, rtol=float(rtol), atol=atol, dscale=dscale, method=method,
               max_switches=max_switches, zeno_count=zeno_count, zeno_window=zw,
               max_step=max_step, P=P, floor=float(converge_floor))
    return _assemble(loop, plant, higs, res, tf, n_samples, storage_m, note)


def _check_stiffness(loop: _Loop, tf: float) -> None:
    """Refuse loops whose fastest rate times the horizon exceeds ``_MAX_WORK`` (named)."""
    rates = []
    for modes in ((int(Mode.INTEGRATOR),) * loop.m, (int(Mode.GAIN),) * loop.m):
        M = loop.flow(modes).M
        rates.append(float(np.max(np.abs(np.linalg.eigvals(M[:loop.n + loop.m,
                                                              :loop.n + loop.m])))))
    rate = max(rates)
    if rate * tf > _MAX_WORK:
        who = "'higs' (omega_h)" if rates[0] > 10 * rates[1] else "'t_final'"
        raise ParameterError(
            f"argument {who}: the loop's fastest rate is {rate:.3g} 1/s, so t_final = "
            f"{tf:.3g} s spans {rate * tf:.3g} time constants (more than {_MAX_WORK:.0e} "
            "solver steps); lower omega_h or shorten t_final")
    if loop.dfn is None:  # the closed-form step follows the balanced norm, not the spectrum
        h = min(natural_step(loop.flow(modes).M) for modes in
                ((int(Mode.INTEGRATOR),) * loop.m, (int(Mode.GAIN),) * loop.m))
        if tf / h > _MAX_WORK / THETA:
            raise ParameterError(
                f"argument 't_final': the loop's closed-form step is {h:.3g} s (its balanced "
                f"flow matrix is far from normal), so t_final = {tf:.3g} s takes "
                f"{tf / h:.3g} steps (more than {_MAX_WORK / THETA:.0e}); shorten t_final")


def _assemble(loop: _Loop, plant: Plant, higs: HIGS, res: _RunResult, tf: float,
              n_samples: int, storage_m: Any, note: str) -> Trajectory:
    grid = np.linspace(0.0, tf, n_samples)
    t, Z, modes = _sample(loop, res.segments, grid)
    n = loop.n
    x = np.ascontiguousarray(Z[:, :n])
    xh = np.ascontiguousarray(Z[:, n:])
    e = x @ loop.C.T
    if loop.dfn is not None:
        d = np.array([loop.d(float(ti)) for ti in t], dtype=float).reshape(t.size, loop.m)
    else:
        d = np.zeros_like(xh)
    W = None if storage_m is None else np.asarray(storage_m.W(x, xh), dtype=float)
    certified = bool(storage_m is not None and storage_m.is_pd)
    gain_time = np.zeros(loop.m)
    for seg in res.segments:
        g = np.array([md == Mode.GAIN for md in seg.modes], dtype=bool)
        gain_time[g] += seg.t1 - seg.t0
    t_end = res.segments[-1].t1 if res.segments else 0.0
    for arr in (t, x, xh, e, d, modes, gain_time):
        arr.setflags(write=False)
    if W is not None:
        W.setflags(write=False)
    return Trajectory(
        t=t, x=x, xh=xh, e=e, u=xh, d=d, mode=modes,
        switch_times=np.asarray(res.switch_times, dtype=float),
        switch_channels=np.asarray(res.switch_channels, dtype=np.int64),
        switch_modes=np.asarray(res.switch_modes, dtype=np.int8), W=W,
        status=res.status, message=res.message, plant=plant, higs=higs, storage=storage_m,
        certified=certified, certificate_note=note, n_zero_length=res.n_zero_length,
        n_events=res.n_events, nfev=res.nfev, t_final=tf, t_end=float(t_end),
        t_converged=res.t_converged, growth=res.growth, gain_time=gain_time,
        _segments=tuple(res.segments))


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

    The HIGS is driven by ``e(t) = sin(w t)`` (generated by an undamped oscillator run by the
    same event-exact simulator, in closed form, so the zero crossings of ``e`` exercise the
    corner ``e = u = 0``), and the first harmonic ``b1 + j a1`` of the output over the last
    period is returned, ``u ~ b1 sin(w t) + a1 cos(w t)``.

    Parameters
    ----------
    higs : HIGS
        A scalar element.
    omega : array_like, shape (k,)
        Positive frequencies in rad/s.
    periods : int, optional
        Periods simulated; the last one is analysed (default 3).
    rtol : float, optional
        Kept for compatibility (default ``1e-11``): the oscillator loop has no disturbance,
        so its modes are advanced in closed form, exact to rounding, and no solver
        tolerance applies.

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
    if not isinstance(higs, HIGS) or higs.is_bank:
        raise ParameterError("argument 'higs': expected a scalar nicert.HIGS")
    w = positive_frequencies("omega", omega)
    positive_int("periods", periods)
    out = np.empty(w.size, dtype=complex)
    for i, wi in enumerate(w):
        osc = Plant(np.array([[0.0, wi], [-wi, 0.0]]), np.zeros((2, 1)), np.array([[1.0, 0.0]]),
                    name="sine")
        loop = _Loop(osc, higs, None)
        T = 2 * math.pi / wi
        tf = periods * T
        res = _run(loop, np.array([0.0, 1.0, 0.0]), tf, rtol=rtol, atol=1e-3 * rtol,
                   dscale=0.0, method="DOP853", max_switches=100 * periods + 10, zeno_count=100,
                   zeno_window=1e-9 * tf, max_step=T / 8)
        if res.status is not SimStatus.COMPLETED:
            out[i] = complex(math.nan, math.nan)
            continue
        out[i] = _harmonic(loop, res.segments, float(wi), tf - T, tf)
    return out
