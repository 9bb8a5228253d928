"""Benchmark: the event-exact HIGS simulation of the MEMS example, and the DF agreement table.

Measured in this run:

* ``hybrid``: :func:`nicert.simulate` of Section IV (``k_h = 0.4939``, ``omega_h = 1.1705e4``
  rad/s, ``x0 = [0.003, 0.024]``, 30 ms), certificate computed once beforehand; each mode is
  advanced in closed form (:mod:`nicert.higs.exact`), its work counted in steps;
* ``baseline``: a plain :func:`scipy.integrate.solve_ivp` of the *open-loop* linear plant
  from the same ``x0`` over the same horizon, DOP853, ``rtol = 1e-10`` and dense output --
  the cost of integrating these dynamics at all with a solver; the ratio ``hybrid /
  baseline`` must stay <= 2 (issue 25) and includes the events, the restarts, the mode
  decisions and the sampling of the trajectory;
* ``naive``: a naive event loop (product event functions without directions, restart on the
  surface, mode from a sign test) -- bounded at ``--naive-iterations`` restarts, it shows the
  trap of the issue: zero-length events at the corner ``e = u = 0``;
* the describing-function table: equation (5) against the first harmonic of the simulated
  HIGS driven by ``sin(w t)``, for the paper's Fig. 2 element and the MEMS element;
* long horizons (issue 10): the MEMS loop for ``t_final = 0.3`` s and ``3`` s -- the ratio of
  their times must stay <= 2 (the run is declared ``converged`` when ``|z| <= 1e-14 |z(0)|``
  and ``W <= 1e-28 W(0)``, and the rest of the horizon costs nothing);
* the two-axis stage with a HIGS bank (``--mimo``): switches per channel and the W decay.

Run with ``/work/venv/bin/python benchmarks/bench_simulate.py [--reps N]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

import nicert
from nicert import HIGS, Mode, describing_function, describing_function_numerical

K_H, OMEGA_H = 0.4939, 1.1705e4
X0 = np.array([0.003, 0.024])
T_FINAL = 0.03
RTOL = 1e-10


def timed(fn, reps: int) -> tuple[float, float, object]:
    """Median wall and process time of ``fn()`` over ``reps`` runs, and its last result."""
    wall, cpu = [], []
    out = None
    for _ in range(reps):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu), out


def open_loop(plant: nicert.Plant):
    A = plant.A
    atol = 1e-3 * RTOL * float(np.max(np.abs(X0)))
    return solve_ivp(lambda t, x: A @ x, (0.0, T_FINAL), X0, method="DOP853", rtol=RTOL,
                     atol=atol, dense_output=True)


def naive_loop(plant: nicert.Plant, higs: HIGS, max_iter: int) -> dict[str, float]:
    """The naive event loop of the issue's "known trap" (bounded)."""
    A, b, c = plant.A, plant.B[:, 0], plant.C[0]
    k, w = higs.k_h, higs.omega_h
    Ag = A + k * np.outer(b, c)

    def f_int(t, z):
        return np.concatenate([A @ z[:2] + b * z[2], [w * (c @ z[:2])]])

    def f_gain(t, x):
        return Ag @ x

    def ev_int(t, z):  # sector function, no direction
        e = c @ z[:2]
        return e * (k * e - z[2])

    def ev_gain(t, x):  # F2 condition, no direction
        e = c @ x
        return w * e * e - k * e * (c @ (Ag @ x))

    ev_int.terminal = True  # type: ignore[attr-defined]
    ev_gain.terminal = True  # type: ignore[attr-defined]
    t, x, xh = 0.0, X0.copy(), 0.0
    mode = Mode.INTEGRATOR
    zero = 0
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        if mode is Mode.INTEGRATOR:
            sol = solve_ivp(f_int, (t, T_FINAL), np.concatenate([x, [xh]]), method="DOP853",
                            rtol=RTOL, atol=1e-13, events=ev_int)
            y = sol.y_events[0][-1] if sol.status == 1 else sol.y[:, -1]
            x, xh = y[:2], float(y[2])
        else:
            sol = solve_ivp(f_gain, (t, T_FINAL), x, method="DOP853", rtol=RTOL, atol=1e-13,
                            events=ev_gain)
            x = sol.y_events[0][-1] if sol.status == 1 else sol.y[:, -1]
            xh = k * float(c @ x)
        t_new = float(sol.t_events[0][-1]) if sol.status == 1 else float(sol.t[-1])
        zero += int(t_new == t)
        t = t_new
        if sol.status != 1:
            break
        e = float(c @ x)
        edot = float(c @ (A @ x + b * xh))
        mode = Mode(int(higs.classify(e, xh, edot, rtol=1e-9)))
        if mode is Mode.OUTSIDE:
            mode = Mode.GAIN
    return {"iterations": it, "t_reached": t, "zero_length": zero}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--naive-iterations", type=int, default=2000)
    ap.add_argument("--long-only", action="store_true",
                    help="only the long-horizon ratio and the two-axis bank")
    args = ap.parse_args()
    if args.long_only:
        long_horizons()
        return

    plant = nicert.examples.mems_nanopositioner()
    cert = nicert.certify(plant)
    higs = HIGS(K_H, OMEGA_H)

    # warm-up (imports, caches)
    nicert.simulate(plant, higs, X0, 0.001, certificate=cert)
    open_loop(plant)

    w_h, c_h, traj = timed(lambda: nicert.simulate(plant, higs, X0, T_FINAL,
                                                   certificate=cert), args.reps)
    w_b, c_b, base = timed(lambda: open_loop(plant), args.reps)
    assert isinstance(traj, nicert.Trajectory)
    sc = traj.check_storage()
    W = np.asarray(traj.W)
    pos = W > 0
    slope = float(np.polyfit(traj.t[pos], np.log(W[pos]), 1)[0])
    sigma = float(-np.max(np.linalg.eigvals(plant.A).real))  # open-loop decay rate
    print(f"MEMS example, k_h = {K_H}, omega_h = {OMEGA_H:g} rad/s, x0 = {X0.tolist()}, "
          f"t_final = {T_FINAL * 1e3:g} ms, DOP853 rtol = {RTOL:g}, {args.reps} repetitions")
    print(f"  status                {traj.status} ({traj.message})")
    print(f"  switches              {traj.n_switches} ({traj.n_zero_length} of zero length), "
          f"gain mode {100 * traj.mode_fraction():.1f} % of the time")
    print(f"  W(0), W(t_final)      {sc.W0:.6g}, {sc.W_final:.4g}  "
          f"(ratio {sc.W_final / sc.W0:.3g})")
    print(f"  largest W increase    {sc.max_increase_rel:.3g} x W(0) between samples "
          f"({'non-increasing' if sc.nonincreasing else 'INCREASED'} at 1e-9)")
    print(f"  decay                 |x(t_f)|/|x0| = "
          f"{np.linalg.norm(traj.x[-1]) / np.linalg.norm(X0):.3g}; log W slope "
          f"{slope:.5g} 1/s (amplitude time constant {2e3 / -slope:.4g} ms; plant alone "
          f"{1e3 / sigma:.4g} ms)")
    print(f"  sector violation      {traj.sector_violation():.3g}; largest x_h jump "
          f"{traj.xh_jump():.3g} (relative to the signal scale)")
    print(f"  work                  hybrid {traj.nfev} closed-form steps, baseline "
          f"{base.nfev} rhs evaluations")  # type: ignore[attr-defined]
    print(f"  time, median wall     hybrid {w_h * 1e3:.1f} ms, baseline {w_b * 1e3:.1f} ms, "
          f"ratio {w_h / w_b:.1f}")
    print(f"  time, median CPU      hybrid {c_h * 1e3:.1f} ms, baseline {c_b * 1e3:.1f} ms, "
          f"ratio {c_h / c_b:.1f}")

    t0 = time.perf_counter()
    nv = naive_loop(plant, higs, args.naive_iterations)
    t_nv = time.perf_counter() - t0
    print(f"naive event loop (no directions, restart on the surface), bounded at "
          f"{args.naive_iterations} restarts: reached t = {nv['t_reached'] * 1e3:.4f} ms of "
          f"{T_FINAL * 1e3:g} ms after {nv['iterations']} restarts, {nv['zero_length']} of "
          f"them zero-length ({t_nv:.2f} s)")

    print("describing function: equation (5) vs first harmonic of the simulated HIGS "
          "(sin input, 3 periods, closed-form flow)")
    print("  element            w/w_h   f (Hz)     |D| eq.(5)   |D| sim      "
          "phase eq.(5)  phase sim    rel. error")
    ratios = np.array([0.01, 0.1, 0.3, 1.0, 3.0, 10.0, 100.0])
    worst = 0.0
    for label, h in (("Fig. 2 (1, 600 pi)", HIGS(1.0, 600 * math.pi)), ("MEMS", higs)):
        w = ratios * h.omega_h
        t0 = time.perf_counter()
        Dn = describing_function_numerical(h, w)
        t_df = time.perf_counter() - t0
        Df = describing_function(h, w)
        for r, wi, a, b in zip(ratios, w, Dn, Df, strict=True):
            err = abs(a - b) / abs(b)
            worst = max(worst, err)
            print(f"  {label:<18} {r:6g} {wi / (2 * math.pi):10.4g}  {abs(b):11.8f}  "
                  f"{abs(a):11.8f}  {np.degrees(np.angle(b)):11.5f}  "
                  f"{np.degrees(np.angle(a)):11.5f}  {err:10.2e}")
        print(f"  ({label}: {len(w)} frequencies simulated in {t_df:.2f} s)")
    print(f"  largest relative error {worst:.2e}")
    hi = complex(describing_function(higs, 1e6 * higs.omega_h))
    lo = abs(complex(describing_function(higs, 1e-6 * higs.omega_h)))
    print(f"limits from the code: |D(w_h 1e-6)| = {lo:.7g}"
          f" (k_h = {higs.k_h}); |D| w/w_h at w = 1e6 w_h: {abs(hi) * 1e6:.5f}, phase "
          f"{math.degrees(math.atan2(hi.imag, hi.real)):.3f} deg")
    long_horizons()


