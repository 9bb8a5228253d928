"""``nicert simulate`` and ``nicert df``: the HIGS loop in time and frequency domain.

Thin layer over :func:`nicert.simulate`, :func:`nicert.step_responses`,
:func:`nicert.describing_function`, :func:`nicert.closed_loop_frf` and :mod:`nicert.plots`.
Defaults reproduce Section IV of the paper: the MEMS nanopositioner, ``k_h = 0.4939``,
``omega_h = 1.1705e4`` rad/s, ``x0 = [0.003, 0.024]``, 30 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["register"]

PAPER_KH = 0.4939
PAPER_OMEGA_H = 1.1705e4
PAPER_X0 = (0.003, 0.024)
PAPER_T_FINAL = 0.03


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", metavar="FILE", default=None,
                   help="plant file (.json/.npz/.mat with A, B, C[, D]); default: the MEMS "
                        "nanopositioner of Section IV")
    p.add_argument("--kh", type=float, default=PAPER_KH, help="HIGS gain k_h (default 0.4939)")
    p.add_argument("--omega-h", type=float, default=PAPER_OMEGA_H,
                   help="HIGS integrator frequency omega_h in rad/s (default 1.1705e4)")
    p.add_argument("--plot", metavar="DIR", default=None, help="write PNG figures to DIR")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def register(subparsers: Any) -> None:
    """Add the ``simulate`` and ``df`` sub-commands to an argparse sub-parser set."""
    p = subparsers.add_parser(
        "simulate", help="simulate a plant in positive feedback with a HIGS",
        description="Event-exact simulation of the plant-HIGS loop (Fig. 4 of the paper); "
                    "prints switches, W(0), W(t_final), the largest increase of W and the "
                    "sector violation. Exit code 1 if the run did not complete or W increased.")
    _add_common(p)
    p.add_argument("--x0", type=float, nargs="+", default=None,
                   help="initial plant state (default 0.003 0.024 for the MEMS model)")
    p.add_argument("--xh0", type=float, default=0.0, help="initial HIGS state (default 0)")
    p.add_argument("--t-final", type=float, default=PAPER_T_FINAL,
                   help="horizon in s (default 0.03)")
    p.add_argument("--samples", type=int, default=3001, help="output samples (default 3001)")
    p.add_argument("--rtol", type=float, default=1e-10, help="solver rtol (default 1e-10)")
    p.add_argument("--step", action="store_true",
                   help="also simulate a unit-step input disturbance, open vs closed loop")
    p.add_argument("--ts", type=float, default=None, metavar="T",
                   help="sample time in s: simulate the digital HIGS on the ZOH-sampled plant "
                        "(sample, update, hold) instead of the continuous HIGS")
    p.add_argument("--rule", choices=("bimodal", "trimodal"), default="bimodal",
                   help="update rule of the digital HIGS (with --ts; default bimodal)")
    p.set_defaults(func=_cmd_simulate)

    q = subparsers.add_parser(
        "df", help="HIGS describing function and closed-loop frequency response",
        description="Describing function of the HIGS (equation (5)), its limits, the "
                    "closed-loop FRF G/(1 - G D) and the damping at resonance.")
    _add_common(q)
    q.add_argument("--f-min", type=float, default=10.0, help="lowest frequency in Hz")
    q.add_argument("--f-max", type=float, default=1e5, help="highest frequency in Hz")
    q.add_argument("--points", type=int, default=2000, help="frequency points (default 2000)")
    q.add_argument("--check", type=int, default=0, metavar="N",
                   help="compare equation (5) with the simulated first harmonic at N "
                        "frequencies")
    q.set_defaults(func=_cmd_df)


def _load_plant(path: str | None) -> tuple[Any, bool]:
    from nicert import Plant, examples

    if path is None:
        return examples.mems_nanopositioner(), True
    return Plant.from_file(path), False


def _savefig(fig: Any, outdir: Path, name: str) -> Path:
    outdir.mkdir(parents=True, exist_ok=True)
    path = outdir / name
    fig.savefig(path, dpi=150)
    return path


def _cmd_simulate(args: argparse.Namespace) -> int:
    import nicert
    from nicert.errors import ParameterError

    plant, is_paper = _load_plant(args.plant)
    higs = nicert.HIGS(args.kh, args.omega_h)
    if args.x0 is None:
        if not is_paper:
            raise ParameterError("argument '--x0': required for a plant given with --plant")
        x0 = np.array(PAPER_X0)
    else:
        x0 = np.array(args.x0, dtype=float)
    if args.ts is not None:  # digital HIGS on the sampled plant
        from nicert.cli.digital_cmd import simulate_sampled_cmd

        return simulate_sampled_cmd(args, plant, x0)
    cert = nicert.certify(plant) if plant.is_siso else None
    t0 = time.perf_counter()
    traj = nicert.simulate(plant, higs, x0, args.t_final, xh0=args.xh0, certificate=cert,
                           n_samples=args.samples, rtol=args.rtol)
    elapsed = time.perf_counter() - t0
    summary: dict[str, Any] = {
        "plant": plant.name or str(args.plant), "k_h": higs.k_h, "omega_h": higs.omega_h,
        "x0": x0.tolist(), "xh0": args.xh0, "t_final": args.t_final,
        "status": str(traj.status), "message": traj.message,
        "switches": traj.n_switches, "zero_length_switches": traj.n_zero_length,
        "gain_mode_fraction": traj.mode_fraction(),
        "sector_violation": traj.sector_violation(), "xh_jump": traj.xh_jump(),
        "state_ratio": float(np.linalg.norm(traj.x[-1]) / np.linalg.norm(traj.x[0]))
        if np.linalg.norm(traj.x[0]) > 0 else math.nan,
        "certified": traj.certified, "certificate": traj.certificate_note,
        "elapsed_s": elapsed,
    }
    ok = traj.completed
    if traj.W is not None:
        sc = traj.check_storage()
        summary.update({"W0": sc.W0, "W_final": sc.W_final,
                        "W_max_increase_rel": sc.max_increase_rel,
                        "W_nonincreasing": sc.nonincreasing})
        ok = ok and sc.nonincreasing
    cmp = None
    if args.step or args.plot:
        cmp = nicert.step_responses(plant, higs, args.t_final, n_samples=args.samples)
        for key, m in (("step_open", cmp.metrics_open), ("step_closed", cmp.metrics_closed)):
            summary[key] = {"final_value": m.final_value, "overshoot_pct": m.overshoot,
                            "settling_time_s": m.settling_time, "peak": m.peak,
                            "peak_time_s": m.peak_time, "rise_time_s": m.rise_time,
                            "settled": m.settled}
        summary["step_closed"]["switches"] = cmp.closed.n_switches
    figures: list[str] = []
    if args.plot:
        from nicert import plots

        out = Path(args.plot)
        figures.append(str(_savefig(plots.plot_trajectory(traj), out, "fig7_trajectory.png")))
        zoom = 0.1 * args.t_final
        figures.append(str(_savefig(
            plots.plot_trajectory(traj, t_max=zoom, title=(
                f"First {1e3 * zoom:.3g} ms: {int(np.sum(traj.switch_times <= zoom))} "
                "switches (gain mode shaded)")),
            out, "fig7_trajectory_zoom.png")))
        if cmp is not None:
            figures.append(str(_savefig(plots.plot_step_responses(cmp), out,
                                        "fig8_step_responses.png")))
    summary["figures"] = figures
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_simulate(summary)
    return 0 if ok else 1


def _print_simulate(s: dict[str, Any]) -> None:
    print(f"plant          {s['plant']}   HIGS k_h = {s['k_h']:g}, "
          f"omega_h = {s['omega_h']:.6g} rad/s")
    print(f"initial state  x0 = {s['x0']}, x_h(0) = {s['xh0']:g};  t_final = "
          f"{s['t_final']:g} s")
    print(f"status         {s['status']}: {s['message']}")
    print(f"switches       {s['switches']} ({s['zero_length_switches']} of zero length); "
          f"gain mode {100 * s['gain_mode_fraction']:.1f} % of the time")
    if "W0" in s:
        verdict = "non-increasing" if s["W_nonincreasing"] else "INCREASED"
        print(f"storage W      W(0) = {s['W0']:.6g}, W(t_final) = {s['W_final']:.6g}")
        print(f"               largest increase between samples {s['W_max_increase_rel']:.3g} "
              f"x W(0): {verdict} (tolerance 1e-9)")
    else:
        print("storage W      not evaluated")
    print(f"certificate    {s['certificate']}")
    print(f"sector         largest violation {s['sector_violation']:.3g} of the signal scale; "
          f"largest x_h jump at a switch {s['xh_jump']:.3g}")
    print(f"decay          |x(t_final)| / |x0| = {s['state_ratio']:.3g}")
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


def _cmd_df(args: argparse.Namespace) -> int:
    import nicert
    from nicert.errors import ParameterError

    if args.points < 2:
        raise ParameterError("argument '--points': need at least 2")
    if not (0 < args.f_min < args.f_max):
        raise ParameterError("arguments '--f-min', '--f-max': need 0 < f_min < f_max")
    plant, _ = _load_plant(args.plant)
    higs = nicert.HIGS(args.kh, args.omega_h)
    w_h = float(higs.omegas[0])
    lo_w = w_h * 1e-6 if w_h > 0 else 1.0
    hi_w = w_h * 1e6 if w_h > 0 else 1.0
    d_lo = complex(nicert.describing_function(higs, lo_w))
    d_hi = complex(nicert.describing_function(higs, hi_w))
    summary: dict[str, Any] = {
        "k_h": float(higs.gains[0]), "omega_h": w_h,
        "cutoff_hz": higs.cutoff_frequency / (2 * math.pi),
        "df_low_frequency_gain": abs(d_lo),
        "df_high_frequency_magnitude_times_omega_over_omega_h":
            abs(d_hi) * hi_w / w_h if w_h > 0 else 0.0,
        "df_high_frequency_phase_deg": math.degrees(math.atan2(d_hi.imag, d_hi.real)),
    }
    w = 2 * math.pi * np.logspace(math.log10(args.f_min), math.log10(args.f_max), args.points)
    frf = nicert.closed_loop_frf(plant, higs, w)
    dmp = nicert.resonance_damping(plant, higs, f_min=args.f_min, f_max=args.f_max)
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
        from nicert import plots

        out = Path(args.plot)
        figures.append(str(_savefig(plots.plot_describing_function(higs, numerical=num), out,
                                    "fig2_describing_function.png")))
        figures.append(str(_savefig(plots.plot_closed_loop_bode(frf), out,
                                    "fig5_closed_loop_bode.png")))
    summary["figures"] = figures
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_df(summary)
    return 0


def _print_df(s: dict[str, Any]) -> None:
    print(f"HIGS           k_h = {s['k_h']:g}, omega_h = {s['omega_h']:.6g} rad/s, cut-off "
          f"omega_c/2pi = {s['cutoff_hz']:.5g} Hz")
    print(f"DF limits      |D| at omega_h*1e-6: {s['df_low_frequency_gain']:.6g} (k_h); at "
          f"omega_h*1e6: |D| omega/omega_h = "
          f"{s['df_high_frequency_magnitude_times_omega_over_omega_h']:.4f}, phase "
          f"{s['df_high_frequency_phase_deg']:.2f} deg")
    r = s["resonance"]
    print(f"open loop      peak {r['open_peak_db']:.2f} dB at {r['open_peak_hz']:.1f} Hz")
    print(f"with HIGS      peak {r['closed_peak_db']:.2f} dB at {r['closed_peak_hz']:.1f} Hz "
          "(describing function, fitted model)")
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
