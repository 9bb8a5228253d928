"""Cheapest-first construction of NI-lemma candidates.

Each route yields a candidate ``Y`` in the *original* coordinates of the plant, or the reason
it could not; the caller (:func:`nicert.certify`) accepts a candidate only after the
independent check :func:`nicert.check_lemma`. Routes are entries of a registry
(:data:`REGISTRY`, one :class:`Route` each: how to build ``Y``, a cost model in units of one
``eig(A)`` and a size cap), tried in the order of :data:`ROUTES`:

``mechanical``
    Second-order structure ``A = [[0, I], [-M^-1 K, -M^-1 D]]`` with collocated input and
    output (:mod:`nicert.ni.lemma.mechanical`): ``Y = blkdiag(K^-1, M^-1)`` directly.
``modal``
    Block-diagonal ``Y`` in scaled real modal coordinates, one small lemma per mode — the
    closed form for sums of modes with PSD residues and first-order lags.
``modal-riccati``
    Coupled ``Y`` in the same coordinates: equality eliminated, forced faces removed, the
    remaining Riccati inequality solved by its central solution (non-proportional damping).
``schur-riccati``
    The same without modal coordinates (defective or ill-conditioned eigenvectors): an
    ordered real Schur split of the imaginary-axis part and the Riccati route on the rest.
``modal-refined``
    The modal routes on eigenpairs refined in ball arithmetic, ``Y`` assembled in ball
    arithmetic (:mod:`nicert.ni.lemma.refined`): for coordinates of condition ``1e4`` and more,
    where the float ``Y`` fails the Lyapunov check by its own rounding.
``sdp``
    The reduced SDP (equality eliminated, faces removed, margin maximised) with Clarabel.

For groups of plants, :func:`prepare_many` and :func:`modal_candidates_many` run
:func:`prepare` and the ``modal`` route on stacks of the members of one size (batched LAPACK,
array expressions); :func:`prepare` and the ``modal`` route of one plant are the same code on
a stack of one, and no member's answer depends on the other members.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from nicert.models.plant import Plant, Scaling
from nicert.ni.lemma.blocks import first_order_blocks, mode_blocks
from nicert.ni.lemma.coupled import coupled_candidates
from nicert.ni.lemma.lossless import LosslessFailure, lossless_Y
from nicert.ni.lemma.mechanical import MechanicalFailure, mechanical_Y
from nicert.ni.lemma.modal import ModalFailure, ModalForm, modal_forms
from nicert.ni.lemma.reductions import Chain, Congruence, Rescale
from nicert.ni.lemma.refined import refined_modal
from nicert.ni.lemma.riccati import THETAS, RiccatiFailure, riccati_extremes
from nicert.ni.lemma.sdp import ReducedProblem, solve_reduced
from nicert.ni.lemma.structure import StructureError, block_split, reduce_problem

__all__ = ["REGISTRY", "ROUTES", "Candidate", "Prepared", "Route", "candidates",
           "modal_candidates_many", "prepare", "prepare_many"]

Array = NDArray[Any]
_T = TypeVar("_T")
_EXPECTED = (StructureError, RiccatiFailure, LosslessFailure, ModalFailure, MechanicalFailure,
             np.linalg.LinAlgError, ValueError)


@dataclass(frozen=True)
class Candidate:
    """A candidate ``Y`` (original coordinates) or why a route produced none."""

    route: str
    Y: Array | None
    reason: str = ""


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
    eig_seconds : float
        Wall-clock time of the one ``eig`` (the unit of the routes' cost models).
    """

    plant: Plant
    scaled: Plant
    sc: Scaling
    b: Array | None
    poles: NDArray[np.complex128]
    modal: ModalForm | None
    modal_reason: str
    eig_seconds: float = 0.0


def prepare(plant: Plant) -> Prepared:
    """Scale the plant, compute its eigen-decomposition and modal form once.

    The result is memoized in :attr:`Plant.memo` (a plant is immutable), so the pole screen,
    the minimality test and every route share one eigen-decomposition and one modal form.
    It is :func:`prepare_many` of one plant (the same stacked core on a stack of one).

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    Prepared
    """
    done = plant.memo.get("prepared")
    if isinstance(done, Prepared):
        return done
    (out,) = _prepare_group([plant])
    if isinstance(out, np.linalg.LinAlgError):
        raise out
    plant.memo["prepared"] = out
    return out


