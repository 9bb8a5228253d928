"""The discrete HIGS: update rules, validation, and the [derived] step-advanced inequality."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nicert import DimensionError, DiscreteHIGS, DiscreteMode, NonFiniteError, ParameterError

EPS = float(np.finfo(float).eps)


def _step_slack(higs: DiscreteHIGS, e: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``e_{k+1}^T (u_{k+1} - u_k) - (V_h(x_{k+1}) - V_h(x_k))`` relative to its scale."""
    k = higs.gains
    dV = np.sum((X[1:] ** 2 - X[:-1] ** 2) / (2 * k), axis=1)
    supply = np.sum(e[1:] * (X[1:] - X[:-1]), axis=1)
    scale = np.sum((X[1:] ** 2 + X[:-1] ** 2) / k + np.abs(e[1:]) * (np.abs(X[1:])
                                                                     + np.abs(X[:-1])), axis=1)
    return (supply - dV) / np.where(scale > 0, scale, 1.0)


def _inputs(rng: np.random.Generator, N: int, m: int) -> np.ndarray:
    """Random inputs over six decades, with runs of one sign and slow sinusoids mixed in."""
    noise = rng.standard_normal((N, m)) * np.exp(rng.uniform(-7, 7, (N, m)))
    t = np.arange(N)[:, None]
    slow = np.sin(2 * np.pi * t / rng.uniform(5, 500, m)) * rng.uniform(0.1, 10, m)
    pick = rng.random((N, m)) < 0.5
    return np.where(pick, noise, slow)


@pytest.mark.parametrize("rule", ["bimodal", "trimodal"])
@pytest.mark.parametrize("seed", [0, 1])
def test_step_advanced_inequality(rule: str, seed: int) -> None:
    """[derived] V_h(x_{k+1}) - V_h(x_k) <= e_{k+1} (u_{k+1} - u_k), 1e5 random steps each."""
    rng = np.random.default_rng(seed)
    k_h = float(rng.uniform(0.1, 5.0))
    ts = 1e-4
    omega = float(rng.uniform(0.01, 1.0)) * k_h / ts  # 0 < omega ts <= k_h
    higs = DiscreteHIGS(k_h, omega, ts, rule=rule)
    N = 100_000
    e = _inputs(rng, N, 1)
    X, modes = higs.run(e)
    slack = _step_slack(higs, e, X)
    assert slack.min() >= -8 * EPS, slack.min()
    # every mode of the rule is exercised
    seen = set(np.unique(modes).tolist())
    want = {1, 2} if rule == "bimodal" else {1, 2, 3}
    assert seen == want


@pytest.mark.parametrize("rule", ["bimodal", "trimodal"])
def test_step_advanced_inequality_bank(rule: str) -> None:
    rng = np.random.default_rng(7)
    higs = DiscreteHIGS([0.5, 2.0, 1.0], [100.0, 5000.0, 9000.0], 1e-4, rule=rule)
    e = _inputs(rng, 50_000, 3)
    X, _ = higs.run(e)
    assert _step_slack(higs, e, X).min() >= -8 * EPS


def test_output_stays_in_the_sector() -> None:
    rng = np.random.default_rng(3)
    for rule in ("bimodal", "trimodal"):
        higs = DiscreteHIGS(0.8, 3000.0, 1e-4, rule=rule)
        e = _inputs(rng, 20_000, 1)
        X, _ = higs.run(e)
        ke = 0.8 * e
        assert np.all((np.minimum(0, ke) <= X) & (X <= np.maximum(0, ke)))


