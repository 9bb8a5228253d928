"""``nicert simulate`` and ``nicert df``: the HIGS loop in time and frequency domain.

Thin layer over :func:`nicert.simulate`, :func:`nicert.step_responses`,
:func:`nicert.describing_function`, :func:`nicert.closed_loop_frf` and :mod:`nicert.higs.plots`.
Without ``--plant`` the defaults reproduce Section IV of the paper: the MEMS nanopositioner,
``k_h = 0.4939``, ``omega_h = 1.1705e4`` rad/s, ``x0 = [0.003, 0.024]``, 30 ms.
``--example two-axis`` runs the illustrative two-axis stage with a HIGS bank. With
``--plant`` every value not given is derived from the plant and printed, or required
(:mod:`nicert.cli.plant_fit`), and a run outside Theorem 2 carries named warnings. The CLI
certifies the plant (a convenience of this layer; :func:`nicert.simulate` never certifies on
its own).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from nicert.cli.plant_fit import (
    BAND_DECADE,
    PAPER_KH,
    PAPER_OMEGA_H,
    Setting,
    TheoryWarning,
    band_default,
    horizon_default,
    kh_default,
    omega_h_default,
    preamble_json,
    preamble_lines,
    save_figure,
    theory_warnings,
)

__all__ = ["register"]

PAPER_X0 = (0.003, 0.024)
PAPER_T_FINAL = 0.03
#: The band of ``nicert df`` on the MEMS example, Hz.
MEMS_BAND = (10.0, 1e5)
# the two-axis stage (illustrative, nicert.examples.two_axis_stage): gains in µN/µm
TWO_AXIS_KH = (40.0, 35.0)
TWO_AXIS_OMEGA_H = (5.0e5, 4.0e5)
TWO_AXIS_X0 = (0.01, -0.005, 0.0, 0.0, 0.0, 0.0)
EXAMPLES = ("mems", "two-axis")
_ORIGIN = {"mems": "the MEMS example, Section IV of the paper",
           "two-axis": "the two-axis example"}

#: Largest number of frequency points of ``nicert df`` (a few seconds of work).
_MAX_POINTS = 100_000

SIMULATE_EXIT = """\
exit status:
  0  the run completed and W (when evaluated) never increased
  1  the run did not complete (diverged, stopped) or W increased
  2  bad input (usage, file or parameter error; an option a plant gives no default for)

With --plant, a value not given is derived from the plant and printed (or required):
  --kh       0.5 x sup k_h of a plant certified NI (Theorem 2; Section IV: 0.4939 under 0.9868)
  --omega-h  k_h x the first resonance: the HIGS turns from gain to integrator at omega_h/k_h
             (Section IV: 1.1705e4/0.4939 rad/s = 1.01 x 2 pi x 3.725 kHz)
  --t-final  10 time constants of the slowest mode, at most 200 of its periods
A run outside Theorem 2 (plant not NI or not proved NI, a pole at the origin, D != 0, k_h
outside the admissible range) prints named warnings and draws them on every figure.
"""

DF_EXIT = """\
exit status:
  0  the describing function and the closed-loop response were computed
  2  bad input (usage, file or parameter error; an option a plant gives no default for)

With --plant, a value not given is derived from the plant and printed (or required):
  --kh, --omega-h  as for 'nicert simulate' (0.5 x sup k_h; k_h x the first resonance)
  --f-min/--f-max  a decade below the smallest / above the largest pole magnitude
