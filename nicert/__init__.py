"""nicert: checkable certificates for negative imaginary plants and HIGS feedback loops.

The public API is re-exported here; the modules behind it are private to the package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from nicert import examples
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
from nicert.closedloop import StorageMatrix, admissible_kh, storage_matrix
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

# Loaded on first use (PEP 562): batch certification pulls in process pools, result files and
# the plant families, which `import nicert` for one certificate does not need.
_LAZY = {
    "families": ("nicert.families", None),
    "BatchResult": ("nicert.batch", "BatchResult"),
    "FamilySummary": ("nicert.batch", "FamilySummary"),
    "ResultRow": ("nicert.batch", "ResultRow"),
    "WorkerPool": ("nicert.batch", "WorkerPool"),
    "certify_family": ("nicert.batch", "certify_family"),
}

if TYPE_CHECKING:
    from nicert import families
    from nicert.batch import BatchResult, FamilySummary, ResultRow, WorkerPool, certify_family


def __getattr__(name: str) -> Any:
    """Import the lazily loaded parts of the public API on first access."""
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'nicert' has no attribute {name!r}") from None
    mod = importlib.import_module(module)
    value = mod if attr is None else getattr(mod, attr)
    globals()[name] = value
    return value
