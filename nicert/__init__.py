"""nicert: checkable certificates for negative imaginary plants and HIGS feedback loops.

The public API is re-exported here; the modules behind it are private to the package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from nicert import _version, examples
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
from nicert.dhigs import DiscreteHIGS, DiscreteMode
from nicert.digital import DigitalStorageCheck, check_sampled_storage, simulate_sampled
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
    ToleranceError,
)
from nicert.frequency_response import (
    ClosedLoopFRF,
    ResonanceDamping,
    closed_loop_frf,
    resonance_damping,
)
from nicert.higs import HIGS, Mode, describing_function
from nicert.plant import Plant
from nicert.sampled import SampledPlant, discretize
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
from nicert.zoh import ZohTolerances, check_zoh
from nicert.zoh_certificate import ZOHCertificate, ZohStatus
from nicert.zoh_certify import certify_zoh

__all__ = [
    "HIGS",
    "AdmissibleGains",
    "BatchResult",
    "CertificateFormatError",
    "ClosedLoopFRF",
    "DigitalStorageCheck",
    "DimensionError",
    "DiscreteHIGS",
    "DiscreteMode",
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
    "SampledPlant",
    "SimStatus",
    "Status",
    "StepComparison",
    "StepMetrics",
    "StorageCheck",
    "StorageMatrix",
    "ToleranceError",
    "Tolerances",
    "Trajectory",
    "VerificationReport",
    "Witness",
    "WorkerPool",
    "ZOHCertificate",
    "ZohStatus",
    "ZohTolerances",
    "admissible_gains",
    "admissible_kh",
    "certify",
    "certify_family",
    "certify_many",
    "certify_zoh",
    "check_lemma",
    "check_sampled_storage",
    "check_witness",
    "check_zoh",
    "closed_loop_frf",
    "describing_function",
    "describing_function_numerical",
    "discretize",
    "examples",
    "families",
    "open_loop_step",
    "resonance_damping",
    "simulate",
    "simulate_sampled",
    "step_metrics",
    "step_responses",
    "storage_matrix",
    "verify_many",
]

__version__ = _version.__version__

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
