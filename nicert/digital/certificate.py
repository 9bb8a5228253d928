"""ZOH-NI certificates of sampled plants: what was proved, re-checkable without any solver.

A :class:`ZOHCertificate` with status ``zoh_ni`` carries the continuous plant, the sample time
``ts``, the sampled matrices ``A_d``, ``B_d`` and a storage matrix ``P``;
:meth:`ZOHCertificate.verify` re-runs :func:`nicert.digital.zoh.check_zoh` on them (recomputing
``A_d``, ``B_d`` from the plant and ``ts``, so an edited ``ts`` or ``P`` fails). The JSON
form has its own ``"format": "nicert-zoh-certificate"``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nicert.digital.zoh import ZohTolerances, check_zoh, strictest_zoh
from nicert.errors import CertificateFormatError, NicertError
from nicert.models.plant import Plant
from nicert.ni.certificate import (
    Check,
    JSONCertificate,
    VerificationReport,
    matrix_field,
    number_dict,
    number_field,
    plant_field,
)

__all__ = ["ZOH_FORMAT", "ZOHCertificate", "ZohStatus"]

Array = NDArray[Any]
ZOH_FORMAT = "nicert-zoh-certificate"
VERSION = 1


class ZohStatus(enum.StrEnum):
    """Verdict of a ZOH-NI certificate."""

    ZOH_NI = "zoh_ni"
    INCONCLUSIVE = "inconclusive"


@dataclass(frozen=True, eq=False)
class ZOHCertificate(JSONCertificate):
    """The answer of :func:`nicert.certify_zoh`.

    Attributes
    ----------
    status : ZohStatus
        ``zoh_ni`` (``P`` proves the sampled plant ZOH-NI) or ``inconclusive``.
    plant : Plant
        The continuous-time plant that is sampled.
    ts : float
        Sample time in s.
    A_d, B_d : ndarray
        The sampled plant (re-checked against ``ZOH(plant, ts)`` by :meth:`verify`).
    P : ndarray of shape (n, n), or None
        Storage matrix of ``V = x^T P x / 2``.
    margins, residuals : dict
        From :func:`nicert.digital.zoh.check_zoh`.
    route : str
        ``"continuous"`` (``P = Y^-1`` of the NI certificate) or ``"sdp"``.
    message : str
        A sentence for people.
    tolerances : ZohTolerances
        Tolerances ``verify()`` uses (never looser than the defaults).
    attempts : tuple of str
        Routes tried, with their outcome.
    """

    status: ZohStatus
    plant: Plant
    ts: float
    A_d: Array
    B_d: Array
    P: Array | None = None
    margins: dict[str, float] = field(default_factory=dict)
    residuals: dict[str, float] = field(default_factory=dict)
    route: str = ""
    message: str = ""
    tolerances: ZohTolerances = field(default_factory=ZohTolerances)
    attempts: tuple[str, ...] = ()

    @property
    def is_zoh_ni(self) -> bool:
        """Whether the certificate proves the sampled plant ZOH-NI."""
        return self.status is ZohStatus.ZOH_NI

    def __repr__(self) -> str:
        return (f"ZOHCertificate(status={self.status.value!r}, ts={self.ts!r}, "
                f"route={self.route!r}, plant={self.plant!r})")

    def __str__(self) -> str:
        lines = [f"ZOH-NI certificate: {self.status.value} at ts = {self.ts:g} s (route "
                 f"{self.route or '--'}) for {self.plant!r}"]
        if self.message:
            lines.append(f"  {self.message}")
        if self.P is not None:
            lines.append(f"  P: {self.P.shape[0]} x {self.P.shape[1]}; cert.verify() "
                         "re-checks it against the ZOH sampling of the plant")
        if self.margins:
            lines.append("  margins: " + ", ".join(f"{k} {v:.3g}"
                                                  for k, v in self.margins.items()))
        return "\n".join(lines)

    def verify(self, *, tolerances: ZohTolerances | None = None) -> VerificationReport:
        """Recompute the ZOH-NI test from the plant, ``ts`` and ``P`` alone.

        Parameters
        ----------
        tolerances : ZohTolerances, optional
            Tolerances to judge by. By default the certificate's own, but never looser than
            :class:`~nicert.digital.zoh.ZohTolerances` ``()`` field by field: an edited file cannot
            make a bad ``P`` pass by carrying loose tolerances.

        Returns
        -------
        VerificationReport
            The checks of :func:`nicert.digital.zoh.check_zoh` (including that ``A_d``, ``B_d`` are
            the ZOH sampling of the plant at ``ts``); a failed report for ``inconclusive``.
        """
        tol = (tolerances if tolerances is not None
               else strictest_zoh(self.tolerances, ZohTolerances()))
        if self.status is not ZohStatus.ZOH_NI:
            return VerificationReport(False, (Check("conclusive", 0.0, 1.0, False,
                                                    self.message),))
        if self.P is None:
            return VerificationReport(False, (Check("P present", 0.0, 1.0, False),))
        try:
            return check_zoh(self.plant, self.ts, self.P, tol, A_d=self.A_d,
                             B_d=self.B_d).report
        except NicertError as exc:
            return VerificationReport(False, (Check("ts valid", math.nan, 0.0, False,
                                                    str(exc)),))

    # ---------------------------------------------------------------- JSON
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (floats keep full precision)."""
        return {
            "format": ZOH_FORMAT,
            "version": VERSION,
            "status": self.status.value,
            "plant": self.plant.to_dict(),
            "ts": self.ts,
            "A_d": np.asarray(self.A_d).tolist(),
            "B_d": np.asarray(self.B_d).tolist(),
            "P": None if self.P is None else np.asarray(self.P).tolist(),
            "margins": dict(self.margins),
            "residuals": dict(self.residuals),
            "route": self.route,
            "message": self.message,
            "tolerances": self.tolerances.to_dict(),
            "attempts": list(self.attempts),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ZOHCertificate:
        """Rebuild a certificate from :meth:`to_dict` output.

        Parameters
        ----------
        data : dict
            The dictionary.

        Raises
        ------
        CertificateFormatError
            If the data is not a ZOH-NI certificate of a known version, or a field (``ts``,
            a tolerance, a matrix) is malformed, non-finite or out of range.
        """
        if not isinstance(data, dict) or data.get("format") != ZOH_FORMAT:
            raise CertificateFormatError(f"not a nicert ZOH-NI certificate (need 'format': "
                                         f"{ZOH_FORMAT!r})")
        version = data.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or version != VERSION:
            raise CertificateFormatError(
                f"field 'version': unknown ZOH certificate version {version!r}")
        try:
            status = ZohStatus(data["status"])
        except (KeyError, ValueError, TypeError):
            raise CertificateFormatError(
                f"field 'status': expected one of {[s.value for s in ZohStatus]}, got "
                f"{data.get('status')!r}") from None
        if "ts" not in data:
            raise CertificateFormatError("field 'ts': missing")
        ts = number_field(data["ts"], "ts")
        if not ts > 0:
            raise CertificateFormatError(f"field 'ts': must be positive and finite, got {ts!r}")
        plant = plant_field(data)
        for name in ("A_d", "B_d"):
            if name not in data:
                raise CertificateFormatError(f"field {name!r}: missing")
        P = data.get("P")
        tol = data.get("tolerances", {})
        if not isinstance(tol, dict):
            raise CertificateFormatError("field 'tolerances': expected an object")
        try:
            tolerances = ZohTolerances(**{str(k): v for k, v in tol.items()})
        except (TypeError, ValueError) as exc:
            # ParameterError / NonFiniteError of ZohTolerances are ValueErrors too
            raise CertificateFormatError(f"field 'tolerances': {exc}") from None
        for name in ("route", "message"):
            if not isinstance(data.get(name, ""), str):
                raise CertificateFormatError(f"field {name!r}: expected a string")
        att = data.get("attempts", [])
        if not isinstance(att, list) or not all(isinstance(x, str) for x in att):
            raise CertificateFormatError("field 'attempts': expected a list of strings")
        return cls(
            status=status, plant=plant, ts=ts, A_d=matrix_field(data["A_d"], "A_d"),
            B_d=matrix_field(data["B_d"], "B_d"),
            P=None if P is None else matrix_field(P, "P"),
            margins=number_dict(data.get("margins", {}), "margins"),
            residuals=number_dict(data.get("residuals", {}), "residuals"),
            route=data.get("route", ""), message=data.get("message", ""),
            tolerances=tolerances, attempts=tuple(att),
        )