def test_update_rules_by_hand() -> None:
    bi = DiscreteHIGS(2.0, 100.0, 0.01)  # h = 1
    tri = DiscreteHIGS(2.0, 100.0, 0.01, rule="trimodal")
    # inside: 0.5 + 1 * 1 = 1.5 in [0, 2]
    assert bi.update([0.5], [1.0], [1.0])[0][0] == 1.5
    assert bi.update([0.5], [1.0], [1.0])[1][0] == DiscreteMode.INTEGRATOR
    # outside above: 1.5 + 1 = 2.5 > 2 -> gain 2
    x, md = bi.update([1.5], [1.0], [1.0])
    assert x[0] == 2.0 and md[0] == DiscreteMode.GAIN
    # sign change: candidate 1.5 - 1 = 0.5 not in [-2, 0]; bimodal -> -2, trimodal -> 0
    x, md = bi.update([1.5], [-1.0], [1.0])
    assert x[0] == -2.0 and md[0] == DiscreteMode.GAIN
    x, md = tri.update([1.5], [-1.0], [1.0])
    assert x[0] == 0.0 and md[0] == DiscreteMode.ZERO
    # trimodal without a sign change takes the gain
    x, md = tri.update([1.5], [1.0], [1.0])
    assert x[0] == 2.0 and md[0] == DiscreteMode.GAIN


@pytest.mark.parametrize("kw, err", [
    ({"k_h": 1.0, "omega_h": 0.0, "ts": 1e-3}, ParameterError),
    ({"k_h": 1.0, "omega_h": -5.0, "ts": 1e-3}, ParameterError),
    ({"k_h": 1.0, "omega_h": 1001.0, "ts": 1e-3}, ParameterError),  # h = 1.001 > k_h
    ({"k_h": 0.0, "omega_h": 1.0, "ts": 1e-3}, ParameterError),
    ({"k_h": 1.0, "omega_h": 1.0, "ts": 0.0}, ParameterError),
    ({"k_h": 1.0, "omega_h": math.nan, "ts": 1e-3}, NonFiniteError),
    ({"k_h": 1.0, "omega_h": 1.0, "ts": math.inf}, NonFiniteError),
    ({"k_h": [1.0, 2.0], "omega_h": [1.0, 2.0, 3.0], "ts": 1e-3}, DimensionError),
    ({"k_h": [1.0, 2.0], "omega_h": [1.0, 2500.0], "ts": 1e-3}, ParameterError),
    ({"k_h": 1.0, "omega_h": 1.0, "ts": 1e-3, "rule": "quadmodal"}, ParameterError),
    ({"k_h": True, "omega_h": 1.0, "ts": 1e-3}, ParameterError),
], ids=["omega0", "omega-neg", "h>k", "k0", "ts0", "nan", "inf", "lengths", "h>k-ch1",
        "rule", "bool"])
def test_validation(kw: dict[str, object], err: type[Exception]) -> None:
    with pytest.raises(err):
        DiscreteHIGS(**kw)  # type: ignore[arg-type]


def test_boundary_h_equal_k_is_allowed() -> None:
    assert DiscreteHIGS(1.0, 1000.0, 1e-3).steps[0] == pytest.approx(1.0)
    with pytest.raises(ParameterError, match="omega_h ts <= k_h"):
        DiscreteHIGS(1.0, 1000.0 * (1 + 1e-12), 1e-3)


def test_scalar_and_bank_shapes() -> None:
    h = DiscreteHIGS([1.0, 2.0], 10.0, 1e-3)
    assert h.n_channels == 2 and h.omega_h == (10.0, 10.0)
    np.testing.assert_array_equal(h.gains, [1.0, 2.0])
    assert DiscreteHIGS(1.0, 10.0, 1e-3).n_channels == 1
    assert h.storage([1.0, 2.0]) == pytest.approx(0.5 + 1.0)


@pytest.mark.parametrize("rule", ["bimodal", "trimodal"])
def test_run_matches_update(rule: str) -> None:
    rng = np.random.default_rng(11)
    higs = DiscreteHIGS([0.7, 1.3], [300.0, 900.0], 1e-3, rule=rule)
    e = _inputs(rng, 2000, 2)
    X, modes = higs.run(e, xh0=[0.1, -0.2], e_init=[1.0, -1.0])
    xh, ep = np.array([0.1, -0.2]), np.array([1.0, -1.0])
    for i in range(e.shape[0]):
        xh, md = higs.update(xh, e[i], ep)
        ep = e[i]
        np.testing.assert_array_equal(X[i], xh)
        np.testing.assert_array_equal(modes[i], md)
