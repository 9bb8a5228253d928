"""``certify``: decide whether a plant is negative imaginary and return a checkable answer.

Order of work, cheapest decisive test first (each stage a function below; each costs
``O(n^3)``):

1. ``D`` must be exactly symmetric (else a ``feedthrough`` witness);
2. appended integrators that ``G`` does not see are removed (proved in exact arithmetic,
   :mod:`nicert.ni.freebody`): the plant without them has exactly the same ``G``;
3. minimality: a structure the given realization carries (second-order ``M``, ``D``,
   ``K``) is tried first; then the realization is reduced with a warning (or refused), and
   the reduction is used only when it agrees with the given data
   (:func:`nicert.ni.realization.reduction_agrees`);
4. pole screen (Definition 1, condition 1): a pole resolved in ``Re s > 0`` or not resolved
   away from the origin is proposed as a witness and reported only when
   :func:`nicert.ni.check.check_witness` proves it;
5. the frequency-domain test of Definition 1 (the stacked witness search of
   :mod:`nicert.ni.stack` on a stack of one first, then
   :func:`nicert.ni.definition.definition_test`):
   a violation that :func:`~nicert.ni.check.check_witness` proves gives ``not_ni`` at once; a
   test that cannot decide gives ``inconclusive`` (no candidate could be confirmed). Every
   ``ni`` needs this test, so an NI plant pays nothing for running it first, and a plant
   that is not NI never reaches the routes (or the SDP, or the import of cvxpy);
6. NI-lemma candidates, cheapest route first (:mod:`nicert.ni.lemma.routes`). A candidate counts
   only if the trusted checker :func:`nicert.ni.check.check_lemma` accepts it **and** the
   frequency-domain test of stage 5 found no violation above the witness floor: two
   independent confirmations (for a reduced realization, the test must also pass on the
   given one);
7. otherwise ``inconclusive`` with every route's reason, never a certificate.

With ``definition="never"`` stage 5 is skipped: the frequency test then runs only to confirm
a candidate, and a plant without one is ``inconclusive``.

:func:`certify_many` gives each plant the verdict of :func:`certify`: plants of one size go
through the stacked not-NI stage of :mod:`nicert.ni.stack` first, then the routed members it
did not prove not NI through the stacked NI stage of :mod:`nicert.ni.stack_ni` (the modal
candidate and the same two confirmations, as arrays), the rest through :func:`certify`.
:func:`verify_many` checks the ``ni`` certificates of a group together by the same rule as
:meth:`NICertificate.verify`.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from nicert.errors import FrequencyDataError, NotMinimalError, ParameterError
from nicert.models.plant import Plant
from nicert.ni.certificate import (
    NICertificate,
    Status,
    definition_check,
    lemma_and_definition,
)
from nicert.ni.check import (
    Tolerances,
    VerificationReport,
    Witness,
    check_lemma,
    check_witness,
    unresolved_poles,
)
from nicert.ni.definition import definition_test
from nicert.ni.extended import certify_free_body
from nicert.ni.freebody import remove_integrators
from nicert.ni.lemma.given import given_candidates
from nicert.ni.lemma.routes import ROUTES, Candidate, Prepared, candidates, prepare
from nicert.ni.poles import pole_witness
from nicert.ni.realization import REDUCTION_RTOL, minimal_part, reduction_agrees
from nicert.ni.stack import SINGLE_MAX, frequency_witnesses, not_ni_certificate, stacked_stage
from nicert.ni.stack_ni import ni_certificate, ni_stacked

__all__ = ["NotMinimalWarning", "certify", "certify_many", "verify_many"]


class NotMinimalWarning(UserWarning):
    """The realization was not minimal and was reduced before certification."""


class _Run:
    """The state of one :func:`certify` call, shared by its stages.

    Parameters
    ----------
    plant : Plant
        The plant as given.
    tol : Tolerances
        Tolerances of the trusted checker.
    deadline : float or None
        A :func:`time.monotonic` time after which no further work starts.
    """

    def __init__(self, plant: Plant, tol: Tolerances, deadline: float | None) -> None:
        self.plant = plant
        self.tol = tol
        self.deadline = deadline
        self.attempts: list[str] = []
        self._definition: dict[int, tuple[Any, Witness | None]] = {}

    def out_of_time(self) -> bool:
        """Whether the time limit has passed."""
        return self.deadline is not None and time.monotonic() > self.deadline

    def result(self, status: Status, p: Plant, **kw: Any) -> NICertificate:
        """A certificate with this run's tolerances and attempts."""
        return NICertificate(status=status, plant=p, tolerances=self.tol,
                             attempts=tuple(self.attempts), **kw)

    def given_proves(self, wit: Witness, work: Plant) -> bool:
        """Whether a witness proved for ``work`` is also proved for the given plant.

        A reduction decided in floating point can drop states the exact data needs, so a
        witness about the reduced realization counts only once it is proved for the given
        plant.
        """
        if work is self.plant or check_witness(self.plant, wit, self.tol).passed:
            return True
        self.attempts.append(f"{wit.kind} witness ({wit.detail}) holds for the reduced "
                             "realization but was not proved for the given one")
        return False

    def definition(self, work: Plant) -> tuple[Any, Witness | None]:
        """The frequency-domain test of Definition 1 on ``work`` (run once per realization)."""
        key = id(work)
        if key not in self._definition:
            self._definition[key] = definition_check(work, self.tol)
        return self._definition[key]


