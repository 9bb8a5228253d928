"""Issue 21, defect 1: resonance samples must never merge into one point.

Every expected verdict comes from :mod:`oracle_exact` (exact rational arithmetic on the
stored floats): where it proves a violation above 1e-8 relative (ten times the witness
tolerance), nicert must not say ``ni``; a ``not_ni`` must carry a witness that the checker
re-proves and the oracle confirms. Instances where the oracle finds no violation are
skipped (the generator did not build its case), never failed.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from attacks_round2 import _lag, _mode, _siso, merged_mimo, merged_siso
from oracle_exact import relative_phi_min, worst_violation

import nicert
from nicert import Plant, Status, check_witness
from nicert.ni.definition import definition_test
from nicert.ni.frequency import _merge
from nicert.ni.poles import FLOATS_PER_HALF_BANDWIDTH, pole_screen, resonance_samples

#: A violation the oracle proves above this (relative) must never be certified ``ni``.
BAD = -1e-8


def _certify(p: Plant) -> nicert.NICertificate:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return nicert.certify(p)


def assert_never_ni(p: Plant) -> None:
    """``certify`` and ``definition_test``: not ``ni``; a ``not_ni`` witness true and re-proved."""
    cert = _certify(p)
    res = definition_test(p)
    assert cert.status is not Status.NI, cert.message
    assert res.is_ni is not True, res.message
    for wit in (cert.witness, res.witness):
        if wit is None:
            continue
        assert check_witness(p, wit).passed
        if wit.kind == "frequency":
            assert wit.omega is not None
            assert relative_phi_min(p.A, p.B, p.C, p.D, wit.omega) < 0, wit


def issue_siso(fast_lag: bool) -> Plant:
    """``1/((s+2e-15)^2+1) - 0.2/((s+2e-15)^2+(1+6e-15)^2) [+ 1e12/(s+1e6)]``."""
    parts = [_mode(2e-15, 1.0, 1.0), _mode(2e-15, 1 + 6e-15, -0.2)]
    if fast_lag:
        parts.append(_lag(1e12, 1e6))
    return _siso(parts)


def issue_mimo() -> Plant:
    """``G11 = 1/((s+2e-15)^2+1) + 1e9/(s+1e8)``, ``G22 = -0.01/((s+2e-15)^2+1) + b/(s+1)``."""
    from scipy.linalg import block_diag

    b = 2 * 0.01 / (65 * 2e-15)
    first = [_mode(2e-15, 1.0, 1.0), _lag(1e9, 1e8)]
    second = [_mode(2e-15, 1.0, -0.01), _lag(b, 1.0)]
    A = block_diag(*[x[0] for x in first + second])
    B = block_diag(np.vstack([x[1] for x in first]), np.vstack([x[1] for x in second]))
    C = block_diag(np.hstack([x[2] for x in first]), np.hstack([x[2] for x in second]))
    return Plant(A, B, C)


@pytest.mark.parametrize("fast_lag", [True, False], ids=["lag", "no-lag"])
def test_issue_siso_reproducer_is_never_ni(fast_lag: bool) -> None:
    p = issue_siso(fast_lag)
    # the oracle: at the float w = 1 + 6e-15 the exact relative lambda_min is about -0.63
    assert relative_phi_min(p.A, p.B, p.C, p.D, 1 + 6e-15) < -0.5
    assert_never_ni(p)


def test_issue_mimo_reproducer_is_never_ni() -> None:
    p = issue_mimo()
    assert relative_phi_min(p.A, p.B, p.C, p.D, 1.0) < -1e-2  # the oracle: -1.94e-2
    assert_never_ni(p)


# seeds not used while the mechanism was written (that used 777 and 4242 streams)
SEEDS = [101, 202, 303]


@pytest.mark.parametrize("fast_lag", [False, True], ids=["no-lag", "lag"])
@pytest.mark.parametrize("zeta", [1e-16, 1e-15, 1e-14, 1e-13])
@pytest.mark.parametrize("mimo", [False, True], ids=["siso", "mimo"])
@pytest.mark.parametrize("seed", SEEDS)
def test_merged_resonances_are_never_ni(seed: int, mimo: bool, zeta: float,
                                        fast_lag: bool) -> None:
    p, hints = (merged_mimo if mimo else merged_siso)(seed, zeta, fast_lag)
    best, _where, absc = worst_violation(p.A, p.B, p.C, p.D, hints)
    if not (best < BAD or absc > 0):
        pytest.skip(f"the oracle finds no violation in the stored data (best {best:.3g})")
    assert_never_ni(p)


# ------------------------------------------------------------------- the mechanism's edges
def test_merge_keeps_floats_one_spacing_apart() -> None:
    w = 1.0
    pts = np.array([w, np.nextafter(w, 2.0), np.nextafter(w, 0.0), w, 0.0, -1.0, np.inf])
    out = _merge(pts)
    assert out.size == 3 and np.all(np.diff(out) > 0)


@pytest.mark.parametrize("zeta", [3e-15, 1e-14, 1e-13])
def test_offsets_of_a_resolved_resonance_are_distinct_floats(zeta: float) -> None:
    p = _siso([_mode(zeta, 1.0, 1.0)])
    pts, notes = resonance_samples(pole_screen(p), 1.0, np.zeros(2, dtype=bool))
    assert not notes
    near = pts[np.abs(pts - 1.0) <= 2.0 * zeta]  # offsets 0 ... +-2 half-bandwidths
    assert near.size >= 13  # 0, +-0.25, +-0.5, +-0.75, +-1, +-1.5, +-2: distinct floats


@pytest.mark.parametrize("zeta", [1e-7, 1e-4, 2e-3, 0.05])
def test_far_offsets_reach_half_the_frequency_and_no_farther(zeta: float) -> None:
    """A lightly damped resonance is sampled out to half its frequency, x4 apart (a sign
    change of j(G - G^*) can sit hundreds of half-bandwidths away); a well damped one gets
    the near offsets alone."""
    from nicert.ni.poles import RESONANCE_FAR_OFFSETS, RESONANCE_FAR_REACH, RESONANCE_OFFSETS

    p = _siso([_mode(zeta, 1.0, 1.0)])
    scr = pole_screen(p)
    pts, notes = resonance_samples(scr, 1.0, np.zeros(2, dtype=bool))
    assert not notes
    k = int(np.argmax(scr.poles.imag))
    w0 = float(scr.poles[k].imag)
    s_lo = -float(scr.poles[k].real) - float(scr.err[k])
    far = [f for f in RESONANCE_FAR_OFFSETS if s_lo * f <= RESONANCE_FAR_REACH * w0]
    for f in far:  # both sides, as floats of the same expression
        assert np.any(pts == w0 + s_lo * f) and np.any(pts == w0 - s_lo * f)
    reach = float(np.max(np.abs(pts - w0)))
    assert reach <= max(RESONANCE_FAR_REACH * w0, s_lo * RESONANCE_OFFSETS[-1]) * (1 + 1e-12)
    assert (len(far) > 0) == (zeta < RESONANCE_FAR_REACH / RESONANCE_FAR_OFFSETS[0])


@pytest.mark.parametrize(("zeta", "why"), [
    # the enclosure (radius 2 ulps: the rounding of its centre) is away from the axis, but
    # the half-bandwidth is below 4 float spacings at w0 = 1
    (5e-16, "not resolved between float frequencies"),
    (1e-15, "not resolved between float frequencies"),
])
def test_unresolved_half_bandwidth_is_a_note_and_forbids_ni(zeta: float, why: str) -> None:
    p = _siso([_mode(zeta, 1.0, 1.0), _lag(1.0, 1.0)])
    _pts, notes = resonance_samples(pole_screen(p), 1.0, np.zeros(3, dtype=bool))
    assert notes and why in notes[0]
    res = definition_test(p)
    assert res.is_ni is not True
    assert why in res.message


def test_pole_not_enclosed_away_from_the_axis_is_a_note() -> None:
    # damping 1e-16: the enclosure reaches the axis, no lower bound of the half-bandwidth
    # (definition_test judges such a pole by its residue instead: it is excluded there)
    p = _siso([_mode(1e-16, 1.0, 1.0)])
    _pts, notes = resonance_samples(pole_screen(p), 1.0, np.zeros(2, dtype=bool))
    assert notes and "not enclosed away from the imaginary axis" in notes[0]
    pts, notes = resonance_samples(pole_screen(p), 1.0, np.ones(2, dtype=bool))
    assert pts.size == 0 and not notes


def test_resolution_threshold_is_four_float_spacings() -> None:
    # a lower bound of the half-bandwidth of 4.5 ulps of w0 = 1: resolved; of 3.5: not
    ulp = math.ulp(1.0)
    for k, resolved in ((4.5, True), (3.5, False)):
        err = float(pole_screen(_siso([_mode(4 * ulp, 1.0, 1.0)])).err[0])
        assert err <= 2.0 * ulp  # the enclosure radius: the rounding of its centre
        sigma = k * ulp + err
        p = _siso([_mode(sigma, 1.0, 1.0)])
        scr = pole_screen(p)
        assert np.all(scr.err <= err)
        _pts, notes = resonance_samples(scr, 1.0, np.zeros(2, dtype=bool))
        assert (not notes) is resolved, (k, notes)
    assert FLOATS_PER_HALF_BANDWIDTH == 4.0


@pytest.mark.parametrize("zeta", [1e-13, 1e-10, 1e-4])
def test_lightly_damped_ni_mode_still_certifies(zeta: float) -> None:
    # the other side of the edge: an NI mode whose half-bandwidth the floats resolve
    p = _siso([_mode(zeta * 3.0, 3.0, 1.0), _lag(2.0, 0.5)])
    best, _w, _a = worst_violation(p.A, p.B, p.C, p.D, np.array([3.0]))
    assert best > BAD  # NI as stored, by the oracle
    res = definition_test(p)
    assert res.is_ni is True, res.message
    assert _certify(p).status is Status.NI
