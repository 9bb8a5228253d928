"""The common case of :func:`nicert.ni.definition.definition_test_many` as array expressions.

A member of a stack is *plain* when the steps of the Definition-1 test
(:func:`nicert.ni.frequency._test_steps`) reduce, for it, to the sweep of condition 2:

* ``D = D^T`` exactly and at most :data:`nicert.ni.frequency._QZ_MAX_STATES` states (the
  crossings from QZ of the pencil);
* the pole screen encloses every pole in ``Re s < 0`` and proves none on the imaginary axis
  (so no pole witness, no imaginary-axis pole, no residue: conditions 1 and 3 hold);
* its float poles are finite and none is treated as an imaginary-axis pole
  (:func:`nicert.ni.frequency._axis_poles`);
* ``G(0)`` proposes no witness (MIMO: its asymmetry is at most the witness floor) and
  ``A`` is not singular in the solve of ``G(0)``; no exact sign symmetry
  (:func:`nicert.ni.frequency.even_by_signs`);
* its pencil is regular and every damped resonance is covered by the samples of
  :func:`nicert.ni.poles.resonance_samples` (no note).

For the plain members of one size the sweep's samples are built as padded rows
(:func:`nicert.ni.frequency._sweep_points`), the modal stage is the steps' own
(:func:`nicert.ni.frequency._modal_stage`), and the sweep is read off the arrays
(:func:`_decide`) where it ends as the steps' sweep ends without a search:

* a clear modal violation (below ``-first`` witness floors) is offered to the checker as
  the steps offer it (:func:`nicert.ni.frequency.modal_proposal`,
  :func:`nicert.ni.frequency.early_result`): proved, the verdict "not NI";
* otherwise, where the modal response proves ``lambda_min(Phi) >= 0`` at every sample but
  at most :data:`nicert.ni.frequency._LU_MAX`, whose LU responses (one stacked call for all
  members) are not negative and not undecided, the verdict "NI" -- no violation proposed,
  no sample negative, none left to ball arithmetic, exactly what the steps conclude then.

Any other plain member (an offer the checker rejects, a negative or undecided sample, more
samples for the Schur form) finishes with the steps' own sweep
(:func:`nicert.ni.frequency._sweep_tail`) from its samples on; a member that is not plain
gets None and runs its steps. Every value of a member comes from its own rows, so its result
does not depend on the stack, and it is the one its steps give
(``tests/test_definition_stack.py`` compares them with this path switched off).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import NDArray

from nicert.models.plant import Plant, Scaling, fill_caches
from nicert.ni import frequency as fq
from nicert.ni.check import Tolerances
from nicert.ni.enclosures import norm2_stack
from nicert.ni.poles import (
    PoleScreen,
    plain_samples_stack,
    pole_screen,
    pole_screens_many,
    resonance_samples,
)

__all__ = ["fast_results"]

Array = NDArray[np.float64]

#: States of all members of one group together (its padded sample rows are about 80 floats
#: per state: 40 MB at this many).
_GROUP_STATES = 1 << 16
#: Whether :func:`fast_results` takes any member (tests switch it off to compare with the
#: steps).
ENABLED = True


@dataclass
class _Plain:
    """A plain member's data up to its sweep's samples."""

    plant: Plant
    ps: Plant
    sc: Scaling
    screen: PoleScreen
    poles: NDArray[np.complex128]
    cross: Array  # merged candidate crossings (scaled units)
    raw: Array  # every raw sample point (scaled units)


def fast_results(plants: Sequence[Plant], tol: Tolerances, axis_rtol: float,
                 crossing_rtol: float, first: float) -> list[fq.DefinitionResult | None]:
    """The result of every plain member of a stack (module docstring); None for the others.

    Parameters
    ----------
    plants : sequence of Plant
        The stack (validated by the caller).
    tol : Tolerances
    axis_rtol, crossing_rtol : float
        As for :func:`nicert.ni.definition.definition_test`.
    first : float
        The sample-first threshold of the steps (in witness floors; ``inf``: off).

    Returns
    -------
    list of DefinitionResult or None
        Per member, its result, or None where its steps must decide.
    """
    out: list[fq.DefinitionResult | None] = [None] * len(plants)
    if not ENABLED:
        return out
    _fill(plants)
    groups: dict[tuple[int, int], list[int]] = {}
    for i, p in enumerate(plants):
        if 0 < p.n_states <= fq._QZ_MAX_STATES:
            groups.setdefault((p.n_states, p.n_io), []).append(i)
    for (n, _m), idx in groups.items():
        step = max(1, _GROUP_STATES // n)  # members per group: bounded padded rows
        for j in range(0, len(idx), step):
            part = idx[j:j + step]
            got = _group([plants[i] for i in part], tol, axis_rtol, crossing_rtol, first)
            for i, r in zip(part, got, strict=True):
                out[i] = r
    return out


def _fill(plants: Sequence[Plant]) -> None:
    """The caches every member's test reads, filled for the stack at once: the scalings and
    the ``eig`` of the scaled plants (:func:`nicert.models.plant.fill_caches`), and the pole
    screens of every dense ``A`` (one block: :func:`nicert.ni.poles.pole_screens_many`). Each
    is the member's own
    value, the one it computes alone; only the work is shared."""
    if len(plants) < 2:
        return
    try:
        fill_caches(plants)
        pole_screens_many(plants)
    except fq._NUMERICAL:  # only caches: each member computes (and reports) its own
        pass


def _group(plants: Sequence[Plant], tol: Tolerances, axis_rtol: float, crossing_rtol: float,
           first: float) -> list[fq.DefinitionResult | None]:
    """:func:`fast_results` of members of one size ``(n, m)``."""
    out: list[fq.DefinitionResult | None] = [None] * len(plants)
    plain: list[tuple[int, _Plain]] = []
    cand = [k for k, ok in enumerate(_candidates(plants, tol)) if ok]
    enc = _resonance_samples([plants[k] for k in cand])
    for k, e in zip(cand, enc, strict=True):
        try:
            mem = _prefix(plants[k], axis_rtol, crossing_rtol, e)
        except fq._NUMERICAL:
            mem = None  # its steps report it
        if mem is not None:
            plain.append((k, mem))
    if plain:
        done = _finish([mem for _, mem in plain], tol, first)
        for (k, _), r in zip(plain, done, strict=True):
            out[k] = r
    return out


def _candidates(plants: Sequence[Plant], tol: Tolerances) -> list[bool]:
    """Which members pass the cheap tests of a plain member (``D``, pole screen, ``G(0)``,
    sign symmetry), as arrays where they are arrays."""
    n, m = plants[0].n_states, plants[0].n_io
    D = np.array([p.D for p in plants]).reshape(len(plants), m, m)
    ok = np.all(D == np.swapaxes(D, 1, 2), axis=(1, 2))
    for k, p in enumerate(plants):
        if ok[k]:
            try:  # a failure is the member's steps' to report
                scr = pole_screen(p)
                p.scaled()
            except fq._NUMERICAL:
                ok[k] = False
                continue
            ok[k] = bool((scr.poles.real + scr.err < 0).all()) and not bool(scr.axis.any())
    idx = [int(k) for k in np.flatnonzero(ok)]
    if not idx:
        return [bool(v) for v in ok]
    scaled = [plants[k].scaled()[0] for k in idx]
    if m == 1:
        # the solve of G(0) (whose failure the steps report): all at once, the same LAPACK call
        # for each member as alone
        try:
            np.linalg.solve(np.array([q.A for q in scaled]).reshape(len(idx), n, n),
                            np.array([q.B for q in scaled]).reshape(len(idx), n, 1))
        except np.linalg.LinAlgError:
            ok[idx] = False
            return [bool(v) for v in ok]
        diag = np.array([np.diagonal(plants[k].A) for k in idx]).reshape(len(idx), n)
        for j, k in enumerate(idx):
            # mirror_signs needs a zero diagonal
            if not (diag[j] != 0).any() and fq.even_by_signs(plants[k]):
                ok[k] = False
    else:
        for k in idx:
            try:
                asym0, _noise, g0, _ = fq._dc_asymmetry(plants[k])
            except fq._NUMERICAL:
                ok[k] = False
                continue
            if asym0 > tol.witness * max(g0, fq._TINY):
                ok[k] = False
    return [bool(v) for v in ok]


def _resonance_samples(plants: Sequence[Plant]) -> list[Array | None]:
    """The resonance samples of candidates of one size (none excluded: no axis pole), where
    every resonance takes the offsets alone (:func:`nicert.ni.poles.plain_samples_stack`,
    all at once; not merged); None where :func:`nicert.ni.poles.resonance_samples` must run
    its loop."""
    if not plants:
        return []
    n = plants[0].n_states
    if any(pole_screen(p).poles.size != n for p in plants):  # pragma: no cover - n each
        return [None] * len(plants)
    c = np.array([pole_screen(p).poles / p.scaled()[1].alpha for p in plants])
    r = np.array([pole_screen(p).err / p.scaled()[1].alpha for p in plants])
    pts, ok = plain_samples_stack(c, r, c.imag > 0)
    return [pts[j] if ok[j] else None for j in range(len(plants))]


def _prefix(p: Plant, axis_rtol: float, crossing_rtol: float, enc_pts: Array | None
            ) -> _Plain | None:
    """A candidate's poles, crossings and raw samples (``enc_pts``: its resonance samples,
    None: to be computed); None where it is not plain."""
    ps, sc = p.scaled()
    screen = pole_screen(p)
    poles = np.asarray(ps.eigen()[0])
    if not np.isfinite(poles).all():
        return None
    if (np.abs(poles.real) <= axis_rtol * np.abs(poles)).any() and np.any(
            fq._axis_poles(poles, sc.alpha, screen, axis_rtol)):
        return None
    try:
        s, singular = fq._pencil_eigs(ps)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if singular:
        return None
    cross, extra = fq._split_candidates(s, crossing_rtol)
    if enc_pts is None:
        enc_pts, notes = resonance_samples(screen, sc.alpha,
                                           np.zeros(screen.poles.size, dtype=bool))
        if notes:
            return None
    cross = fq._merge(cross)
    raw = np.concatenate([cross, extra, np.abs(poles.imag), np.abs(poles), enc_pts,
                          np.abs(screen.poles) / sc.alpha,
                          np.abs(screen.poles.imag) / sc.alpha])
    return _Plain(p, ps, sc, screen, poles, cross, raw)


def _finish(mems: Sequence[_Plain], tol: Tolerances, first: float
            ) -> list[fq.DefinitionResult | None]:
    """The sweeps of plain members of one size: samples and modal stage for all at once, the
    verdict "NI" as arrays where it is reached as the steps reach it (:func:`_decide`), else
    the steps' sweep (:func:`nicert.ni.frequency._sweep_tail`)."""
    k = len(mems)
    raw = np.full((k, max(mem.raw.size for mem in mems)), np.nan)
    for j, mem in enumerate(mems):
        raw[j, :mem.raw.size] = mem.raw
    pts_rows, n_pts = fq._sweep_points(raw)
    valid = np.arange(pts_rows.shape[1])[None, :] < n_pts[:, None]
    # a sample that is not finite (an overflowing midpoint) is the steps' to handle
    use = [int(j) for j in np.flatnonzero(np.all(np.isfinite(pts_rows) | ~valid, axis=1))]
    pts = [pts_rows[j, :int(n_pts[j])] for j in use]
    w_rows, n_w = pts_rows[use], n_pts[use]
    if np.any(w_rows[:, 1:] == w_rows[:, :-1]):  # a repeated sample: the distinct ones
        w_rows, n_w = fq._merge_rows(w_rows)
    ws = [w_rows[r, :int(n_w[r])] for r in range(len(use))]
    answers = fq._modal_stage([(mems[j].ps, w) for j, w in zip(use, ws, strict=True)])
    floors = np.array([fq.static_gain_scale(mems[j].ps) for j in use])
    out: list[fq.DefinitionResult | None] = [None] * k
    tabled = [r for r, a in enumerate(answers) if isinstance(a, tuple)]
    decided = _decide([mems[use[r]] for r in tabled], [pts[r] for r in tabled],
                      [ws[r] for r in tabled], [cast(_Table, answers[r])[1] for r in tabled],
                      floors[tabled], tol, first)
    for r, res in zip(tabled, decided, strict=True):
        out[use[r]] = res
    for r, a in enumerate(answers):
        j = use[r]
        if out[j] is not None:
            continue
        if isinstance(a, BaseException):
            out[j] = fq.numerical_failure(a)
        else:
            out[j] = _tail(mems[j], pts[r], ws[r], a, float(floors[r]), tol, first)
    return out


