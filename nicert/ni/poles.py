"""The pole screen: condition 1 of Definition 1, searched in floating point.

:func:`pole_witness` looks for a pole that Definition 1 forbids and proposes a witness; the
witness counts only after :func:`nicert.ni.check.check_witness` has proved it (an inertia
argument for a right-half-plane pole, exact rational arithmetic for a pole at the origin).
Each computed eigenvalue is judged against its own first-order error bound
(:func:`nicert.ni.enclosures.pole_bounds`), never against the largest pole: a slow mode under fast
ones is resolved or left undecided, and ``A = diag(1e-8, -1e6)`` has a pole at ``+1e-8``, not
at the origin.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from nicert.models.plant import Plant
from nicert.ni.check import Witness
from nicert.ni.enclosures import block_pole_bounds_many, pole_bounds_full

__all__ = ["PoleScreen", "pole_screen", "pole_screens_many", "pole_witness",
           "resonance_samples"]

_Bounds = tuple[NDArray[np.complex128], NDArray[np.float64], NDArray[np.bool_]]


class PoleScreen:
    """Poles of a realization sorted into what floating point can and cannot decide.

    Parameters
    ----------
    plant : Plant
        A realization; its eigenvalues are the candidate poles.
    bounds : tuple of ndarray, optional
        ``pole_bounds_full(plant.A)`` when the caller has it (:func:`pole_screens_many`).

    Attributes
    ----------
    poles : ndarray of complex, shape (n,)
    err : ndarray, shape (n,)
        First-order error bound of each computed pole.
    rhp : ndarray of bool
        ``Re p > err``: resolved in the open right half plane.
    origin : ndarray of bool
        ``|p| <= err``: not resolved away from the origin.
    unresolved : ndarray of bool
        ``|Re p| <= err`` but away from the origin: on the imaginary axis within precision.
    axis : ndarray of bool
        Proved to lie exactly on the imaginary axis (an inclusion of a block with
        ``S A S = -A``, see :func:`nicert.ni.enclosures.pole_bounds_full`).
    """

    def __init__(self, plant: Plant, bounds: _Bounds | None = None) -> None:
        if bounds is None:
            bounds = pole_bounds_full(plant.A)
        self.poles, self.err, self.axis = bounds
        self.rhp = self.poles.real > self.err
        self.origin = np.abs(self.poles) <= self.err
        self.unresolved = (np.abs(self.poles.real) <= self.err) & ~self.origin


def pole_screen(plant: Plant) -> PoleScreen:
    """Classify the poles of ``plant`` (see :class:`PoleScreen`), once per plant.

    The screen is memoized in :attr:`Plant.memo` (a plant is immutable), so the pole screen
    of :func:`nicert.certify` and that of the frequency test share one computation.

    Parameters
    ----------
    plant : Plant
    """
    done = plant.memo.get("pole_screen")
    if not isinstance(done, PoleScreen):
        done = PoleScreen(plant)
        plant.memo["pole_screen"] = done
    return done


def pole_screens_many(plants: Sequence[Plant]) -> None:
    """:func:`pole_screen` of the members of a stack whose ``A`` has no zero entry, memoized,
    for those of one size at once.

    Such an ``A`` is one block (:func:`nicert.ni.enclosures.components`), whose bounds
    :func:`nicert.ni.enclosures.pole_bounds_full` takes from
    :func:`nicert.ni.enclosures.block_pole_bounds_many` of the block alone; here that of the
    stack, which gives each member the same arrays. A member whose bounds that does not give
    (a failed ``eig``, non-finite entries) computes (and reports) its own screen later.
    """
    dense: dict[int, list[Plant]] = {}
    for p in plants:
        if "pole_screen" not in p.memo and p.n_states and bool((p.A != 0).all()):
            dense.setdefault(p.n_states, []).append(p)
    for same in dense.values():
        if len(same) < 2:
            continue
        got = block_pole_bounds_many(np.stack([p.A for p in same]))
        for p, bounds in zip(same, got, strict=True):
            if bounds is not None:
                p.memo["pole_screen"] = PoleScreen(p, bounds)


def pole_witness(plant: Plant, screen: PoleScreen | None = None) -> Witness | None:
    """Propose a witness for a forbidden pole (right half plane or origin), if any.

    Parameters
    ----------
    plant : Plant
        A minimal realization.
    screen : PoleScreen, optional
        The classification, when the caller already has it.

    Returns
    -------
    Witness or None
        A ``pole`` witness (not yet verified), or ``None``.

    References
    ----------
    Definition 1, condition 1 of the paper.
    """
    sc = screen or pole_screen(plant)
    # the same computation for the plant's own (memoized) screen: memoized with it, so the
    # pole stage of certify and the frequency test share it
    own = sc is plant.memo.get("pole_screen")
    if own and "pole_witness" in plant.memo:
        done: Witness | None = plant.memo["pole_witness"]
        return done
    found = _pole_witness(plant, sc)
    if own:
        plant.memo["pole_witness"] = found
    return found


def _pole_witness(plant: Plant, sc: PoleScreen) -> Witness | None:
    if np.any(sc.rhp):
        k = int(np.argmax(np.where(sc.rhp, sc.poles.real - sc.err, -np.inf)))
        p = complex(sc.poles[k])
        return Witness("pole", f"a pole in the right half plane at {p:.6g} (error bound "
                       f"{sc.err[k]:.2g})", pole_real=p.real, pole_imag=p.imag)
    if np.any(sc.origin):
        return Witness("pole", "a pole at the origin (A is singular)", pole_real=0.0,
                       pole_imag=0.0)
    # SISO: near-axis poles closer to each other than their error bounds are a repeated axis
    # pole (a minimal SISO realization has one Jordan block per eigenvalue); a MIMO plant
    # may repeat a semisimple axis pole legitimately (a residue of rank > 1)
    if plant.n_io != 1:
        return None
    idx = np.flatnonzero(sc.unresolved & (sc.poles.imag > 0))
    for a in idx:
        for b in idx:
            if b > a and abs(sc.poles[a] - sc.poles[b]) <= sc.err[a] + sc.err[b]:
                w = float(0.5 * (sc.poles[a].imag + sc.poles[b].imag))
                return Witness("pole", f"a repeated pole (order > 1) on the imaginary axis "
                               f"at {w:.6g}j", pole_real=0.0, pole_imag=w)
    return None


#: Offsets, in half-bandwidths, at which every damped resonance is sampled about its enclosed
#: centre (finest next to the peak, where a violation hides in a band of about one
#: half-bandwidth).
RESONANCE_OFFSETS = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0,
                              16.0, 32.0, 64.0])
#: Farther offsets (x4 apart, in half-bandwidths) of a lightly damped resonance, used while
#: they stay within :data:`RESONANCE_FAR_REACH` of its frequency. Next to a pole
#: ``-sigma + j w0`` with residue ``H + jN`` (``H``, ``N`` Hermitian), ``j(G - G^*)`` at
#: ``w0 + delta`` is about ``2 (sigma H + delta N) / (sigma^2 + delta^2)`` [derived]: a small
#: anti-Hermitian part ``N`` turns its sign at ``delta ~ -sigma H / N``, which can be
#: hundreds of half-bandwidths away (a violation band from 270 to 23000 half-bandwidths below
#: a resonance of damping ratio 1.7e-7 was missed when the offsets stopped at 64; its
#: crossings, in coordinates of condition 1e10, were not found either).
RESONANCE_FAR_OFFSETS = 4.0 ** np.arange(4, 13)
#: The far offsets of a resonance reach at most this fraction of its frequency.
RESONANCE_FAR_REACH = 0.5
#: Reach of the sampled window about a resonance, in (upper bounds of) half-bandwidths.
RESONANCE_REACH = 16.0
#: Fewest float spacings per (lower bound of the) half-bandwidth for a resonance to count as
#: resolved by floating-point frequencies: the offsets +-0.25, +-0.5 ... then fall on distinct
#: floats, one or more apart.
FLOATS_PER_HALF_BANDWIDTH = 4.0
#: Most samples of uniform windows over poles enclosed less tightly than a quarter of their
#: half-bandwidth (all resonances together); beyond, the sweep cannot place them.
WINDOW_SAMPLES_MAX = 20000


def resonance_samples(screen: PoleScreen, alpha: float, exclude: NDArray[np.bool_]
                      ) -> tuple[NDArray[np.float64], list[str]]:
    """Sample frequencies for every damped resonance, placed from the poles' enclosures.

    For each pole of the screen with ``Im p > 0`` (the given data's poles, each within
    ``err`` of its computed centre ``c``; in the units of a plant scaled by ``alpha``) that is
    not in ``exclude`` (poles the caller treats as imaginary-axis poles), the half-bandwidth
    ``sigma = -Re p`` lies in ``[s_lo, s_hi] = [-Re c - err, -Re c + err]``:

    * ``s_lo <= 0`` (not proved strictly stable): the resonance may be arbitrarily narrow
      and no sample plan covers it -- a note;
    * ``s_lo`` below :data:`FLOATS_PER_HALF_BANDWIDTH` float spacings at ``Im c``: the
      float frequencies do not resolve the resonance (``j(G - G^*)`` can dip between two
      adjacent floats) -- a note;
    * ``err <= s_lo / 4``: samples at ``Im c +- s_lo * RESONANCE_OFFSETS`` (distinct floats);
    * otherwise also a uniform grid of step ``s_lo / 2`` over
      ``Im c +- (err + RESONANCE_REACH * s_hi)``, as long as all such windows together need
      at most :data:`WINDOW_SAMPLES_MAX` points (else a note).

    Parameters
    ----------
    screen : PoleScreen
        The pole screen of the given plant.
    alpha : float
        The frequency scale of the plant the samples are for (``1`` for the given plant).
    exclude : ndarray of bool, shape (n,)
        Screen poles not to sample (judged as imaginary-axis poles elsewhere).

    Returns
    -------
    samples : ndarray
        Positive frequencies (scaled units), sorted, distinct.
    notes : list of str
        One sentence per resonance the samples cannot cover (in the given plant's units); a
        caller must not conclude ``NI`` from its sweep while there is one.
    """
    c = screen.poles / alpha
    r = screen.err / alpha
    fast = _plain_samples(c, r, np.flatnonzero((c.imag > 0) & ~exclude))
    if fast is not None:
        return fast, []
    out: list[NDArray[np.float64]] = []
    notes: list[str] = []
    window_total = 0
    for k in np.flatnonzero((c.imag > 0) & ~exclude):
        w0, rk = float(c[k].imag), float(r[k])
        s_lo, s_hi = -float(c[k].real) - rk, -float(c[k].real) + rk
        where = f"the pole near {complex(screen.poles[k]):.6g}"
        if not (s_lo > 0 and math.isfinite(s_hi)):
            notes.append(f"{where} is not enclosed away from the imaginary axis (error bound "
                         f"{screen.err[k]:.2g}): its resonance may be narrower than any "
                         "sample plan")
            continue
        reach = rk + RESONANCE_REACH * s_hi
        if s_lo < FLOATS_PER_HALF_BANDWIDTH * math.ulp(w0 + reach):
            notes.append(f"{where} has a half-bandwidth of {s_lo * alpha:.3g} rad/s, below "
                         f"{FLOATS_PER_HALF_BANDWIDTH:g} floating-point spacings of its "
                         "frequency: j(G - G^*) is not resolved between float frequencies")
            continue
        out.append(resonance_offsets(np.array(w0), np.array(s_lo)))
        if rk > 0.25 * s_lo:
            steps = 2.0 * reach / (0.5 * s_lo)
            if not window_total + steps < WINDOW_SAMPLES_MAX:
                notes.append(f"{where} is enclosed only to {screen.err[k]:.2g}, "
                             f"{rk / s_lo:.3g} half-bandwidths: its resonance cannot be "
                             "sampled")
                continue
            count = math.ceil(steps) + 1
            window_total += count
            out.append(np.linspace(w0 - reach, w0 + reach, count))
    if not out:
        return np.zeros(0), notes
    pts = np.concatenate(out)
    return np.unique(pts[np.isfinite(pts) & (pts > 0)]), notes


def _plain_samples(c: NDArray[np.complex128], r: NDArray[np.float64], idx: NDArray[np.intp]
                   ) -> NDArray[np.float64] | None:
    """:func:`resonance_samples` when every resonance takes the offsets alone, as arrays.

    That is, when each pole of ``idx`` is enclosed away from the axis, resolved by the float
    frequencies and enclosed to a quarter of its half-bandwidth: then no note and no uniform
    window, and the samples are ``Im c +- s_lo * RESONANCE_OFFSETS`` (the same floats the
    loop of :func:`resonance_samples` computes). None otherwise (the loop decides).
    :func:`plain_samples_stack` of one member.
    """
    if idx.size == 0:
        return np.zeros(0)
    pts, ok = plain_samples_stack(c[idx][None], r[idx][None], np.ones((1, idx.size), dtype=bool))
    if not ok[0]:
        return None
    p = pts[0]
    return np.unique(p[np.isfinite(p) & (p > 0)])


def resonance_offsets(w0: NDArray[np.float64], s_lo: NDArray[np.float64]
                      ) -> NDArray[np.float64]:
    """The offset samples of resonances at ``w0`` with half-bandwidths of at least ``s_lo``.

    ``w0 +- s_lo * RESONANCE_OFFSETS`` and, while ``s_lo * offset`` is at most
    :data:`RESONANCE_FAR_REACH` ``* w0``, ``w0 +- s_lo * RESONANCE_FAR_OFFSETS`` (NaN beyond).
    Shape ``w0.shape + (2 * (len(RESONANCE_OFFSETS) + len(RESONANCE_FAR_OFFSETS)),)``;
    elementwise, so a resonance's floats do not depend on the others.
    """
    near = np.concatenate([-RESONANCE_OFFSETS[::-1], RESONANCE_OFFSETS])
    far = np.concatenate([-RESONANCE_FAR_OFFSETS[::-1], RESONANCE_FAR_OFFSETS])
    w = w0[..., None]
    s = s_lo[..., None]
    with np.errstate(all="ignore"):
        pts_near = w + s * near
        reach = s * np.abs(far)
        pts_far = np.where(reach <= RESONANCE_FAR_REACH * w, w + s * far, np.nan)
    k = RESONANCE_FAR_OFFSETS.size
    return np.concatenate([pts_far[..., :k], pts_near, pts_far[..., k:]], axis=-1)


def plain_samples_stack(c: NDArray[np.complex128], r: NDArray[np.float64],
                        sel: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The samples of :func:`_plain_samples` for each member of a stack, and where they apply.

    ``c`` and ``r`` (k, p): each member's enclosed poles and radii (in the units of its
    sweep), ``sel`` the poles to sample. Returns the samples (k, p * 48; NaN for a pole not
    selected or a far offset beyond its reach, not yet merged) and, per member, whether
    every selected pole takes the offsets alone (otherwise :func:`resonance_samples` must
    run its loop for it). Elementwise: a member's floats do not depend on the stack.
    """
    w0 = c.imag
    s_lo = -c.real - r
    s_hi = -c.real + r
    with np.errstate(all="ignore"):
        top = w0 + (r + RESONANCE_REACH * s_hi)
        fine = ((s_lo > 0) & np.isfinite(s_hi) & np.isfinite(top)
                & (s_lo >= FLOATS_PER_HALF_BANDWIDTH * np.spacing(top)) & (r <= 0.25 * s_lo))
        pts = resonance_offsets(w0, s_lo)
    pts[~sel] = np.nan
    return pts.reshape(c.shape[0], -1), np.all(fine | ~sel, axis=1)
