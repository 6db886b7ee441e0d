"""Physical realisability: replay in MuJoCo, local errors, invariants, resolution, verdict."""

from ..thesis.tables import table_names, table_solution
from .replay import Replay, interval_replay, replay
from .report import write_validation
from .verdict import VERDICTS, Thresholds, Validation, unpowered_problem, validate

__all__ = [
    "VERDICTS",
    "Replay",
    "Thresholds",
    "Validation",
    "interval_replay",
    "replay",
    "table_names",
    "table_solution",
    "unpowered_problem",
    "validate",
    "write_validation",
]