_Table = tuple[fq._Modal, fq.ModalTable]


def _decide(mems: Sequence[_Plain], pts: Sequence[Array], ws: Sequence[Array],
            tables: Sequence[fq.ModalTable], floors: Array, tol: Tolerances, first: float
            ) -> list[fq.DefinitionResult | None]:
    """The verdict "NI" of the members whose sweep reaches it without a search, as arrays.

    That is what the steps' sweep (``_Sweep.modal_violation``, ``_Sweep.rel``) concludes when
    no sample's modal upper end ``(lambda_min + bound) / scale`` is below ``-first`` witness
    floors where the modal response does not prove ``lambda_min >= 0`` (no violation to
    offer to the checker), and each sample either is proved by the modal response or, at
    most :data:`nicert.ni.frequency._LU_MAX` of them, has an LU response
    (:func:`nicert.ni.frequency.lu_responses`, all members' at once) whose upper end is at
    least 0 and whose lower end is not undecided (below ``-witness`` with the upper end
    above it): then no sample is negative and none is left to ball arithmetic. The smallest
    upper end and its first frequency are the sweep's (the modal samples first, an LU one
    only when smaller). None for every other member (its sweep decides).
    """
    K = len(mems)
    if K == 0:
        return []
    sizes = np.array([p.size for p in pts], dtype=np.intp)
    mem = np.repeat(np.arange(K), sizes)
    starts = np.cumsum(sizes) - sizes
    G = np.concatenate([t[0] for t in tables])
    bound = np.concatenate([t[1] for t in tables])
    done = np.concatenate([t[2] for t in tables])
    phi = np.concatenate([t[3] for t in tables])
    gn = np.concatenate([t[4] for t in tables])
    tsz = np.array([w.size for w in ws], dtype=np.intp)
    if not np.array_equal(tsz, sizes):  # repeated samples: each one's row of its table
        look = np.concatenate([np.searchsorted(w, p) for w, p in zip(ws, pts, strict=True)])
        look += np.repeat(np.cumsum(tsz) - tsz, sizes)
        G, bound, done, phi, gn = G[look], bound[look], done[look], phi[look], gn[look]
    w = np.concatenate(pts)
    hi, good = fq.modal_upper((G, bound, done, phi, gn), floors[mem])
    offer = _any(good & (hi < -first * tol.witness), mem, K)  # a violation to offer
    out: list[fq.DefinitionResult | None] = [None] * K
    for j in (int(i) for i in np.flatnonzero(offer)):
        sl = slice(int(starts[j]), int(starts[j] + sizes[j]))
        try:
            out[j] = _offered(mems[j], pts[j], int(tsz[j]), hi[sl], good[sl], tol, first)
        except fq._NUMERICAL:  # the steps' sweep meets (and reports) it again
            out[j] = None
    ok = ~offer
    undone = ~done
    n_und = np.bincount(mem, weights=undone, minlength=K)
    ok &= n_und <= fq._LU_MAX
    if not np.any(ok):
        return out
    rows = np.flatnonzero(undone & ok[mem])
    if rows.size:
        try:
            hi[rows], fine = _lu_upper(mems, mem[rows], w[rows], floors, tol)
        except fq._NUMERICAL:  # each member's sweep meets (and reports) it alone
            fine = np.zeros(rows.size, dtype=bool)
        ok &= ~_any(~fine, mem[rows], K)
    with np.errstate(invalid="ignore"):
        b_done, at_done = _first_min(np.where(done, hi, np.inf), mem, starts, K)
        b_lu, at_lu = _first_min(np.where(done, np.inf, hi), mem, starts, K)
    for j in (int(i) for i in np.flatnonzero(ok)):
        p = mems[j]
        best, at = b_done[j], at_done[j]
        if b_lu[j] < best:
            best, at = b_lu[j], at_lu[j]
        alpha = p.sc.alpha
        out[j] = fq.ni_result(float(best), float(w[at]) * alpha, int(sizes[j]),
                              int(p.cross.size), p.cross * alpha)
    return out


