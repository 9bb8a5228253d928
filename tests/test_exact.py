"""The closed-form flow of a mode (nicert.higs.exact) against high-precision and solve_ivp."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

import nicert
from nicert import HIGS, SimStatus, simulate
from nicert.higs.exact import DEGREE, THETA, ExactSolution, advance, exact_flow
from nicert.higs.simulation import _Loop

_EPS = float(np.finfo(float).eps)
MEMS_HIGS = HIGS(0.4939, 1.1705e4)
MEMS_X0 = np.array([0.003, 0.024])


def _expm_mp(M: np.ndarray, t: float, z: np.ndarray) -> np.ndarray:
    """``expm(M t) z`` at 40 digits on the exact float entries (the oracle)."""
    with mpmath.workdps(40):
        E = mpmath.expm(mpmath.matrix(M.tolist()) * mpmath.mpf(t))
        v = E * mpmath.matrix(z.tolist())
        return np.array([float(v[i]) for i in range(len(z))])


def _flows() -> dict[str, np.ndarray]:
    loop = _Loop(nicert.examples.mems_nanopositioner(), MEMS_HIGS, None)
    rng = np.random.default_rng(7)
    D = np.diag(np.logspace(-4, 4, 3))  # badly scaled coordinates of a damped oscillator
    osc = np.array([[-0.05, 1.0, 0.0], [-1.0, -0.05, 0.3], [0.0, 0.0, -0.5]])
    return {
        "mems-integrator": loop.flow((1,)).M,
        "mems-gain": loop.flow((2,)).M,
        "badly-scaled": D @ osc @ np.linalg.inv(D),
        "jordan": np.array([[-2.0, 1.0, 0.0], [0.0, -2.0, 1.0], [0.0, 0.0, -2.0]]),
        "random": rng.standard_normal((4, 4)),
        "zero": np.zeros((2, 2)),
    }


FLOWS = _flows()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_series_is_exact_at_the_largest_step(sign):
    """|h M| = THETA exactly (M diagonal, already balanced): expm to rounding, not to the
    truncation of a too short series (degree 5 would be 3e-7 off)."""
    M = np.diag([sign * 4.0, -sign * 0.5])
    fl = exact_flow(M, 1.0)
    assert fl.h == THETA / 4.0 and DEGREE >= 10
    phi = fl.powers[0]
    want = np.array([math.exp(sign * THETA), math.exp(-sign * THETA / 8)])
    np.testing.assert_allclose(np.diag(phi), want, rtol=4 * _EPS)
    assert phi[0, 1] == 0.0 and phi[1, 0] == 0.0


@pytest.mark.parametrize("name", sorted(FLOWS))
def test_dense_solution_equals_expm_to_rounding(name):
    """States at step ends and inside steps against mpmath's expm, in balanced units."""
    from scipy.linalg import matrix_balance

    M = FLOWS[name]
    N = M.shape[0]
    _, T = matrix_balance(M, permute=False)
    scale = np.diag(T)
    fl = exact_flow(M, 1.0)
    z0 = np.linspace(1.0, -0.5, N) * scale  # of unit size in the balanced coordinates
    steps = 70  # more than two blocks
    t_end = steps * fl.h if math.isfinite(fl.h) else 1.0
    # the step states as advance() builds them (no event: runs to t_end)
    t1, z1, i_ev, sol, _work = advance(fl, 0.0, z0, t_end, [])
    assert i_ev == -1 and t1 == t_end and isinstance(sol, ExactSolution)
    ts = np.concatenate([np.linspace(0.0, t_end, 37), [fl.h * 0.5, fl.h * 33.25]])
    ts = ts[ts <= t_end]
    got = sol(ts)
    ref = np.array([_expm_mp(M, float(ti), z0) for ti in ts]).T
    # error in balanced units, relative to the largest balanced entry along the way
    err = np.abs(got - ref) / scale[:, None]
    size = np.max(np.abs(ref) / scale[:, None])
    assert float(np.max(err)) <= 1e3 * _EPS * size, name
    np.testing.assert_allclose(z1, ref[:, np.argmax(ts)], rtol=0,
                               atol=1e3 * _EPS * size * float(np.max(scale)))
    assert np.array_equal(sol(0.0), z0)


