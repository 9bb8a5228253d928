"""NI certificates: what was proved, with the data to re-check it without any solver.

A :class:`NICertificate` with status ``ni`` carries the matrix ``Y`` of the NI lemma
(Lemma 1 of the paper): ``Y = Y^T > 0``, ``A Y + Y A^T <= 0`` and ``B + A Y C^T = 0``, with
``det A != 0`` and ``D = D^T``. A ``not_ni`` certificate carries a :class:`Witness` (a
frequency where ``j(G(jw) - G(jw)^*)`` has a negative eigenvalue, or an offending pole) that
is re-checked the same way. :meth:`NICertificate.verify` recomputes every condition from the
plant and ``Y`` (or the witness) alone, with tolerances relative to the data's scale.
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from functools import cached_property
from typing import Any, Self

import numpy as np
from numpy.typing import NDArray

from nicert.errors import CertificateFormatError, NicertError
from nicert.models.plant import Plant
from nicert.ni.check import (
    Check,
    LemmaCheck,
    Tolerances,
    VerificationReport,
    Witness,
    check_lemma,
    check_lemma_many,
    check_witness,
)
from nicert.ni.definition import definition_test_many
from nicert.ni.origin import (
    ORIGIN_KINDS,
    SecondOrderProof,
    SplitProof,
    check_origin_witness,
    check_second_order,
    check_split,
    proof_from_dict,
)
from nicert.ni.violation import Violation, violation_report

__all__ = [
    "GUARANTEE_FREE_BODY",
    "GUARANTEE_NI",
    "GUARANTEE_SPLIT",
    "Check",
    "JSONCertificate",
    "LemmaCheck",
    "NICertificate",
    "Status",
    "Tolerances",
    "VerificationReport",
    "Witness",
    "check_lemma",
    "check_lemma_many",
    "check_witness",
    "load_json",
    "matrix_field",
    "number_dict",
    "number_field",
    "plant_field",
]

Array = NDArray[Any]
FORMAT = "nicert-certificate"
VERSION = 2

#: What a verified ``ni`` certificate proves, written into every ``ni`` file (field
#: ``guarantee``). It is informational: ``verify()`` recomputes everything and never reads it,
#: and a file without it (older files) or with another text is judged the same way.
GUARANTEE_NI = (
    "For the realization (A, B, C, D) stored here, its floats taken as exact: Y > 0 (proved); "
    "AY + YA^T <= delta I with delta at most twice the rounding level of its floating-point "
    "evaluation (plus the eigensolver bound); ||B + AYC^T|| within 'equality' of ||B|| plus "
    "the rounding level of AYC^T; D = D^T exactly; every pole proved strictly stable or proved "
    "exactly on the imaginary axis (sign-symmetry proof: simple, or semisimple in decoupled "
    "blocks, with a Hermitian PSD residue within 'witness'), none at the origin -- a pole "
    "that the data leave on either side of the axis is never certified; and at every "
    "frequency the search of Definition 1 evaluated, lambda_min(j(G - G^*)) >= -witness * "
    "max(||G(jw)||, ||G(0)||, ||D||), with no sign change between evaluations that the "
    "crossing search missed. When 'reduced_from' is set, Y is for this reduced realization, "
    "whose transfer function agreed with the given one within 1e-4 relative at every pole "
    "frequency and half-bandwidth, and the given realization's poles passed the same pole "
    "rule and its frequency test of Definition 1. See docs/soundness.md."
)


#: What a verified ``ni`` certificate with a ``free_body`` proof proves (extended definition).
GUARANTEE_FREE_BODY = (
    "For the realization (A, B, C, D) stored here, its floats taken as exact: G is negative "
    "imaginary under the extended definition of Mabrok, Kallapur, Petersen and Lanzon (IEEE "
    "TAC 2014), which admits poles at the origin of order <= 2 with lim s^2 G(s) PSD. Proved "
    "in exact rational arithmetic, with no tolerance: the position/velocity form of (A, B, C), "
    "D = D^T, and the stored M~ = M~^T > 0 with M~ B_v = C_0^T, K~ = -M~ X symmetric PSD and "
    "D~ + D~^T >= 0 (D~ = -M~ Y), so that s (G(s) - D) is positive real. The HIGS results of "
    "the seed paper (finite G(0)) do not apply. See docs/soundness.md, 'Free-body NI'."
)


#: The same for a ``free_body`` proof of route ``split``.
GUARANTEE_SPLIT = (
    "For the realization (A, B, C, D) stored here, its floats taken as exact: G = G_0 + G_r "
    "is negative imaginary under the extended definition of Mabrok, Kallapur, Petersen and "
    "Lanzon (IEEE TAC 2014). Exact: the states 'origin_states' form blocks of A decoupled from "
    "the rest and nilpotent, whose G_0 = R1/s + R2/s^2 has R2 symmetric PSD and R1 + R1^T PSD. "
    "The remainder G_r (the other states, with D) satisfies what an 'ni' certificate of "
    "Definition 1 guarantees, with the stored Y (see that guarantee and docs/soundness.md). "
    "The HIGS results of the seed paper (finite G(0)) do not apply."
)


class Status(enum.StrEnum):
    """Verdict of a certificate."""

    NI = "ni"
    NOT_NI = "not_ni"
    INCONCLUSIVE = "inconclusive"


def _array_or_none(v: Any, name: str) -> Array | None:
    if v is None:
        return None
    a = matrix_field(v, name)
    return a


def matrix_field(v: Any, name: str) -> Array:
    """A 2-D finite float array from nested lists of numbers (no strings, booleans or nesting).

    Parameters
    ----------
    v : object
        The field's value.
    name : str
        The field's name, for the message.

    Raises
    ------
    CertificateFormatError
        Naming the field, if ``v`` is not a non-empty list of equal rows of finite numbers.
    """
    if not isinstance(v, list) or not v or not all(isinstance(r, list) for r in v):
        raise CertificateFormatError(f"field {name!r}: expected a non-empty list of rows")
    width = len(v[0])
    for r in v:
        if len(r) != width:
            raise CertificateFormatError(f"field {name!r}: rows of different lengths")
        for x in r:
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise CertificateFormatError(
                    f"field {name!r}: entries must be numbers, got {type(x).__name__}")
    try:
        a = np.asarray(v, dtype=float)
    except OverflowError:
        raise CertificateFormatError(f"field {name!r}: an integer beyond the float range"
                                     ) from None
    if not np.all(np.isfinite(a)):
        raise CertificateFormatError(f"field {name!r}: entries must be finite")
    return a


class JSONCertificate:
    """JSON text for a certificate class that has ``to_dict`` and ``from_dict``.

    ``from_json`` parses with :func:`load_json` (which bounds nesting and integers) and hands
    the dictionary to the class's own validating ``from_dict``.
    """

    def to_dict(self) -> dict[str, Any]:  # pragma: no cover - every certificate has its own
        raise NotImplementedError

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Self:  # pragma: no cover - as to_dict
        raise NotImplementedError

    def to_json(self, *, indent: int | None = None) -> str:
        """Serialize to JSON; :meth:`from_json` restores an equal certificate.

        Parameters
        ----------
        indent : int, optional
            Indentation passed to :func:`json.dumps`.
        """
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_json(cls, text: str | bytes) -> Self:
        """Parse :meth:`to_json` output.

        Parameters
        ----------
        text : str or bytes
            The JSON text (bytes must be UTF-8).

        Raises
        ------
        CertificateFormatError
            If the text is not valid JSON or not a certificate of this class.
        """
        return cls.from_dict(load_json(text))


@dataclass(frozen=True, eq=False)
class NICertificate(JSONCertificate):
    """The answer of :func:`nicert.certify`.

    Attributes
    ----------
    status : Status
        ``ni``, ``not_ni`` or ``inconclusive``.
    plant : Plant
        The realization the certificate refers to (minimal; see ``reduced_from``).
    Y : ndarray of shape (n, n), or None
        The NI-lemma matrix (only for ``ni``).
    witness : Witness or None
        Why the plant is not NI (only for ``not_ni``).
    margins : dict
        Slack of each condition (see :func:`check_lemma`).
    residuals : dict
        Violation of each equality (see :func:`check_lemma`).
    route : str
        How ``Y`` or the witness was found (e.g. ``"structured"``, ``"riccati"``, ``"sdp"``,
        ``"frequency"``).
    message : str
        A sentence for people (for ``inconclusive``: the reason).
    tolerances : Tolerances
        The tolerances ``verify()`` uses.
    reduced_from : int or None
        Order of the given realization when it was not minimal and was reduced.
    attempts : tuple of str
        Routes tried, in order, with their outcome.
    free_body : SecondOrderProof or SplitProof or None
        The proof of an ``ni`` under the extended (free-body) definition
        (:func:`nicert.ni.origin.check_second_order`, or :func:`nicert.ni.origin.check_split`
        with the Definition-1 rules for the remainder); None for Definition 1.
    """

    status: Status
    plant: Plant
    Y: Array | None = None
    witness: Witness | None = None
    margins: dict[str, float] = field(default_factory=dict)
    residuals: dict[str, float] = field(default_factory=dict)
    route: str = ""
    message: str = ""
    tolerances: Tolerances = field(default_factory=Tolerances)
    reduced_from: int | None = None
    attempts: tuple[str, ...] = ()
    free_body: SecondOrderProof | SplitProof | None = None

    @property
    def is_ni(self) -> bool:
        """Whether the certificate proves the NI property."""
        return self.status is Status.NI

    def __repr__(self) -> str:
        return (f"NICertificate(status={self.status.value!r}, route={self.route!r}, "
                f"plant={self.plant!r})")

    def __str__(self) -> str:
        lines = [f"NI certificate: {self.status.value} (route {self.route or '--'}) for "
                 f"{self.plant!r}"]
        if self.reduced_from is not None:
            lines.append(f"  reduced from a non-minimal realization with {self.reduced_from} "
                         "states")
        if self.message:
            lines.append(f"  {self.message}")
        if self.Y is not None:
            ev = np.linalg.eigvalsh(0.5 * (self.Y + self.Y.T))
            lines.append(f"  Y: {self.Y.shape[0]} x {self.Y.shape[1]}, eigenvalues "
                         f"{ev[0]:.3g} .. {ev[-1]:.3g}; cert.verify() re-checks it")
        if self.witness is not None:
            detail = "" if self.witness.detail == self.message else f": {self.witness.detail}"
            lines.append(f"  witness: {self.witness.kind}{detail}; cert.verify() re-checks it")
        if self.margins:
            lines.append("  margins: " + ", ".join(f"{k} {v:.3g}"
                                                  for k, v in self.margins.items()))
        return "\n".join(lines)

    @property
    def guarantee(self) -> str:
        """What a verified certificate of this status proves (:data:`GUARANTEE_NI` for ``ni``;
        empty otherwise: a ``not_ni`` witness states its own claim)."""
        if self.status is not Status.NI:
            return ""
        if isinstance(self.free_body, SplitProof):
            return GUARANTEE_SPLIT
        return GUARANTEE_NI if self.free_body is None else GUARANTEE_FREE_BODY

    @cached_property
    def violation(self) -> Violation | None:
        """How large the violation of a ``not_ni`` verdict is (:mod:`nicert.ni.violation`).

        A description computed after the verdict (the witness is the proof); ``None`` for
        ``ni`` and ``inconclusive``. Not part of the JSON file.
        """
        if self.status is not Status.NOT_NI or self.witness is None:
            return None
        try:
            return violation_report(self.plant, self.witness)
        except (np.linalg.LinAlgError, ValueError, ZeroDivisionError):  # a description only
            return None

    def verify(self, *, tolerances: Tolerances | None = None) -> VerificationReport:
        """Recompute every condition from the plant and ``Y`` (or the witness) alone.

        Parameters
        ----------
        tolerances : Tolerances, optional
            Tolerances to judge by. Whatever is given (and whatever the certificate file
            carries), they are combined with the defaults so that they can only make the
            check stricter: see :meth:`Tolerances.for_ni` and :meth:`Tolerances.for_not_ni`.

        Returns
        -------
        VerificationReport
            For ``ni``: the NI-lemma conditions of :func:`nicert.ni.check.check_lemma` and the
            frequency-domain test of Definition 1 (:func:`nicert.ni.definition.definition_test`),
            which must agree. For ``not_ni``: the witness re-check of
            :func:`nicert.ni.check.check_witness`. For ``inconclusive``: a failed report
            (nothing was proved).
        """
        base = self.tolerances if tolerances is None else tolerances
        if self.status is Status.NI and isinstance(self.free_body, SecondOrderProof):
            return check_second_order(self.plant, self.free_body)
        if self.status is Status.NI and isinstance(self.free_body, SplitProof):
            return self._verify_split(self.free_body, base.for_ni())
        if self.status is Status.NOT_NI and self.witness is not None and (
                self.witness.kind in ORIGIN_KINDS):
            return check_origin_witness(self.plant, self.witness, base.for_not_ni())
        if self.status is Status.NI:
            if self.Y is None:
                return VerificationReport(False, (Check("Y present", 0.0, 1.0, False),))
            return lemma_and_definition([self.plant], [self.Y], base.for_ni())[0]
        if self.status is Status.NOT_NI:
            if self.witness is None:
                return VerificationReport(False, (Check("witness present", 0.0, 1.0, False),))
            return check_witness(self.plant, self.witness, base.for_not_ni())
        return VerificationReport(False, (Check("conclusive", 0.0, 1.0, False, self.message),))

    def _verify_split(self, proof: SplitProof, tol: Tolerances) -> VerificationReport:
        """The exact checks of the split, then Definition 1 for the remainder (Y and the
        frequency test, as for any ``ni``)."""
        exact_part = check_split(self.plant, proof)
        if not exact_part.passed or proof.Y is None:
            return exact_part
        _, rest = proof.parts(self.plant)
        assert rest is not None  # a Y only with a remainder (check_split)
        rep = lemma_and_definition([rest], [proof.Y], tol)[0]
        return VerificationReport(rep.passed, (*exact_part.checks, *rep.checks))

    # ---------------------------------------------------------------- JSON
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (floats keep full precision)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "status": self.status.value,
            "plant": self.plant.to_dict(),
            "Y": None if self.Y is None else np.asarray(self.Y).tolist(),
            "witness": None if self.witness is None else asdict(self.witness),
            "margins": dict(self.margins),
            "residuals": dict(self.residuals),
            "route": self.route,
            "message": self.message,
            "tolerances": asdict(self.tolerances),
            "reduced_from": self.reduced_from,
            "attempts": list(self.attempts),
            "guarantee": self.guarantee,
            "free_body": None if self.free_body is None else self.free_body.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NICertificate:
        """Rebuild a certificate from :meth:`to_dict` output, validating every field.

        Parameters
        ----------
        data : dict
            The dictionary.

        Raises
        ------
        CertificateFormatError
            If the data is not a nicert certificate of a known version, or a field has the
            wrong type or value (the message names the field).
        ToleranceError
            If a tolerance is unknown, not a number, not finite, zero or negative.
        """
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise CertificateFormatError("not a nicert certificate (missing 'format' field)")
        version = data.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or version != VERSION:
            raise CertificateFormatError(
                f"field 'version': expected {VERSION}, got {data.get('version')!r} "
                "(re-certify the plant with this version of nicert)")
        try:
            status = Status(data["status"])
        except (KeyError, ValueError, TypeError):
            raise CertificateFormatError(
                f"field 'status': expected one of {[s.value for s in Status]}, got "
                f"{data.get('status')!r}") from None
        plant = plant_field(data)
        w = data.get("witness")
        witness = None
        if w is not None:
            if not isinstance(w, dict):
                raise CertificateFormatError("field 'witness': expected an object or null")
            try:
                witness = Witness(**w)
            except (TypeError, ValueError) as exc:
                raise CertificateFormatError(f"field 'witness': {exc}") from None
        tol = Tolerances.from_mapping(data.get("tolerances", {}))
        margins = number_dict(data.get("margins", {}), "margins")
        residuals = number_dict(data.get("residuals", {}), "residuals")
        for name in ("route", "message"):
            if not isinstance(data.get(name, ""), str):
                raise CertificateFormatError(f"field {name!r}: expected a string")
        red = data.get("reduced_from")
        if red is not None and (isinstance(red, bool) or not isinstance(red, int)):
            raise CertificateFormatError("field 'reduced_from': expected an integer or null")
        if not isinstance(data.get("guarantee", ""), str):  # informational, never trusted
            raise CertificateFormatError("field 'guarantee': expected a string")
        att = data.get("attempts", [])
        if not isinstance(att, list) or not all(isinstance(x, str) for x in att):
            raise CertificateFormatError("field 'attempts': expected a list of strings")
        fb = data.get("free_body")
        free_body = None if fb is None else proof_from_dict(fb, plant.n_states, matrix_field)
        return cls(
            status=status, plant=plant, Y=_array_or_none(data.get("Y"), "Y"), witness=witness,
            margins=margins, residuals=residuals, route=data.get("route", ""),
            message=data.get("message", ""), tolerances=tol, reduced_from=red,
            attempts=tuple(att), free_body=free_body,
        )


class HugeInteger:
    """A JSON integer beyond the float range, kept as text (see :func:`load_json`).

    It is no number (``isinstance(x, int | float)`` is false), so every field's own type
    check refuses it with the field's name.
    """

    __slots__ = ("digits",)

    def __init__(self, text: str) -> None:
        self.digits = len(text.lstrip("-"))

    def __repr__(self) -> str:
        return f"an integer of {self.digits} digits (beyond the float range)"


def _parse_int(text: str) -> int | HugeInteger:
    """A JSON integer as an ``int``, or as a :class:`HugeInteger` beyond 308 digits.

    A 400-digit integer would otherwise reach ``float()`` or ``math.isfinite`` in some field's
    validation and raise ``OverflowError``, and one of more than 4300 digits ``int()`` itself
    (``ValueError``). Every integer of at most 308 digits is below ``1e308``, within the float
    range.
    """
    if len(text.lstrip("-")) > 308:
        return HugeInteger(text)
    return int(text)


def load_json(text: str | bytes) -> Any:
    """Parse a certificate file's text: never a traceback, only :class:`CertificateFormatError`.

    Integers beyond the float range become :class:`HugeInteger` (refused by the field that
    holds them); ``NaN`` and ``Infinity`` stay floats (refused where a finite number is
    needed).

    Parameters
    ----------
    text : str or bytes
        The JSON text (bytes must be UTF-8).

    Raises
    ------
    CertificateFormatError
        If the text is not UTF-8, not valid JSON, or nested too deeply.
    """
    if isinstance(text, bytes | bytearray):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise CertificateFormatError("certificate is not UTF-8 text") from None
    if not isinstance(text, str):
        raise CertificateFormatError(f"certificate: expected text, got {type(text).__name__}")
    try:
        return json.loads(text, parse_int=_parse_int)
    except json.JSONDecodeError as exc:
        raise CertificateFormatError(f"certificate is not valid JSON: {exc}") from None
    except RecursionError:
        raise CertificateFormatError("certificate JSON is nested too deeply") from None
    except ValueError as exc:  # e.g. a number text that Python refuses to convert
        raise CertificateFormatError(f"certificate JSON holds a bad value: {exc}") from None


def plant_field(data: dict[str, Any]) -> Plant:
    """The ``plant`` field of a certificate: an object of finite matrices ``A, B, C[, D]``.

    Parameters
    ----------
    data : dict
        The certificate's data.

    Raises
    ------
    CertificateFormatError
        Naming the field (``plant.A`` ...), if it is missing or malformed.
    """
    if "plant" not in data:
        raise CertificateFormatError("field 'plant': missing")
    p = data["plant"]
    if not isinstance(p, dict):
        raise CertificateFormatError("field 'plant': expected an object with A, B, C, D")
    for k in ("A", "B", "C"):
        if k not in p:
            raise CertificateFormatError(f"field 'plant.{k}': missing")
        matrix_field(p[k], f"plant.{k}")
    if p.get("D") not in (None, []):
        matrix_field(p["D"], "plant.D")
    if not isinstance(p.get("name", ""), str):
        raise CertificateFormatError("field 'plant.name': expected a string")
    try:
        return Plant.from_dict(p)
    except (NicertError, TypeError, ValueError, OverflowError) as exc:
        raise CertificateFormatError(f"field 'plant': {exc}") from None


def number_field(v: Any, name: str, *, finite: bool = True) -> float:
    """A JSON number as a float, or a :class:`CertificateFormatError` naming the field.

    Parameters
    ----------
    v : object
        The value (booleans, strings, :class:`HugeInteger` and ``int`` beyond the float
        range are refused).
    name : str
        The field's name, for the message.
    finite : bool, optional
        Refuse NaN and infinities too (default True).
    """
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise CertificateFormatError(f"field {name!r}: expected a number, got {v!r}")
    try:
        x = float(v)
    except OverflowError:
        raise CertificateFormatError(f"field {name!r}: the integer is beyond the float "
                                     "range") from None
    if finite and not math.isfinite(x):
        raise CertificateFormatError(f"field {name!r}: must be finite, got {x!r}")
    return x


def number_dict(v: Any, name: str) -> dict[str, float]:
    """An object of numbers (``margins``, ``residuals``; NaN and infinities allowed).

    Parameters
    ----------
    v : object
    name : str
        The field's name, for the message.
    """
    if not isinstance(v, dict):
        raise CertificateFormatError(f"field {name!r}: expected an object of numbers")
    return {str(k): number_field(x, f"{name}.{k}", finite=False) for k, x in v.items()}


def definition_check(plant: Plant, tol: Tolerances) -> tuple[Check, Witness | None]:
    """The frequency-domain test as a :class:`Check`, with a verified witness if it found one.

    :func:`definition_check_many` on a stack of one.

    Parameters
    ----------
    plant : Plant
    tol : Tolerances
    """
    return definition_check_many([plant], tol)[0]


def lemma_and_definition(plants: Sequence[Plant], Ys: Sequence[Array], tol: Tolerances
                         ) -> list[VerificationReport]:
    """The rule of an ``ni``: ``Y`` passes the NI-lemma check and Definition 1 is confirmed.

    The two independent confirmations :meth:`NICertificate.verify` asks of every ``ni``, for a
    group of plants at once (the stacked :func:`nicert.ni.check.check_lemma_many` and
    :func:`definition_check_many`; each member's report is the one it gets alone).

    Parameters
    ----------
    plants : sequence of Plant
    Ys : sequence of ndarray
        The NI-lemma matrices, one per plant.
    tol : Tolerances
        Those to judge by (already combined with the defaults).

    Returns
    -------
    list of VerificationReport
        In the order of ``plants``: the failed lemma report, or the lemma checks followed by
        the Definition-1 check (passed only if that test confirms ``ni``).
    """
    out = []
    for lemma, definition in confirm_many(plants, Ys, tol):
        if definition is None:
            out.append(lemma.report)
        else:
            out.append(VerificationReport(definition[0].passed,
                                          (*lemma.report.checks, definition[0])))
    return out


def confirm_many(plants: Sequence[Plant], Ys: Sequence[Array], tol: Tolerances
                 ) -> list[tuple[LemmaCheck, tuple[Check, Witness | None] | None]]:
    """The two confirmations of an ``ni`` for a group: the lemma check, then Definition 1.

    Parameters
    ----------
    plants : sequence of Plant
    Ys : sequence of ndarray
    tol : Tolerances

    Returns
    -------
    list of (LemmaCheck, (Check, Witness or None) or None)
        Per plant: the lemma check and, only where it passed, the Definition-1 check with the
        witness the test proved (if any).
    """
    lemmas = check_lemma_many(plants, Ys, tol)
    todo = [i for i, lem in enumerate(lemmas) if lem.report.passed]
    out: list[tuple[LemmaCheck, tuple[Check, Witness | None] | None]] = [
        (lem, None) for lem in lemmas]
    for i, res in zip(todo, definition_check_many([plants[i] for i in todo], tol),
                      strict=True):
        out[i] = (lemmas[i], res)
    return out



def definition_check_many(plants: Sequence[Plant], tol: Tolerances
                          ) -> list[tuple[Check, Witness | None]]:
    """:func:`definition_check` of every plant of a stack (:func:`definition_test_many`).

    Parameters
    ----------
    plants : sequence of Plant
    tol : Tolerances

    Returns
    -------
    list of (Check, Witness or None)
        One per plant, in order; each member's the one it gets alone.
    """
    return [(Check("Definition 1 (frequency domain)",
                   res.min_eig if np.isfinite(res.min_eig) else 0.0, -tol.witness,
                   res.is_ni is True, res.message), res.witness)
            for res in definition_test_many(plants, tol=tol)]
