"""Stacked NI stage of :func:`nicert.certify_many`: ``ni`` certificates for many plants.

The members of a group of one size ``(n, m)`` that the stacked not-NI stage
(:mod:`nicert.ni.stack`) routed -- ``D = D^T``, float poles clearly stable and distinct,
modes clearly visible, ``G(0)`` clearly symmetric -- and did not prove not NI are taken
through the ``ni`` path of :func:`nicert.certify` as arrays:

1. :func:`nicert.ni.lemma.routes.prepare` of every member (its minimality decision: a member
   whose modal form is not proved minimal leaves the stage, as :func:`nicert.certify` would
   reduce it);
2. the first candidate ``Y`` of the routes up to ``modal``, as :func:`nicert.certify` would
   adjudicate it (a member with a structure of its own, whose candidates ``certify`` tries
   first, leaves the stage);
3. the two independent confirmations every ``ni`` needs, unchanged:
   :func:`nicert.ni.check.check_lemma_many` (the trusted checker) and the Definition-1 test,
   through :func:`nicert.ni.certificate.confirm_many`, the rule
   :meth:`nicert.NICertificate.verify` applies.

A member passes only if both confirm; its certificate is the one :func:`nicert.certify`
gives it (the same candidate, checks, margins and attempts; ``tests/test_stack.py`` compares
the two as dictionaries). Every other member returns ``None`` and goes to
:func:`nicert.certify`, which decides it with all its routes. Nothing here proves anything
itself: a member's verdict is that of the same trusted functions on that member alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.models.plant import Plant, fill_caches
from nicert.ni.certificate import NICertificate, Status, confirm_many
from nicert.ni.check import Check, LemmaCheck, Tolerances
from nicert.ni.lemma.given import given_candidates
from nicert.ni.lemma.routes import (
    ROUTES,
    Candidate,
    Prepared,
    candidates,
    modal_candidates_many,
    prepare_many,
)

__all__ = ["NI_MESSAGE", "ni_certificate", "ni_stacked"]

Array = NDArray[Any]

#: The message of every ``ni`` certificate of the Definition-1 pipeline.
NI_MESSAGE = ("NI-lemma matrix Y verified and Definition 1 confirmed in the frequency "
              "domain")


def ni_certificate(plant: Plant, cand: Candidate, lemma: LemmaCheck, definition: Check,
                   tol: Tolerances, attempts: tuple[str, ...],
                   reduced_from: int | None = None) -> NICertificate:
    """The ``ni`` certificate of a candidate both confirmations accepted.

    Parameters
    ----------
    plant : Plant
        The realization ``Y`` refers to.
    cand : Candidate
        The candidate (route and ``Y``).
    lemma : LemmaCheck
        Its passed check (:func:`nicert.ni.check.check_lemma`).
    definition : Check
        The passed Definition-1 check (its value: the smallest relative eigenvalue).
    tol : Tolerances
    attempts : tuple of str
    reduced_from : int, optional
        Order of the given realization if ``plant`` is its reduction.
    """
    margins = dict(lemma.margins)
    margins["definition_min_eig"] = float(definition.value)
    return NICertificate(status=Status.NI, plant=plant, Y=cand.Y, margins=margins,
                         residuals=lemma.residuals, route=cand.route, message=NI_MESSAGE,
                         tolerances=tol, attempts=attempts, reduced_from=reduced_from)


def _candidates(plants: list[Plant]) -> list[tuple[Candidate, tuple[str, ...]] | None]:
    """The candidate :func:`nicert.certify` would adjudicate first, with the attempts before it.

    :func:`nicert.ni.lemma.routes.prepare_many` and the ``modal`` route
    (:func:`~nicert.ni.lemma.routes.modal_candidates_many`) run on the group; the routes
    before ``modal`` (cheap pattern tests) per member. None for a member ``certify`` would
    take another path with: a realization its modal form does not prove minimal (it would be
    reduced), a structure the plant carries (:func:`nicert.ni.lemma.given.given_candidates`,
    tried before the routes), no candidate up to ``modal`` (the costlier routes stay with
    ``certify``), or a member whose ``prepare`` fails.
    """
    try:
        preps: list[Prepared | None] = list(prepare_many(plants))
    except np.linalg.LinAlgError:  # every other member's result is stored
        preps = [p.memo.get("prepared") for p in plants]
    out: list[tuple[Candidate, tuple[str, ...]] | None] = [None] * len(plants)
    before: dict[int, tuple[str, ...]] = {}
    earlier = ROUTES[:ROUTES.index("modal")]
    for k, (p, prep) in enumerate(zip(plants, preps, strict=True)):
        if not isinstance(prep, Prepared) or prep.modal is None or prep.modal.minimal is not True:
            continue
        if next(given_candidates(p, prep, will_reduce=False), None) is not None:
            continue
        attempts: list[str] = []
        for cand in candidates(prep, routes=earlier):
            if cand.Y is not None:
                out[k] = (cand, tuple(attempts))
                break
            attempts.append(f"{cand.route}: {cand.reason}")  # as certify records it
        else:
            before[k] = tuple(attempts)
    todo = list(before)
    for k, cand in zip(todo, modal_candidates_many([plants[k] for k in todo]), strict=True):
        if cand.Y is not None:
            out[k] = (cand, before[k])
    return out


def ni_stacked(plants: Sequence[Plant], routed: Sequence[bool], tol: Tolerances
               ) -> list[NICertificate | None]:
    """An ``ni`` certificate for each routed member both confirmations accept, else None.

    Parameters
    ----------
    plants : sequence of Plant
    routed : sequence of bool
        Whether the stacked not-NI stage routed the member and proved no witness
        (:func:`nicert.ni.stack.stacked_stage`).
    tol : Tolerances

    Returns
    -------
    list of NICertificate or None
        In the order of ``plants``; None for a member left to :func:`nicert.certify`.
    """
    out: list[NICertificate | None] = [None] * len(plants)
    idx = [i for i, r in enumerate(routed) if r]
    fill_caches([plants[i] for i in idx])
    cands: dict[int, tuple[Candidate, tuple[str, ...]]] = {}
    ys: dict[int, Array] = {}
    for i, first in zip(idx, _candidates([plants[i] for i in idx]), strict=True):
        if first is not None and first[0].Y is not None:
            cands[i], ys[i] = first, first[0].Y
    todo = list(cands)
    for i, (lemma, definition) in zip(todo, confirm_many(
            [plants[i] for i in todo], [ys[i] for i in todo], tol), strict=True):
        if definition is None:
            continue  # the lemma check failed: certify tries its other routes
        chk, wit = definition
        if wit is not None or not chk.passed:
            continue  # certify decides it (a witness, or the test did not confirm)
        cand, before = cands[i]
        attempts = (*before, f"{cand.route}: passed the lemma check",
                    f"definition: {chk.meaning}")
        out[i] = ni_certificate(plants[i], cand, lemma, chk, tol, attempts)
    return out