@dataclass
class _Work:
    """The realization the stages work on: the given one or its minimal part."""

    plant: Plant
    prep: Prepared
    reduced_from: int | None = None


def _check_arguments(plant: Plant | Any, definition: str, time_limit: float | None) -> Plant:
    """Stage 0: the arguments (a python-control system becomes a :class:`Plant`)."""
    if not isinstance(plant, Plant):
        try:
            plant = Plant.from_control(plant)
        except FrequencyDataError as exc:
            raise FrequencyDataError(str(exc).replace("argument 'sys'", "argument 'plant'")
                                     ) from None
        except (TypeError, ImportError):
            raise TypeError(
                f"argument 'plant': expected a nicert.Plant, got {type(plant).__name__}"
            ) from None
    if definition not in ("on_failure", "always", "never"):
        raise ParameterError(
            f"argument 'definition': expected 'on_failure', 'always' or 'never', got {definition!r}"
        )
    if time_limit is not None and (
            isinstance(time_limit, bool) or not isinstance(time_limit, int | float)
            or not (math.isfinite(time_limit) and time_limit > 0)):
        raise ParameterError(
            f"argument 'time_limit': need a finite number of seconds > 0, got {time_limit!r}")
    return plant


def _screen_feedthrough(run: _Run) -> NICertificate | None:
    """Stage 1: ``D`` must be exactly symmetric (NI lemma condition 1)."""
    plant = run.plant
    D = plant.D
    if np.array_equal(D, D.T):
        return None
    w = Witness("feedthrough", "D is not symmetric, so j(G - G^*) -> j(D - D^T) "
                "is indefinite at high frequency",
                eigenvalue=float(np.max(np.abs(D - D.T))))
    if check_witness(plant, w, run.tol).passed:
        return run.result(Status.NOT_NI, plant, witness=w, route="validation",
                          message="D != D^T (NI lemma condition 1)")
    return run.result(Status.INCONCLUSIVE, plant, route="validation",
                      message="D is not exactly symmetric, but its asymmetry is below the "
                      "witness floor: symmetrize D if it should be symmetric")


def _remove_integrators(run: _Run, *, routes: tuple[str, ...], reduce: bool,
                        definition: Literal["on_failure", "always", "never"]
                        ) -> NICertificate | None:
    """Stage 2: appended integrators that ``G`` does not see (:mod:`nicert.ni.freebody`).

    Proved uncontrollable in exact arithmetic, they are removed and the plant without them,
    which has exactly the same ``G``, is certified instead.
    """
    removal = remove_integrators(run.plant) if reduce else None
    if removal is None:
        return None
    left = None if run.deadline is None else max(run.deadline - time.monotonic(), 1e-3)
    inner = certify(removal.plant, tolerances=run.tol, routes=routes, reduce=reduce,
                    definition=definition, time_limit=left)
    return dataclasses.replace(inner, reduced_from=inner.reduced_from or run.plant.n_states,
                               attempts=(f"integrators: {removal.detail}", *inner.attempts))


