"""Stacked not-NI stage of :func:`nicert.certify_many`: a frequency witness for many plants.

Plants of one size ``(n, m)`` are decided together as numpy arrays (batched LAPACK on the
stack, error bounds as array expressions), so the Python overhead of a per-plant pipeline is
paid once per stack, not once per plant:

1. routing (no verdict): a member goes on only if it has at most ``STACK_MAX`` states,
   ``D = D^T`` exactly, its float poles lie
   clearly in ``Re s < 0`` (``Re p < -STABLE_RTOL |p|``) and clearly distinct, every mode is clearly
   visible in ``C`` and ``B`` (no numerical reduction would be needed), and, for ``m > 1``, its
   float ``G(0)`` is clearly symmetric. Everything else is left to :func:`nicert.certify`, whose
   earlier stages (the feedthrough, integrator, minimality, pole and ``G(0)`` screens) would decide
   it there;
2. the search: ``G(jw)`` in modal form (one batched ``eig`` and ``solve``) at the float
   poles' moduli and imaginary parts, where a mode of negative gain shows;
   ``lambda_min(j(G - G^*))`` relative to ``max(||G(jw)||, ||G(0)||, ||D||)``;
3. the proof: the deepest sample of a member, if below ``-2 witness``, is proposed as a
   ``frequency`` witness and proved by :func:`nicert.ni.check.frequency_checks` on the
   stack: the same function :func:`nicert.check_witness` runs (on a stack of one) before its
   ball enclosure, so ``verify()`` of the certificate repeats the proof.

:func:`nicert.certify` runs the stage on a stack of one (:func:`frequency_witnesses`) before
its own Definition-1 test. A member the stage does not prove returns ``None`` and goes to
:func:`nicert.certify`. A
proved witness is a proof that the given plant is not NI, whatever the routes would find;
the routing keeps to plants where :func:`nicert.certify` reaches its own frequency-domain
witness (so the answer matches it, which ``tests/test_stack.py`` asserts). NI members are
not decided here: routed members without a witness go to the stacked NI stage of
:mod:`nicert.ni.stack_ni`, the rest to :func:`nicert.certify`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.models.plant import Plant
from nicert.ni.certificate import NICertificate, Status
from nicert.ni.check import Tolerances, Witness, frequency_checks
from nicert.ni.enclosures import WITNESS_BALL_MAX
from nicert.ni.frequency import frequency_witness

__all__ = ["DISTINCT_RTOL", "SINGLE_MAX", "STABLE_RTOL", "STACK_MAX", "VISIBLE_RTOL",
           "frequency_witnesses", "not_ni_certificate", "not_ni_stacked",
           "stacked_stage"]

Array = NDArray[Any]

#: Routing: a float pole ``p`` is clearly stable when ``Re p < -STABLE_RTOL |p|`` (the
#: certify pipeline's pole screen treats ``|Re p| <= 1e-9 |p|`` as on the axis).
STABLE_RTOL = 1e-6
#: Routing: mode ``k`` (right and left eigenvectors ``v_k``, ``w_k``) is clearly visible
#: when ``||w_k B|| > VISIBLE_RTOL ||w_k|| ||B||`` and ``||C v_k|| > VISIBLE_RTOL ||v_k||
#: ||C||``: the PBH test of :mod:`nicert.ni.lemma.modal` (at ``1e-10``) with a margin of 100,
#: so :func:`nicert.certify` finds the realization minimal and reduces nothing.
VISIBLE_RTOL = 1e-8
#: Routing: the float poles are clearly distinct (gaps above this fraction of the largest
#: ``|p|``; the modal form asks ``1e-8`` of its scale).
DISTINCT_RTOL = 1e-6
#: Proposal: a sample is proposed when its relative eigenvalue is below ``-PROPOSE``
#: times the witness floor (the early proposal of :func:`nicert.ni.definition.definition_test`).
PROPOSE = 2.0
#: Members above this order go to :func:`nicert.certify` (there the ``O(n^3)`` float
#: enclosure would cost more than the Python overhead the stack saves; it is also the
#: checker's limit, :data:`nicert.ni.enclosures.WITNESS_BALL_MAX`).
STACK_MAX = WITNESS_BALL_MAX
#: :func:`nicert.certify` runs the stage on a stack of one up to this order: above, one
#: ``eig`` dominates and the stage (about two of them) would cost an NI plant more than it
#: saves a plant that is not NI.
SINGLE_MAX = 60


def not_ni_stacked(plants: Sequence[Plant], tol: Tolerances) -> list[NICertificate | None]:
    """A proved not-NI certificate for each plant the stacked stage decides, else ``None``.

    Parameters
    ----------
    plants : sequence of Plant
    tol : Tolerances
        Those of the certificates (the witness floor of the proof).

    Returns
    -------
    list of NICertificate or None
        In the order of ``plants``; ``None`` for a member left to :func:`nicert.certify`.
    """
    return [None if w is None else not_ni_certificate(p, w, tol)
            for p, w in zip(plants, frequency_witnesses(plants, tol), strict=True)]


def not_ni_certificate(plant: Plant, witness: Witness, tol: Tolerances) -> NICertificate:
    """The ``not_ni`` certificate of a witness the stage proved.

    Parameters
    ----------
    plant : Plant
    witness : Witness
    tol : Tolerances
    """
    return NICertificate(status=Status.NOT_NI, plant=plant, witness=witness, route="frequency",
                         message=witness.detail, tolerances=tol)


def frequency_witnesses(plants: Sequence[Plant], tol: Tolerances) -> list[Witness | None]:
    """A ``frequency`` witness proved for each plant the stacked stage decides, else ``None``.

    Parameters
    ----------
    plants : sequence of Plant
    tol : Tolerances
        The witness floor of the proof.

    Returns
    -------
    list of Witness or None
        In the order of ``plants``; each witness passes :func:`nicert.check_witness`. The
        answer is kept in each plant's memo (per witness floor), so :func:`nicert.certify`
        of a member :func:`nicert.certify_many` already searched does not search again.
    """
    return [w for w, _ in stacked_stage(plants, tol)]


def stacked_stage(plants: Sequence[Plant], tol: Tolerances
                  ) -> list[tuple[Witness | None, bool]]:
    """The stage's witness for each plant and whether the plant was routed through it.

    Parameters
    ----------
    plants : sequence of Plant
    tol : Tolerances
        The witness floor of the proof.

    Returns
    -------
    list of (Witness or None, bool)
        In the order of ``plants``: the proved witness (as :func:`frequency_witnesses`) and
        whether the member met the routing rules of the module docstring (clearly stable,
        distinct and visible poles, ``D = D^T``, ``G(0)`` clearly symmetric): the stacked
        NI stage (:mod:`nicert.ni.stack_ni`) takes only such members. Kept in each plant's
        memo per witness floor.
    """
    key = f"stacked_witness:{tol.witness!r}"  # the answer depends on the floor alone
    out: list[tuple[Witness | None, bool]] = [(None, False)] * len(plants)
    groups: dict[tuple[int, int], list[int]] = {}
    for i, p in enumerate(plants):
        if key in p.memo:  # already searched (certify after certify_many's stage)
            out[i] = p.memo[key]
        elif p.n_states <= STACK_MAX:
            groups.setdefault((p.n_states, p.n_io), []).append(i)
    for idx in groups.values():
        for i, res in zip(idx, _group([plants[i] for i in idx], tol), strict=True):
            out[i] = res
            plants[i].memo[key] = res
    return out


def _eig(A: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Batched ``eig``; a member LAPACK fails on is marked not ``ok``."""
    try:
        lam, V = np.linalg.eig(A)
    except np.linalg.LinAlgError:
        k, n, _ = A.shape
        lam, V = np.zeros((k, n), complex), np.zeros((k, n, n), complex)
        for i in range(k):
            try:
                lam[i], V[i] = np.linalg.eig(A[i])
            except np.linalg.LinAlgError:
                lam[i], V[i] = np.nan, np.nan
    ok = np.all(np.isfinite(lam), axis=1) & np.all(np.isfinite(V), axis=(1, 2))
    return lam, V, ok