def _offered(mem: _Plain, pts: Array, n_distinct: int, hi: Array, good: NDArray[np.bool_],
             tol: Tolerances, first: float) -> fq.DefinitionResult | None:
    """The steps' first look at a member's modal response (``_sweep_tail``): the most negative
    modal upper end at the poles' frequencies, then at the rest, offered to the checker
    (``_Sweep.modal_violation``: :func:`nicert.ni.frequency.first_below` on the upper ends of
    :func:`nicert.ni.frequency.modal_upper`; :func:`nicert.ni.frequency.early_result`).

    ``hi`` and ``good`` are given at the sorted samples ``pts`` (``n_distinct`` distinct):
    a repeated sample repeats its row, so the first smallest over a part's rows is the one
    over its distinct frequencies. The verdict "not NI" if the first offer is proved; None
    otherwise (the steps' sweep then decides from its samples on)."""
    alpha = mem.sc.alpha
    at_poles = np.isin(pts, fq._merge(np.concatenate([
        np.abs(mem.poles.imag), np.abs(mem.poles), np.abs(mem.screen.poles.imag) / alpha])))
    below = -first * tol.witness
    for in_part in (at_poles, ~at_poles):
        early = fq.first_below(pts[in_part], hi[in_part], good[in_part], below)
        if early is not None:
            # the frequencies judged so far: those of the first part, or all of them
            count = int(np.unique(pts[in_part]).size) if in_part is at_poles else n_distinct
            return fq.early_result(mem.plant, alpha, early, mem.cross * alpha, count, tol)
    return None  # pragma: no cover - the offer is in one of the two parts


