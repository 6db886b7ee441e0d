"""Physical realisability: replay in MuJoCo, local errors, invariants, resolution, verdict."""

from .replay import Replay, interval_replay, replay
from .report import write_validation
from .tables import table_names, table_solution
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