def test_event_is_located_to_four_eps_on_the_exact_solution():
    """z = (sin w t, cos w t): the event z_0 falls through 0 at t = pi / w."""
    w = 2 * math.pi * 3.7e3
    M = np.array([[0.0, w], [-w, 0.0]])
    fl = exact_flow(M, 1.0)
    t0 = 1e-3 * math.pi / w
    z0 = np.array([math.sin(w * t0), math.cos(w * t0)])

    def down(t, z):
        return z[..., 0]

    t_ev, z_ev, i_ev, _sol, _ = advance(fl, t0, z0, 1.0, [down])
    assert i_ev == 0
    exact = math.pi / w
    assert abs(t_ev - exact) <= 8 * _EPS * exact + 2 * _EPS  # rounding of z0 itself
    assert abs(z_ev[0]) <= 1e-14 and z_ev[1] == pytest.approx(-1.0, abs=1e-13)
    # the rising crossing at 0 is not an event of direction -1; the falling one at pi is
    t2, _, i2, _, _ = advance(fl, exact + t0, -z0, 1.0, [lambda t, z: -z[..., 0]])
    assert i2 == 0 and t2 == pytest.approx(2 * math.pi / w, rel=1e-13)


def test_first_of_several_events_wins():
    M = np.array([[0.0, 1.0], [-1.0, 0.0]])
    fl = exact_flow(M, 1.0)
    z0 = np.array([0.0, 1.0])  # (sin t, cos t)
    evs = [lambda t, z: z[..., 1] + 0.5, lambda t, z: z[..., 1]]  # cos t = -1/2 after cos = 0
    t_ev, _, i_ev, _, _ = advance(fl, 0.0, z0, 10.0, evs)
    assert i_ev == 1 and t_ev == pytest.approx(math.pi / 2, rel=1e-14)


def _switch_error(a, b) -> float:
    assert a.n_switches == b.n_switches
    np.testing.assert_array_equal(a.switch_modes, b.switch_modes)
    return float(np.max(np.abs(a.switch_times - b.switch_times) / b.switch_times))


def test_mems_loop_in_closed_form_equals_solve_ivp_at_tight_tolerance():
    """The same loop through solve_ivp (a zero callable disturbance forces it): solve_ivp's
    switch times and states converge to the closed form's as its rtol goes down."""
    mems = nicert.examples.mems_nanopositioner()
    tf = 0.008
    exact = simulate(mems, MEMS_HIGS, MEMS_X0, tf, storage=False, n_samples=401)
    runs = {rt: simulate(mems, MEMS_HIGS, MEMS_X0, tf, storage=False, n_samples=401,
                         rtol=rt, disturbance=lambda t: 0.0) for rt in (1e-10, 1e-13)}
    assert exact.status is SimStatus.COMPLETED and exact.n_switches > 60
    err = {rt: _switch_error(exact, tr) for rt, tr in runs.items()}
    assert err[1e-13] <= 1e-11 and err[1e-13] <= 1e-2 * err[1e-10], err
    ivp = runs[1e-13]
    grid = np.linspace(0.0, tf, 401)
    a = np.isin(exact.t, grid) & np.concatenate([[True], np.diff(exact.t) > 0])
    b = np.isin(ivp.t, grid) & np.concatenate([[True], np.diff(ivp.t) > 0])
    assert a.sum() == b.sum() == grid.size
    np.testing.assert_allclose(exact.x[a], ivp.x[b], rtol=0,
                               atol=1e-11 * float(np.max(np.abs(ivp.x))))
    np.testing.assert_allclose(exact.xh[a], ivp.xh[b], rtol=0,
                               atol=1e-11 * float(np.max(np.abs(ivp.xh))))


def test_bank_in_closed_form_equals_solve_ivp_at_tight_tolerance():
    """The two-axis stage with a HIGS bank (4 mode combinations), 1 ms, solve_ivp rtol 1e-13."""
    stage = nicert.examples.two_axis_stage()
    bank = HIGS([40.0, 35.0], [5.0e5, 4.0e5])
    x0 = np.array([0.01, -0.005, 0, 0, 0, 0])
    exact = simulate(stage, bank, x0, 1e-3, storage=False, n_samples=201)
    ivp = simulate(stage, bank, x0, 1e-3, storage=False, n_samples=201, rtol=1e-13,
                   disturbance=lambda t: 0.0)
    assert exact.status is ivp.status is SimStatus.COMPLETED
    assert exact.n_switches > 20
    np.testing.assert_array_equal(exact.switch_channels, ivp.switch_channels)
    assert _switch_error(exact, ivp) <= 1e-11
    np.testing.assert_allclose(exact.x[-1], ivp.x[-1], rtol=0,
                               atol=1e-10 * float(np.max(np.abs(ivp.x))))