def prepare_many(plants: Sequence[Plant]) -> list[Prepared]:
    """:func:`prepare` for a group of plants, vectorized over the members of one size.

    The ``-A^{-1} B`` solve and the modal form (:func:`nicert.ni.lemma.modal.modal_forms`)
    run as batched LAPACK calls and array expressions on a stack of the members of each
    size ``(n, m)``; a member's answer does not depend on the others (a member whose stacked
    solve fails is solved alone). Each result is stored in ``plant.memo["prepared"]``, where
    :func:`prepare` (and so :func:`nicert.certify`) finds it.

    Parameters
    ----------
    plants : sequence of Plant

    Returns
    -------
    list of Prepared
        In the order of ``plants`` (the same object for a plant given twice).

    Raises
    ------
    numpy.linalg.LinAlgError
        If the ``eig`` of a member fails (as :func:`prepare` of it would), after every
        other member's result has been stored.
    """
    out: list[Prepared | None] = [None] * len(plants)
    groups: dict[tuple[int, int], dict[int, list[int]]] = {}
    for i, p in enumerate(plants):
        done = p.memo.get("prepared")
        if isinstance(done, Prepared):
            out[i] = done
        else:
            groups.setdefault((p.n_states, p.n_io), {}).setdefault(id(p), []).append(i)
    errors: list[np.linalg.LinAlgError] = []
    for (n, _m), group in groups.items():
        where = list(group.values())
        for part in _chunks(where, n):
            for pos, prep in zip(part, _prepare_group([plants[ix[0]] for ix in part]),
                                 strict=True):
                if isinstance(prep, np.linalg.LinAlgError):
                    errors.append(prep)
                    continue
                prep.plant.memo["prepared"] = prep
                for i in pos:
                    out[i] = prep
    if errors:
        raise errors[0]
    return [o for o in out if o is not None]


#: Largest number of entries of one stacked ``(K, n, n)`` array (32 MiB of floats): larger
#: groups are computed in chunks (members are independent, so the chunking changes nothing).
_STACK_ENTRIES = 1 << 22