def long_horizons() -> None:
    """MEMS 0.3 s vs 3 s (the cost must follow the work), and the two-axis bank."""
    plant = nicert.examples.mems_nanopositioner()
    cert = nicert.certify(plant)
    higs = HIGS(K_H, OMEGA_H)
    rows = {}
    for tf in (0.3, 3.0):
        w, c, tr = timed(lambda tf=tf: nicert.simulate(plant, higs, X0, tf, certificate=cert), 1)
        assert isinstance(tr, nicert.Trajectory)
        sc = tr.check_storage()
        rows[tf] = (w, c, tr)
        print(f"MEMS t_final = {tf:g} s: {tr.status} at t = {tr.t_converged!r} s, "
              f"{tr.n_switches} switches, {tr.nfev} steps, W non-increasing "
              f"{sc.nonincreasing} (largest rel. increase {sc.max_increase_rel:.3g}); "
              f"wall {w:.2f} s, CPU {c:.2f} s")
    print(f"  ratio 3 s / 0.3 s: wall {rows[3.0][0] / rows[0.3][0]:.2f}, CPU "
          f"{rows[3.0][1] / rows[0.3][1]:.2f} (required <= 2)")
    stage = nicert.examples.two_axis_stage()
    scert = nicert.certify(stage)
    bank = HIGS([40.0, 35.0], [5.0e5, 4.0e5])
    adm = nicert.admissible_gains(stage, bank.gains)
    x0 = np.array([0.01, -0.005, 0, 0, 0, 0])
    w, c, tr = timed(lambda: nicert.simulate(stage, bank, x0, 0.03, certificate=scert), 1)
    assert isinstance(tr, nicert.Trajectory)
    sc = tr.check_storage()
    W = np.asarray(tr.W)
    slope = float(np.polyfit(tr.t, np.log(W), 1)[0])
    print(f"two-axis stage, k = {bank.gains.tolist()}, omega_h = {bank.omegas.tolist()}: "
          f"lambda_max = {adm.lambda_max:.6g}, margin {adm.margin:.4g}, scale_sup "
          f"{adm.scale_sup:.4g}; equal-gain sup {nicert.admissible_kh(stage):.5g}")
    print(f"  30 ms: {tr.status}, switches {tr.n_switches} "
          f"({[int(tr.switches_of(i).size) for i in range(2)]} per channel), "
          f"W {sc.W0:.4g} -> {sc.W_final:.4g} (ratio {sc.W_final / sc.W0:.3g}, log-slope "
          f"{slope:.4g} 1/s), largest rel. increase {sc.max_increase_rel:.3g}, "
          f"wall {w:.2f} s")


if __name__ == "__main__":
    main()