A plant outside Theorem 2 gets named warnings on every figure; the damping figures are then
those of the quasi-linear describing-function loop only.
"""


def _add_common(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument("--plant", metavar="FILE", default=None,
                     help="plant file (.json/.npz/.mat with A, B, C[, D]); default: the MEMS "
                          "nanopositioner of Section IV")
    src.add_argument("--example", choices=EXAMPLES, default=None,
                     help="a built-in example: 'mems' (default, Section IV) or 'two-axis' "
                          "(the illustrative 2x2 stage with a HIGS bank)")
    p.add_argument("--kh", type=float, nargs="+", default=None, metavar="K",
                   help="HIGS gain k_h, one per channel or one for all (default: 0.4939 "
                        "for the MEMS example, 40 35 for two-axis, 0.5 x sup k_h with "
                        "--plant)")
    p.add_argument("--omega-h", type=float, nargs="+", default=None, metavar="W",
                   help="HIGS integrator frequency omega_h in rad/s, one per channel or one "
                        "for all (default: 1.1705e4 for the MEMS example, 5e5 4e5 for "
                        "two-axis, k_h x the first resonance with --plant)")
    p.add_argument("--plot", metavar="DIR", default=None,
                   help="write PNG figures to DIR (default: no figures)")
    p.add_argument("--json", action="store_true",
                   help="print the summary as JSON (default: text)")


def register(subparsers: Any) -> None:
    """Add the ``simulate`` and ``df`` sub-commands to an argparse sub-parser set.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The object returned by :meth:`argparse.ArgumentParser.add_subparsers`.
    """
    p = subparsers.add_parser(
        "simulate", help="simulate a plant in positive feedback with a HIGS",
        description="Event-exact simulation of the plant-HIGS loop (Fig. 4 of the paper); "
                    "prints switches, W(0), W(t_final), the largest increase of W and the "
                    "sector violation.",
        epilog=SIMULATE_EXIT, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_common(p)
    p.add_argument("--x0", type=float, nargs="+", default=None,
                   help="initial plant state (default: 0.003 0.024 for the MEMS example, "
                        "0.01 -0.005 0 0 0 0 for two-axis; required with --plant)")
    p.add_argument("--xh0", type=float, default=0.0, help="initial HIGS state (default 0)")
    p.add_argument("--t-final", type=float, default=None,
                   help="horizon in s (default: 0.03 for the examples, from the slowest mode "
                        "with --plant)")
    p.add_argument("--samples", type=int, default=3001, help="output samples (default 3001)")
    p.add_argument("--rtol", type=float, default=1e-10,
                   help="solve_ivp rtol (default 1e-10); the loop without a disturbance is "
                        "advanced in closed form, exact to rounding, where it does not apply")
    p.add_argument("--step", action="store_true",
                   help="also simulate a unit-step input disturbance, open vs closed loop "
                        "(default: off; SISO)")
    p.add_argument("--ts", type=float, default=None, metavar="T",
                   help="sample time in s: simulate the digital HIGS on the ZOH-sampled plant "
                        "(sample, update, hold) instead of the continuous HIGS (default: "
                        "continuous)")
    p.add_argument("--rule", choices=("bimodal", "trimodal"), default="bimodal",
                   help="update rule of the digital HIGS (with --ts; default bimodal)")
    p.set_defaults(func=_cmd_simulate)

    q = subparsers.add_parser(
        "df", help="HIGS describing function and closed-loop frequency response",
        description="Describing function of the HIGS (equation (5)), its limits, the "
                    "closed-loop FRF G/(1 - G D) and the damping at resonance.",
        epilog=DF_EXIT, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_common(q)
    q.add_argument("--f-min", type=float, default=None,
                   help="lowest frequency in Hz (default: 10 for the MEMS example, a decade "
                        "below the smallest pole magnitude with --plant)")
    q.add_argument("--f-max", type=float, default=None,
                   help="highest frequency in Hz (default: 1e5 for the MEMS example, a "
                        "decade above the largest pole magnitude with --plant)")
    q.add_argument("--points", type=int, default=2000,
                   help=f"frequency points (default 2000, at most {_MAX_POINTS})")
    q.add_argument("--check", type=int, default=0, metavar="N",
                   help="compare equation (5) with the simulated first harmonic at N "
                        "frequencies (default 0: no comparison)")
    q.set_defaults(func=_cmd_df)


def _load_plant(path: str | None, example: str | None = None) -> tuple[Any, str]:
    """The plant and which example it is (``"mems"``, ``"two-axis"`` or ``""`` for a file)."""
    from nicert import Plant
    from nicert.models import examples

    if path is not None:
        return Plant.from_file(path), ""
    if example == "two-axis":
        return examples.two_axis_stage(), "two-axis"
    return examples.mems_nanopositioner(), "mems"


def _example_value(which: str, mems: Any, two_axis: Any, name: str, unit: str = ""
                   ) -> Setting:
    return Setting(name, mems if which == "mems" else two_axis, _ORIGIN[which], unit)


def _per_channel(values: list[float], m: int, names: str) -> list[float]:
    """One value per channel: a single value is repeated (a CLI convenience)."""
    import nicert

    if len(values) not in (1, m):
        raise nicert.ParameterError(f"arguments {names}: the plant has {m} input(s); give "
                                    f"{'one value' if m == 1 else f'1 or {m} values'} each")
    return values * m if len(values) == 1 else values


def _higs(args: argparse.Namespace, plant: Any, which: str, cert: Any
          ) -> tuple[Any, list[Setting]]:
    """The HIGS of the command line (one value is repeated over the plant's channels) and
    the settings that were not given."""
    import nicert

    m = plant.n_io
    names = "'--kh', '--omega-h'"
    settings: list[Setting] = []
    if args.kh is None:
        s = (_example_value(which, PAPER_KH, TWO_AXIS_KH, "k_h") if which
             else kh_default(plant, cert))
        settings.append(s)
        kh = _per_channel(list(s.value) if isinstance(s.value, tuple) else [s.value], m, names)
    else:
        kh = _per_channel(list(args.kh), m, names)
    if args.omega_h is None:
        s = (_example_value(which, PAPER_OMEGA_H, TWO_AXIS_OMEGA_H, "omega_h", "rad/s")
             if which else omega_h_default(plant, kh))
        settings.append(s)
        wh = _per_channel(list(s.value) if isinstance(s.value, tuple) else [s.value], m, names)
    else:
        wh = _per_channel(list(args.omega_h), m, names)
    if m == 1:
        return nicert.HIGS(kh[0], wh[0]), settings
    return nicert.HIGS(tuple(kh), tuple(wh)), settings


def _certificate_for(plant: Any) -> tuple[Any, Any, str]:
    """CLI convenience: certify the plant. Returns the certificate, the one ``W`` may use
    (only for the same realization, else None) and a note."""
    import nicert

    cert = nicert.certify(plant)
    cp = getattr(cert, "plant", None)
    same = cp is not None and cp.A.shape == plant.A.shape and bool(
        np.array_equal(cp.A, plant.A) and np.array_equal(cp.B, plant.B)
        and np.array_equal(cp.C, plant.C))
    if str(cert.status) == "ni" and not same:
        return cert, None, ("the plant was certified on a reduced realization (it is not "
                            "minimal), so W is not available in the simulated coordinates")
    return cert, cert, ""


def _run_settings(args: argparse.Namespace, plant: Any, which: str
                  ) -> tuple[Any, float, list[Setting]]:
    """``x0`` and ``t_final`` of ``nicert simulate`` and the settings that were not given."""
    from nicert.errors import ParameterError

    settings: list[Setting] = []
    if args.x0 is None:
        if not which:
            raise ParameterError("argument '--x0': required for a plant given with --plant")
        s = _example_value(which, PAPER_X0, TWO_AXIS_X0, "x0")
        settings.append(s)
        x0 = np.array(s.value, dtype=float)
    else:
        x0 = np.array(args.x0, dtype=float)
    if args.t_final is None:
        s = (_example_value(which, PAPER_T_FINAL, PAPER_T_FINAL, "t_final", "s") if which
             else horizon_default(plant))
        settings.append(s)
        t_final = float(s.value)
    else:
        t_final = float(args.t_final)
    return x0, t_final, settings


def _cmd_simulate(args: argparse.Namespace) -> int:
    import nicert
    from nicert.errors import ParameterError

    plant, which = _load_plant(args.plant, args.example)
    x0, t_final, run_settings = _run_settings(args, plant, which)
    if args.ts is not None:  # Y in the simulated coordinates
        cert = nicert.certify(plant, reduce=False)
        w_cert, cert_note = (cert if cert.is_ni else None), ""
    else:
        cert, w_cert, cert_note = _certificate_for(plant)
    higs, settings = _higs(args, plant, which, cert)
    settings += run_settings
    warns = theory_warnings(plant, cert, higs.gains.tolist())
    if args.ts is not None:  # digital HIGS on the sampled plant
        from nicert.cli.digital_cmd import simulate_sampled_cmd

        return simulate_sampled_cmd(args, plant, x0, higs, t_final=t_final,
                                    certificate=w_cert, settings=settings, warnings=warns)
    t0 = time.perf_counter()
    traj = nicert.simulate(plant, higs, x0, t_final, xh0=args.xh0, certificate=w_cert,
                           n_samples=args.samples, rtol=args.rtol)
    elapsed = time.perf_counter() - t0
    bank = higs.is_bank
    summary: dict[str, Any] = {
        "plant": plant.name or str(args.plant),
        "k_h": higs.gains.tolist() if bank else float(higs.gains[0]),
        "omega_h": higs.omegas.tolist() if bank else float(higs.omegas[0]),
        "x0": x0.tolist(), "xh0": args.xh0, "t_final": t_final,
        **preamble_json(settings, warns),
        "status": str(traj.status), "message": traj.message,
        "t_end": traj.t_end, "t_converged": traj.t_converged,
        "switches": traj.n_switches,
        "switches_per_channel": [int(traj.switches_of(i).size)
                                 for i in range(traj.n_channels)],
        "zero_length_switches": traj.n_zero_length,
        "gain_mode_fraction": traj.mode_fraction(),
        "sector_violation": traj.sector_violation(), "xh_jump": traj.xh_jump(),
        "state_ratio": float(np.linalg.norm(traj.x[-1]) / np.linalg.norm(traj.x[0]))
        if np.linalg.norm(traj.x[0]) > 0 else math.nan,
        "growth": traj.growth,
        "certified": traj.certified,
        "certificate": cert_note or traj.certificate_note,
        "elapsed_s": elapsed,
    }
    if bank:
        try:
            adm = nicert.admissible_gains(plant, higs.gains)
        except ZeroDivisionError:  # a pole at the origin: warned about above
            adm = None
        if adm is not None:
            summary["gains"] = {"lambda_max": adm.lambda_max, "margin": adm.margin,
                                "admissible": adm.admissible, "scale_sup": adm.scale_sup}
    ok = traj.completed
    if traj.W is not None:
        sc = traj.check_storage()
        summary.update({"W0": sc.W0, "W_final": sc.W_final,
                        "W_max_increase_rel": sc.max_increase_rel,
                        "W_nonincreasing": sc.nonincreasing})
        ok = ok and sc.nonincreasing
    cmp = None
    if (args.step or args.plot) and plant.is_siso:
        cmp = nicert.step_responses(plant, higs, t_final, n_samples=args.samples)
        for key, m in (("step_open", cmp.metrics_open), ("step_closed", cmp.metrics_closed)):
            summary[key] = {"final_value": m.final_value, "overshoot_pct": m.overshoot,
                            "settling_time_s": m.settling_time, "peak": m.peak,
                            "peak_time_s": m.peak_time, "rise_time_s": m.rise_time,
                            "settled": m.settled}
        summary["step_closed"]["switches"] = cmp.closed.n_switches
    elif args.step:
        raise ParameterError("argument '--step': the step comparison is SISO")
    figures: list[str] = []
    if args.plot:
        has_region = "gains" in summary and math.isfinite(summary["gains"]["scale_sup"])
        figures = _simulate_figures(Path(args.plot), plant, higs, traj, cmp, which, warns,
                                    has_region, t_final)
    summary["figures"] = figures
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_simulate(summary, preamble_lines(settings, warns))
    return 0 if ok else 1


def _simulate_figures(out: Path, plant: Any, higs: Any, traj: Any, cmp: Any, which: str,
                      warns: list[TheoryWarning], has_region: bool, t_final: float
                      ) -> list[str]:
    import nicert
    from nicert.errors import ParameterError
    from nicert.higs import plots

    units = {"mems": ("V", "model units"), "two-axis": ("µm, µN", "µm, µm/s")}.get(which,
                                                                                 ("", ""))
    figures = [str(save_figure(plots.plot_trajectory(traj, signal_unit=units[0],
                                                     state_unit=units[1]),
                               out, "fig7_trajectory.png", warns))]
    zoom = 0.1 * t_final
    figures.append(str(save_figure(
        plots.plot_trajectory(traj, t_max=zoom, signal_unit=units[0], state_unit=units[1],
                              zoom=0.0, title=(
            f"First {_fmt_time(zoom)}: {int(np.sum(traj.switch_times <= zoom))} switches")),
        out, "fig7_trajectory_zoom.png", warns)))
    if cmp is not None:
        figures.append(str(save_figure(plots.plot_step_responses(cmp), out,
                                       "fig8_step_responses.png", warns)))
    if higs.is_bank and plant.n_io == 2 and has_region:
        outside = tuple(2.0 * higs.gains * nicert.admissible_gains(plant, higs.gains).scale_sup
                        / 1.6)
        figures.append(str(save_figure(plots.plot_gain_region(
            plant, banks=[tuple(higs.gains), outside],
            gain_unit="µN/µm" if which == "two-axis" else ""), out, "gain_region.png",
            warns)))
    try:  # the smallest pole magnitude away from the origin: a decade above the band's start
        w0 = 2 * math.pi * BAND_DECADE * float(band_default(plant).value[0])
    except ParameterError:  # every pole at the origin: no frequency scale
        w0 = 0.0
    if higs.is_bank and w0 > 0:
        w = np.logspace(math.log10(w0 / 30), math.log10(w0 * 30), 1500)
        frf = nicert.closed_loop_frf(plant, higs, w)
        figures.append(str(save_figure(plots.plot_closed_loop_sigma(
            frf, unit="µm/µN" if which == "two-axis" else ""), out, "mimo_sigma.png",
            warns)))
    return figures


def _fmt_time(t: float) -> str:
    """A duration in ms below one second, else in s."""
    return f"{1e3 * t:.3g} ms" if t < 1.0 else f"{t:.3g} s"


def _fmt(v: Any, spec: str) -> str:
    if isinstance(v, list):
        return "(" + ", ".join(format(x, spec) for x in v) + ")"
    return format(v, spec)


def _print_simulate(s: dict[str, Any], preamble: list[str]) -> None:
    print(f"plant          {s['plant']}   HIGS k_h = {_fmt(s['k_h'], 'g')}, "
          f"omega_h = {_fmt(s['omega_h'], '.6g')} rad/s")
    for line in preamble:
        print(line)
    print(f"initial state  x0 = {s['x0']}, x_h(0) = {s['xh0']:g};  t_final = "
          f"{s['t_final']:g} s")
    print(f"status         {s['status']}: {s['message']}")
    per = (" = " + " + ".join(str(v) for v in s["switches_per_channel"]) + " per channel"
           if len(s["switches_per_channel"]) > 1 else "")
    print(f"switches       {s['switches']}{per} ({s['zero_length_switches']} of zero length); "
          f"gain mode {100 * s['gain_mode_fraction']:.1f} % of the time")
    if "gains" in s:
        g = s["gains"]
        print(f"gains          lambda_max(K^1/2 G(0) K^1/2) = {g['lambda_max']:.6g}, margin "
              f"{g['margin']:.3g}; admissible up to {g['scale_sup']:.4g} x these gains")
    if "W0" in s:
        verdict = "non-increasing" if s["W_nonincreasing"] else "INCREASED"
        print(f"storage W      W(0) = {s['W0']:.6g}, W(t_end) = {s['W_final']:.6g}")
        print(f"               largest increase between samples {s['W_max_increase_rel']:.3g} "
              f"x W(0): {verdict} (tolerance 1e-9)")
    else:
        print("storage W      not evaluated")
    print(f"certificate    {s['certificate']}")
    print(f"sector         largest violation {s['sector_violation']:.3g} of the signal scale; "
          f"largest x_h jump at a switch {s['xh_jump']:.3g}")
    print(f"decay          |x(t_end)| / |x0| = {s['state_ratio']:.3g}; largest growth "
          f"|z(t)|/|z(0)| = {s['growth']:.3g}")
    print(f"run time       {s['elapsed_s']:.3f} s (simulation only)")
    for key, label in (("step_open", "step, open"), ("step_closed", "step, HIGS")):
        if key in s:
            m = s[key]
            st = (f"{1e3 * m['settling_time_s']:.3f} ms" if m["settled"]
                  else "not settled in the horizon")
            print(f"{label:<15}final value {m['final_value']:.4g}, overshoot "
                  f"{m['overshoot_pct']:.1f} %, 2 % settling {st}")
    for f in s["figures"]:
        print(f"wrote          {f}")


def _band(args: argparse.Namespace, plant: Any, which: str) -> tuple[float, float,
                                                                      list[Setting]]:
    """The band of ``nicert df`` in Hz and the settings that were not given."""
    from nicert.errors import ParameterError

    settings: list[Setting] = []
    f_min, f_max = args.f_min, args.f_max
    if f_min is None or f_max is None:
        s = (Setting("band", MEMS_BAND, _ORIGIN["mems"], "Hz") if which == "mems"
             else band_default(plant))
        f_min = s.value[0] if f_min is None else f_min
        f_max = s.value[1] if f_max is None else f_max
        settings.append(Setting("band", (f_min, f_max), s.origin, "Hz"))
    if not (math.isfinite(f_min) and math.isfinite(f_max) and 0 < f_min < f_max):
        raise ParameterError(f"arguments '--f-min', '--f-max': need 0 < f_min < f_max, got "
                             f"{f_min:g} and {f_max:g} Hz")
    return float(f_min), float(f_max), settings


def _cmd_df(args: argparse.Namespace) -> int:
    import nicert
    from nicert.errors import ParameterError

    if not 2 <= args.points <= _MAX_POINTS:
        raise ParameterError(f"argument '--points': need 2 <= points <= {_MAX_POINTS} "
                             f"(got {args.points}; each point solves the loop at one frequency)")
    for name, v in (("--f-min", args.f_min), ("--f-max", args.f_max)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ParameterError(f"argument '{name}': need a positive finite frequency in "
                                 f"Hz, got {v:g} (0 < f_min < f_max)")
    plant, which = _load_plant(args.plant, args.example)
    if not plant.is_siso:
        raise ParameterError("argument '--plant'/'--example': nicert df is SISO; for a bank "
                             "use nicert simulate --plot (singular values of the "
                             "describing-function loop)")
    cert = nicert.certify(plant)
    higs, settings = _higs(args, plant, which, cert)
    f_min, f_max, more = _band(args, plant, which)
    settings += more
    warns = theory_warnings(plant, cert, higs.gains.tolist())
    w_h = float(higs.omegas[0])
    lo_w = w_h * 1e-6 if w_h > 0 else 1.0
    hi_w = w_h * 1e6 if w_h > 0 else 1.0
    d_lo = complex(nicert.describing_function(higs, lo_w))
    d_hi = complex(nicert.describing_function(higs, hi_w))
    summary: dict[str, Any] = {
        "plant": plant.name or str(args.plant),
        "k_h": float(higs.gains[0]), "omega_h": w_h, "f_min": f_min, "f_max": f_max,
        **preamble_json(settings, warns),
        "model": "describing function, fitted model" if which == "mems"
                 else "describing function",
        "cutoff_hz": higs.cutoff_frequency / (2 * math.pi),
        "df_low_frequency_gain": abs(d_lo),
        "df_high_frequency_magnitude_times_omega_over_omega_h":
            abs(d_hi) * hi_w / w_h if w_h > 0 else 0.0,
        "df_high_frequency_phase_deg": math.degrees(math.atan2(d_hi.imag, d_hi.real)),
    }
    w = 2 * math.pi * np.logspace(math.log10(f_min), math.log10(f_max), args.points)
    frf = nicert.closed_loop_frf(plant, higs, w)
    dmp = nicert.resonance_damping(plant, higs, f_min=f_min, f_max=f_max)
    summary["resonance"] = {
        "open_peak_hz": dmp.open_peak_hz, "open_peak_db": dmp.open_peak_db,
        "closed_peak_hz": dmp.closed_peak_hz, "closed_peak_db": dmp.closed_peak_db,
        "peak_reduction_db": dmp.peak_reduction_db,
        "reduction_at_open_peak_db": dmp.reduction_at_open_peak_db,
    }
    table: list[dict[str, float]] = []
    num = None
    if args.check > 0:
        if w_h <= 0:
            raise ParameterError("argument '--check': needs omega_h > 0")
        wc = w_h * np.logspace(-2, 2, args.check)
        Dn = nicert.describing_function_numerical(higs, wc)
        Df = nicert.describing_function(higs, wc)
        num = (wc, Dn)
        for wi, a, b in zip(wc, Dn, Df, strict=True):
            table.append({"omega_over_omega_h": float(wi / w_h),
                          "hz": float(wi / (2 * math.pi)),
                          "abs_formula": float(abs(b)), "abs_simulated": float(abs(a)),
                          "phase_formula_deg": float(np.degrees(np.angle(b))),
                          "phase_simulated_deg": float(np.degrees(np.angle(a))),
                          "relative_error": float(abs(a - b) / abs(b))})
    summary["df_check"] = table
    figures: list[str] = []
    if args.plot:
        from nicert.higs import plots

        out = Path(args.plot)
        figures.append(str(save_figure(plots.plot_describing_function(higs, numerical=num),
                                       out, "fig2_describing_function.png", warns)))
        figures.append(str(save_figure(plots.plot_closed_loop_bode(frf), out,
                                       "fig5_closed_loop_bode.png", warns)))
    summary["figures"] = figures
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_df(summary, preamble_lines(settings, warns))
    return 0


def _print_df(s: dict[str, Any], preamble: list[str]) -> None:
    print(f"plant          {s['plant']}   band {s['f_min']:.4g} .. {s['f_max']:.4g} Hz")
    print(f"HIGS           k_h = {s['k_h']:g}, omega_h = {s['omega_h']:.6g} rad/s, cut-off "
          f"omega_c/2pi = {s['cutoff_hz']:.5g} Hz")
    print(f"DF limits      |D| at omega_h*1e-6: {s['df_low_frequency_gain']:.6g} (k_h); at "
          f"omega_h*1e6: |D| omega/omega_h = "
          f"{s['df_high_frequency_magnitude_times_omega_over_omega_h']:.4f}, phase "
          f"{s['df_high_frequency_phase_deg']:.2f} deg")
    for line in preamble:
        print(line)
    r = s["resonance"]
    print(f"open loop      peak {r['open_peak_db']:.2f} dB at {r['open_peak_hz']:.5g} Hz")
    print(f"with HIGS      peak {r['closed_peak_db']:.2f} dB at {r['closed_peak_hz']:.5g} Hz "
          f"({s['model']})")
    print(f"damping        peak lowered by {r['peak_reduction_db']:.2f} dB; at the open-loop "
          f"resonance |G/T| = {r['reduction_at_open_peak_db']:.2f} dB")
    if s["df_check"]:
        print("DF check       omega/omega_h      Hz   |D| eq.(5)  |D| sim   phase eq.(5)  "
              "phase sim   rel. error")
        for row in s["df_check"]:
            print(f"               {row['omega_over_omega_h']:10.4g} {row['hz']:9.4g} "
                  f"{row['abs_formula']:10.6f} {row['abs_simulated']:9.6f} "
                  f"{row['phase_formula_deg']:11.4f} {row['phase_simulated_deg']:11.4f} "
                  f"{row['relative_error']:11.2e}")
    for f in s["figures"]:
        print(f"wrote          {f}")
