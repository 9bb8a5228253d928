"""Event-exact simulation of plant + HIGS: reference cases, the MEMS example, W, bad input."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import nicert
from nicert import (
    HIGS,
    Mode,
    NICertificate,
    Plant,
    SimStatus,
    Status,
    check_lemma,
    simulate,
    step_metrics,
    step_responses,
)
from nicert.errors import (
    DimensionError,
    FeedthroughError,
    NonFiniteError,
    ParameterError,
)

MEMS_HIGS = HIGS(0.4939, 1.1705e4)
MEMS_X0 = np.array([0.003, 0.024])


@pytest.fixture(scope="module")
def mems():
    return nicert.examples.mems_nanopositioner()


@pytest.fixture(scope="module")
def mems_cert(mems):
    cert = nicert.certify(mems)
    assert cert.status is Status.NI
    assert cert.verify().passed  # re-check independently of the solver
    return cert


@pytest.fixture(scope="module")
def mems_traj(mems, mems_cert):
    return simulate(mems, MEMS_HIGS, MEMS_X0, 0.03, certificate=mems_cert)


def hand_cert_mems(plant: Plant) -> NICertificate:
    """Y for the MEMS realization by hand: diagonal Y solving B + A Y C^T = 0, AY + YA^T <= 0.

    With C = [0, c2] and Y = diag(y1, y2): A Y C^T = c2 y2 A[:, 1] = -B gives y2, and the
    off-diagonal of A Y + Y A^T vanishes for y1 = -A[0, 1] y2 / A[1, 0], leaving
    diag(2 A[0, 0] y1, 0) <= 0.
    """
    A, B, C = plant.A, plant.B, plant.C
    y2 = -np.linalg.solve(A, B)[1, 0] / C[0, 1]
    y1 = -A[0, 1] * y2 / A[1, 0]
    Y = np.diag([y1, y2])
    assert check_lemma(plant, Y).report.passed
    return NICertificate(status=Status.NI, plant=plant, Y=Y)


def oscillator(omega: float) -> Plant:
    """An exosystem with output e = sin(omega t) from x0 = [0, 1] (no input: B = 0)."""
    return Plant(np.array([[0.0, omega], [-omega, 0.0]]), np.zeros((2, 1)),
                 np.array([[1.0, 0.0]]), name="sine")


def lag(a: float, g: float) -> Plant:
    return Plant([[-a]], [[g]], [[1.0]], name="lag")


def lag_cert(p: Plant) -> NICertificate:
    Y = np.array([[p.B[0, 0] / -p.A[0, 0]]])  # B + A Y C^T = g - a Y = 0
    assert check_lemma(p, Y).report.passed
    return NICertificate(status=Status.NI, plant=p, Y=Y)


# ----------------------------------------------------------------------------- reference cases
@pytest.mark.parametrize("ratio", [0.2, 1.0, 8.0])
def test_sinusoidal_input_against_closed_form(ratio):
    """e = sin(w t): integrator u = (w_h/w)(1 - cos) until theta = gamma, then gain to pi."""
    h = HIGS(1.0, 600 * math.pi)
    w = ratio * h.omega_h
    T = 2 * math.pi / w
    traj = simulate(oscillator(w), h, [0.0, 1.0], 2 * T, storage=False, n_samples=4001,
                    rtol=1e-11)
    assert traj.completed
    assert traj.n_zero_length == 0
    gamma = float(h.switching_angle(w))
    expected = []
    for k in range(4):
        expected += [(k * math.pi + gamma) / w, (k + 1) * math.pi / w]
    expected = expected[:-1]  # the last zero crossing is t_final itself
    assert traj.n_switches == len(expected)
    np.testing.assert_allclose(traj.switch_times, expected, rtol=0, atol=1e-9 * T)
    assert traj.switch_modes.tolist() == [2, 1] * 3 + [2]
    theta = (w * traj.t) % math.pi
    sgn = np.where((w * traj.t) % (2 * math.pi) < math.pi, 1.0, -1.0)
    u_ref = np.where(theta <= gamma, sgn * h.omega_h / w * (1 - np.cos(theta)),
                     h.k_h * np.sin(w * traj.t))
    assert np.max(np.abs(traj.u[:, 0] - u_ref)) <= 1e-8 * np.max(np.abs(u_ref))
    assert traj.sector_violation() <= 1e-12


def test_pure_gain_mode_segment_against_closed_form():
    """Lag g/(s+a) started on the line u = k_h e with a > k_h g: gain mode forever."""
    a, g = 3.0, 2.0
    p = lag(a, g)
    h = HIGS(0.5, 10.0)  # k_h g = 1 < a
    traj = simulate(p, h, [1.0], 2.0, xh0=h.k_h * 1.0, certificate=lag_cert(p))
    assert traj.completed and traj.n_switches == 0
    assert np.all(traj.mode == Mode.GAIN)
    x_ref = np.exp(-(a - h.k_h * g) * traj.t)
    np.testing.assert_allclose(traj.x[:, 0], x_ref, rtol=1e-8)
    np.testing.assert_array_equal(traj.u, h.k_h * traj.e)
    assert traj.u.shape == (traj.t.size, 1)
    assert traj.check_storage().nonincreasing


def test_pure_integrator_segment_against_closed_form():
    """Lag from x = 1, x_h = 0: linear integrator flow until u = k_h e, located exactly."""
    a, g = 1.0, 1.0
    p = lag(a, g)
    h = HIGS(0.5, 2.0)
    M = np.array([[-a, g], [h.omega_h, 0.0]])
    z0 = np.array([1.0, 0.0])

    def z(t: float) -> np.ndarray:
        return sla.expm(M * t) @ z0

    t_sw = brentq(lambda t: h.k_h * z(t)[0] - z(t)[1], 1e-6, 5.0, xtol=1e-15, rtol=1e-15)
    traj = simulate(p, h, [1.0], 1.5 * t_sw, certificate=lag_cert(p))
    assert traj.completed
    assert traj.switch_modes[0] == Mode.GAIN
    assert traj.switch_times[0] == pytest.approx(t_sw, rel=1e-10)
    seg = np.nonzero(traj.t <= traj.switch_times[0])[0]
    assert np.all(traj.mode[seg][:-1, 0] == Mode.INTEGRATOR)
    check = seg[:: max(1, seg.size // 60)]
    Z = np.array([z(t) for t in traj.t[check]])
    np.testing.assert_allclose(traj.x[check, 0], Z[:, 0], rtol=1e-8)
    np.testing.assert_allclose(traj.xh[check, 0], Z[:, 1], rtol=1e-8, atol=1e-12)
    assert traj.check_storage().nonincreasing


# ----------------------------------------------------------------------------- the MEMS example
def test_mems_storage_never_increases(mems_traj):
    sc = mems_traj.check_storage(tol=1e-9)
    assert mems_traj.completed
    assert mems_traj.certified and sc.positive_definite
    assert sc.nonincreasing and sc.max_increase_rel <= 1e-9
    assert mems_traj.W[0] == sc.W0


def test_mems_state_converges(mems_traj):
    sc = mems_traj.check_storage()
    assert sc.W_final / sc.W0 <= 1e-20  # measured: 2.8e-35
    assert np.linalg.norm(mems_traj.x[-1]) / np.linalg.norm(MEMS_X0) <= 1e-10
    # W at the end of each millisecond: strictly decreasing until the state reaches the
    # converge floor (1e-14 |z(0)|), then 0 (the equilibrium)
    assert mems_traj.status is SimStatus.CONVERGED, mems_traj.message
    tc = mems_traj.t_converged
    ms = np.arange(0, 31) * 1e-3
    W_ms = np.interp(ms, mems_traj.t, mems_traj.W)
    assert np.all(np.diff(W_ms[ms < tc]) < 0)
    assert np.all(W_ms[ms > tc] == 0)


def test_mems_sector_and_continuity(mems_traj):
    assert mems_traj.sector_violation() <= 1e-9
    assert mems_traj.xh_jump() <= 1e-9
    assert mems_traj.n_zero_length == 0
    modes = mems_traj.switch_modes.tolist()
    assert modes[0] == Mode.GAIN  # starts in the integrator from u = 0
    assert all(m1 != m2 for m1, m2 in itertools.pairwise(modes))
    assert mems_traj.n_switches > 100  # it oscillates through the whole horizon


def test_mems_switches_sit_on_the_surfaces(mems, mems_traj):
    """At each switch: int->gain on u = k_h e; gain->int where omega_h e^2 = k_h e edot."""
    h = MEMS_HIGS
    same = np.nonzero(np.diff(mems_traj.t) == 0.0)[0]
    scale = mems_traj.signal_scale()
    for i in same:
        x, u, e = mems_traj.x[i], float(mems_traj.u[i, 0]), float(mems_traj.e[i, 0])
        if mems_traj.mode[i + 1, 0] == Mode.GAIN:
            assert abs(u - h.k_h * e) <= 1e-12 * scale
        else:
            # g = e (omega_h e - k_h edot) = 0: a zero of e or of the second factor
            edot = float(mems.C[0] @ (mems.A @ x + mems.B[:, 0] * u))
            e_scale = scale / h.k_h
            factor = abs(h.omega_h * e - h.k_h * edot) / (h.omega_h * abs(e) + h.k_h * abs(edot))
            assert abs(e) <= 1e-12 * e_scale or factor <= 1e-9


def test_mems_hand_certificate_gives_the_same_W(mems, mems_traj):
    """The Y computed by hand and the one of certify() give the same W along the run."""
    hand = hand_cert_mems(mems)
    W_hand = nicert.storage_matrix(hand, MEMS_HIGS.k_h).W(mems_traj.x, mems_traj.xh)
    np.testing.assert_allclose(W_hand, mems_traj.W, rtol=1e-9, atol=1e-12 * mems_traj.W[0])
    traj = simulate(mems, MEMS_HIGS, MEMS_X0, 0.003, certificate=hand)
    assert traj.certified and traj.check_storage().nonincreasing


def test_simulator_never_certifies_on_its_own(mems, mems_cert, monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("simulate() must not call certify()")

    import sys

    monkeypatch.setattr(nicert, "certify", boom)
    monkeypatch.setattr(sys.modules["nicert.ni.pipeline"], "certify", boom)
    traj = simulate(mems, MEMS_HIGS, MEMS_X0, 0.001)
    assert traj.W is None and not traj.certified
    assert "no certificate given" in traj.certificate_note
    traj = simulate(mems, MEMS_HIGS, MEMS_X0, 0.001, certificate=mems_cert)
    assert traj.W is not None and traj.certified
    assert "Theorem 2" in traj.certificate_note


def test_Y_instead_of_a_certificate(mems, mems_cert):
    traj = simulate(mems, MEMS_HIGS, MEMS_X0, 0.002, Y=mems_cert.Y)
    ref = simulate(mems, MEMS_HIGS, MEMS_X0, 0.002, certificate=mems_cert)
    assert traj.certified and "Y given and checked" in traj.certificate_note
    np.testing.assert_array_equal(traj.W, ref.W)
    with pytest.raises(ParameterError, match="'Y'"):  # -Y fails the NI lemma
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.002, Y=-mems_cert.Y)
    with pytest.raises(DimensionError, match="'Y'"):
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.002, Y=np.eye(3))
    with pytest.raises(ParameterError, match="not both"):
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.002, Y=mems_cert.Y, certificate=mems_cert)


def test_plant_without_certificate_has_no_W():
    unstable = Plant([[1.0]], [[1.0]], [[1.0]])  # a pole in the right half plane: not NI
    traj = simulate(unstable, HIGS(0.5, 1.0), [1.0], 1.0, certificate=nicert.certify(unstable))
    assert traj.completed and traj.W is None and not traj.certified
    assert "not_ni" in traj.certificate_note
    with pytest.raises(ParameterError):
        traj.check_storage()


# ----------------------------------------------------------------------------- corners, guards
def test_start_on_the_corner_does_not_chatter(mems, mems_cert):
    """x0 with e = C x0 = 0 and x_h = 0: the restart point of the known trap."""
    traj = simulate(mems, MEMS_HIGS, [0.003, 0.0], 0.01, certificate=mems_cert)
    assert traj.completed
    assert traj.n_zero_length == 0
    assert traj.mode[0, 0] == Mode.INTEGRATOR
    assert traj.check_storage().nonincreasing
    assert traj.n_switches < 400


def test_state_at_rest_stays_at_rest(mems, mems_cert):
    traj = simulate(mems, MEMS_HIGS, [0.0, 0.0], 0.01, certificate=mems_cert)
    assert traj.completed and traj.n_switches == 0
    assert np.all(traj.x == 0) and np.all(traj.W == 0)
    assert traj.check_storage().nonincreasing


def test_start_in_gain_mode(mems, mems_cert):
    e0 = float(mems.C[0] @ [0.0, 0.024])  # edot(0) = C A x0 = 0: omega_h e^2 > 0 -> F2
    traj = simulate(mems, MEMS_HIGS, [0.0, 0.024], 0.002, xh0=MEMS_HIGS.k_h * e0,
                    certificate=mems_cert)
    assert traj.mode[0, 0] == Mode.GAIN
    assert traj.check_storage().nonincreasing


def test_max_switches_bounds_the_loop(mems, mems_cert):
    traj = simulate(mems, MEMS_HIGS, MEMS_X0, 0.03, certificate=mems_cert, max_switches=5)
    assert traj.status is SimStatus.MAX_SWITCHES
    assert traj.n_switches == 5 and traj.t[-1] < 0.03
    assert "max_switches" in traj.message


def test_accumulation_guard_reports_zeno(mems, mems_cert):
    # every window of 3 events counts as an accumulation: the guard must stop and say so
    traj = simulate(mems, MEMS_HIGS, MEMS_X0, 0.03, certificate=mems_cert, zeno_count=3,
                    zeno_window=0.03)
    assert traj.status is SimStatus.ZENO
    assert not traj.completed
    assert "Zeno" in traj.message
    assert traj.t[-1] < 0.03


def test_gain_outside_admissible_range_is_simulated_but_not_certified(mems, mems_cert):
    traj = simulate(mems, HIGS(1.2, 1.1705e4), MEMS_X0, 0.003, certificate=mems_cert)
    assert traj.completed
    assert not traj.certified
    assert "no certificate covers" in traj.certificate_note
    sc = traj.check_storage()
    assert not sc.positive_definite
    # the loop diverges (k_h G(0) > 1), yet dW/dt <= 0 still holds: W -> -inf
    assert np.linalg.norm(traj.x[-1]) > 1e3 * np.linalg.norm(MEMS_X0)
    assert sc.nonincreasing and sc.W_final < 0


# ----------------------------------------------------------------------------- disturbance
def test_step_disturbance_reaches_gain_mode_equilibrium(mems, mems_cert):
    cmp = step_responses(mems, MEMS_HIGS, 0.03)
    g0 = float(mems.dc_gain()[0, 0])
    assert cmp.metrics_open.final_value == pytest.approx(g0)
    assert cmp.metrics_closed.final_value == pytest.approx(g0 / (1 - MEMS_HIGS.k_h * g0))
    assert cmp.final_error_closed <= 1e-3
    assert cmp.closed.completed and cmp.closed.sector_violation() <= 1e-9
    # open loop is a pure second-order lag: overshoot exp(-pi zeta / sqrt(1 - zeta^2))
    lam = np.linalg.eigvals(mems.A)[0]
    zeta = -lam.real / abs(lam)
    os_ref = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert cmp.metrics_open.overshoot == pytest.approx(os_ref, rel=1e-4)
    assert cmp.metrics_open.settled and cmp.metrics_closed.settled
    assert cmp.metrics_closed.overshoot < cmp.metrics_open.overshoot


def test_callable_disturbance(mems, mems_cert):
    traj = simulate(mems, MEMS_HIGS, [0.0, 0.0], 0.002,
                    disturbance=lambda t: math.sin(2 * math.pi * 1e3 * t), storage=False)
    assert traj.completed and traj.W is None
    assert traj.d[0] == 0.0 and np.max(np.abs(traj.d)) == pytest.approx(1.0, rel=1e-3)
    assert traj.sector_violation() <= 1e-9
    with pytest.raises(ParameterError):
        traj.check_storage()


def test_step_metrics_of_an_exact_second_order_response():
    s, wd = 2.0, 20.0
    t = np.linspace(0, 5, 200001)
    y = 1 - np.exp(-s * t) * (np.cos(wd * t) + s / wd * np.sin(wd * t))
    m = step_metrics(t, y, final_value=1.0)
    assert m.overshoot == pytest.approx(100 * math.exp(-s * math.pi / wd), rel=1e-6)
    assert m.peak_time == pytest.approx(math.pi / wd, abs=1e-4)
    assert m.settled
    after = t >= m.settling_time + 1e-6
    assert np.all(np.abs(y[after] - 1) <= 0.02)
    before = (t < m.settling_time) & (t > m.settling_time - 0.05)
    assert np.any(np.abs(y[before] - 1) > 0.02)
    m2 = step_metrics(t[:1000], y[:1000], final_value=1.0)
    assert not m2.settled and math.isnan(m2.settling_time)
    with pytest.raises(ParameterError):
        step_metrics(t, y, final_value=0.0)
    with pytest.raises(DimensionError):
        step_metrics(t[:3], y[:4])


# ----------------------------------------------------------------------------- bad input
def test_bad_input_raises_named_errors(mems, mems_cert):
    mimo = Plant(np.diag([-1.0, -2.0]), np.eye(2), np.eye(2))
    with pytest.raises(DimensionError, match="higs"):  # one channel for two inputs
        simulate(mimo, MEMS_HIGS, [1.0, 1.0], 1.0)
    with pytest.raises(FeedthroughError):
        simulate(Plant([[-1.0]], [[1.0]], [[1.0]], [[0.5]]), MEMS_HIGS, [1.0], 1.0)
    with pytest.raises(NonFiniteError):
        simulate(mems, MEMS_HIGS, [math.nan, 0.0], 0.01, certificate=mems_cert)
    with pytest.raises(DimensionError):
        simulate(mems, MEMS_HIGS, [0.1, 0.2, 0.3], 0.01, certificate=mems_cert)
    for tf in (0.0, -1.0):
        with pytest.raises(ParameterError):
            simulate(mems, MEMS_HIGS, MEMS_X0, tf, certificate=mems_cert)
    with pytest.raises(NonFiniteError):
        simulate(mems, MEMS_HIGS, MEMS_X0, math.inf, certificate=mems_cert)
    with pytest.raises(ParameterError):  # u = -1 with e > 0 is outside the sector
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.01, xh0=-1.0, certificate=mems_cert)
    with pytest.raises(ParameterError):
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.01, certificate=lag_cert(lag(1.0, 1.0)))
    with pytest.raises(ParameterError):
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.01, disturbance="step")  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        simulate(mems, (0.5, 1.0), MEMS_X0, 0.01)  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.01, n_samples=1)
    for kw in ({"rtol": "1e-10"}, {"rtol": 1.0}, {"atol": "x"}, {"atol": -1.0},
               {"max_step": "x"}, {"max_step": 0.0}, {"method": "Euler"},
               {"zeno_window": -1.0}, {"zeno_window": math.nan}, {"max_switches": True},
               {"zeno_count": 1}, {"n_samples": 2.5}):
        name = next(iter(kw))
        with pytest.raises(ParameterError, match=f"'{name}'"):
            simulate(mems, MEMS_HIGS, MEMS_X0, 0.01, **kw)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="'disturbance'"):  # wrong shape later on
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.001, disturbance=lambda t: 0.0 if t == 0 else [1, 2])
    with pytest.raises(NonFiniteError, match="'disturbance'"):
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.001,
                 disturbance=lambda t: 0.0 if t == 0 else math.nan)
    # every one of them is also a ValueError
    with pytest.raises(ValueError):
        simulate(mems, MEMS_HIGS, MEMS_X0, -1.0)


# ----------------------------------------------------------------------------- property tests
def ni_mode_sum(omegas, zetas, gains, T):
    """sum_i k_i / (s^2 + 2 zeta_i w_i s + w_i^2) in coordinates x' = T x, with its Y.

    Physical coordinates [q, dq/dt] per mode: A = [[0, 1], [-w^2, -2 zeta w]], B = [0, 1]^T,
    C = [k, 0] and Y = (1/k) diag(1/w^2, 1): A Y C^T = [0, -1]^T = -B and
    A Y + Y A^T = diag(0, -4 zeta w / k) <= 0. In new coordinates Y' = T Y T^T.
    """
    p = nicert.examples.mode_sum(list(omegas), list(zetas), list(gains))
    Y = sla.block_diag(*[np.diag([1 / w**2, 1.0]) / k for w, k in zip(omegas, gains,
                                                                        strict=True)])
    Ti = np.linalg.inv(T)
    plant = Plant(T @ p.A @ Ti, T @ p.B, p.C @ Ti, name="random-ni")
    return plant, T @ Y @ T.T


@st.composite
def ni_loops(draw):
    n_modes = draw(st.integers(1, 3))
    w1 = draw(st.floats(0.5, 2.0))
    omegas = [w1 * (1 + 0.7 * i) * draw(st.floats(1.0, 1.3)) for i in range(n_modes)]
    # damped modes only: an undamped mode in these random coordinates is on the imaginary
    # axis only to rounding, and the checker rightly refuses the known Y (its pole rule)
    zetas = [draw(st.floats(0.01, 0.3)) for _ in range(n_modes)]
    gains = [draw(st.floats(0.2, 2.0)) for _ in range(n_modes)]
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    n = 2 * n_modes
    Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    T = Q1 @ np.diag(np.logspace(0, 1, n)) @ Q2  # cond(T) = 10
    plant, Y = ni_mode_sum(omegas, zetas, gains, T)
    g0 = sum(k / w**2 for w, k in zip(omegas, gains, strict=True))
    k_h = draw(st.floats(0.05, 0.95)) / g0
    omega_h = draw(st.floats(0.05, 20.0)) * w1
    x0 = rng.standard_normal(n)
    return plant, Y, HIGS(k_h, omega_h), x0, 4 * math.pi / min(omegas)


@settings(max_examples=12, deadline=None)
@given(ni_loops())
def test_W_never_increases_on_random_ni_loops(loop):
    plant, Y, higs, x0, tf = loop
    assert check_lemma(plant, Y).report.passed
    cert = NICertificate(status=Status.NI, plant=plant, Y=Y)
    traj = simulate(plant, higs, x0, tf, certificate=cert, n_samples=1501)
    assert traj.completed, traj.message
    assert traj.certified
    sc = traj.check_storage(tol=1e-8)
    assert sc.nonincreasing, sc
    assert traj.sector_violation() <= 1e-9
    assert traj.xh_jump() <= 1e-9


# ----------------------------------------------------------------------------- long runs (issue 10)
@pytest.fixture(scope="module")
def mems_long(mems, mems_cert):
    """MEMS loop over 0.3 s and 3 s: the state falls below the float64 range of W(0)."""
    return {tf: simulate(mems, MEMS_HIGS, MEMS_X0, tf, certificate=mems_cert, n_samples=3001)
            for tf in (0.3, 3.0)}


@pytest.mark.parametrize("tf", [0.3, 3.0])
def test_long_mems_run_converges_instead_of_a_false_zeno(mems_long, tf):
    tr = mems_long[tf]
    assert tr.status is SimStatus.CONVERGED, tr.message
    assert tr.completed and tr.t_end == tf
    assert tr.t_converged is not None and tr.t_converged < 0.03
    assert "1e-14 |z(0)|" in tr.message and "non-increasing" in tr.message
    sc = tr.check_storage()
    assert sc.nonincreasing and sc.positive_definite
    # just before t_converged W / W(0) is at the floor (1e-14)^2, and after it the run is at
    # the equilibrium
    Wc = np.interp(tr.t_converged * (1 - 1e-12), tr.t, tr.W)
    assert Wc / sc.W0 <= 1.01e-28
    after = tr.t > tr.t_converged
    assert np.all(tr.x[after] == 0) and np.all(tr.xh[after] == 0)
    assert tr.n_zero_length == 0 and tr.sector_violation() <= 1e-9


def test_converge_floor_zero_runs_to_the_float64_range(mems, mems_cert):
    """converge_floor=0: the older rule (W below the float64 range of W(0)) still holds."""
    tr = simulate(mems, MEMS_HIGS, MEMS_X0, 0.3, certificate=mems_cert, converge_floor=0.0,
                  n_samples=301)
    assert tr.status is SimStatus.CONVERGED and "float64" in tr.message
    assert 0.03 < tr.t_converged < 0.3


def test_without_a_certificate_the_run_stops_at_the_floor(mems):
    """No W: the run stops when |z| reaches the floor and says that nothing covers the rest."""
    tr = simulate(mems, MEMS_HIGS, MEMS_X0, 0.3, n_samples=301)
    assert tr.status is SimStatus.CONVERGED, tr.message
    assert tr.t_end == tr.t_converged < 0.03
    assert "no certificate covers the loop" in tr.message
    z_end = np.concatenate([tr.x[-1], tr.xh[-1]])
    z0 = np.concatenate([MEMS_X0, [0.0]])
    assert np.linalg.norm(z_end) <= 1e-14 * np.linalg.norm(z0) * (1 + 1e-6)
    assert tr.t[-1] <= tr.t_end


@pytest.mark.parametrize("bad", [-1e-3, 1.0, float("nan"), "x"])
def test_converge_floor_is_checked(mems, bad):
    with pytest.raises(ParameterError, match="converge_floor"):
        simulate(mems, MEMS_HIGS, MEMS_X0, 0.01, converge_floor=bad)


def test_long_mems_cost_follows_the_work(mems_long):
    """3 s costs what 0.3 s costs: the same switches, and the solver work within 10 %."""
    a, b = mems_long[0.3], mems_long[3.0]
    assert a.t_converged == b.t_converged
    assert a.n_switches == b.n_switches
    assert b.nfev <= 1.1 * a.nfev


def test_scale_of_the_initial_state_does_not_matter(mems, mems_cert):
    """The loop is homogeneous: x0 * 1e-200 switches at the same instants (no underflow)."""
    ref = simulate(mems, MEMS_HIGS, MEMS_X0, 0.01, certificate=mems_cert)
    tiny = simulate(mems, MEMS_HIGS, MEMS_X0 * 1e-200, 0.01, certificate=mems_cert)
    assert tiny.status is SimStatus.COMPLETED, tiny.message
    np.testing.assert_allclose(tiny.switch_times, ref.switch_times, rtol=1e-12)
    np.testing.assert_allclose(tiny.x, ref.x * 1e-200, rtol=1e-9, atol=1e-12 * 1e-200 * 0.024)


def test_gain_outside_the_range_reports_divergence(mems, mems_cert):
    tr = simulate(mems, HIGS(2.0, 1.1705e4), MEMS_X0, 0.03, certificate=mems_cert)
    assert tr.status is SimStatus.DIVERGED and not tr.completed
    assert "grew" in tr.message
    assert tr.t_end < 0.03 and tr.t[-1] == tr.t_end
    assert tr.growth >= (1 - 1e-9) / np.finfo(float).eps
    assert not tr.certified


@pytest.mark.parametrize("omega_h", [1e300, 1e200, 1e30])
def test_huge_omega_h_is_a_named_error(mems, omega_h):
    with pytest.raises(ParameterError, match="omega_h"):
        simulate(mems, HIGS(0.4939, omega_h), MEMS_X0, 0.03)


def test_long_horizon_is_a_named_error(mems):
    with pytest.raises(ParameterError, match="t_final"):
        simulate(mems, MEMS_HIGS, MEMS_X0, 1e6)


def test_far_from_normal_flow_is_a_named_error_not_a_hang():
    """A defective A with |A| = 2e7 and both poles at -1: the spectrum allows t_final = 1e3 s,
    the closed-form step (|h B| <= 1/4 on the balanced flow) would take 8e10 steps."""
    x = 1e7
    p = Plant(np.array([[x - 1, x], [-x, -x - 1]]), np.array([[1.0], [0.0]]),
              np.array([[1.0, 0.0]]))
    with pytest.raises(ParameterError, match=r"'t_final'.*closed-form step"):
        simulate(p, HIGS(0.1, 1.0), [1.0, 0.0], 1e3)
    tr = simulate(p, HIGS(0.1, 1.0), [1.0, 0.0], 1e-4, storage=False, n_samples=11)
    assert tr.completed