def _given_structure(run: _Run, given: _Work, *, will_reduce: bool) -> NICertificate | None:
    """A structure the user gave (e.g. second-order M, D, K), tried before a reduction
    destroys it (:func:`nicert.ni.lemma.given.given_candidates`)."""
    for cand in given_candidates(given.plant, given.prep, will_reduce=will_reduce):
        cert = _accept(run, given, cand)
        if cert is not None and cert.status is not Status.INCONCLUSIVE:
            return cert
    return None


def _reduce(run: _Run, reduce: bool) -> tuple[_Work, NICertificate | None]:
    """Stage 3: a minimal realization (reduced with a warning, or refused).

    A reduction is used only when it agrees with the given data
    (:func:`nicert.ni.realization.reduction_agrees`); a structure the given realization has is
    tried first (:func:`_given_structure`), which may already decide.
    """
    plant = run.plant
    prep = prepare(plant)
    given = _Work(plant, prep)
    work: Plant = plant
    report = None
    if prep.modal is None or prep.modal.minimal is not True:
        work, report = minimal_part(plant)
        if work is not plant:
            agrees, why = reduction_agrees(plant, work, REDUCTION_RTOL)
            if not agrees:  # the rank decisions changed the plant: keep the given realization
                run.attempts.append(f"the numerical reduction to {report.n_minimal} states was "
                                    f"not used: {why}")
                work = plant
    if reduce or work is plant:
        cert = _given_structure(run, given, will_reduce=work is not plant)
        if cert is not None:
            return given, cert
    if work is plant or report is None:
        return given, None
    if not reduce:
        raise NotMinimalError(
            f"argument 'plant': the realization has {report.n_states} states but a minimal "
            f"one has {report.n_minimal}; pass reduce=True to reduce it"
        )
    warnings.warn(
        f"realization is not minimal: reduced from {report.n_states} to "
        f"{report.n_minimal} states", NotMinimalWarning, stacklevel=3)
    return _Work(work, prepare(work), report.n_states), None


def _screen_poles(run: _Run, w: _Work) -> tuple[NICertificate | None, _Work]:
    """Stage 4: the pole screen (Definition 1, condition 1), its witness proved.

    A pole witness of the reduced realization that the given one does not have means the
    reduction changed the plant: the stages go on with the given realization (the checker
    does not need minimality: ``Y > 0``, ``AY + YA^T <= 0`` and ``B = -AYC^T`` give
    ``j(G - G^*) = w C (jwI - A)^{-1} (-AY - YA^T) (jwI - A)^{-*} C^T``).
    """
    pw = pole_witness(w.plant)
    proved = pw is not None and check_witness(w.plant, pw, run.tol).passed
    if pw is not None and proved and not run.given_proves(pw, w.plant):
        run.attempts.append("the numerically reduced realization differs from the given one: "
                            "going on with the given realization")
        w = _Work(run.plant, prepare(run.plant))
        pw = pole_witness(w.plant)
        proved = pw is not None and check_witness(w.plant, pw, run.tol).passed
    if pw is not None and proved:
        return run.result(Status.NOT_NI, run.plant, witness=pw, route="poles",
                          message=pw.detail), w
    if pw is not None:
        run.attempts.append(f"poles: {pw.detail}, but the independent proof failed")
    return None, w


