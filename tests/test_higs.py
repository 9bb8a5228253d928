"""The HIGS element: validation, sector, modes of F1/F2, describing function (equation (5))."""

from __future__ import annotations

import math

import numpy as np
import pytest

import nicert
from nicert import HIGS, Mode, describing_function, describing_function_numerical
from nicert.errors import NicertError, NonFiniteError, ParameterError

PAPER_FIG2 = HIGS(1.0, 600 * math.pi)  # the element of the paper's Fig. 2
MEMS_HIGS = HIGS(0.4939, 1.1705e4)  # Section IV


def literal_eq5(h: HIGS, w: np.ndarray) -> np.ndarray:
    """Equation (5) typed in exactly as printed (reference; loses accuracy for w << w_h)."""
    g = 2 * np.arctan(h.k_h * w / h.omega_h)
    j = 1j
    integ = h.omega_h / (j * w) * (g / np.pi + j * (np.exp(-2 * j * g) - 1) / (2 * np.pi)
                                   - 4 * j * (np.exp(-j * g) - 1) / (2 * np.pi))
    gain = h.k_h * ((np.pi - g) / np.pi + j * (np.exp(-2 * j * g) - 1) / (2 * np.pi))
    return np.asarray(integ + gain)


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("k_h", "omega_h", "exc"),
    [
        pytest.param(0.0, 1.0, ParameterError, id="k_h=0"),
        pytest.param(-1.0, 1.0, ParameterError, id="k_h<0"),
        pytest.param(1.0, -1e-12, ParameterError, id="omega_h<0"),
        pytest.param(math.nan, 1.0, NonFiniteError, id="k_h=nan"),
        pytest.param(math.inf, 1.0, NonFiniteError, id="k_h=inf"),
        pytest.param(1.0, math.inf, NonFiniteError, id="omega_h=inf"),
        pytest.param(True, 1.0, ParameterError, id="k_h=bool"),
        pytest.param("1", 1.0, ParameterError, id="k_h=str"),
    ],
)
def test_bad_parameters_raise_named_errors(k_h, omega_h, exc):
    with pytest.raises(exc) as info:
        HIGS(k_h, omega_h)
    assert isinstance(info.value, NicertError)
    assert isinstance(info.value, ValueError)


def test_valid_parameters_are_stored_as_floats():
    h = HIGS(2, 0)
    assert h.k_h == 2.0 and isinstance(h.k_h, float)
    assert h.omega_h == 0.0
    with pytest.raises(AttributeError):
        h.k_h = 3.0  # type: ignore[misc]


# ----------------------------------------------------------------------------- sector
def test_sector_is_between_zero_and_k_h_e():
    h = HIGS(2.0, 1.0)
    e = 1.5
    inside = [0.0, 1.0, 3.0]  # 0 <= u <= k_h e = 3
    outside = [-1e-9, 3.0 + 1e-9, -1.0, 4.0]
    assert np.all(h.in_sector(e, inside))
    assert not np.any(h.in_sector(e, outside))
    assert np.all(h.in_sector(-e, [-x for x in inside]))
    assert not np.any(h.in_sector(-e, [-x for x in outside]))
    # margin is e u - u^2/k_h, distance is to the interval [0, k_h e]
    np.testing.assert_allclose(h.sector_margin(e, 1.0), 1.5 - 0.5)
    np.testing.assert_allclose(h.sector_distance(e, [4.0, -1.0, 2.0]), [1.0, 1.0, 0.0])


def test_sector_boundary_flips_with_epsilon():
    h = HIGS(0.5, 3.0)
    e = 2.0
    assert h.in_sector(e, h.k_h * e)
    assert not h.in_sector(e, h.k_h * e * (1 + 1e-12))
    assert h.in_sector(e, h.k_h * e * (1 + 1e-12), rtol=1e-10)


def test_classify_follows_F1_F2():
    h = HIGS(1.0, 2.0)
    e = 1.0
    # on the line u = k_h e: gain iff omega_h e^2 > k_h e edot, i.e. edot < 2
    assert h.classify(e, 1.0, 1.0) == Mode.GAIN
    assert h.classify(e, 1.0, 2.0) == Mode.INTEGRATOR  # equality: not in F2 (strict)
    assert h.classify(e, 1.0, 3.0) == Mode.INTEGRATOR
    assert h.classify(e, 0.5, -5.0) == Mode.INTEGRATOR  # inside, off the line
    assert h.classify(e, 1.5, 0.0) == Mode.OUTSIDE
    assert h.classify(0.0, 0.0, 1.0) == Mode.INTEGRATOR  # the corner is in F1
    assert h.classify(-1.0, -1.0, -1.0) == Mode.GAIN
    codes = h.classify([1.0, 1.0, 1.0], [1.0, 0.5, 2.0], [0.0, 0.0, 0.0])
    assert codes.dtype == np.int8
    assert codes.tolist() == [2, 1, 0]


