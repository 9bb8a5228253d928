"""nicert: checkable certificates for negative imaginary plants and HIGS feedback loops.

The public API is re-exported here; the modules behind it are private to the package.
"""

from __future__ import annotations

from nicert import examples, families
from nicert.batch import BatchResult, FamilySummary, ResultRow, WorkerPool, certify_family
from nicert.certificate import (
    NICertificate,
    Status,
    Tolerances,
    VerificationReport,
    Witness,
    check_lemma,
    check_witness,
)
from nicert.certify import certify, certify_many, verify_many
from nicert.closedloop import (
    AdmissibleGains,
    StorageMatrix,
    admissible_gains,
    admissible_kh,
    storage_matrix,
)
from nicert.errors import (
    CertificateFormatError,
    DimensionError,
    FamilySpecError,
    FeedthroughError,
    NicertError,
    NonFiniteError,
    NotMinimalError,
    NotSISOError,
    NotSquareError,
    ParameterError,
    PlantFileError,
)
from nicert.frequency_response import (
    ClosedLoopFRF,
    ResonanceDamping,
    closed_loop_frf,
    resonance_damping,
)
from nicert.higs import HIGS, Mode, describing_function
from nicert.plant import Plant
from nicert.simulate import (
    SimStatus,
    StorageCheck,
    Trajectory,
    describing_function_numerical,
    simulate,
)
from nicert.steps import (
    StepComparison,
    StepMetrics,
    open_loop_step,
    step_metrics,
    step_responses,
)

__all__ = [
    "HIGS",
    "AdmissibleGains",
    "BatchResult",
    "CertificateFormatError",
    "ClosedLoopFRF",
    "DimensionError",
    "FamilySpecError",
    "FamilySummary",
    "FeedthroughError",
    "Mode",
    "NICertificate",
    "NicertError",
    "NonFiniteError",
    "NotMinimalError",
    "NotSISOError",
    "NotSquareError",
    "ParameterError",
    "Plant",
    "PlantFileError",
    "ResonanceDamping",
    "ResultRow",
    "SimStatus",
    "Status",
    "StepComparison",
    "StepMetrics",
    "StorageCheck",
    "StorageMatrix",
    "Tolerances",
    "Trajectory",
    "VerificationReport",
    "Witness",
    "WorkerPool",
    "admissible_gains",
    "admissible_kh",
    "certify",
    "certify_family",
    "certify_many",
    "check_lemma",
    "check_witness",
    "closed_loop_frf",
    "describing_function",
    "describing_function_numerical",
    "examples",
    "families",
    "open_loop_step",
    "resonance_damping",
    "simulate",
    "step_metrics",
    "step_responses",
    "storage_matrix",
    "verify_many",
]

__version__ = "0.1.0"