def _frequency_first(run: _Run, w: _Work) -> NICertificate | None:
    """Stage 5: the Definition-1 test before any NI-lemma route (verdict first).

    Every ``ni`` needs this test anyway, so an NI plant pays nothing extra; a plant it proves
    not NI skips the routes (down to the SDP). For the given realization the stacked
    frequency-witness stage of :mod:`nicert.ni.stack` goes first (on a stack of one, a few array
    operations, up to ``SINGLE_MAX`` states): a clear violation it proves ends the test. When
    the test neither passes nor proves a
    witness, no candidate could be confirmed, and the verdict is ``inconclusive`` without the
    routes.
    """
    if w.plant is run.plant and w.plant.n_states <= SINGLE_MAX:  # the stacked stage
        quick = frequency_witnesses([run.plant], run.tol)[0]
        if quick is not None:
            return run.result(Status.NOT_NI, run.plant, witness=quick, route="frequency",
                              message=quick.detail)
    fchk, wit = run.definition(w.plant)
    if wit is not None:
        if run.given_proves(wit, w.plant):
            return run.result(Status.NOT_NI, run.plant, witness=wit, route="frequency",
                              message=wit.detail)
        if not run.out_of_time():
            # the reduced realization's witness is at a sample (the first the checker proved
            # for it) where the given data's G may differ from the reduced one's: the deepest
            # point of each negative interval instead, the minimizer's witness
            deep = definition_test(w.plant, tol=run.tol, sample_first=False).witness
            if deep is not None and deep != wit and run.given_proves(deep, w.plant):
                return run.result(Status.NOT_NI, run.plant, witness=deep, route="frequency",
                                  message=deep.detail)
        return run.result(Status.INCONCLUSIVE, w.plant, route="frequency",
                          message=f"{wit.detail} holds for the reduced realization but was "
                          "not proved for the given one", reduced_from=w.reduced_from)
    if not fchk.passed:
        run.attempts.append(f"definition: {fchk.meaning}")
        return run.result(Status.INCONCLUSIVE, w.plant, route="frequency",
                          message="the frequency-domain test of Definition 1 could not decide, "
                          f"so no NI-lemma candidate could be confirmed: {fchk.meaning}",
                          reduced_from=w.reduced_from)
    return None


def _accept(run: _Run, w: _Work, cand: Candidate) -> NICertificate | None:
    """Adjudicate a candidate: the lemma check and the frequency test must agree."""
    work, reduced_from, plant = w.plant, w.reduced_from, run.plant
    label = cand.route
    if cand.Y is None:
        run.attempts.append(f"{label}: {cand.reason}")
        return None
    chk = check_lemma(work, cand.Y, run.tol)
    if not chk.report.passed:
        failed = "; ".join(f"{c.name} ({c.value:.2e} vs {c.limit:.0e})"
                           for c in chk.report.failures())
        run.attempts.append(f"{label}: candidate failed the check: {failed}")
        return None
    run.attempts.append(f"{label}: passed the lemma check")
    if run.out_of_time():
        return run.result(Status.INCONCLUSIVE, work, route=cand.route,
                          message="time limit: a Y passed the lemma check but the time ran "
                          "out before the frequency-domain confirmation",
                          reduced_from=reduced_from)
    fchk, wit = run.definition(work)
    run.attempts.append(f"definition: {fchk.meaning}")
    if wit is not None:
        if run.given_proves(wit, work):
            return run.result(Status.NOT_NI, plant, witness=wit, route="frequency",
                              message=f"{wit.detail} (a Y satisfied the NI lemma only within "
                              "its stated margins)")
        return run.result(Status.INCONCLUSIVE, work, route=cand.route,
                          message=f"{wit.detail} holds for the reduced realization but was "
                          "not proved for the given one", reduced_from=reduced_from)
    if not fchk.passed:
        return run.result(Status.INCONCLUSIVE, work, route=cand.route,
                          message="a Y passed the lemma check but the frequency-domain test "
                          f"of Definition 1 did not confirm it: {fchk.meaning}",
                          reduced_from=reduced_from)
    if work is not plant:
        # Y certifies the numerically reduced realization; the given one's poles must also be
        # proved strictly stable or on the axis (a dropped mode at +1e-17 + 39j with a residue
        # of 1e-26 changes G by 1e-9 at 39 rad/s, within the reduction's margin, but makes
        # j(G - G^*) = -2e-9 ||G|| between the floats next to 39), and Definition 1 must hold
        # for it, whose transfer function the reduction only approximates
        left = unresolved_poles(plant.A)
        if left:
            return run.result(Status.INCONCLUSIVE, work, route=cand.route,
                              message="a Y passed the lemma check for the reduced realization "
                              f"but {left} pole(s) of the given realization are proved neither "
                              "strictly stable nor on the imaginary axis",
                              reduced_from=reduced_from)
        gchk, gwit = run.definition(plant)
        run.attempts.append(f"definition (given realization): {gchk.meaning}")
        if gwit is not None:
            return run.result(Status.NOT_NI, plant, witness=gwit, route="frequency",
                              message=f"{gwit.detail} (on the given realization; its "
                              "numerical reduction satisfied the NI lemma)")
        if not gchk.passed:
            return run.result(Status.INCONCLUSIVE, work, route=cand.route,
                              message="a Y passed the lemma check for the reduced realization "
                              "but the frequency-domain test of Definition 1 on the given "
                              f"realization did not confirm it: {gchk.meaning}",
                              reduced_from=reduced_from)
    return ni_certificate(work, cand, chk, fchk, run.tol, tuple(run.attempts), reduced_from)


