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

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from nicert.lemma.lossless import LosslessFailure, lossless_Y
from nicert.lemma.modal import ModalFailure, ModalForm, modal_form
from nicert.lemma.riccati import RiccatiFailure, riccati_Z
from nicert.lemma.structure import Reduction, StructureError, block_split, reduce_problem
from nicert.plant import Plant, Scaling

__all__ = ["ROUTES", "Candidate", "candidates"]

Array = NDArray[np.float64]
_EXPECTED = (StructureError, RiccatiFailure, LosslessFailure, ModalFailure,
             np.linalg.LinAlgError, ValueError)


@dataclass(frozen=True)
class Candidate:
    """A candidate ``Y`` (original coordinates) or why a route produced none."""

    route: str
    Y: Array | None
    reason: str = ""


@dataclass(frozen=True)
class _Work:
    """Data shared by the routes of one plant (computed once)."""

    plant: Plant
    scaled: Plant
    sc: Scaling
    b: Array  # -A^{-1} B of the scaled plant


def _stable_Y(A: Array, C: Array, b: Array) -> tuple[Array, Reduction]:
    red = reduce_problem(A, C, b)
    return red.Y(riccati_Z(red)), red


def _assemble(T: Array, Yz: Array, w: _Work) -> Array:
    Ys = T @ Yz @ T.T
    return w.sc.unscale_Y(0.5 * (Ys + Ys.T))


def _modal(w: _Work, mf: ModalForm) -> Array:
    Ti_b = np.linalg.solve(mf.T, w.b)
    n = mf.Am.shape[0]
    Yz = np.zeros((n, n))
    for start, size in mf.blocks:
        sl = slice(start, start + size)
        Ak, Ck, bk = mf.Am[sl, sl], mf.Cm[:, sl], Ti_b[sl]
        if start < mf.n_lossless:
            Yz[sl, sl] = lossless_Y(Ak, Ck, bk)
        else:
            Yz[sl, sl] = _stable_Y(Ak, Ck, bk)[0]
    return _assemble(mf.T, Yz, w)


def _split_solve(w: _Work, T: Array, Az: Array, Cz: Array, bz: Array, k: int,
                 lossless_blocks: tuple[tuple[int, int], ...] | None) -> Array:
    n = Az.shape[0]
    Yz = np.zeros((n, n))
    if k:
        if lossless_blocks:
            for start, size in lossless_blocks:
                sl = slice(start, start + size)
                Yz[sl, sl] = lossless_Y(Az[sl, sl], Cz[:, sl], bz[sl])
        else:
            Yz[:k, :k] = lossless_Y(Az[:k, :k], Cz[:, :k], bz[:k])
    if k < n:
        Yz[k:, k:] = _stable_Y(Az[k:, k:], Cz[:, k:], bz[k:])[0]
    return _assemble(T, Yz, w)


def _modal_riccati(w: _Work, mf: ModalForm) -> Array:
    bz = np.linalg.solve(mf.T, w.b)
    k = mf.n_lossless
    loss = tuple(bl for bl in mf.blocks if bl[0] < k)
    return _split_solve(w, mf.T, mf.Am, mf.Cm, bz, k, loss)


def _schur_riccati(w: _Work) -> Array:
    A, C = w.scaled.A, w.scaled.C
    T, k = block_split(A)
    Az = np.linalg.solve(T, A @ T)
    bz = np.linalg.solve(T, w.b)
    return _split_solve(w, T, Az, C @ T, bz, k, None)


def _sdp(w: _Work, mf: ModalForm | None) -> Array:
    from nicert.lemma.sdp import ReducedProblem, solve_reduced

    if mf is not None:
        T, Az, Cz = mf.T, mf.Am, mf.Cm
        k = mf.n_lossless
    else:
        T, k = block_split(w.scaled.A)
        Az = np.linalg.solve(T, w.scaled.A @ T)
        Cz = w.scaled.C @ T
    bz = np.linalg.solve(T, w.b)
    n = Az.shape[0]
    Yz = np.zeros((n, n))
    if k:
        Yz[:k, :k] = lossless_Y(Az[:k, :k], Cz[:, :k], bz[:k])
    if k < n:
        red = reduce_problem(Az[k:, k:], Cz[:, k:], bz[k:])
        res = solve_reduced(ReducedProblem(A=red.A, Y0=red.Y0, U=red.U, W=red.W))
        if res.Y is None:
            raise RiccatiFailure(f"reduced SDP: {res.status}: {res.message}")
        Yz[k:, k:] = res.Y
    return _assemble(T, Yz, w)


ROUTES: tuple[str, ...] = ("modal", "modal-riccati", "schur-riccati", "sdp")


def candidates(plant: Plant, *, routes: tuple[str, ...] = ROUTES) -> Iterator[Candidate]:
    """Yield NI-lemma candidates for ``plant``, cheapest route first.

    Parameters
    ----------
    plant : Plant
        A minimal realization with ``det A != 0`` (checked by the caller).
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
    scaled, sc = plant.scaled()
    lu = sla.lu_factor(scaled.A)
    work = _Work(plant=plant, scaled=scaled, sc=sc, b=-sla.lu_solve(lu, scaled.B))
    mf: ModalForm | None = None
    mf_reason = ""
    if any(r.startswith("modal") or r == "sdp" for r in routes):
        try:
            mf = modal_form(scaled.A, scaled.B, scaled.C)
        except (ModalFailure, np.linalg.LinAlgError) as exc:
            mf_reason = f"modal form unavailable: {exc}"
    for route in routes:
        fn: Callable[[], Array]
        if route == "modal":
            if mf is None:
                yield Candidate(route, None, mf_reason)
                continue
            fn = lambda mf=mf: _modal(work, mf)  # noqa: E731
        elif route == "modal-riccati":
            if mf is None:
                yield Candidate(route, None, mf_reason)
                continue
            fn = lambda mf=mf: _modal_riccati(work, mf)  # noqa: E731
        elif route == "schur-riccati":
            fn = lambda: _schur_riccati(work)  # noqa: E731
        else:
            fn = lambda mf=mf: _sdp(work, mf)  # noqa: E731
        try:
            Y = fn()
        except _EXPECTED as exc:
            yield Candidate(route, None, f"{type(exc).__name__}: {exc}")
            continue
        if not np.all(np.isfinite(Y)):
            yield Candidate(route, None, "candidate has non-finite entries")
            continue
        yield Candidate(route, Y)
