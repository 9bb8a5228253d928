"""The Definition-1 test of :mod:`nicert.ni.frequency`, for one plant and for a stack.

:func:`definition_test` decides the conditions of Definition 1 of the paper for a minimal
realization and returns a witness anyone can re-check when one fails (the conditions, their
order and the tolerances are in the docstring of :mod:`nicert.ni.frequency`, which holds the
steps). :func:`definition_test_many` runs the test on a stack of plants: the common members
as array expressions (:mod:`nicert.ni.frequency_stack`), every other member by its own
steps with the modal stage shared. :func:`definition_test` is the stack of one.

This module only joins the two: the steps (:mod:`nicert.ni.frequency`) and the array path
(:mod:`nicert.ni.frequency_stack`, which builds on the steps) do not import it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from nicert.errors import ParameterError
from nicert.models.plant import Plant
from nicert.ni import frequency as fq
from nicert.ni.check import Tolerances
from nicert.ni.frequency import DefinitionResult
from nicert.ni.frequency_stack import fast_results

__all__ = ["definition_test", "definition_test_many"]


def definition_test(plant: Plant, *, tol: Tolerances | None = None, axis_rtol: float = 1e-9,
                    crossing_rtol: float = 1e-2, sample_first: bool = True) -> DefinitionResult:
    """Decide Definition 1 for a minimal realization, with a checkable witness if not NI.

    Parameters
    ----------
    plant : Plant
        A minimal realization: ``A (n, n)``, ``B (n, m)``, ``C (m, n)``, ``D (m, m)``. (The
        caller reduces a non-minimal one; an uncontrollable or unobservable mode would be
        judged as a pole.)
    tol : Tolerances, optional
        ``witness`` (relative size of a frequency or residue violation) and ``symmetry``
        (``D`` and ``G(0)``); default :class:`nicert.Tolerances`.
    axis_rtol : float
        A pole ``p`` is on the imaginary axis when ``|Re p| <= axis_rtol * |p|``.
    crossing_rtol : float
        A pencil eigenvalue ``s`` is a candidate crossing when
        ``|Re s| <= crossing_rtol * |s|``.
    sample_first : bool
        Offer a clear violation at a sample to the checker before the sweep is finished and
        before its interval is refined (docstring of :mod:`nicert.ni.frequency`). False:
        every frequency witness is the minimizer's (the deepest point of its interval), as a
        caller wants whose witness must also hold for another realization of the plant.

    Returns
    -------
    DefinitionResult
        ``is_ni`` True / False (with a witness confirmed by :func:`nicert.check_witness`) /
        None (undecided, with the reason in ``message``), the candidate crossings, the
        smallest relative eigenvalue of ``j(G(jw) - G(jw)^*)`` found and where, and the
        number of frequency responses evaluated. For a SISO plant the frequency condition
        is ``Im G(jw) <= 0``.

    Raises
    ------
    TypeError
        If ``plant`` is not a :class:`nicert.Plant`.
    ParameterError
        If ``axis_rtol`` or ``crossing_rtol`` is not in ``(0, 1)``.

    Notes
    -----
    Cost ``O(n^3)``: a Schur form of ``A`` (poles, residues, frequency responses at
    ``O(n^2 m)`` each), one QZ of the ``(2n + m)``-square pencil of ``G(s) - G(-s)^T``, and
    ``O(n)`` frequency responses. When that pencil is singular (``det(G(s) - G(-s)^T)``
    vanishes identically, e.g. a lossless channel) its eigenvalues are supplemented by the
    zeros of ``det(Phi + eps I)`` for ``eps / g = 1e-2, 1e-5, 1e-8`` (``g`` the size of the
    scaled plant), which bracket every region where ``lambda_min(Phi) < -eps``.

    References
    ----------
    Definition 1 (negative imaginary systems) of the paper: condition 1 (poles), condition 2
    (``j(G(jw) - G(jw)^*) >= 0`` for ``w > 0``, with its limits ``D = D^T`` and
    ``G(0) = G(0)^T``) and condition 3 (simple imaginary-axis poles with Hermitian PSD
    residues).
    """
    if not isinstance(plant, Plant):
        raise TypeError(f"argument 'plant': expected a nicert.Plant, got {type(plant).__name__}")
    return definition_test_many([plant], tol=tol, axis_rtol=axis_rtol,
                                crossing_rtol=crossing_rtol, sample_first=sample_first)[0]


def definition_test_many(plants: Sequence[Plant], *, tol: Tolerances | None = None,
                         axis_rtol: float = 1e-9, crossing_rtol: float = 1e-2,
                         sample_first: bool = True) -> list[DefinitionResult]:
    """:func:`definition_test` of every plant of a stack, the sweeps' modal stage shared.

    The common members go through the array path of :mod:`nicert.ni.frequency_stack` (the
    same steps as arrays; module docstring); each other member runs its own test up to the
    frequency sweep (the feedthrough, pole, DC-gain and residue conditions, the crossings by
    QZ of its pencil, its samples); then the modal responses of all members at all their
    samples are evaluated together (:func:`_modal_table`: elementwise over the stack, one
    matrix product per member), and each member finishes its sweep on them -- where the
    modal response proves ``lambda_min(Phi) >= 0`` at every sample, that is the whole
    sweep. Members are
    independent: a member's result is the one it gets alone (bit for bit), whatever the
    stack; a member whose computation fails numerically gets an ``inconclusive`` result
    naming the failure, and no other member is affected.

    Parameters
    ----------
    plants : sequence of Plant
        Minimal realizations, of any sizes.
    tol : Tolerances, optional
        As for :func:`definition_test`.
    axis_rtol : float
        As for :func:`definition_test`.
    crossing_rtol : float
        As for :func:`definition_test`.
    sample_first : bool
        As for :func:`definition_test`.

    Returns
    -------
    list of DefinitionResult
        One per plant, in order.

    Raises
    ------
    TypeError
        If a member of ``plants`` is not a :class:`nicert.Plant`.
    ParameterError
        If ``axis_rtol`` or ``crossing_rtol`` is not in ``(0, 1)``.
    """
    plants = list(plants)
    for i, p in enumerate(plants):
        if not isinstance(p, Plant):
            raise TypeError(f"argument 'plants': item {i} is not a nicert.Plant "
                            f"({type(p).__name__})")
    for name, val in (("axis_rtol", axis_rtol), ("crossing_rtol", crossing_rtol)):
        if not (isinstance(val, int | float) and 0.0 < val < 1.0):
            raise ParameterError(f"argument {name!r}: need 0 < value < 1, got {val!r}")
    tol = tol or Tolerances()
    first = fq._SAMPLE_FIRST if sample_first else math.inf
    # the common case as array expressions (nicert.ni.frequency_stack); the others' steps
    out = fast_results(plants, tol, axis_rtol, crossing_rtol, first)
    waiting: list[tuple[int, fq._Steps, fq._Request]] = []
    for i, p in enumerate(plants):
        if out[i] is not None:
            continue
        steps = fq._test_steps(p, tol, axis_rtol, crossing_rtol, first)
        req = fq._advance(steps, None, start=True)
        if isinstance(req, DefinitionResult):
            out[i] = req
        else:
            waiting.append((i, steps, req))
    answers = fq._modal_stage([r for _, _, r in waiting]) if waiting else []
    for (i, steps, _), t in zip(waiting, answers, strict=True):
        res = fq._advance(steps, t)
        if not isinstance(res, DefinitionResult):  # pragma: no cover - one request each
            raise RuntimeError("the Definition-1 test asked for a second modal stage")
        out[i] = res
    return [r for r in out if r is not None]
