"""One door to both HIGS loops: :func:`simulate`.

A :class:`~nicert.higs.element.HIGS` (or bank) runs the continuous loop of
:mod:`nicert.higs.simulation`; a :class:`~nicert.digital.dhigs.DiscreteHIGS` runs the
sampled-data loop of :mod:`nicert.digital.loop`. This module sits above both packages so that
neither imports the other's way back.
"""

from __future__ import annotations

import math
from typing import Any

from numpy.typing import ArrayLike

from nicert.digital.dhigs import DiscreteHIGS
from nicert.digital.loop import simulate_sampled
from nicert.errors import ParameterError
from nicert.higs.element import HIGS
from nicert.higs.simulation import Disturbance, simulate_continuous
from nicert.higs.trajectory import Trajectory
from nicert.models.plant import Plant

__all__ = ["simulate"]


def simulate(plant: Plant, higs: HIGS | DiscreteHIGS, x0: ArrayLike, t_final: float, *,
             certificate: Any = None, Y: ArrayLike | None = None,
             xh0: float | ArrayLike = 0.0, disturbance: Disturbance = None,
             storage: bool = True, n_samples: int = 3001, rtol: float = 1e-10,
             atol: float | None = None, method: str = "DOP853", max_step: float = math.inf,
             max_switches: int = 100_000, zeno_count: int = 100,
             zeno_window: float | None = None, converge_floor: float = 1e-14) -> Trajectory:
    """Simulate a square plant in positive feedback with a HIGS (bank), exactly as the DAE (1).

    The loop of Fig. 4: ``dx/dt = A x + B (u + d(t))``, ``e = y = C x``, ``u = x_h``; channel
    ``i`` has ``dx_h,i/dt = omega_i e_i`` in the integrator mode and ``x_h,i = k_i e_i`` in the
    gain mode. Switches are located by event root finding with directions, per channel (see
    the docstring of :mod:`nicert.higs.simulation` for the exact conditions and for
    ``converged`` / ``diverged``).

    Parameters
    ----------
    plant : Plant
        Square (``m`` inputs and outputs), ``D = 0``.
    higs : HIGS or DiscreteHIGS
        The element (SISO plant) or a bank of ``m`` channels. A
        :class:`~nicert.digital.dhigs.DiscreteHIGS` runs the sampled-data loop instead
        (:func:`nicert.digital.loop.simulate_sampled`; only ``certificate``, ``Y`` and ``xh0``
        apply).
    x0 : array_like, shape (n,)
        Initial plant state.
    t_final : float
        Horizon in s (positive, finite).
    certificate : NICertificate, optional
        A NI certificate of ``plant`` (same realization); its ``Y`` gives ``W``. The simulator
        never certifies on its own: without ``certificate`` or ``Y`` there is no ``W``.
    Y : array_like, shape (n, n), optional
        A matrix of the NI lemma for ``plant`` instead of a certificate; it is checked with
        :func:`nicert.check_lemma` before ``W`` is built from it.
    xh0 : float or array_like, shape (m,), optional
        Initial HIGS state; each ``(e_i(0), x_h,i(0))`` must lie in the sector ``F``.
    disturbance : float, array_like of shape (m,) or callable, optional
        Input disturbance ``d(t)`` added to ``u``: a number or vector is a step for
        ``t >= 0``; a callable ``d(t)`` (number or ``m``-vector) must be continuous on
        ``[0, t_final]`` (modes are re-decided only at events, with ``d`` frozen there).
    storage : bool, optional
        Whether to evaluate ``W`` along the trajectory when a certificate is given (default
        True).
    n_samples : int, optional
        Points of the uniform output grid (switching instants are added). Default 3001.
    rtol : float, optional
        Relative tolerance of :func:`scipy.integrate.solve_ivp` (default ``1e-10``). Without
        a disturbance every mode is a linear flow advanced in closed form, exact to rounding
        (:mod:`nicert.higs.exact`), and ``rtol``, ``atol`` and ``method`` do not apply.
    atol : float, optional
        Fixed absolute tolerance in state units; it turns off the normalization of the
        state. By default ``1e-3 rtol`` times the larger of ``|z(0)|`` and the static
        responses to the disturbance, fixed for the whole run.
    method : str, optional
        ``solve_ivp`` method with dense output: ``"DOP853"`` (default), ``"RK45"``,
        ``"RK23"``, ``"Radau"``, ``"BDF"`` or ``"LSODA"``.
    max_step : float, optional
        Largest solver step in s, or largest closed-form step (default unbounded).
    max_switches : int, optional
        Stop with status ``max_switches`` after this many switches (default 100000).
    zeno_count : int, optional
        Number of consecutive switching events that, inside ``zeno_window``, stop the
        simulation with status ``zeno`` (default 100).
    zeno_window : float, optional
        Default ``1e-9 * t_final``.
    converge_floor : float, optional
        Stop with status ``converged`` once ``|z(t)| <= converge_floor |z(0)|`` (2-norms of
        ``z = (x, x_h)``) and, when a certificate gives ``W``, ``W(t) <= converge_floor^2
        W(0)`` (default ``1e-14``; 0 turns it off). With ``W`` the rest of the horizon is the
        equilibrium (``W`` is non-increasing, so ``|z|`` stays below ``sqrt(cond P)`` times
        the floor); without, the trajectory ends there and the message says so. Applies to
        the normalized runs (no disturbance, no ``atol``).

    Returns
    -------
    Trajectory
        Samples, switches per channel, ``W`` and the status. ``trajectory.certified`` says
        whether Theorem 2 covers the loop; gains outside the admissible region are simulated
        all the same, with ``certified = False``.

    Raises
    ------
    FeedthroughError
        If ``D != 0``.
    DimensionError
        If ``x0`` does not have ``n`` entries, ``xh0`` not ``m``, or the HIGS has another
        number of channels than the plant has inputs.
    NonFiniteError
        If ``x0``, ``xh0`` or ``t_final`` is NaN or infinite.
    ParameterError
        If ``t_final <= 0``, an option is out of range, the initial point is outside the
        sector, ``Y`` fails the NI lemma, the certificate refers to another realization, or
        the loop is too stiff to simulate over the horizon (``omega_h`` or ``t_final`` too
        large: more than ``1e9`` times the fastest rate).

    References
    ----------
    Equations (1)-(4), Fig. 4 and Theorem 2 of the paper; the bank is section 1 of
    ``mimo-and-digital-higs.md`` (derived).
    """
    if isinstance(higs, DiscreteHIGS):  # the sampled-data loop
        if disturbance is not None:
            raise ParameterError("argument 'disturbance': not supported for a DiscreteHIGS")
        return simulate_sampled(plant, higs, x0, t_final, certificate=certificate, Y=Y,
                                xh0=xh0)
    return simulate_continuous(
        plant, higs, x0, t_final, certificate=certificate, Y=Y, xh0=xh0,
        disturbance=disturbance, storage=storage, n_samples=n_samples, rtol=rtol, atol=atol,
        method=method, max_step=max_step, max_switches=max_switches, zeno_count=zeno_count,
        zeno_window=zeno_window, converge_floor=converge_floor)