def _any(flag: NDArray[np.bool_], mem: NDArray[np.intp], K: int) -> NDArray[np.bool_]:
    """Whether any row of each member has ``flag``."""
    return np.asarray(np.bincount(mem[flag], minlength=K) > 0)


def _first_min(v: Array, mem: NDArray[np.intp], starts: NDArray[np.intp], K: int
               ) -> tuple[Array, NDArray[np.intp]]:
    """The smallest value of each member's (non-empty, contiguous) rows and the first row
    attaining it (``inf`` where every value is; meaningless where the smallest is NaN)."""
    low = np.minimum.reduceat(v, starts) if v.size else np.zeros(0)
    at = np.flatnonzero(v == low[mem])
    if at.size == 0:
        return low, np.zeros(K, dtype=np.intp)
    # the first row at or after each member's start (its own where it attains its smallest
    # value, i.e. where that is not NaN; the others are not read)
    return low, at[np.minimum(np.searchsorted(at, starts), at.size - 1)]


def _lu_upper(mems: Sequence[_Plain], rm: NDArray[np.intp], w: Array, floors: Array,
              tol: Tolerances) -> tuple[Array, NDArray[np.bool_]]:
    """The steps' LU samples (``_Sweep._rel``) of rows ``w`` of members ``rm``: the upper end
    ``(lambda_min + rnd) / scale``, and where it is at least 0 with the sample decided."""
    ps = [p.ps for p in mems]
    n, m = ps[0].n_states, ps[0].n_io
    A, B, C, D = (np.array([getattr(q, x) for q in ps])[rm] for x in "ABCD")
    dn = np.array([fq.norm2(q.D) for q in ps])[rm]
    with np.errstate(all="ignore"):
        G, mag = fq.lu_responses(A, B, C, D, w, dn)
        good = np.all(np.isfinite(G), axis=(1, 2)) & np.isfinite(mag)
        hi = np.full(w.size, np.nan)
        fine = good.copy()
        if np.any(good):
            lam = fq._phi_min(G[good])
            scale = np.maximum(np.maximum(norm2_stack(G[good]), floors[rm[good]]), fq._TINY)
            rnd = fq._NOISE * (n + m) * fq._EPS * mag[good]
            hg = (lam + rnd) / scale
            lo = (lam - rnd) / scale
            hi[good] = hg
            fine[good] = (hg >= 0) & ~((lo < -tol.witness) & (hg >= -tol.witness))
    return hi, fine


def _tail(mem: _Plain, pts: Array, w_all: Array, answer: fq._Answer, floor: float,
          tol: Tolerances, first: float) -> fq.DefinitionResult:
    """The steps' sweep of a plain member from its samples on (its modal stage answered)."""
    resp = fq._Response(mem.ps)
    sweep = fq._Sweep(resp, tol.witness, floor)
    if answer is not None:
        sweep.attach(answer[0], w_all, answer[1])
    alpha = mem.sc.alpha
    at_poles = np.isin(pts, fq._merge(np.concatenate([
        np.abs(mem.poles.imag), np.abs(mem.poles), np.abs(mem.screen.poles.imag) / alpha])))
    t = fq._Tail(mem.plant, mem.ps, mem.sc, resp, sweep, pts, np.zeros(pts.size, dtype=bool),
                 pts, at_poles, mem.cross, "", "", fq.static_gain_scale(mem.plant))
    try:
        return fq._sweep_tail(t, tol, first)
    except fq._NUMERICAL as exc:
        return fq.numerical_failure(exc)