def test_xh_dot_per_mode():
    h = HIGS(0.5, 4.0)
    out = h.xh_dot([1.0, 1.0, 1.0], [3.0, 3.0, 3.0], [Mode.INTEGRATOR, Mode.GAIN, Mode.OUTSIDE])
    assert out[0] == 4.0 and out[1] == 1.5 and math.isnan(out[2])


def test_storage_function_of_theorem_1():
    h = HIGS(0.25, 1.0)
    assert h.storage(1.0) == pytest.approx(2.0)


# ----------------------------------------------------------------------------- describing fn
@pytest.mark.parametrize("higs", [PAPER_FIG2, MEMS_HIGS, HIGS(3.0, 5.0)],
                         ids=["fig2", "mems", "kh3"])
def test_describing_function_equals_printed_equation(higs):
    w = higs.omega_h * np.logspace(-2, 3, 300)
    ref = literal_eq5(higs, w)
    got = describing_function(higs, w)
    np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_describing_function_low_frequency_limit_is_k_h():
    for h in (PAPER_FIG2, MEMS_HIGS):
        D = describing_function(h, h.omega_h * np.array([1e-9, 1e-6, 1e-4]))
        np.testing.assert_allclose(D.real, h.k_h, rtol=1e-8)
        assert np.all(np.abs(D.imag) <= 1e-8 * h.k_h)
        assert describing_function(h, 0.0) == h.k_h


def test_describing_function_high_frequency_limit():
    """|D| w / w_h -> 1.62 and phase -> -38.1 deg (the paper's rounded values)."""
    h = PAPER_FIG2
    w = h.omega_h * 1e6
    D = complex(describing_function(h, w))
    mag = abs(D) * w / h.omega_h
    phase = math.degrees(math.atan2(D.imag, D.real))
    assert round(mag, 2) == 1.62
    assert round(phase, 1) == -38.1
    # the exact limit (w_h / jw)(1 + 4j/pi)
    np.testing.assert_allclose(mag, abs(1 + 4j / math.pi), rtol=1e-5)
    # phase lead over a linear integrator: about 52 degrees
    assert 51.5 < phase + 90.0 < 52.2


def test_describing_function_is_vectorised_and_validates():
    w = np.array([[1.0, 10.0], [100.0, 1000.0]])
    D = describing_function(MEMS_HIGS, w)
    assert D.shape == (2, 2)
    np.testing.assert_allclose(D[1, 0], describing_function(MEMS_HIGS, 100.0))
    with pytest.raises(ParameterError):
        describing_function(MEMS_HIGS, [-1.0])
    with pytest.raises(NonFiniteError):
        describing_function(MEMS_HIGS, [math.nan])
    assert np.all(describing_function(HIGS(1.0, 0.0), [0.0, 1.0, 1e3]) == 0)


def test_cutoff_frequency():
    assert PAPER_FIG2.cutoff_frequency == pytest.approx(600 * math.pi * abs(1 + 4j / math.pi))


def test_switching_angle():
    h = HIGS(2.0, 4.0)
    assert h.switching_angle(2.0) == pytest.approx(2 * math.atan(1.0))
    assert HIGS(1.0, 0.0).switching_angle(3.0) == pytest.approx(math.pi)


@pytest.mark.parametrize("ratio", [0.01, 0.3, 1.0, 3.0, 30.0, 300.0])
def test_simulated_first_harmonic_matches_equation_5(ratio):
    """Drive the HIGS with sin(w t) in the event-exact simulator: first harmonic = eq. (5)."""
    h = PAPER_FIG2
    w = ratio * h.omega_h
    Dn = describing_function_numerical(h, [w])[0]
    Df = describing_function(h, w)
    assert abs(Dn - Df) <= 1e-8 * abs(Df)


def test_numerical_describing_function_validates():
    with pytest.raises(ParameterError):
        describing_function_numerical(PAPER_FIG2, [0.0])
    with pytest.raises(ParameterError):
        describing_function_numerical(PAPER_FIG2, [1.0], periods=0)
    with pytest.raises(NonFiniteError):
        describing_function_numerical(PAPER_FIG2, [math.inf])


def test_public_names():
    for name in ("HIGS", "Mode", "describing_function", "describing_function_numerical"):
        assert name in nicert.__all__
