"""``certify``: decide whether a plant is negative imaginary and return a checkable answer.

Order of work (each step's cost is ``O(n^3)``):

1. validation: ``D = D^T``; minimality (reduce with a warning, or refuse);
2. pole screen (Definition 1, condition 1): a pole in ``Re s > 0``, at the origin, or a
   repeated imaginary-axis pole gives ``not_ni`` with the pole as witness;
3. NI-lemma candidates, cheapest route first (:mod:`nicert.lemma.routes`); the first one that
   passes the independent check :func:`nicert.check_lemma` gives ``ni``;
4. otherwise the frequency-domain test of Definition 1 looks for a witness; a witness is
   reported only if :func:`nicert.check_witness` confirms it;
5. otherwise ``inconclusive`` with every route's reason — never a certificate.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from nicert.certificate import (
    NICertificate,
    Status,
    Tolerances,
    VerificationReport,
    Witness,
    axis_pole_is_multiple,
    check_lemma,
    check_witness,
)
from nicert.errors import NotMinimalError
from nicert.lemma.routes import ROUTES, Candidate, candidates, prepare, stacked_candidate
from nicert.plant import Plant
from nicert.realization import minimal_part

__all__ = ["NotMinimalWarning", "certify", "certify_many", "pole_witness", "verify_many"]


class NotMinimalWarning(UserWarning):
    """The realization was not minimal and was reduced before certification."""


def pole_witness(plant: Plant, *, axis_rtol: float = 1e-9,
                 poles: np.ndarray | None = None) -> Witness | None:
    """Check condition 1 of Definition 1 (and simplicity of imaginary-axis poles).

    Parameters
    ----------
    plant : Plant
        A minimal realization (its eigenvalues are the poles).
    axis_rtol : float
        A pole with ``|Re p| <= axis_rtol * max|p|`` counts as on the imaginary axis.
    poles : ndarray of complex, optional
        The eigenvalues of ``A`` when the caller already has them.

    Returns
    -------
    Witness or None
        A ``pole`` witness for a pole in ``Re s > 0``, at the origin, or a repeated pole on
        the imaginary axis; ``None`` if every pole is allowed.

    References
    ----------
    Definition 1, conditions 1 and 3 (simple imaginary-axis poles).
    """
    ev = plant.poles() if poles is None else np.asarray(poles, dtype=complex)
    scale = max(float(np.max(np.abs(ev))), 1e-300)
    tol = axis_rtol * scale
    origin = np.abs(ev) <= tol
    if np.any(origin):
        p = ev[np.argmax(origin)]
        return Witness("pole", "a pole at the origin (det A = 0)", pole_real=float(p.real),
                       pole_imag=float(p.imag))
    # a pole of order k on the axis is split by rounding to ~eps^(1/k) off the axis: look for
    # near-axis clusters that are not semisimple before calling anything right-half-plane
    near = np.where(np.abs(ev.real) <= 1e-6 * scale)[0]
    for i in near:
        close = np.abs(ev[near] - ev[i]) <= 1e-6 * scale
        if np.count_nonzero(close) >= 2:
            p = complex(0.0, float(np.mean(ev[near][close]).imag))
            if axis_pole_is_multiple(plant.A, p, ev):
                return Witness(
                    "pole", f"a repeated pole (order > 1) on the imaginary axis at {p:.6g}",
                    pole_real=0.0, pole_imag=p.imag)
    rhp = ev.real > tol
    if np.any(rhp):
        p = ev[np.argmax(np.where(rhp, ev.real, -np.inf))]
        return Witness("pole", f"a pole in the right half plane at {p:.6g}",
                       pole_real=float(p.real), pole_imag=float(p.imag))
    axis = np.where(np.abs(ev.real) <= tol)[0]
    for i in axis:
        close = np.abs(ev[axis] - ev[i]) <= 1e-6 * scale
        if np.count_nonzero(close) >= 2 and axis_pole_is_multiple(plant.A, ev[i], ev):
            p = ev[i]
            return Witness("pole", f"a repeated pole (order > 1) on the imaginary axis at {p:.6g}",
                           pole_real=float(p.real), pole_imag=float(p.imag))
    return None


def _definition_witness(plant: Plant, tol: Tolerances) -> tuple[Witness | None, str]:
    """Run the frequency-domain test; return a confirmed witness or a note."""
    from nicert.frequency import definition_test  # imports nicert.certify: import here

    res = definition_test(plant, tol=tol)
    if res.witness is not None and check_witness(plant, res.witness, tol).passed:
        return res.witness, res.message
    return None, res.message


def certify(
    plant: Plant | Any,
    *,
    tolerances: Tolerances | None = None,
    routes: tuple[str, ...] = ROUTES,
    reduce: bool = True,
    definition: Literal["on_failure", "always", "never"] = "on_failure",
    stacked: bool = True,
) -> NICertificate:
    """Certify that ``plant`` is negative imaginary, or show that it is not.

    Parameters
    ----------
    plant : Plant or python-control LTI object
        The plant (square, continuous time).
    tolerances : Tolerances, optional
        Tolerances of the independent check (default :class:`Tolerances`).
    routes : tuple of str
        NI-lemma routes to try, in order (see :data:`nicert.lemma.routes.ROUTES`).
    reduce : bool
        Reduce a non-minimal realization (with a :class:`NotMinimalWarning`); when False, a
        non-minimal realization raises :class:`NotMinimalError`.
    definition : {"on_failure", "always", "never"}
        When to run the frequency-domain test of Definition 1: only to look for a witness
        when no lemma candidate verifies (default), also as a cross-check of a verified
        ``Y`` (a disagreement makes the result ``inconclusive``), or never.
    stacked : bool
        Try the stacked implementation of the modal routes first (see
        :func:`nicert.lemma.routes.candidates`).

    Returns
    -------
    NICertificate
        ``ni`` with a verified ``Y``; ``not_ni`` with a verified witness; or
        ``inconclusive`` with the reason.

    Raises
    ------
    TypeError
        If ``plant`` is not a :class:`Plant` or a python-control system.
    NotMinimalError
        If the realization is not minimal and ``reduce`` is False.

    References
    ----------
    Definition 1 and Lemma 1 (NI lemma) of the paper.
    """
    if not isinstance(plant, Plant):
        try:
            plant = Plant.from_control(plant)
        except (TypeError, ImportError):
            raise TypeError(
                f"argument 'plant': expected a nicert.Plant, got {type(plant).__name__}"
            ) from None
    if definition not in ("on_failure", "always", "never"):
        raise ValueError(
            f"argument 'definition': expected 'on_failure', 'always' or 'never', got {definition!r}"
        )
    tol = tolerances or Tolerances()
    attempts: list[str] = []

    def result(status: Status, p: Plant, **kw: Any) -> NICertificate:
        return NICertificate(status=status, plant=p, tolerances=tol, attempts=tuple(attempts),
                             **kw)

    D = plant.D
    dscale = max(float(np.linalg.norm(D)), 1e-300)
    if float(np.linalg.norm(D - D.T)) > tol.symmetry * dscale:
        w = Witness("feedthrough", "D is not symmetric, so j(G - G^*) -> j(D - D^T) "
                    "is indefinite at high frequency", eigenvalue=float(np.linalg.norm(D - D.T)))
        return result(Status.NOT_NI, plant, witness=w, route="validation",
                      message="D != D^T (NI lemma condition 1)")

    def accept(work: Plant, cand: Candidate, reduced_from: int | None
               ) -> NICertificate | None:
        """Verify a candidate; the certificate if it passes, else record why not."""
        label = f"{cand.route} ({cand.variant})" if cand.variant else cand.route
        if cand.Y is None:
            attempts.append(f"{label}: {cand.reason}")
            return None
        chk = check_lemma(work, cand.Y, tol)
        if not chk.report.passed:
            failed = "; ".join(f"{c.name} ({c.value:.2e} vs {c.limit:.0e})"
                               for c in chk.report.failures())
            attempts.append(f"{label}: candidate failed the check: {failed}")
            return None
        attempts.append(f"{label}: verified")
        if definition == "always":
            wit, note = _definition_witness(work, tol)
            if wit is not None:
                attempts.append(f"definition: witness {wit.detail}")
                return result(Status.INCONCLUSIVE, work, route=cand.route,
                              message="a verified Y and a verified frequency witness "
                              "disagree: numerical trouble, no verdict",
                              reduced_from=reduced_from)
            attempts.append(f"definition: {note}")
        return result(Status.NI, work, Y=cand.Y, margins=chk.margins, residuals=chk.residuals,
                      route=cand.route, message="NI-lemma matrix Y found and verified",
                      reduced_from=reduced_from)

    if stacked and "modal" in routes:
        # the stacked modal routes prove minimality (PBH with distinct poles) and stability
        # themselves, so they can run before the one-plant preparation
        cert = accept(plant, stacked_candidate(plant), None)
        if cert is not None:
            return cert

    prep = prepare(plant)
    work = plant
    reduced_from: int | None = None
    if prep.modal is None or prep.modal.minimal is not True:
        work, report = minimal_part(plant)
    if work is not plant:
        if not reduce:
            raise NotMinimalError(
                f"argument 'plant': the realization has {report.n_states} states but a minimal "
                f"one has {report.n_minimal}; pass reduce=True to reduce it"
            )
        warnings.warn(
            f"realization is not minimal: reduced from {report.n_states} to "
            f"{report.n_minimal} states", NotMinimalWarning, stacklevel=2)
        reduced_from = report.n_states
        prep = prepare(work)

    pw = pole_witness(work, poles=prep.poles)
    if pw is not None and check_witness(work, pw, tol).passed:
        return result(Status.NOT_NI, work, witness=pw, route="poles", message=pw.detail,
                      reduced_from=reduced_from)

    for cand in candidates(prep, routes=routes):
        cert = accept(work, cand, reduced_from)
        if cert is not None:
            return cert

    if definition != "never":
        wit, note = _definition_witness(work, tol)
        if wit is not None:
            return result(Status.NOT_NI, work, witness=wit, route="frequency",
                          message=wit.detail, reduced_from=reduced_from)
        attempts.append(f"definition: {note}")
    return result(Status.INCONCLUSIVE, work, route="",
                  message="no NI-lemma candidate passed the independent check and no "
                  "not-NI witness was confirmed", reduced_from=reduced_from)


def certify_many(
    plants: Sequence[Plant],
    *,
    tolerances: Tolerances | None = None,
    definition: Literal["on_failure", "always", "never"] = "on_failure",
) -> list[NICertificate]:
    """Certify many plants; same-size plants share stacked linear algebra.

    Plants of equal size go through the *modal* and *modal-riccati* routes and the
    independent check together, on ``(N, n, n)`` arrays (:mod:`nicert.lemma.stacked`); every
    plant the stacked path does not
    settle — lossless or repeated poles, coupled modes, a failed check — is certified on its
    own by :func:`certify`. The verdicts are those of :func:`certify`: a stacked ``ni``
    certificate passed the same checks (with a safety factor of two on every tolerance), and
    its :meth:`~NICertificate.verify` recomputes them one plant at a time.

    Parameters
    ----------
    plants : sequence of Plant
    tolerances : Tolerances, optional
    definition : {"on_failure", "always", "never"}
        As for :func:`certify`; with ``"always"`` every plant takes the one-plant path.

    Returns
    -------
    list of NICertificate
        In the order of ``plants``.
    """
    from nicert.lemma.stacked import check_lemma_stack, modal_candidates

    tol = tolerances or Tolerances()
    out: list[NICertificate | None] = [None] * len(plants)
    groups: dict[tuple[int, int], list[int]] = {}
    for i, p in enumerate(plants):
        if not isinstance(p, Plant):
            raise TypeError(f"argument 'plants': item {i} is a {type(p).__name__}, not a Plant")
        if definition != "always":
            groups.setdefault((p.n_states, p.n_io), []).append(i)
    for idx in groups.values():
        A = np.stack([plants[i].A for i in idx])
        B = np.stack([plants[i].B for i in idx])
        C = np.stack([plants[i].C for i in idx])
        D = np.stack([plants[i].D for i in idx])
        with np.errstate(all="ignore"):
            Y, ok, _poles, riccati = modal_candidates(A, B, C)
            passed, margins, residuals = check_lemma_stack(A, B, C, D, Y, tol)
        for j in np.nonzero(ok & passed)[0]:
            i = idx[j]
            route = "modal-riccati" if riccati[j] else "modal"
            out[i] = NICertificate(
                status=Status.NI, plant=plants[i], Y=Y[j],
                margins={k: float(v[j]) for k, v in margins.items()},
                residuals={k: float(v[j]) for k, v in residuals.items()},
                route=route, message="NI-lemma matrix Y found and verified",
                tolerances=tol, attempts=(f"{route} (stacked): verified",))
    # plants the stacked pass left over already failed it: go straight to the other routes
    return [c if c is not None else certify(plants[i], tolerances=tol, definition=definition,
                                            stacked=definition == "always")
            for i, c in enumerate(out)]


def verify_many(certs: Sequence[NICertificate]) -> list[VerificationReport]:
    """:meth:`NICertificate.verify` for many certificates, ``ni`` ones checked in stacks.

    ``ni`` certificates of equal size are re-checked together by
    :func:`nicert.lemma.stacked.check_lemma_stack` — the conditions of
    :func:`nicert.check_lemma`, recomputed from each plant and ``Y`` with plain numpy, with
    every tolerance halved; any certificate that does not pass there, and every other
    certificate, is re-checked one at a time by its own :meth:`~NICertificate.verify`.

    Parameters
    ----------
    certs : sequence of NICertificate

    Returns
    -------
    list of VerificationReport
        In the order of ``certs``.
    """
    from nicert.certificate import Check, strictest
    from nicert.lemma.stacked import check_lemma_stack

    out: list[VerificationReport | None] = [None] * len(certs)
    groups: dict[tuple[int, int, Tolerances], list[int]] = {}
    for i, c in enumerate(certs):
        if c.status is Status.NI and c.Y is not None and c.Y.shape == (c.plant.n_states,) * 2:
            tol = strictest(c.tolerances, Tolerances())
            groups.setdefault((c.plant.n_states, c.plant.n_io, tol), []).append(i)
    for (_n, _m, tol), idx in groups.items():
        A, B, C, D = (np.stack([getattr(certs[i].plant, k) for i in idx]) for k in "ABCD")
        Y = np.stack([np.asarray(certs[i].Y, dtype=float) for i in idx])
        with np.errstate(all="ignore"):
            passed, margins, residuals = check_lemma_stack(A, B, C, D, Y, tol)
        for j in np.nonzero(passed)[0]:
            checks = (
                Check("Y > 0", float(margins["y_min_eig"][j]), tol.pd, True,
                      "lambda_min(Yn) / ||Yn|| (stacked re-check)"),
                Check("AY + YA^T <= 0", float(margins["lyapunov_max_eig"][j]), tol.psd, True,
                      "lambda_max(Ln) / (||An|| ||Yn||) (stacked re-check)"),
                Check("B + AYC^T = 0", float(residuals["equality"][j]), tol.equality, True,
                      "relative residual (stacked re-check)"),
                Check("det A != 0", float(margins["a_rcond"][j]), 0.0, True,
                      "1 / cond_1(An) (stacked re-check)"),
                Check("D = D^T", float(residuals["symmetry_D"][j]), tol.symmetry, True,
                      "||D - D^T|| relative (stacked re-check)"),
            )
            out[idx[j]] = VerificationReport(True, checks)
    return [r if r is not None else certs[i].verify() for i, r in enumerate(out)]
