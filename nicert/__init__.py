"""nicert: checkable certificates for negative imaginary plants and HIGS feedback loops.

The public API is re-exported here; the modules behind it are private to the package.
"""

from __future__ import annotations

from nicert import examples, families
from nicert.certificate import (
    NICertificate,
    Status,
    Tolerances,
    VerificationReport,
    Witness,
    check_lemma,
    check_witness,
)
from nicert.certify import certify
from nicert.closedloop import StorageMatrix, admissible_kh, storage_matrix
from nicert.errors import (
    CertificateFormatError,
    DimensionError,
    FamilySpecError,
    NicertError,
    NonFiniteError,
    NotMinimalError,
    NotSquareError,
    PlantFileError,
)
from nicert.plant import Plant

__all__ = [
    "CertificateFormatError",
    "DimensionError",
    "FamilySpecError",
    "NICertificate",
    "NicertError",
    "NonFiniteError",
    "NotMinimalError",
    "NotSquareError",
    "Plant",
    "PlantFileError",
    "Status",
    "StorageMatrix",
    "Tolerances",
    "VerificationReport",
    "Witness",
    "admissible_kh",
    "certify",
    "check_lemma",
    "check_witness",
    "examples",
    "families",
    "storage_matrix",
]

__version__ = "0.1.0"
