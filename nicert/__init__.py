"""nicert: checkable certificates for negative imaginary plants and HIGS feedback loops.

The public API is re-exported here; the modules behind it are private to the package. Only
the error classes are imported with the package: every other name is loaded on first use
(PEP 562 ``__getattr__``, as SciPy does for its subpackages), so ``import nicert`` costs a few
milliseconds and a script pays for the parts it uses (``from nicert import certify`` loads
NumPy, SciPy and the certification stack).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from nicert import _version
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
    OriginPoleError,
    ParameterError,
    PlantFileError,
    ToleranceError,
)

__all__ = [
    "FRD",
    "HIGS",
    "AdmissibleGains",
    "BatchResult",
    "CertificateFormatError",
    "ClosedLoopFRF",
    "DigitalStorageCheck",
    "DimensionError",
    "DiscreteHIGS",
    "DiscreteMode",
    "FRDScreen",
    "FamilySpecError",
    "FamilySummary",
    "FeedthroughError",
    "Mode",
    "NICertificate",
    "NIFit",
    "NicertError",
    "NonFiniteError",
    "NotMinimalError",
    "NotSISOError",
    "NotSquareError",
    "OriginPoleError",
    "ParameterError",
    "Plant",
    "PlantFileError",
    "Repair",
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
    "Tuning",
    "VerificationReport",
    "Violation",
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
    "check_lemma_many",
    "check_sampled_storage",
    "check_witness",
    "check_zoh",
    "closed_loop_frd",
    "closed_loop_frf",
    "damping_table",
    "describing_function",
    "describing_function_numerical",
    "discretize",
    "enforce_ni",
    "examples",
    "families",
    "fit_ni",
    "open_loop_step",
    "read_frd",
    "resonance_damping",
    "screen_frd",
    "simulate",
    "simulate_sampled",
    "step_metrics",
    "step_responses",
    "storage_matrix",
    "tune_higs",
    "verify_many",
]

__version__ = _version.__version__

# Loaded on first use (PEP 562): name -> (module, attribute or None for the module itself).
_LAZY: dict[str, tuple[str, str | None]] = {
    "examples": ("nicert.models.examples", None),
    "families": ("nicert.models.families", None),
    "NICertificate": ("nicert.ni.certificate", "NICertificate"),
    "Status": ("nicert.ni.certificate", "Status"),
    "Tolerances": ("nicert.ni.certificate", "Tolerances"),
    "VerificationReport": ("nicert.ni.certificate", "VerificationReport"),
    "Witness": ("nicert.ni.certificate", "Witness"),
    "check_lemma": ("nicert.ni.certificate", "check_lemma"),
    "check_lemma_many": ("nicert.ni.certificate", "check_lemma_many"),
    "check_witness": ("nicert.ni.certificate", "check_witness"),
    "certify": ("nicert.ni.pipeline", "certify"),
    "certify_many": ("nicert.ni.pipeline", "certify_many"),
    "verify_many": ("nicert.ni.pipeline", "verify_many"),
    "AdmissibleGains": ("nicert.higs.closedloop", "AdmissibleGains"),
    "StorageMatrix": ("nicert.higs.closedloop", "StorageMatrix"),
    "admissible_gains": ("nicert.higs.closedloop", "admissible_gains"),
    "admissible_kh": ("nicert.higs.closedloop", "admissible_kh"),
    "storage_matrix": ("nicert.higs.closedloop", "storage_matrix"),
    "DiscreteHIGS": ("nicert.digital.dhigs", "DiscreteHIGS"),
    "DiscreteMode": ("nicert.digital.dhigs", "DiscreteMode"),
    "DigitalStorageCheck": ("nicert.digital.loop", "DigitalStorageCheck"),
    "check_sampled_storage": ("nicert.digital.loop", "check_sampled_storage"),
    "simulate_sampled": ("nicert.digital.loop", "simulate_sampled"),
    "ClosedLoopFRF": ("nicert.higs.response", "ClosedLoopFRF"),
    "ResonanceDamping": ("nicert.higs.response", "ResonanceDamping"),
    "closed_loop_frf": ("nicert.higs.response", "closed_loop_frf"),
    "resonance_damping": ("nicert.higs.response", "resonance_damping"),
    "HIGS": ("nicert.higs.element", "HIGS"),
    "Mode": ("nicert.higs.element", "Mode"),
    "describing_function": ("nicert.higs.element", "describing_function"),
    "Plant": ("nicert.models.plant", "Plant"),
    "SampledPlant": ("nicert.digital.sampled", "SampledPlant"),
    "discretize": ("nicert.digital.sampled", "discretize"),
    "SimStatus": ("nicert.higs.simulation", "SimStatus"),
    "StorageCheck": ("nicert.higs.simulation", "StorageCheck"),
    "Trajectory": ("nicert.higs.simulation", "Trajectory"),
    "describing_function_numerical": ("nicert.higs.simulation", "describing_function_numerical"),
    "simulate": ("nicert.loops", "simulate"),
    "StepComparison": ("nicert.higs.steps", "StepComparison"),
    "StepMetrics": ("nicert.higs.steps", "StepMetrics"),
    "open_loop_step": ("nicert.higs.steps", "open_loop_step"),
    "step_metrics": ("nicert.higs.steps", "step_metrics"),
    "step_responses": ("nicert.higs.steps", "step_responses"),
    "ZohTolerances": ("nicert.digital.zoh", "ZohTolerances"),
    "check_zoh": ("nicert.digital.zoh", "check_zoh"),
    "ZOHCertificate": ("nicert.digital.certificate", "ZOHCertificate"),
    "ZohStatus": ("nicert.digital.certificate", "ZohStatus"),
    "certify_zoh": ("nicert.digital.certify", "certify_zoh"),
    "BatchResult": ("nicert.batch", "BatchResult"),
    "FamilySummary": ("nicert.batch", "FamilySummary"),
    "ResultRow": ("nicert.batch", "ResultRow"),
    "WorkerPool": ("nicert.batch", "WorkerPool"),
    "certify_family": ("nicert.batch", "certify_family"),
    "FRD": ("nicert.frd.data", "FRD"),
    "read_frd": ("nicert.frd.io", "read_frd"),
    "FRDScreen": ("nicert.frd.screen", "FRDScreen"),
    "screen_frd": ("nicert.frd.screen", "screen_frd"),
    "NIFit": ("nicert.frd.nifit", "NIFit"),
    "fit_ni": ("nicert.frd.nifit", "fit_ni"),
    "closed_loop_frd": ("nicert.frd.loop", "closed_loop_frd"),
    "damping_table": ("nicert.frd.loop", "damping_table"),
    "Tuning": ("nicert.frd.tune", "Tuning"),
    "tune_higs": ("nicert.frd.tune", "tune_higs"),
    "enforce_ni": ("nicert.ni.repair", "enforce_ni"),
    "Repair": ("nicert.ni.repair", "Repair"),
    "Violation": ("nicert.ni.violation", "Violation"),
}

if TYPE_CHECKING:
    from nicert.batch import (
        BatchResult,
        FamilySummary,
        ResultRow,
        WorkerPool,
        certify_family,
    )
    from nicert.digital.certificate import (
        ZOHCertificate,
        ZohStatus,
    )
    from nicert.digital.certify import (
        certify_zoh,
    )
    from nicert.digital.dhigs import (
        DiscreteHIGS,
        DiscreteMode,
    )
    from nicert.digital.loop import (
        DigitalStorageCheck,
        check_sampled_storage,
        simulate_sampled,
    )
    from nicert.digital.sampled import (
        SampledPlant,
        discretize,
    )
    from nicert.digital.zoh import (
        ZohTolerances,
        check_zoh,
    )
    from nicert.frd.data import FRD
    from nicert.frd.io import read_frd
    from nicert.frd.loop import closed_loop_frd, damping_table
    from nicert.frd.nifit import NIFit, fit_ni
    from nicert.frd.screen import FRDScreen, screen_frd
    from nicert.frd.tune import Tuning, tune_higs
    from nicert.higs.closedloop import (
        AdmissibleGains,
        StorageMatrix,
        admissible_gains,
        admissible_kh,
        storage_matrix,
    )
    from nicert.higs.element import (
        HIGS,
        Mode,
        describing_function,
    )
    from nicert.higs.response import (
        ClosedLoopFRF,
        ResonanceDamping,
        closed_loop_frf,
        resonance_damping,
    )
    from nicert.higs.simulation import (
        SimStatus,
        StorageCheck,
        Trajectory,
        describing_function_numerical,
    )
    from nicert.higs.steps import (
        StepComparison,
        StepMetrics,
        open_loop_step,
        step_metrics,
        step_responses,
    )
    from nicert.loops import simulate
    from nicert.models import examples, families
    from nicert.models.plant import (
        Plant,
    )
    from nicert.ni.certificate import (
        NICertificate,
        Status,
        Tolerances,
        VerificationReport,
        Witness,
        check_lemma,
        check_witness,
    )
    from nicert.ni.pipeline import (
        certify,
        certify_many,
        verify_many,
    )
    from nicert.ni.repair import Repair, enforce_ni
    from nicert.ni.violation import Violation


def __getattr__(name: str) -> Any:
    """Import a name of the public API on first access."""
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'nicert' has no attribute {name!r}") from None
    mod = importlib.import_module(module)
    value = mod if attr is None else getattr(mod, attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
