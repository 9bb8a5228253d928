"""Matplotlib figures of the HIGS side of the paper (Figs. 2, 5, 7 and 8).

Outer layer: matplotlib is imported inside each function, figures are built on the Agg
canvas without pyplot (no global state, no display needed). Each function returns a
:class:`matplotlib.figure.Figure`; saving is the caller's business (``fig.savefig(path)``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from nicert.frequency_response import ClosedLoopFRF
from nicert.higs import HIGS, Mode, describing_function
from nicert.simulate import Trajectory
from nicert.steps import StepComparison

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "plot_closed_loop_bode",
    "plot_describing_function",
    "plot_step_responses",
    "plot_trajectory",
]


def _figure(nrows: int, *, height: float = 5.5, sharex: bool = True) -> tuple[Figure, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, axes


def _phase_deg(H: np.ndarray) -> np.ndarray:
    return np.asarray(np.degrees(np.unwrap(np.angle(H))))


def plot_describing_function(higs: HIGS, *, f_min: float | None = None,
                             f_max: float | None = None, n_points: int = 400,
                             numerical: tuple[ArrayLike, ArrayLike] | None = None) -> Figure:
    """Bode plot of the HIGS describing function, equation (5) (the paper's Fig. 2).

    Parameters
    ----------
    higs : HIGS
    f_min, f_max : float, optional
        Frequency band in Hz (default two decades either side of ``omega_h / 2 pi``).
    n_points : int, optional
        Grid points.
    numerical : (omega, D) pair of arrays, optional
        Simulated describing function (rad/s, complex) drawn as markers.

    Returns
    -------
    matplotlib.figure.Figure
    """
    wh = float(higs.omegas[0])
    fh = max(wh, 1e-12) / (2 * math.pi)
    lo = f_min if f_min is not None else fh / 100
    hi = f_max if f_max is not None else fh * 100
    f = np.logspace(math.log10(lo), math.log10(hi), n_points)
    D = describing_function(higs, 2 * math.pi * f)
    fig, (ax_m, ax_p) = _figure(2)
    ax_m.semilogx(f, 20 * np.log10(np.abs(D)), label="describing function, eq. (5)")
    ax_p.semilogx(f, np.degrees(np.angle(D)), label="describing function, eq. (5)")
    with np.errstate(divide="ignore"):
        integ = wh / (1j * 2 * math.pi * f)
    ax_m.semilogx(f, 20 * np.log10(np.abs(integ)), ":", color="gray",
                  label=r"linear integrator $\omega_h/(j\omega)$")
    ax_p.semilogx(f, np.full_like(f, -90.0), ":", color="gray",
                  label=r"linear integrator $\omega_h/(j\omega)$")
    if numerical is not None:
        wn = np.asarray(numerical[0], dtype=float)
        Dn = np.asarray(numerical[1], dtype=complex)
        ax_m.semilogx(wn / (2 * math.pi), 20 * np.log10(np.abs(Dn)), "o", mfc="none",
                      label="first harmonic of simulation")
        ax_p.semilogx(wn / (2 * math.pi), np.degrees(np.angle(Dn)), "o", mfc="none",
                      label="first harmonic of simulation")
    fc = higs.cutoff_frequency / (2 * math.pi)
    for ax in (ax_m, ax_p):
        if lo < fc < hi:
            ax.axvline(fc, color="k", lw=0.8, ls="--")
        ax.grid(True, which="both", alpha=0.3)
    ax_m.set_ylabel("Magnitude (dB)")
    ax_p.set_ylabel("Phase (deg)")
    ax_p.set_xlabel("Frequency (Hz)")
    ax_m.set_title(f"HIGS describing function, $k_h$ = {float(higs.gains[0]):g}, "
                   rf"$\omega_h$ = {wh:.5g} rad/s" "\n"
                   rf"(dashed: cut-off $\omega_c/2\pi$ = {fc:.4g} Hz)", fontsize="medium")
    ax_m.legend(loc="lower left", fontsize="small")
    ax_p.legend(loc="lower left", fontsize="small")
    return fig


def plot_closed_loop_bode(frf: ClosedLoopFRF, *, title: str = "") -> Figure:
    """Open- vs closed-loop Bode plot (the paper's Fig. 5).

    Parameters
    ----------
    frf : ClosedLoopFRF
        From :func:`nicert.closed_loop_frf`.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    f = frf.hz
    fig, (ax_m, ax_p) = _figure(2)
    ax_m.semilogx(f, frf.db(frf.G), label="open loop $G$")
    ax_m.semilogx(f, frf.db(frf.T), label="with HIGS, $G/(1-GD)$")
    ax_p.semilogx(f, _phase_deg(frf.G), label="open loop $G$")
    ax_p.semilogx(f, _phase_deg(frf.T), label="with HIGS, $G/(1-GD)$")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="lower left", fontsize="small")
    ax_m.set_ylabel("Magnitude (dB)")
    ax_p.set_ylabel("Phase (deg)")
    ax_p.set_xlabel("Frequency (Hz)")
    ax_m.set_title(title or "Plant in open loop and with the HIGS (describing function)")
    return fig


def _shade_gain(ax: Axes, traj: Trajectory, scale: float, t_max: float) -> None:
    first = True
    for seg in traj._segments:
        if seg.modes[0] == Mode.GAIN and seg.t1 > seg.t0 and seg.t0 <= t_max:
            ax.axvspan(seg.t0 * scale, seg.t1 * scale, color="tab:orange", alpha=0.12, lw=0,
                       label="gain mode" if first else None)
            first = False


def plot_trajectory(traj: Trajectory, *, t_max: float | None = None,
                    title: str = "") -> Figure:
    """States, HIGS signals and ``W`` along a trajectory, gain mode shaded (the paper's Fig. 7).

    Parameters
    ----------
    traj : Trajectory
        From :func:`nicert.simulate`.
    t_max : float, optional
        Show ``[0, t_max]`` seconds only (default: the whole record).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    has_w = traj.W is not None
    fig, axes = _figure(3 if has_w else 2, height=7.5 if has_w else 5.5)
    ms = 1e3
    tm = float(traj.t[-1]) if t_max is None else float(t_max)
    keep = traj.t <= tm
    t = traj.t[keep] * ms
    ax = axes[0]
    for i in range(traj.x.shape[1]):
        ax.plot(t, traj.x[keep, i], lw=1.0, label=f"$x_{i + 1}$")
    ax.set_ylabel("plant state")
    ax = axes[1]
    ax.plot(t, traj.e[keep, 0], lw=1.0, label="$e = y = Cx$")
    ax.plot(t, traj.u[keep, 0], lw=1.0, label="$u = x_h$")
    ax.set_ylabel("HIGS input / output")
    if has_w and traj.W is not None:
        ax = axes[2]
        W = np.asarray(traj.W)[keep]
        pos = W > 0
        ax.semilogy(t[pos], W[pos], color="k", lw=1.0, label="$W(x, x_h)$")
        ax.set_ylabel("storage $W$")
    for ax in axes:
        _shade_gain(ax, traj, ms, tm)
        ax.set_xlim(0.0, tm * ms)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("Time (ms)")
    axes[0].set_title(title or (
        f"Plant with HIGS ($k_h$ = {traj.higs.gains[0]:g}, $\\omega_h$ = {traj.higs.omegas[0]:.5g} "
        f"rad/s): {traj.n_switches} switches"))
    return fig


def plot_step_responses(cmp: StepComparison, *, title: str = "") -> Figure:
    """Open- and closed-loop responses to a unit input disturbance (the paper's Fig. 8).

    Parameters
    ----------
    cmp : StepComparison
        From :func:`nicert.step_responses`.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = _figure(1, height=4.0)
    ax = axes[0]
    ms = 1e3
    mo, mc = cmp.metrics_open, cmp.metrics_closed
    ax.plot(cmp.t_open * ms, cmp.y_open, lw=1.0,
            label=f"open loop (overshoot {mo.overshoot:.0f} %, "
                  f"2 % settling {mo.settling_time * ms:.2f} ms)")
    ax.plot(cmp.closed.t * ms, cmp.closed.e, lw=1.0,
            label=f"with HIGS (overshoot {mc.overshoot:.0f} %, "
                  f"2 % settling {mc.settling_time * ms:.2f} ms)")
    for m, color in ((mo, "tab:blue"), (mc, "tab:orange")):
        ax.axhline(m.final_value, color=color, lw=0.6, ls="--")
    ax.set_xlabel("Time (ms)")
    ax.set_ylabel("output $y$ (sensor units)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    ax.set_title(title or "Response to a unit step input disturbance")
    return fig