def _chunks(items: list[_T], n: int) -> Iterator[list[_T]]:
    """``items`` in consecutive chunks whose ``(K, n, n)`` stacks stay within the budget."""
    size = max(1, _STACK_ENTRIES // max(n * n, 1))
    for s in range(0, len(items), size):
        yield items[s:s + size]


def _solve_many(A: Array, B: Array) -> list[Array | np.linalg.LinAlgError]:
    """``A_k^{-1} B_k`` for a stack; a member whose solve fails gets its own error."""
    if A.shape[0] == 0:
        return []
    try:
        return list(np.linalg.solve(A, B))
    except np.linalg.LinAlgError:  # one singular member fails the stack: each alone
        out: list[Array | np.linalg.LinAlgError] = []
        for k in range(A.shape[0]):
            try:
                out.append(np.linalg.solve(A[k:k + 1], B[k:k + 1])[0])
            except np.linalg.LinAlgError as exc:
                out.append(exc.with_traceback(None))  # no frame cycle kept
        return out


def _prepare_group(plants: list[Plant]) -> list[Prepared | np.linalg.LinAlgError]:
    """:func:`prepare_many` of distinct plants of one size (none memoized); a member whose
    ``eig`` fails gets its error."""
    scs = [p.scaling() for p in plants]
    scaled = [Rescale(sc).apply(p) for p, sc in zip(plants, scs, strict=True)]
    out: list[Prepared | np.linalg.LinAlgError | None] = [None] * len(plants)
    good: list[int] = []
    eigs, secs = [], []
    for k, q in enumerate(scaled):
        t0 = time.perf_counter()
        try:
            eig = q.eigen()
        except np.linalg.LinAlgError as exc:
            out[k] = exc.with_traceback(None)
            continue
        secs.append(time.perf_counter() - t0)
        eigs.append(eig)
        good.append(k)
    done = _prepared([plants[k] for k in good], [scs[k] for k in good],
                     [scaled[k] for k in good], eigs, secs)
    for k, prep in zip(good, done, strict=True):
        out[k] = prep
    return [o for o in out if o is not None]


def _prepared(plants: list[Plant], scs: list[Scaling], scaled: list[Plant],
              eigs: list[tuple[NDArray[np.complex128], NDArray[np.complex128]]],
              secs: list[float]) -> list[Prepared]:
    """The stacked core of :func:`prepare_many`: members of one size with their scaling,
    scaled plant, ``eig`` of it and its time."""
    if not plants:
        return []
    lam = np.array([e[0] for e in eigs])  # np.array of a list: np.stack, with less overhead
    absl = np.abs(lam)
    regular = absl.min(axis=1) > 1e-13 * np.maximum(absl.max(axis=1), 1e-300)
    idx = np.nonzero(regular)[0].tolist()
    bs: list[Array | None] = [None] * len(plants)
    mfs: list[ModalForm | None] = [None] * len(plants)
    reasons = ["A is singular"] * len(plants)
    if idx:
        A = np.array([scaled[k].A for k in idx])
        B = np.array([scaled[k].B for k in idx])
        C = np.array([scaled[k].C for k in idx])
        V = np.array([eigs[k][1] for k in idx])
        forms = modal_forms(A, B, C, (lam if len(idx) == len(plants) else lam[idx], V))
        for k, x, form in zip(idx, _solve_many(A, B), forms, strict=True):
            if isinstance(x, np.linalg.LinAlgError):
                # an exactly zero pivot although no eigenvalue is tiny (rigid bodies whose
                # eig is ~1e-8): the factorization of old, which gives a non-finite b
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", sla.LinAlgWarning)
                    bs[k] = -sla.lu_solve(sla.lu_factor(scaled[k].A, check_finite=False),
                                          scaled[k].B, check_finite=False)
            else:
                bs[k] = -x
            if isinstance(form, ModalFailure):
                reasons[k] = f"modal form unavailable: {form}"
            else:
                mfs[k], reasons[k] = form, ""
    return [Prepared(plant=p, scaled=q, sc=sc, b=b, poles=np.asarray(e[0] * sc.alpha,
                                                                      dtype=complex),
                     modal=mf, modal_reason=r, eig_seconds=t)
            for p, q, sc, b, e, mf, r, t in zip(plants, scaled, scs, bs, eigs, mfs, reasons,
                                                secs, strict=True)]


def modal_candidates_many(plants: Sequence[Plant]) -> list[Candidate]:
    """The ``modal`` route's candidate for a group of plants, vectorized by size.

    For each plant exactly what ``candidates(prepare(plant), routes=("modal",))`` yields
    first: the closed-form block-diagonal ``Y`` in modal coordinates (the blocks of all
    members of one size in one array computation), mapped back to the plant's coordinates,
    or the reason there is none. The candidates are proposals: only the checker decides.

    Parameters
    ----------
    plants : sequence of Plant

    Returns
    -------
    list of Candidate
        In the order of ``plants``.
    """
    preps = prepare_many(plants)
    out: list[Candidate | None] = [None] * len(plants)
    groups: dict[tuple[int, int], list[int]] = {}
    for i, prep in enumerate(preps):
        if prep.b is None:
            out[i] = Candidate("modal", None, "A is singular")
        elif prep.modal is None:
            out[i] = Candidate("modal", None, prep.modal_reason)
        else:
            groups.setdefault((prep.plant.n_states, prep.plant.n_io), []).append(i)
    for (n, _m), idx in groups.items():
        for part in _chunks(idx, n):
            built = _modal_many([_Work(preps[i]) for i in part])
            for i, red in zip(part, built, strict=True):
                out[i] = _candidate("modal", red)
    return [o for o in out if o is not None]


def _conditioning(Y: Array) -> float:
    d = np.sqrt(np.abs(np.diag(Y))) + 1e-300
    ev = np.linalg.eigvalsh(Y / d[:, None] / d[None, :])
    return float(ev[0] / max(ev[-1], 1e-300))


def _stable_Y(A: Array, C: Array, b: Array, rtol: float = 1e-9) -> Array:
    """``Y`` for a stable block: the two common face patterns first, else the general reduction."""
    with np.errstate(all="ignore"):
        Yc, ok = coupled_candidates(A[None], C[None], b[None])
    if ok[0]:
        return np.asarray(Yc[0])
    red = reduce_problem(A, C, b, rtol=rtol)
    if red.U.shape[1] == 0:
        return red.Y(None)
    zmin, zmax = riccati_extremes(red)
    return max((red.Y(zmin + th * (zmax - zmin)) for th in THETAS), key=_conditioning)


def _b(w: Prepared) -> Array:
    if w.b is None:  # pragma: no cover - candidates() returns early
        raise StructureError("A is singular")
    return w.b


def _is_pd(Y: Array) -> bool:
    return bool(np.all(np.isfinite(Y)) and np.linalg.eigvalsh(0.5 * (Y + Y.T))[0] > 0)


@dataclass(frozen=True)
class Reduced:
    """A route's ``Y`` in its reduced coordinates and the chain that maps it back."""

    Y: Array
    chain: Chain


@dataclass
class _Work:
    """Per-call memo shared by the routes of one :func:`candidates` run (each thing once)."""

    prep: Prepared
    memo: dict[str, Any] = field(default_factory=dict)

    @property
    def scaled(self) -> Chain:
        """The chain to the balanced, normalised plant (where every float route works)."""
        return Chain((Rescale(self.prep.sc),))

    @property
    def modal(self) -> ModalForm:
        if self.prep.modal is None:  # pragma: no cover - the registry checks needs_modal
            raise ModalFailure(self.prep.modal_reason)
        return self.prep.modal

    def modal_b(self) -> Array:
        """``b = -A^{-1} B`` in modal coordinates, from the modal data themselves.

        ``-Am^{-1} Bm`` rather than ``T^{-1} b``: the closed-form blocks and the Riccati
        reduction solve ``Bm + Am Yz Cm^T = 0`` for the computed ``Am, Bm``, so ``b`` must be
        consistent with them (``T^{-1} b`` carries the rounding of ``T`` differently, and in
        coordinates of condition 1e4 the assembled ``Y`` then fails the Lyapunov check).
        """
        (b,) = _modal_b_many([self])
        if isinstance(b, np.linalg.LinAlgError):
            raise b
        return b

    def split(self) -> tuple[Array, Array, Array, Array, int]:
        """``(T, Az, Cz, bz, k)``: an ordered real Schur split of the lossless part."""
        if "split" not in self.memo:
            A, C = self.prep.scaled.A, self.prep.scaled.C
            T, k = block_split(A)
            Az, bz, Cz = Congruence(T).apply(A, _b(self.prep), C)  # b = -A^-1 B maps like B
            self.memo["split"] = (T, Az, Cz, bz, k)
        return self.memo["split"]


def _mechanical(w: _Work) -> Reduced:
    sc = w.prep.scaled
    return Reduced(mechanical_Y(sc.A, sc.B, sc.C), w.scaled)


def _modal_b_many(works: list[_Work]) -> list[Array | np.linalg.LinAlgError]:
    """:meth:`_Work.modal_b` of works of one size (memoized in each; one stacked solve)."""
    todo = [w for w in works if "modal_b" not in w.memo]
    if todo:
        Am = np.array([w.modal.Am for w in todo])
        Bm = np.array([w.modal.Bm for w in todo])
        for w, x in zip(todo, _solve_many(Am, Bm), strict=True):
            w.memo["modal_b"] = x if isinstance(x, np.linalg.LinAlgError) else -x
    return [w.memo["modal_b"] for w in works]


def _modal(w: _Work) -> Reduced:
    (red,) = _modal_many([w])
    if isinstance(red, Exception):
        raise red
    return red


def _modal_many(works: list[_Work]) -> list[Reduced | Exception]:
    """The ``modal`` route of works of one size: :func:`_modal_Yz_many` and its chain."""
    bs = _modal_b_many(works)
    live = [(k, b) for k, b in enumerate(bs) if not isinstance(b, Exception)]
    out: list[Reduced | Exception | None] = [
        b if isinstance(b, Exception) else None for b in bs]
    Yzs = _modal_Yz_many([works[k].modal for k, _ in live], [b for _, b in live])
    for (k, _), Yz in zip(live, Yzs, strict=True):
        w = works[k]
        out[k] = Yz if isinstance(Yz, Exception) else Reduced(
            Yz, w.scaled.then(Congruence(w.modal.T)))
    return [o for o in out if o is not None]


def _modal_Yz(mf: ModalForm, Ti_b: Array) -> Array:
    """Block-diagonal ``Y`` in the modal coordinates of ``mf`` (``Ti_b = -Am^{-1} Bm``)."""
    (Yz,) = _modal_Yz_many([mf], [Ti_b])
    if isinstance(Yz, Exception):
        raise Yz
    return Yz


def _modal_Yz_many(mfs: list[ModalForm], bs: list[Array]) -> list[Array | Exception]:
    """:func:`_modal_Yz` of modal forms of one size: the closed-form blocks of all members
    in one array computation; a member's failure is its own (the expected exception).

    The order of a member's failures is that of the construction: its lossless part, the
    stacked SVD of its mode blocks, a mode not NI on its own, a block without a positive
    definite solution.
    """
    K = len(mfs)
    if K == 0:
        return []
    n = mfs[0].Am.shape[0]
    Am = np.array([mf.Am for mf in mfs])
    Cm = np.array([mf.Cm for mf in mfs])
    Tb = np.array(bs)
    Yz = np.zeros((K, n, n))
    err: list[Exception | None] = [None] * K
    for k, mf in enumerate(mfs):
        q = mf.n_lossless
        if q:  # jointly: repeated lossless poles (MIMO residues of rank > 1) couple their blocks
            try:
                Yz[k, :q, :q] = lossless_Y(Am[k, :q, :q], Cm[k, :, :q], Tb[k, :q])
            except _EXPECTED as exc:
                err[k] = exc.with_traceback(None)
    rest: list[list[tuple[int, int, Array]]] = [[] for _ in range(K)]  # (start, size, closed)
    k1: list[int] = []
    s1: list[int] = []
    k2: list[int] = []
    s2: list[int] = []
    for k, mf in enumerate(mfs):
        for st, sz in mf.blocks:
            if st >= mf.n_lossless:
                (k1 if sz == 1 else k2).append(k)
                (s1 if sz == 1 else s2).append(st)
    if k1:
        kk, st1 = np.array(k1), np.array(s1)
        y, ok = first_order_blocks(Am[kk, st1, st1], np.ascontiguousarray(Cm[kk, :, st1]),
                                   np.ascontiguousarray(Tb[kk, st1]), rtol=_BLOCK_RTOL)
        Yz[kk[ok], st1[ok], st1[ok]] = y[ok]
        for k, st, yy in zip(kk[~ok], st1[~ok], y[~ok], strict=True):
            rest[k].append((int(st), 1, np.array([[yy]])))
    if k2:
        kk, st2 = np.array(k2), np.array(s2)
        ii = st2[:, None] + np.arange(2)[None, :]
        m = Cm.shape[1]
        # flat indices into the contiguous stacks (one take each: cheaper than 3 index arrays)
        blk = (kk * (n * n))[:, None, None] + ii[:, :, None] * n + ii[:, None, :]
        Ak = Am.take(blk)
        Ck = Cm.take((kk * (m * n))[:, None, None] + np.arange(m)[None, :, None] * n
                     + ii[:, None, :])
        bk = Tb.take((kk * (n * m))[:, None, None] + ii[:, :, None] * m
                     + np.arange(m)[None, None, :])
        Yk, ok, infeasible = _mode_blocks_many(Ak, Ck, bk, kk, err)
        if infeasible.any():
            count = np.bincount(kk[infeasible], minlength=K)
            for j in np.nonzero(count)[0]:
                if err[j] is None:
                    err[j] = StructureError(
                        f"{int(count[j])} mode(s) are not NI on their own: the modes are "
                        "coupled, no block-diagonal Y exists")
        Yz.put(blk[ok], Yk[ok])
        for j in np.nonzero(~ok)[0]:
            rest[kk[j]].append((int(st2[j]), 2, Yk[j]))
    for k in range(K):
        if err[k] is None and rest[k]:
            try:
                _rest_blocks(Yz[k], Am[k], Cm[k], Tb[k], rest[k])
            except StructureError as exc:
                err[k] = exc.with_traceback(None)
    return [Yz[k] if err[k] is None else err[k] for k in range(K)]  # type: ignore[misc]


def _mode_blocks_many(Ak: Array, Ck: Array, bk: Array, owner: Array,
                      err: list[Exception | None]) -> tuple[Array, Array, Array]:
    """:func:`mode_blocks` of the 2x2 blocks of several members (``owner``: the member of
    each block). Its SVD fails for the whole array when one member's data are not finite:
    then each member's blocks are solved alone, and a member whose SVD fails gets the error
    in ``err`` (its blocks are marked neither solved nor infeasible)."""
    reach = _face_reach(Ck, bk, owner)
    try:
        return mode_blocks(Ak, Ck, bk, rtol=_BLOCK_RTOL, reach=reach)
    except np.linalg.LinAlgError:
        L = Ak.shape[0]
        Yk, ok, inf = np.zeros((L, 2, 2)), np.zeros(L, dtype=bool), np.zeros(L, dtype=bool)
        for k in np.unique(owner):
            j = np.nonzero(owner == k)[0]
            try:
                Yk[j], ok[j], inf[j] = mode_blocks(Ak[j], Ck[j], bk[j], rtol=_BLOCK_RTOL,
                                                   reach=reach[j])
            except np.linalg.LinAlgError as exc:
                if err[k] is None:
                    err[k] = exc.with_traceback(None)
        return Yk, ok, inf


def _face_reach(Ck: Array, bk: Array, owner: Array) -> Array:
    """Per-block reach of the move onto the face ``M = 0`` (see :data:`_FACE_REACH`).

    A mode whose weight ``||C_k|| ||b_k||`` (the size of its ``G(0)`` term) is at most
    :data:`_NEGLIGIBLE_MODE` times the largest of its member's modes is numerically
    uncontrollable and unobservable: its modal data are rounding of the rest of the plant, far
    off in relative terms, so it may be moved any distance up to ``|phi|`` (reach 1). The
    assembled ``Y`` is checked as always; a block no larger reach could move stays as before.
    """
    g = (np.linalg.norm(Ck.reshape(Ck.shape[0], -1), axis=1)
         * np.linalg.norm(bk.reshape(bk.shape[0], -1), axis=1))
    gmax = np.zeros(int(owner.max()) + 1 if owner.size else 0)
    np.maximum.at(gmax, owner, g)
    return np.where(g <= _NEGLIGIBLE_MODE * gmax[owner], 1.0, _FACE_REACH)


def _rest_blocks(Yz: Array, Am: Array, Cm: Array, Ti_b: Array,
                 rest: list[tuple[int, int, Array]]) -> None:
    """Fill the blocks the closed forms did not solve into ``Yz`` (one member)."""
    for start, size, closed in rest:
        sl = slice(start, start + size)
        Ak2, Ck2, bk2 = Am[sl, sl], Cm[:, sl], Ti_b[sl]
        # a mode's own data carry the rounding of the whole eigendecomposition: judge its
        # faces with a looser tolerance; when that solve fails or gives an indefinite block,
        # keep the closed form if it is positive definite (the assembled Y is verified anyway:
        # lightly damped modes in ill-conditioned coordinates fail the per-block test by
        # rounding alone)
        try:
            Yb: Array | None = _stable_Y(Ak2, Ck2, bk2, _BLOCK_RTOL)
        except _EXPECTED:
            Yb = None
        if Yb is None or not _is_pd(Yb):
            if not _is_pd(closed):
                raise StructureError(f"no positive definite block for the mode at state {start}")
            Yb = closed
        Yz[sl, sl] = Yb


def _split_Yz(Az: Array, Cz: Array, bz: Array, k: int, rtol: float) -> Array:
    """``Y`` for a realization whose first ``k`` states are the lossless part (jointly)."""
    n = Az.shape[0]
    Yz = np.zeros((n, n))
    if k:  # jointly: repeated lossless poles (MIMO residues of rank > 1) couple their blocks
        Yz[:k, :k] = lossless_Y(Az[:k, :k], Cz[:, :k], bz[:k])
    if k < n:
        Yz[k:, k:] = _stable_Y(Az[k:, k:], Cz[:, k:], bz[k:], rtol)
    return Yz


def _modal_riccati(w: _Work) -> Reduced:
    mf = w.modal
    # modal data carry the rounding of the eigendecomposition: faces at the modal tolerance
    return Reduced(_split_Yz(mf.Am, mf.Cm, w.modal_b(), mf.n_lossless, _BLOCK_RTOL),
                   w.scaled.then(Congruence(mf.T)))


def _schur_riccati(w: _Work) -> Reduced:
    T, Az, Cz, bz, k = w.split()
    return Reduced(_split_Yz(Az, Cz, bz, k, 1e-9), w.scaled.then(Congruence(T)))


def _modal_refined(w: _Work) -> Reduced:
    p = w.prep.plant
    rm = refined_modal(p.A, p.B, p.C)
    mf = rm.form
    bz = -np.linalg.solve(mf.Am, mf.Bm)
    try:
        Yz = _modal_Yz(mf, bz)
    except _EXPECTED:
        Yz = _split_Yz(mf.Am, mf.Cm, bz, mf.n_lossless, _BLOCK_RTOL)
    return Reduced(Yz, Chain((rm,)))  # from the given plant, the congruence in balls


def _sdp(w: _Work) -> Reduced:
    mf = w.prep.modal
    if mf is not None:
        T, Az, Cz, bz, k = mf.T, mf.Am, mf.Cm, w.modal_b(), mf.n_lossless
    else:
        T, Az, Cz, bz, k = w.split()
    n = Az.shape[0]
    Yz = np.zeros((n, n))
    if k:
        Yz[:k, :k] = lossless_Y(Az[:k, :k], Cz[:, :k], bz[:k])
    if k < n:
        if n - k > SDP_MAX_STATES:
            raise RiccatiFailure(f"{n - k} states exceed the SDP fallback's limit "
                                 f"{SDP_MAX_STATES} (its cost grows like n^6)")
        red = reduce_problem(Az[k:, k:], Cz[:, k:], bz[k:])
        res = solve_reduced(ReducedProblem(A=red.A / _lmi_scale(red.A), Y0=red.Y0, U=red.U,
                                           W=red.W))
        if res.Y is None:
            raise RiccatiFailure(f"reduced SDP: {res.status}: {res.message}")
        Yz[k:, k:] = res.Y
    return Reduced(Yz, w.scaled.then(Congruence(T)))


def _lmi_scale(A: Array) -> float:
    """``||A||_2``, the factor that gives the reduced SDP its ``O(1)`` state matrix (1 if 0).

    The LMI ``W^T (A Y + Y A^T) W <= 0`` is positively homogeneous in ``A`` and the equality
    is encoded in ``Y0`` and ``U``, so ``A / ||A||_2`` has the same feasible ``Y``; only the
    margin's balance between ``Y > 0`` and the LMI changes. Modal coordinates need it: their
    ``||Am||_2`` is the spectral radius, which for a balanced, normalised plant in
    ill-conditioned coordinates is far below one (random NI plants with ``condition=1e2``:
    ``1e-4 .. 1e-2``), and with the LMI's entries that small Clarabel stopped with
    ``NumericalError`` at its first iteration.
    """
    s = float(np.linalg.norm(A, 2))
    return s if np.isfinite(s) and s > 0.0 else 1.0


_BLOCK_RTOL = 1e-6
#: How far (relative to the mode's own ``Y_k u``) a mode whose ``M`` is positive beyond the
#: rounding slack may be moved onto its face ``M = 0`` (see ``blocks._onto_face``): ten times
#: that slack. A weak mode's modal data in coordinates of condition 1e6 are this far off
#: (gauss n = 2000: one mode, 1.3e-3). A heuristic of the construction, not of the verdict:
#: the assembled ``Y`` (and so the changed ``b``) is checked independently.
_FACE_REACH = 1e-2
#: A mode whose ``||C_k|| ||b_k||`` is at most this fraction of the largest of its plant's is
#: negligible: its move onto the face may reach ``|phi|`` (see :func:`_face_reach`). One drawn
#: residue ``psi^2 = 7e-19`` among ``O(1)`` ones (random_ni_plant(20, 1, rng=1056), weight
#: ratio 5e-20) needs a move of 5.7e-2 ``|phi|`` in coordinates of condition 1e2.
_NEGLIGIBLE_MODE = 1e-12
#: Largest stable part handed to the SDP fallback (its cost grows like ``n^6``).
SDP_MAX_STATES = 30
#: Largest plant handed to the Riccati routes: their Hamiltonian has ``2n`` states, so one
#: eigen-decomposition of it costs about ten ``eig(A)`` (see the costs in REGISTRY).
RICCATI_MAX_STATES = 1000
#: Largest plant handed to the refined modal route (ball arithmetic, ``O(n^3)`` products at
#: 160 bits: about 1 s at n = 120 on this machine).
REFINED_MAX_STATES = 200

@dataclass(frozen=True)
class Route:
    """One way to construct an NI-lemma candidate.

    Attributes
    ----------
    name : str
        The route's name (as in :data:`ROUTES` and in certificates).
    build : callable
        ``build(work) -> Reduced``: ``Y`` in the route's reduced coordinates with the chain
        of :mod:`nicert.ni.lemma.reductions` that maps it back; raises one of the expected failures
        with the reason.
    cost : float
        Estimated wall-clock time in units of one ``eig(A)`` of the same plant (used with a
        deadline: a route that would not finish in time is skipped).
    max_states : int or None
        Size cap: larger plants are not tried (the reason says so). ``None`` for the routes
        whose cost stays below one ``eig(A)`` at every size (they scale like it).
    needs_modal : bool
        Whether the route needs the modal form.
    """

    name: str
    build: Callable[[_Work], Reduced] = field(repr=False)
    cost: float
    max_states: int | None = None
    needs_modal: bool = False


#: The routes, cheapest first. Costs: the route's own time over one eig(A), measured on
#: random NI plants (mechanical, modal: n = 200..2000, <= 0.25; modal-riccati 8-11 and
#: schur-riccati 7-12 at n = 200..800), rounded up.
REGISTRY: dict[str, Route] = {r.name: r for r in (
    Route("mechanical", _mechanical, cost=0.5),
    Route("modal", _modal, cost=0.5, needs_modal=True),
    Route("modal-riccati", _modal_riccati, cost=12.0, max_states=RICCATI_MAX_STATES,
          needs_modal=True),
    Route("schur-riccati", _schur_riccati, cost=15.0, max_states=RICCATI_MAX_STATES),
    Route("modal-refined", _modal_refined, cost=400.0, max_states=REFINED_MAX_STATES),
    Route("sdp", _sdp, cost=50.0),  # capped inside: SDP_MAX_STATES stable states
)}

ROUTES: tuple[str, ...] = tuple(REGISTRY)


def candidates(prep: Prepared, *, routes: tuple[str, ...] = ROUTES,
               deadline: float | None = None) -> Iterator[Candidate]:
    """Yield NI-lemma candidates for a prepared plant, cheapest route first.

    Parameters
    ----------
    prep : Prepared
        From :func:`prepare` of a minimal realization with ``det A != 0``.
    routes : tuple of str
        Subset and order of :data:`ROUTES` to try.
    deadline : float, optional
        A :func:`time.monotonic` time. A route whose cost model (its :attr:`Route.cost`
        times ``prep.eig_seconds``) says it would end after the deadline is skipped with the
        reason ``"time limit: ..."``; once the deadline has passed, every remaining route is
        reported with the reason ``"time limit reached"`` and the iteration stops.

    Yields
    ------
    Candidate
        ``Y`` in the plant's coordinates (unverified), or ``None`` with the reason.
    """
    unknown = [r for r in routes if r not in REGISTRY]
    if unknown:
        raise ValueError(f"argument 'routes': unknown route(s) {unknown}; choose from {ROUTES}")
    if prep.b is None:
        for name in routes:
            yield Candidate(name, None, "A is singular")
        return
    work = _Work(prep)
    n = prep.plant.n_states
    for i, name in enumerate(routes):
        route = REGISTRY[name]
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                for later in routes[i:]:
                    yield Candidate(later, None, "time limit reached")
                return
            estimate = route.cost * prep.eig_seconds
            if estimate > left:
                yield Candidate(name, None, f"time limit: estimated {estimate:.3g} s "
                                f"({route.cost:g} x eig), {left:.3g} s left")
                continue
        if route.max_states is not None and n > route.max_states:
            yield Candidate(name, None, f"{n} states exceed the route's size cap "
                            f"{route.max_states}")
            continue
        if route.needs_modal and prep.modal is None:
            yield Candidate(name, None, prep.modal_reason)
            continue
        try:
            built: Reduced | Exception = route.build(work)
        except _EXPECTED as exc:
            # kept as a value: without its traceback (frame -> exception -> frame cycles
            # would hold every member's arrays until the cyclic collector runs)
            built = exc.with_traceback(None)
        yield _candidate(name, built)


def _candidate(name: str, built: Reduced | Exception) -> Candidate:
    """A route's candidate in the plant's coordinates, or why there is none."""
    if isinstance(built, Exception):
        return Candidate(name, None, f"{type(built).__name__}: {built}")
    try:
        Y = built.chain.invert(built.Y)
    except _EXPECTED as exc:
        return Candidate(name, None, f"{type(exc).__name__}: {exc}")
    if not np.isfinite(Y).all():
        return Candidate(name, None, "candidate has non-finite entries")
    return Candidate(name, Y)
