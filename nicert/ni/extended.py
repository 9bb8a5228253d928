"""Certification under the extended (free-body) definition of NI.

``nicert.certify(plant, free_body=True)`` comes here. The definition (Mabrok, Kallapur,
Petersen and Lanzon, IEEE TAC 59(10), 2014) admits poles of ``G`` at the origin of order at
most two with ``lim s^2 G(s)`` Hermitian PSD; docs/soundness.md ("Free-body NI") states it
and the proofs. The exact work is in :mod:`nicert.ni.origin`; this module orders it and falls
back to the Definition-1 pipeline, whose verdict counts where it carries over.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from nicert.models.plant import Plant
from nicert.ni.certificate import NICertificate, Status
from nicert.ni.check import Tolerances, Witness
from nicert.ni.origin import (
    ORIGIN_MAX,
    SplitProof,
    check_origin_witness,
    check_second_order,
    frequency_witness,
    origin_part,
    origin_witness_kind,
    second_order_proof,
    split_states,
)

__all__ = ["carries_over", "certify_free_body"]



def carries_over(cert: NICertificate) -> bool:
    """Whether a Definition-1 verdict is also one under the extended definition.

    An ``ni`` under Definition 1 is NI under the extended one (condition 4 is then void).
    A ``not_ni`` witness carries over unless it is a pole on the imaginary axis at ``Re s =
    0`` (the origin, or a repeated pole that may be the double pole the extended definition
    allows); every other witness is a violation of a condition both definitions share.

    Parameters
    ----------
    cert : NICertificate
    """
    if cert.status is Status.NI:
        return True
    if cert.status is Status.NOT_NI and cert.witness is not None:
        w = cert.witness
        return not (w.kind == "pole" and w.pole is not None and w.pole.real == 0)
    return False


def certify_free_body(plant: Plant, tol: Tolerances,
                      definition1: Callable[[Plant], NICertificate]) -> NICertificate:
    """Certify ``plant`` under the extended (free-body) definition of NI.

    Order: ``D`` asymmetric or more than :data:`nicert.ni.origin.ORIGIN_MAX` states: the
    Definition-1 verdict where it carries over (:func:`carries_over`), else
    ``inconclusive``. Otherwise the exact principal part at ``s = 0``
    (:func:`nicert.ni.origin.origin_part`): a failed condition there is an exact ``not_ni``
    witness; then the exact position/velocity proof
    (:func:`nicert.ni.origin.check_second_order`), an ``ni`` with ``free_body`` proof; then the
    Definition-1 pipeline, whose verdict counts where it carries over.

    Parameters
    ----------
    plant : Plant
    tol : Tolerances
    definition1 : callable
        The Definition-1 :func:`nicert.certify` with the caller's options.

    Returns
    -------
    NICertificate
    """
    attempts: list[str] = []

    def result(status: Status, **kw: Any) -> NICertificate:
        return NICertificate(status=status, plant=plant, tolerances=tol,
                             attempts=tuple(attempts), **kw)

    def fallback(why: str) -> NICertificate:
        cert = definition1(plant)
        attempts.extend(cert.attempts)
        if carries_over(cert):
            return dataclasses.replace(cert, attempts=tuple(attempts),
                                       message=f"{cert.message} (Definition 1; it carries "
                                       "over to the extended definition)")
        return result(Status.INCONCLUSIVE, route="free_body",
                      message=f"{why}; the Definition-1 pipeline gave {cert.status.value}: "
                      f"{cert.message}")

    if not np.array_equal(plant.D, plant.D.T) or plant.n_states > ORIGIN_MAX:
        return fallback(f"the exact analysis at the origin needs D = D^T and at most "
                        f"{ORIGIN_MAX} states")
    part = origin_part(plant)
    assert part is not None  # n <= ORIGIN_MAX
    found = origin_witness_kind(part)
    if found is not None:
        kind, detail = found
        w = Witness(kind, detail)
        if check_origin_witness(plant, w, tol).passed:
            return result(Status.NOT_NI, witness=w, route="origin", message=detail)
        attempts.append(f"origin: {detail}, but the re-check failed")  # pragma: no cover
    attempts.append(f"origin: pole of order {part.order} at s = 0; "
                    + ("its conditions hold (exact)" if part.order else "none"))
    why = "no exact proof under the extended definition"
    so = plant.memo.get("second_order")
    proof = second_order_proof(plant, None if so is None else so.M)
    if proof is not None:
        rep = check_second_order(plant, proof)
        if rep.passed:
            return result(Status.NI, free_body=proof, route="second_order",
                          message="NI under the extended (free-body) definition: exact "
                          "position/velocity proof, s (G(s) - D) positive real")
        why = ("the exact position/velocity proof failed: "
               + "; ".join(f"{c.name} fails" for c in rep.failures()))
        attempts.append(f"second_order: {why}")
    else:
        attempts.append("second_order: not in position/velocity form, too large, or no exact "
                        "M~ with M~ B_v = C_0^T and M~ X symmetric")
    if part.order == 0:
        return fallback("G has no pole at the origin (exact)")
    cert = _split(plant, tol, definition1, attempts)
    if cert is not None:
        return cert
    why = f"{why} ({attempts[-1]}; the exact proofs are sufficient conditions only)"
    fw = frequency_witness(plant, tol)
    if fw is not None:
        return result(Status.NOT_NI, witness=fw, route="frequency", message=fw.detail)
    attempts.append("frequency: no violation at w > 0 proved")
    return fallback(why)


def _split(plant: Plant, tol: Tolerances, definition1: Callable[[Plant], NICertificate],
           attempts: list[str]) -> NICertificate | None:
    """The split route: exact rigid-body blocks plus a remainder NI by Definition 1."""
    S0 = split_states(plant)
    if S0 is None:
        attempts.append("split: no exactly decoupled nilpotent block of A")
        return None
    proof = SplitProof(S0, None)
    _, rest = proof.parts(plant)
    if rest is not None:
        sub = definition1(rest)
        attempts.extend(f"split remainder: {a}" for a in sub.attempts)
        if (sub.status is not Status.NI or sub.Y is None or sub.reduced_from is not None
                or sub.free_body is not None):
            attempts.append(f"split: the remainder G_r ({rest.n_states} states) is "
                            f"{sub.status.value} by Definition 1"
                            + (" (for a reduced realization)" if sub.reduced_from else ""))
            return None
        proof = SplitProof(S0, sub.Y)
    cert = NICertificate(status=Status.NI, plant=plant, tolerances=tol, free_body=proof,
                         route="split", attempts=tuple(attempts),
                         message="NI under the extended (free-body) definition: exact "
                         "rigid-body blocks G_0 = R1/s + R2/s^2 plus a remainder NI by "
                         "Definition 1")
    rep = cert.verify()
    if rep.passed:
        return cert
    attempts.append("split: " + "; ".join(f"{c.name} fails" for c in rep.failures()))
    return None
