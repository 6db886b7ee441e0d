"""Physical realisability: replay in MuJoCo, local errors, invariants, resolution, verdict; and
the unpowered reference (a solve of its own, run beside the validation)."""

from ..outcome import ReplayIntegrator, Verdict
from .reference import Reference, unpowered_problem, unpowered_reference
from .replay import Replay, interval_replay, replay
from .report import write_validation
from .verdict import VERDICTS, Thresholds, Validation, validate

__all__ = [
    "VERDICTS",
    "Reference",
    "Replay",
    "ReplayIntegrator",
    "Thresholds",
    "Validation",
    "Verdict",
    "interval_replay",
    "replay",
    "unpowered_problem",
    "unpowered_reference",
    "validate",
    "write_validation",
]
