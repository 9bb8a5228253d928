"""Cheapest-first construction of NI-lemma candidates.

Each route yields a candidate ``Y`` in the *original* coordinates of the plant, or the reason
it could not; the caller (:func:`nicert.certify`) accepts a candidate only after the
independent check :func:`nicert.check_lemma`. Routes, in order:

``modal``
    Block-diagonal ``Y`` in scaled real modal coordinates, one small lemma per mode — the
    closed form for sums of modes with PSD residues and first-order lags.
``modal-riccati``
    Coupled ``Y`` in the same coordinates: equality eliminated, forced faces removed, the
    remaining Riccati inequality solved by its central solution (non-proportional damping).
``schur-riccati``
    The same without modal coordinates (defective or ill-conditioned eigenvectors): an
    ordered real Schur split of the imaginary-axis part and the Riccati route on the rest.
``sdp``
    The reduced SDP (equality eliminated, faces removed, margin maximised) with Clarabel.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from nicert.lemma.blocks import first_order_blocks, mode_blocks
from nicert.lemma.lossless import LosslessFailure, lossless_Y
from nicert.lemma.modal import ModalFailure, ModalForm, modal_form
from nicert.lemma.riccati import RiccatiFailure, riccati_extremes
from nicert.lemma.structure import Reduction, StructureError, block_split, reduce_problem
from nicert.plant import Plant, Scaling

__all__ = ["ROUTES", "Candidate", "Prepared", "candidates", "prepare", "stacked_candidate"]

Array = NDArray[Any]
_EXPECTED = (StructureError, RiccatiFailure, LosslessFailure, ModalFailure,
             np.linalg.LinAlgError, ValueError)


@dataclass(frozen=True)
class Candidate:
    """A candidate ``Y`` (original coordinates) or why a route produced none."""

    route: str
    Y: Array | None
    reason: str = ""
    variant: str = ""


@dataclass(frozen=True)
class Prepared:
    """Data shared by the pole screen, the minimality test and the routes (computed once).

    Attributes
    ----------
    plant : Plant
        The plant in its own coordinates.
    scaled : Plant
        The balanced, normalised plant (see :meth:`Plant.scaling`).
    sc : Scaling
        The scaling that maps ``scaled`` back to ``plant``.
    b : ndarray, shape (n, m)
        ``-A^{-1} B`` of the scaled plant (``None`` when ``A`` is singular).
    poles : ndarray of complex, shape (n,)
        Eigenvalues of the plant's ``A`` (one ``eig`` of the scaled ``A``, rescaled).
    modal : ModalForm or None
        Scaled real modal coordinates, when the eigenvectors are well conditioned.
    modal_reason : str
        Why ``modal`` is None.
    """

    plant: Plant
    scaled: Plant
    sc: Scaling
    b: Array | None
    poles: NDArray[np.complex128]
    modal: ModalForm | None
    modal_reason: str


def prepare(plant: Plant) -> Prepared:
    """Scale the plant, compute its eigen-decomposition and modal form once.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    Prepared
    """
    scaled, sc = plant.scaled()
    eig = np.linalg.eig(scaled.A)
    poles = np.asarray(eig[0] * sc.alpha, dtype=complex)
    mf: ModalForm | None = None
    reason = ""
    b: Array | None = None
    if np.min(np.abs(eig[0])) > 1e-13 * max(float(np.max(np.abs(eig[0]))), 1e-300):
        b = -sla.lu_solve(sla.lu_factor(scaled.A, check_finite=False), scaled.B,
                          check_finite=False)
        try:
            mf = modal_form(scaled.A, scaled.B, scaled.C, eigen=eig)
        except (ModalFailure, np.linalg.LinAlgError) as exc:
            reason = f"modal form unavailable: {exc}"
    else:
        reason = "A is singular"
    return Prepared(plant=plant, scaled=scaled, sc=sc, b=b, poles=poles, modal=mf,
                    modal_reason=reason)



#: Points between the extremal Riccati solutions that are tried, as fractions of the way
#: from the minimal to the maximal one; the best-conditioned ``Y`` is kept. The maximal
#: solution of a lightly damped plant can be orders of magnitude larger than the minimal
#: one, so the midpoint alone can leave ``Y`` too ill-conditioned to verify.
THETAS = (0.5, 0.05, 0.005, 5e-4, 5e-5)


def _conditioning(Y: Array) -> float:
    d = np.sqrt(np.abs(np.diag(Y))) + 1e-300
    ev = np.linalg.eigvalsh(Y / d[:, None] / d[None, :])
    return float(ev[0] / max(ev[-1], 1e-300))


def _stable_Y(A: Array, C: Array, b: Array, rtol: float = 1e-9) -> tuple[Array, Reduction]:
    red = reduce_problem(A, C, b, rtol=rtol)
    if red.U.shape[1] == 0:
        return red.Y(None), red
    zmin, zmax = riccati_extremes(red)
    best = max((red.Y(zmin + th * (zmax - zmin)) for th in THETAS), key=_conditioning)
    return best, red


def _b(w: Prepared) -> Array:
    if w.b is None:  # pragma: no cover - candidates() returns early
        raise StructureError("A is singular")
    return w.b


def _assemble(T: Array, Yz: Array, w: Prepared) -> Array:
    Ys = T @ Yz @ T.T
    return w.sc.unscale_Y(0.5 * (Ys + Ys.T))


def _modal(w: Prepared, mf: ModalForm) -> Array:
    Ti_b = np.linalg.solve(mf.T, _b(w))
    n = mf.Am.shape[0]
    Yz = np.zeros((n, n))
    ones = [st for st, sz in mf.blocks if sz == 1 and st >= mf.n_lossless]
    twos = [st for st, sz in mf.blocks if sz == 2 and st >= mf.n_lossless]
    rest: list[tuple[int, int]] = []
    k = mf.n_lossless
    if k:  # jointly: repeated lossless poles (MIMO residues of rank > 1) couple their blocks
        Yz[:k, :k] = lossless_Y(mf.Am[:k, :k], mf.Cm[:, :k], Ti_b[:k])
    if ones:
        idx = np.array(ones)
        y, ok = first_order_blocks(mf.Am[idx, idx], mf.Cm[:, idx].T, Ti_b[idx],
                                   rtol=_BLOCK_RTOL)
        Yz[idx[ok], idx[ok]] = y[ok]
        rest += [(int(st), 1) for st in idx[~ok]]
    if twos:
        idx = np.array(twos)
        ii = idx[:, None] + np.arange(2)[None, :]
        Ak = mf.Am[ii[:, :, None], ii[:, None, :]]
        Ck = np.transpose(mf.Cm[:, ii], (1, 0, 2))
        bk = Ti_b[ii]
        Yk, ok, infeasible = mode_blocks(Ak, Ck, bk, rtol=_BLOCK_RTOL)
        if np.any(infeasible):
            raise StructureError(
                f"{int(np.count_nonzero(infeasible))} mode(s) are not NI on their own: the "
                "modes are coupled, no block-diagonal Y exists")
        for j in np.nonzero(ok)[0]:
            st = int(idx[j])
            Yz[st:st + 2, st:st + 2] = Yk[j]
        rest += [(int(st), 2) for st in idx[~ok]]
    for start, size in rest:
        sl = slice(start, start + size)
        Ak2, Ck2, bk2 = mf.Am[sl, sl], mf.Cm[:, sl], Ti_b[sl]
        # a mode's own data carry the rounding of the whole eigendecomposition:
        # judge its faces with a looser tolerance (the assembled Y is verified anyway)
        Yz[sl, sl] = _stable_Y(Ak2, Ck2, bk2, _BLOCK_RTOL)[0]
    return _assemble(mf.T, Yz, w)


def _split_solve(w: Prepared, T: Array, Az: Array, Cz: Array, bz: Array, k: int,
                 rtol: float = 1e-9) -> Array:
    """``Y`` for a realization whose first ``k`` states are the lossless part (jointly)."""
    n = Az.shape[0]
    Yz = np.zeros((n, n))
    if k:  # jointly: repeated lossless poles (MIMO residues of rank > 1) couple their blocks
        Yz[:k, :k] = lossless_Y(Az[:k, :k], Cz[:, :k], bz[:k])
    if k < n:
        Yz[k:, k:] = _stable_Y(Az[k:, k:], Cz[:, k:], bz[k:], rtol)[0]
    return _assemble(T, Yz, w)


def _modal_riccati(w: Prepared, mf: ModalForm) -> Array:
    bz = np.linalg.solve(mf.T, _b(w))
    # modal data carry the rounding of the eigendecomposition: faces at the modal tolerance
    return _split_solve(w, mf.T, mf.Am, mf.Cm, bz, mf.n_lossless, _BLOCK_RTOL)


def _schur_riccati(w: Prepared) -> Array:
    A, C = w.scaled.A, w.scaled.C
    T, k = block_split(A)
    Az = np.linalg.solve(T, A @ T)
    bz = np.linalg.solve(T, _b(w))
    return _split_solve(w, T, Az, C @ T, bz, k)


def _sdp(w: Prepared, mf: ModalForm | None) -> Array:
    from nicert.lemma.sdp import ReducedProblem, solve_reduced

    if mf is not None:
        T, Az, Cz = mf.T, mf.Am, mf.Cm
        k = mf.n_lossless
    else:
        T, k = block_split(w.scaled.A)
        Az = np.linalg.solve(T, w.scaled.A @ T)
        Cz = w.scaled.C @ T
    bz = np.linalg.solve(T, _b(w))
    n = Az.shape[0]
    Yz = np.zeros((n, n))
    if k:
        Yz[:k, :k] = lossless_Y(Az[:k, :k], Cz[:, :k], bz[:k])
    if k < n:
        if n - k > SDP_MAX_STATES:
            raise RiccatiFailure(f"{n - k} states exceed the SDP fallback's limit "
                                 f"{SDP_MAX_STATES} (its cost grows like n^6)")
        red = reduce_problem(Az[k:, k:], Cz[:, k:], bz[k:])
        res = solve_reduced(ReducedProblem(A=red.A, Y0=red.Y0, U=red.U, W=red.W))
        if res.Y is None:
            raise RiccatiFailure(f"reduced SDP: {res.status}: {res.message}")
        Yz[k:, k:] = res.Y
    return _assemble(T, Yz, w)


_BLOCK_RTOL = 1e-6
#: Largest stable part handed to the SDP fallback.
SDP_MAX_STATES = 30

ROUTES: tuple[str, ...] = ("modal", "modal-riccati", "schur-riccati", "sdp")


def stacked_candidate(plant: Plant) -> Candidate:
    """The stacked implementation of the modal routes (:mod:`nicert.lemma.stacked`) on one plant.

    A second, independently written implementation with its own balancing, which settles
    some ill-conditioned plants the one-plant routes do not. It yields a candidate only for
    a stable plant with distinct poles that passes its PBH minimality test.
    """
    from nicert.lemma.stacked import modal_candidates

    with np.errstate(all="ignore"):
        Ys, ok, _poles, ric = modal_candidates(plant.A[None], plant.B[None], plant.C[None])
    name = "modal-riccati" if ric[0] else "modal"
    if ok[0]:
        return Candidate(name, Ys[0], variant="stacked")
    return Candidate(name, None, "stacked implementation: no candidate", variant="stacked")


def candidates(prep: Prepared, *, routes: tuple[str, ...] = ROUTES) -> Iterator[Candidate]:
    """Yield NI-lemma candidates for a prepared plant, cheapest route first.

    Parameters
    ----------
    prep : Prepared
        From :func:`prepare` of a minimal realization with ``det A != 0``.
    routes : tuple of str
        Subset and order of :data:`ROUTES` to try.

    Yields
    ------
    Candidate
        ``Y`` in the plant's coordinates (unverified), or ``None`` with the reason.
    """
    unknown = [r for r in routes if r not in ROUTES]
    if unknown:
        raise ValueError(f"argument 'routes': unknown route(s) {unknown}; choose from {ROUTES}")
    work = prep
    mf = prep.modal
    mf_reason = prep.modal_reason
    if prep.b is None:
        for route in routes:
            yield Candidate(route, None, "A is singular")
        return
    for route in routes:
        if route in ("modal", "modal-riccati") and mf is None:
            yield Candidate(route, None, mf_reason)
            continue
        try:
            if route == "modal":
                assert mf is not None
                Y = _modal(work, mf)
            elif route == "modal-riccati":
                assert mf is not None
                Y = _modal_riccati(work, mf)
            elif route == "schur-riccati":
                Y = _schur_riccati(work)
            else:
                Y = _sdp(work, mf)
        except _EXPECTED as exc:
            yield Candidate(route, None, f"{type(exc).__name__}: {exc}")
            continue
        if not np.all(np.isfinite(Y)):
            yield Candidate(route, None, "candidate has non-finite entries")
            continue
        yield Candidate(route, Y)
