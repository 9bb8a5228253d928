"""NI repair: the nearest NI model found, certified, with a bound on the change.

:func:`enforce_ni` brings a plant that violates NI by a little (rounding, identification or
reduction error) to a model that :func:`nicert.certify` certifies, and says how much it
changed. Candidates (docs/models.md, theory note §1 and §5):

* **skew correction** (:mod:`nicert.ni.skewfix`), tried when the violation is a skew
  ``G(0)`` or ``D``: the given realization plus a skew term ``K`` with ``K(0) = skew G(0)``
  and a symmetric ``1/s^2`` coefficient, ``D`` symmetrised. Its proved change is
  ``||skew D|| + ||skew G(0)|| + (a term made small by the choice of K)``, against the floor
  ``||skew G(0)||`` no NI model can beat.
* **projection** of the modal form (:mod:`nicert.ni.modalform`): appended integrators that
  ``G`` does not see are removed exactly (:func:`nicert.ni.freebody.remove_integrators`), a
  non-minimal realization is reduced (:func:`nicert.ni.realization.minimal_part`), then term
  by term onto a convex set of NI terms ([derived]): ``D -> (D + D^T) / 2``; ``Q_l -> `` its
  nearest PSD matrix; ``N1_k -> N1'`` PSD, then ``N0_k -> N0' = c N1' + psd(sym(N0_k) - c
  N1')`` with ``c = |p_k|^2 / (2 sigma_k)``. A term ``(N1 s + N0) / (s^2 + 2 sigma s +
  w0^2)`` with symmetric ``N0, N1`` has ``j(h - h^*) = 2 w (2 sigma N0 - (w0^2 - w^2) N1) /
  |d(jw)|^2``, PSD for every ``w > 0`` iff ``N1 >= 0`` and ``2 sigma N0 >= w0^2 N1``; sums of
  NI terms are NI. Dropping the ``s`` part is preferred unless it costs more than
  :data:`nicert.ni.modalform.PREFER_STRUCTURE` times as much. Eigen-components below
  :data:`DROP_RTOL` of ``||G||_inf`` are dropped (counted in the change).
* **re-fit** (:mod:`nicert.ni.refit`): the residues on the same poles fitted again, PSD, by
  weighted least squares to the modal form on a grid refined around every pole (weights from
  ``band``).
* **blend**: ``G_theta = G + theta (G_best - G)`` toward the best of the two (term by term,
  ``D`` symmetrised). NI is convex in ``G`` for fixed stable poles, and ``lambda_min(j(G_theta
  - G_theta^*))`` is concave in ``theta`` at each frequency, so the smallest ``theta`` that
  makes it ``>= 0`` on a dense grid is found by bisection
  (:func:`nicert.ni.modalform.smallest_theta`); it is tried with the margins
  :data:`BLEND_STEPS`. The change is ``theta`` times the candidate's:
  a residue that neighbouring modes partly mask is only reduced as far as needed, where the
  projection removes it whole. ``certify`` decides; up to :data:`BLEND_MAX_STATES` states.

Each candidate's change (:class:`Change`) is a **proved bound** on the edit (for the modal
candidates the smaller of the theory's formula and the grid bound of
:mod:`nicert.ni.supbound`, both on the difference of the two modal forms), plus the sampled
error of the modal form itself (what the reduction and the float eigen-decomposition missed;
exactly 0 for the skew correction, which keeps the given states), and never below the sampled
change. Relative figures are relative to the sampled ``||G||_inf`` (a lower bound of the true
one, so they are not understated by it). Candidates above ``max_change`` are refused; the
others go to :func:`nicert.certify`, smallest change first (smallest in-band change with a
``band``), and the first certified ``ni`` is the repair.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.models.plant import Plant
from nicert.ni.certificate import NICertificate, Status
from nicert.ni.freebody import remove_integrators
from nicert.ni.modalform import (
    ModalTerms,
    OutsideMethod,
    blend,
    modal_terms,
    project,
    realize,
    realize_general,
    residue_form,
    smallest_theta,
    theory_bound,
)
from nicert.ni.pipeline import NotMinimalWarning, certify
from nicert.ni.realization import minimal_part
from nicert.ni.refit import OUTSIDE_WEIGHT, fit_grid, refit_residues
from nicert.ni.skewfix import skew_candidates
from nicert.ni.supbound import sup_bound
from nicert.ni.violation import _lam_min, sample_grid  # the report's own lambda_min

__all__ = ["DROP_RTOL", "MAX_CHANGE", "Change", "Repair", "enforce_ni"]

Array = NDArray[Any]

#: Default refusal limit: a repair that changes ``G`` by more than this (relative to
#: ``||G||_inf``) is refused: the nearest NI model is far, and the model should be checked.
MAX_CHANGE = 0.1
#: Eigen-components of a residue whose contribution to ``||G||_inf`` is below this fraction
#: are dropped (rank truncation of rounding noise; counted in the change).
DROP_RTOL = 1e-13
#: The sampling grid of the change (:func:`nicert.ni.violation.sample_grid`): log-spaced points,
#: and points within ``2 |Re p|`` of every resonance (the peak and its half-power points).
GRID_POINTS = 300
GRID_PER_POLE = 5
#: The re-fit is skipped for more modal terms than this (an SDP with one PSD variable per
#: term; 133 terms of 3 x 3 take about 6 s here).
REFIT_MAX_TERMS = 200
#: A blend is tried when ``j(G - G^*) >= 0`` holds on the dense grid from ``theta`` below this
#: (beyond, it gains little over the candidate itself) ...
BLEND_MAX = 0.9
#: ... at ``theta + f (1 - theta)`` for these ``f``: margins for what the grid does not see
#: (the sampled ``theta`` makes ``lambda_min`` touch 0 on the grid, between points it dips).
BLEND_STEPS = (0.1, 0.4)
#: Blends are tried up to this many states (measured: at 266 states the routes were
#: inconclusive on every blend tried, after 5 s each).
BLEND_MAX_STATES = 100
#: The skew screen's allowance: ``lambda_min`` above ``-SCREEN_RTOL ||G||_inf`` counts as
#: ``>= 0`` (float evaluation of ``G(jw)`` near ``w = 0`` cancels to about ``1e-16`` of it; an
#: ordering only).
SCREEN_RTOL = 1e-13
#: At most this many skew corrections go to ``certify`` (the next is a different ``w_c`` or
#: damping; beyond two the causes of a failure are elsewhere).
SKEW_TRIES = 2
#: Plants with more states get a grid of ``GRID_POINTS // 3`` log-spaced points and 3 per
#: resonance (``Plant.freqresp`` costs ``O(n^3)`` per frequency).
FULL_GRID_STATES = 100
#: The re-fit's residue directions below this fraction of the term's largest are dropped (a
#: least-squares residue is full rank: noise directions would triple the states; counted in
#: the change).
REFIT_RANK_RTOL = 1e-6


@dataclass(frozen=True)
class Change:
    """How much the repair changed ``G``, relative to the sampled ``||G||_inf``.

    Attributes
    ----------
    bound : float
        Proved bound on ``||G_new - G_ref||_inf``, relative, where ``G_ref`` is the modal form
        (modal candidates) or the given realization (skew correction).
    modal_error : float
        Sampled ``max ||G_ref(jw) - G(jw)||`` (what the modal form missed), relative; 0 when
        ``G_ref`` is ``G`` exactly.
    sampled : float
        Sampled ``max ||G_new(jw) - G(jw)||``, relative.
    grid : str
        The grid of the sampled figures.
    method : str
        The candidate: ``"skew correction"``, ``"projection"`` or ``"re-fit"``.
    floor : float
        The violation size, relative: the larger of the violation report's
        (:mod:`nicert.ni.violation`) and ``max -lambda_min(j(G - G^*)) / 2`` on the grid. No
        NI model changes ``G`` by less (float figures; 0 when no violation is seen).
    band : (float, float) or None
        The band the repair was asked to stay closest in.
    in_band : float or None
        Proved bound on the change over ``band`` (plus the modal error there), relative.
    scale : float
        The sampled ``||G||_inf`` the figures are relative to (absolute = relative * scale).

    Notes
    -----
    :attr:`value` ``= max(bound + modal_error, sampled)``: a bound on the edit plus a sampled
    modal error, never smaller than the sampled change.
    """

    bound: float
    modal_error: float
    sampled: float
    grid: str
    method: str = ""
    floor: float = 0.0
    band: tuple[float, float] | None = None
    in_band: float | None = None
    scale: float = 0.0

    @property
    def value(self) -> float:
        """``max(bound + modal_error, sampled)``."""
        return max(self.bound + self.modal_error, self.sampled)

    @property
    def ratio(self) -> float:
        """``value / floor``: how far above the smallest possible change (``inf`` without)."""
        return self.value / self.floor if self.floor > 0 else float("inf")

    def summary(self) -> str:
        """One line for people."""
        band = ("" if self.in_band is None or self.band is None else
                f"; in the band [{self.band[0]:.3g}, {self.band[1]:.3g}] rad/s "
                f"{self.in_band:.3g}")
        floor = (f"; {self.ratio:.3g} x the violation {self.floor:.3g}" if self.floor > 0
                 else "")
        return (f"{self.method + ': ' if self.method else ''}relative change {self.value:.3g}"
                f" (proved bound on the edit {self.bound:.3g} + sampled modal-form error "
                f"{self.modal_error:.3g}; sampled change {self.sampled:.3g} on {self.grid})"
                f"{floor}{band}")


@dataclass(frozen=True)
class Repair:
    """The result of :func:`enforce_ni`.

    Attributes
    ----------
    status : str
        ``"unchanged"`` (already certified ``ni``), ``"repaired"``, ``"refused"`` (the nearest
        model found is further than the limit, or the plant is outside the method) or
        ``"failed"`` (no candidate was certified).
    plant : Plant or None
        The repaired plant (``ni``-certified), the given one for ``"unchanged"``, else None.
    certificate : NICertificate or None
        Its certificate (for ``"unchanged"`` and ``"repaired"``).
    change : Change or None
        How much ``G`` changed.
    report : tuple of str
        What was done, step by step.
    reason : str
        Why it was refused or failed ("" otherwise).
    seconds : float
        Wall time.
    """

    status: str
    plant: Plant | None
    certificate: NICertificate | None
    change: Change | None
    report: tuple[str, ...] = field(default_factory=tuple)
    reason: str = ""
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        """Whether :attr:`plant` is certified ``ni``."""
        return self.status in ("unchanged", "repaired")


def _sampled_violation(G: NDArray[np.complex128]) -> float:
    """``max(0, max_i -lambda_min(j(G_i - G_i^*)) / 2)``: a lower bound on any NI change."""
    return max(0.0, -float(np.min(_lam_min(G))) / 2)


def _max_norm(G: NDArray[np.complex128]) -> float:
    return float(np.max(np.linalg.norm(G, 2, axis=(1, 2))))


@dataclass(frozen=True)
class _Candidate:
    plant: Plant
    change: Change
    detail: str
    screened: bool = True  # j(G' - G'^*) >= 0 on the dense grid (skew corrections: sampled)

    def key(self) -> float:
        c = self.change
        return c.in_band if c.in_band is not None else c.value

    def order(self) -> tuple[bool, float]:
        return (not self.screened, self.key())


def _weights(w: Array, band: tuple[float, float] | None) -> Array:
    if band is None:
        return np.ones(w.size)
    inside = (w >= band[0]) & (w <= band[1])
    return np.where(inside, 1.0, OUTSIDE_WEIGHT)


def enforce_ni(plant: Plant, *, band: tuple[float, float] | None = None,
               max_change: float = MAX_CHANGE) -> Repair:
    """The nearest NI model found, certified, with a proved bound on the change.

    Parameters
    ----------
    plant : Plant
        The plant (square, continuous time).
    band : (float, float), optional
        The band in rad/s where the repaired model must stay closest to the given one (e.g.
        the band the model is used in): the re-fit weighs its points 1 and the others
        :data:`nicert.ni.refit.OUTSIDE_WEIGHT`, the change is also bounded over the band
        (:attr:`Change.in_band`), and the candidate with the smallest in-band change (within
        ``max_change`` overall) is chosen.
    max_change : float
        Refuse candidates whose relative change (:attr:`Change.value`) exceeds this.

    Returns
    -------
    Repair
        ``repaired`` with an ``ni`` plant and certificate, or ``unchanged``, ``refused`` or
        ``failed`` with the reason. Never raises for a plant outside the method.

    Raises
    ------
    TypeError
        If ``plant`` is not a :class:`Plant`.
    ValueError
        If ``band`` is not two positive increasing numbers or ``max_change`` is not positive.

    References
    ----------
    Theory note ``frd-fit-and-repair.md`` §1 (NI modal class) and §5 (repair and the bound).
    """
    from nicert.errors import ParameterError

    if not isinstance(plant, Plant):
        raise TypeError(f"argument 'plant': expected a nicert.Plant, got {type(plant).__name__}")
    if band is not None and not (len(band) == 2 and 0 < band[0] < band[1] < np.inf):
        raise ParameterError(f"argument 'band': need (w_lo, w_hi) with 0 < w_lo < w_hi, got "
                             f"{band!r}")
    if not (isinstance(max_change, int | float) and max_change > 0):
        raise ParameterError(f"argument 'max_change': need a number > 0, got {max_change!r}")
    t0 = time.perf_counter()
    log: list[str] = []

    def done(status: str, p: Plant | None, cert: NICertificate | None, change: Change | None,
             reason: str = "") -> Repair:
        return Repair(status=status, plant=p, certificate=cert, change=change,
                      report=tuple(log), reason=reason, seconds=time.perf_counter() - t0)

    def quiet_certify(p: Plant) -> NICertificate:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotMinimalWarning)
            return certify(p)

    given = quiet_certify(plant)
    log.append(f"given plant: {given.status} ({given.message})")
    if given.status is Status.NI:
        return done("unchanged", plant, given,
                    Change(0.0, 0.0, 0.0, "no change", method="none", band=band,
                           in_band=None if band is None else 0.0))
    kind = "" if given.witness is None else str(given.witness.kind)
    if given.violation is not None:
        log.append(f"violation: {given.violation.summary()}")
    exact = plant
    rem = remove_integrators(exact)
    if rem is not None:
        log.append(rem.detail)
        exact = rem.plant
    work, mrep = minimal_part(exact)
    if mrep.n_minimal < mrep.n_states:
        log.append(f"reduced from {mrep.n_states} to {mrep.n_minimal} states")
    # one grid for the sampled figures: the poles of the modal candidates are those of
    # ``work``; a large plant's response costs O(n^3) per frequency, so it gets a coarser one
    big = plant.n_states > FULL_GRID_STATES
    points, per_pole = (GRID_POINTS // 3, 3) if big else (GRID_POINTS, GRID_PER_POLE)
    w = sample_grid(work, points=points, per_pole=per_pole)
    if band is not None:
        w = np.unique(np.concatenate([w, np.geomspace(band[0], band[1], points)]))
    G = plant.freqresp(w)
    gscale = _max_norm(G)
    if not gscale > 0:
        return done("refused", None, None, None, "G is zero on the grid")
    # the floor: no NI model is closer than -lambda_min(j(G - G^*)) / 2 at any frequency
    # (sampled here, as in the violation report), nor than the report's size
    floor = max(given.violation.size if given.violation is not None else 0.0,
                _sampled_violation(G)) / gscale
    grid = (f"{w.size} frequencies {w[0]:.3g}..{w[-1]:.3g} rad/s ({points} log-spaced, "
            f"{per_pole} within 2 |Re p| of every resonance of the reduced plant"
            + (", the band's points" if band is not None else "") + ")")
    inb = None if band is None else (w >= band[0]) & (w <= band[1])
    name = f"{plant.name} (NI repair)" if plant.name else "NI repair"

    def change_of(Gnew: NDArray[np.complex128], bound: float, ref_err: Array, method: str,
                  band_bound: float | None) -> Change:
        d = np.linalg.norm(Gnew - G, 2, axis=(1, 2))
        in_band = None
        if inb is not None and band_bound is not None:
            in_band = max(band_bound + float(np.max(ref_err[inb], initial=0.0)),
                          float(np.max(d[inb], initial=0.0))) / gscale
        return Change(bound=bound / gscale, modal_error=float(np.max(ref_err)) / gscale,
                      sampled=float(np.max(d)) / gscale, grid=grid, method=method,
                      floor=floor, band=band, in_band=in_band, scale=gscale)

    cands: list[_Candidate] = []
    refusals: list[str] = []
    terms: ModalTerms | None = None
    try:
        terms = modal_terms(work)
    except OutsideMethod as exc:
        refusals.append(f"modal form: {exc}")
    if kind in ("dc_gain", "feedthrough") and exact.poles().real.max() < 0:
        zero = np.zeros(w.size)  # the skew correction keeps the (exactly reduced) states
        # screen on a dense grid (the modal form's response is cheap): a correction whose
        # sampled lambda_min(j(G' - G'^*)) is negative goes after those without (an ordering
        # only: certify decides)
        wd = w if terms is None else fit_grid(terms, band)
        Gd = G if terms is None else terms.response(wd)
        for fix in skew_candidates(exact, name=name):
            low = float(np.min(_lam_min(Gd + fix.change(wd))))
            # G_new = G + (D' - D) - K exactly (block diagonal): K's response, not the plant's
            ch = change_of(G + fix.change(w), fix.bound, zero, "skew correction",
                           None if band is None else fix.bound)
            cands.append(_Candidate(fix.plant, ch, f"{fix.detail}; sampled lambda_min {low:.3g}",
                                    screened=low >= -SCREEN_RTOL * gscale))
    if terms is not None:
        ref_err = np.linalg.norm(terms.response(w) - G, 2, axis=(1, 2))
        drop = DROP_RTOL * gscale
        proposals = [("projection", project(terms, DROP_RTOL * gscale))]
        n_terms = len(terms.pairs) + len(terms.reals)
        if n_terms <= REFIT_MAX_TERMS:
            wf = fit_grid(terms, band)
            proposals.append(("re-fit", refit_residues(terms, wf, _weights(wf, band),
                                                       feedthrough=bool(np.any(terms.D)))))
        else:
            log.append(f"re-fit skipped: {n_terms} modal terms > {REFIT_MAX_TERMS}")
        reached: list[tuple[float, ModalTerms]] = []

        def add(method: str, new: Plant, real: ModalTerms) -> _Candidate:
            dD, poles, res = residue_form(terms, real)
            sb = sup_bound(dD, poles, res)
            bound = min(theory_bound(terms, real), sb.bound)
            bb = None if band is None else sup_bound(dD, poles, res, band=band).bound
            # the realization's response is that of its terms (block diagonal, exact algebra)
            c = _Candidate(new, change_of(real.response(w), bound, ref_err, method, bb),
                           f"{method}: {len(terms.pairs)} pole pair(s), {len(terms.reals)} "
                           f"real pole(s); {new.n_states} states; grid bound on {sb.points} "
                           "points")
            cands.append(c)
            return c

        for method, prop in proposals:
            try:
                new, real = realize(prop, drop, name, 0.0 if method == "projection"
                                    else REFIT_RANK_RTOL)
            except OutsideMethod as exc:
                refusals.append(f"{method}: {exc}")
                continue
            c = add(method, new, real)
            reached.append((c.key(), real))
        # blend: the given modal form moved only part of the way to the best NI candidate
        if reached:
            target = min(reached, key=lambda kr: kr[0])[1]
            wd = fit_grid(terms, band)
            theta = smallest_theta(terms, target, wd, _lam_min, SCREEN_RTOL)
            if theta == 0.0:
                log.append(f"no violation on {wd.size} frequencies (lambda_min(j(G - G^*)) >= "
                           "0 there): the given plant may well be NI, which certify could not "
                           "prove; the candidates below are certifiable models near it")
            elif theta is not None and theta < BLEND_MAX and work.n_states > BLEND_MAX_STATES:
                log.append(f"blend skipped: {work.n_states} states > {BLEND_MAX_STATES} (a "
                           "blend keeps part of a negative residue, which only the LMI routes "
                           "prove, and they do not reach this size)")
            elif theta is not None and theta < BLEND_MAX:
                log.append(f"blend: j(G - G^*) >= 0 on {wd.size} frequencies from theta = "
                           f"{theta:.3g} of the way to the best candidate")
                for frac in BLEND_STEPS:
                    th = theta + frac * (1.0 - theta)
                    try:
                        new, real = realize_general(blend(terms, target, th), drop, name)
                    except OutsideMethod as exc:
                        refusals.append(f"blend: {exc}")
                        continue
                    add(f"blend {th:.3g}", new, real)
    for c in cands:
        log.append(f"candidate {c.detail}; {c.change.summary()}")
    if not cands:
        reason = "; ".join(refusals) or "no candidate"
        log.append(f"refused: {reason}")
        return done("refused", None, None, None, reason)
    cands.sort(key=_Candidate.order)
    within = [c for c in cands if c.change.value <= max_change]
    if not within:
        best = min(cands, key=lambda c: c.change.value)
        reason = (f"the nearest NI model found changes G by {best.change.value:.3g} relative, "
                  f"above the limit {max_change:.3g}: the plant is far from NI (check the "
                  "model, its collocation and units, rather than repair it)")
        log.append(f"refused: {reason}")
        return done("refused", None, None, best.change, reason)
    last: tuple[_Candidate, NICertificate] | None = None
    skew_tried = 0
    for c in within:
        if c.change.method == "skew correction":
            if skew_tried >= SKEW_TRIES:
                continue
            skew_tried += 1
        cert = quiet_certify(c.plant)
        log.append(f"{c.change.method}: {cert.status} via {cert.route or '--'} "
                   f"({cert.message})")
        if cert.status is Status.NI:
            return done("repaired", c.plant, cert, c.change)
        last = (c, cert)
    assert last is not None
    return done("failed", None, last[1], last[0].change,
                f"no candidate was certified; the last ({last[0].change.method}): "
                f"{last[1].status}: {last[1].message}")