def _solve(V: Array, B: Array) -> tuple[Array, NDArray[np.bool_]]:
    """Batched ``solve``; a member singular in floating point is marked not ``ok``."""
    try:
        X = np.linalg.solve(V, B)
    except np.linalg.LinAlgError:
        X = np.zeros(B.shape, complex)
        for i in range(V.shape[0]):
            try:
                X[i] = np.linalg.solve(V[i], B[i])
            except np.linalg.LinAlgError:
                X[i] = np.nan
    return X, np.all(np.isfinite(X), axis=(1, 2))


def _phi_min(G: Array) -> Array:
    """``lambda_min(j(G - G^*))`` for a stack ``(..., m, m)``."""
    if G.shape[-1] == 1:
        return np.asarray(-2.0 * G[..., 0, 0].imag)
    Phi = 1j * (G - np.conj(np.swapaxes(G, -1, -2)))
    # LAPACK fails the whole stack on one non-finite member: those get nan, and leave it
    bad = ~np.all(np.isfinite(Phi), axis=(-2, -1))
    Phi[bad] = 0.0
    out = np.linalg.eigvalsh(0.5 * (Phi + np.conj(np.swapaxes(Phi, -1, -2))))[..., 0]
    out[bad] = np.nan
    return np.asarray(out)


def _group(plants: list[Plant], tol: Tolerances) -> list[tuple[Witness | None, bool]]:
    """The stage on plants of one size: each member's witness and whether it was routed."""
    out: list[Witness | None] = [None] * len(plants)
    A = np.stack([p.A for p in plants])
    B = np.stack([p.B for p in plants])
    C = np.stack([p.C for p in plants])
    D = np.stack([p.D for p in plants])
    m = D.shape[1]
    keep = np.all(D == np.swapaxes(D, 1, 2), axis=(1, 2))
    with np.errstate(all="ignore"):
        lam, V, ok = _eig(A)
        keep &= ok & np.all(lam.real < -STABLE_RTOL * np.abs(lam), axis=1)
        V[~keep], lam[~keep] = np.eye(A.shape[1]), -1.0
        Vi, ok = _solve(V, np.broadcast_to(np.eye(A.shape[1], dtype=complex), V.shape))
        keep &= ok
        WB, CV = Vi @ B, C @ V
        # the PBH test of the modal form (nicert.ni.lemma.modal), with a margin: each mode
        # clearly controllable and observable, the poles clearly distinct
        nB = np.linalg.norm(B, axis=(1, 2))[:, None]
        nC = np.linalg.norm(C, axis=(1, 2))[:, None]
        b = np.linalg.norm(WB, axis=2) / (np.linalg.norm(Vi, axis=2) * nB)
        c = np.linalg.norm(CV, axis=1) / (np.linalg.norm(V, axis=1) * nC)
        keep &= np.all((b > VISIBLE_RTOL) & (c > VISIBLE_RTOL), axis=1)
        srt = np.sort_complex(lam)
        gap = np.min(np.abs(np.diff(srt, axis=1)), axis=1, initial=np.inf)
        keep &= gap > DISTINCT_RTOL * np.max(np.abs(lam), axis=1)
        G0 = D - np.einsum("kaj,kj,kjb->kab", CV, 1.0 / lam, WB)
        g0 = np.linalg.norm(G0, axis=(1, 2))
        if m > 1:
            asym = np.linalg.norm(G0 - np.swapaxes(G0, 1, 2), axis=(1, 2))
            keep &= asym <= 0.1 * tol.witness * g0
        om = np.concatenate([np.abs(lam), np.abs(lam.imag)], axis=1)  # (k, F)
        om[om <= 0] = np.nan
        G = D[:, None] + np.einsum("kaj,kfj,kjb->kfab", CV,
                                   1.0 / (1j * om[:, :, None] - lam[:, None, :]), WB)
        # no sample where om is NaN (a real pole, a member left out) or G is not finite:
        # LAPACK's eigvalsh may raise on such a sample (it did on a lossless MIMO plant)
        fin = np.all(np.isfinite(G), axis=(2, 3))
        G[~fin] = 0.0
        gn = np.linalg.norm(G, axis=(2, 3))
        scale = np.maximum(np.maximum(gn, g0[:, None]), np.linalg.norm(D, axis=(1, 2))[:, None])
        rel = _phi_min(G) / scale
    rel[~(np.isfinite(rel) & fin)] = np.inf
    best = np.argmin(rel, axis=1)
    rows = np.arange(len(plants))
    depth = rel[rows, best]
    cand = np.where(keep & (depth < -PROPOSE * tol.witness))[0]
    routed = [bool(k) for k in keep]
    if cand.size == 0:
        return list(zip(out, routed, strict=True))
    sub = [plants[i] for i in cand]
    omega = om[cand, best[cand]]
    passed, _value, Gm = frequency_checks(sub, omega, tol.witness)
    for j in np.where(passed)[0]:
        i = int(cand[j])
        out[i] = frequency_witness(Gm[j], float(omega[j]), float(depth[i]))
    return list(zip(out, routed, strict=True))