def _lemma_routes(run: _Run, w: _Work, routes: tuple[str, ...]) -> NICertificate | None:
    """Stage 6: NI-lemma candidates, cheapest route first, each adjudicated."""
    for cand in candidates(w.prep, routes=routes, deadline=run.deadline):
        cert = _accept(run, w, cand)
        if cert is not None:
            return cert
    return None


def _last_word(run: _Run, w: _Work, definition: str) -> NICertificate:
    """Stage 7: no candidate passed: a frequency witness if one is proved, else inconclusive."""
    if run.out_of_time():
        return run.result(Status.INCONCLUSIVE, w.plant, route="", message="time limit reached "
                          "before any candidate passed both checks",
                          reduced_from=w.reduced_from)
    if definition != "never":
        fchk, wit = run.definition(w.plant)
        if wit is not None and run.given_proves(wit, w.plant):
            return run.result(Status.NOT_NI, run.plant, witness=wit, route="frequency",
                              message=wit.detail)
        run.attempts.append(f"definition: {fchk.meaning}")
    return run.result(Status.INCONCLUSIVE, w.plant, route="",
                      message="no NI-lemma candidate passed both checks and no not-NI witness "
                      "was proved", reduced_from=w.reduced_from)


def certify(
    plant: Plant | Any,
    *,
    tolerances: Tolerances | None = None,
    routes: tuple[str, ...] = ROUTES,
    reduce: bool = True,
    definition: Literal["on_failure", "always", "never"] = "on_failure",
    time_limit: float | None = None,
    free_body: bool = False,
) -> NICertificate:
    """Certify that ``plant`` is negative imaginary, or show that it is not.

    Parameters
    ----------
    plant : Plant or python-control LTI object
        The plant (square, continuous time).
    tolerances : Tolerances, optional
        Tolerances of the independent check (default :class:`Tolerances`).
    routes : tuple of str
        NI-lemma routes to try, in order (see :data:`nicert.ni.lemma.routes.ROUTES`).
    reduce : bool
        Reduce a non-minimal realization (with a :class:`NotMinimalWarning`); when False, a
        non-minimal realization raises :class:`NotMinimalError`.
    definition : {"on_failure", "always", "never"}
        The frequency-domain test of Definition 1 always confirms an ``ni`` verdict. With
        ``"never"`` it is not run to look for a witness when no candidate passes (the result
        is then ``inconclusive``); ``"on_failure"`` and ``"always"`` run it.
    time_limit : float, optional
        Seconds of wall time. Routes that would not finish in time are skipped, and once the
        limit has passed no further work starts: the answer is then ``inconclusive`` with
        "time limit" in its message (a verdict already reached is kept). A check or frequency
        test that has started runs to its end.
    free_body : bool
        Judge by the extended definition of Mabrok, Kallapur, Petersen and Lanzon (IEEE TAC
        2014), which admits rigid-body modes (double poles at the origin with a PSD
        ``lim s^2 G(s)``): :func:`nicert.ni.freebody.certify_free_body`. Default False:
        Definition 1 of the paper.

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
    plant = _check_arguments(plant, definition, time_limit)
    if free_body is not False:
        if free_body is not True:
            raise ParameterError(f"argument 'free_body': expected True or False, got {free_body!r}")
        return certify_free_body(plant, tolerances or Tolerances(), lambda p: certify(
            p, tolerances=tolerances, routes=routes, reduce=reduce, definition=definition,
            time_limit=time_limit))
    deadline = None if time_limit is None else time.monotonic() + float(time_limit)
    run = _Run(plant, tolerances or Tolerances(), deadline)
    cert = _screen_feedthrough(run)
    if cert is not None:
        return cert
    cert = _remove_integrators(run, routes=routes, reduce=reduce, definition=definition)
    if cert is not None:
        return cert
    w, cert = _reduce(run, reduce)
    if cert is not None:
        return cert
    cert, w = _screen_poles(run, w)
    if cert is None and definition != "never":
        cert = _frequency_first(run, w)
    if cert is None:
        cert = _lemma_routes(run, w, routes)
    return cert if cert is not None else _last_word(run, w, definition)


def certify_many(
    plants: Sequence[Plant],
    *,
    tolerances: Tolerances | None = None,
    definition: Literal["on_failure", "always", "never"] = "on_failure",
    free_body: bool = False,
) -> list[NICertificate]:
    """Certify many plants, with the verdict :func:`certify` gives each.

    Plants of one size are first taken through the stacked not-NI stage
    (:func:`nicert.ni.stack.stacked_stage`: a frequency witness searched and proved for the
    whole stack as arrays), then the members it routed and did not prove not NI through the
    stacked NI stage (:func:`nicert.ni.stack_ni.ni_stacked`: the ``modal`` candidate, the
    lemma check and the Definition-1 test on the stack); every member neither decides goes
    to :func:`certify`.

    Parameters
    ----------
    plants : sequence of Plant
    tolerances : Tolerances, optional
    definition : {"on_failure", "always", "never"}
        As for :func:`certify`.
    free_body : bool
        As for :func:`certify`: judge by the extended (free-body) definition. Each member then
        goes to ``certify(p, free_body=True)`` (its exact stages are per plant; nothing is
        stacked).

    Returns
    -------
    list of NICertificate
        In the order of ``plants``.

    Raises
    ------
    TypeError
        If an item is not a :class:`Plant`.
    """
    for i, p in enumerate(plants):
        if not isinstance(p, Plant):
            raise TypeError(f"argument 'plants': item {i} is a {type(p).__name__}, not a Plant")
    if free_body is not False:
        if free_body is not True:
            raise ParameterError(f"argument 'free_body': expected True or False, got {free_body!r}")
        return [certify(p, tolerances=tolerances, definition=definition, free_body=True)
                for p in plants]
    tol = tolerances or Tolerances()
    stage = stacked_stage(plants, tol)
    stacked: list[NICertificate | None] = [None] * len(plants)
    if definition != "never":  # certify seeks no witness then: no stacked one either
        stacked = [None if w is None else not_ni_certificate(p, w, tol)
                   for p, (w, _) in zip(plants, stage, strict=True)]
    ni = ni_stacked(plants, [routed and w is None for w, routed in stage], tol)
    return [c if c is not None else n if n is not None else
            certify(p, tolerances=tolerances, definition=definition)
            for p, c, n in zip(plants, stacked, ni, strict=True)]


def verify_many(certs: Sequence[NICertificate]) -> list[VerificationReport]:
    """:meth:`NICertificate.verify` for each certificate (``ni`` ones checked as stacks).

    The ``ni`` certificates of Definition 1 with a ``Y`` are grouped by their tolerances and
    checked together by :func:`nicert.ni.certificate.lemma_and_definition` (the rule of
    ``verify()``, with the stacked checker); each report is the one ``verify()`` gives.

    Parameters
    ----------
    certs : sequence of NICertificate

    Returns
    -------
    list of VerificationReport
        In the order of ``certs``.
    """
    out: list[VerificationReport | None] = [None] * len(certs)
    groups: dict[Tolerances, list[tuple[int, Any]]] = {}
    for i, c in enumerate(certs):
        if c.status is Status.NI and c.free_body is None and c.Y is not None:
            groups.setdefault(c.tolerances.for_ni(), []).append((i, c.Y))
        else:
            out[i] = c.verify()
    for tol, members in groups.items():
        idx = [i for i, _ in members]
        reports = lemma_and_definition([certs[i].plant for i in idx],
                                       [Y for _, Y in members], tol)
        for i, rep in zip(idx, reports, strict=True):
            out[i] = rep
    return [r for r in out if r is not None]
