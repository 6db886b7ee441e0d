"""`stc-mj check`: scenario files run on the sweep machinery and held to their [expect]
tables and, optionally, to a baseline run; reported per case, as JUnit XML and as JSON."""

from .cases import CheckTask, run_case, scenario_files
from .expectations import BaselineTolerances, Outcome, compare_baseline, evaluate
from .report import json_report, junit_xml

__all__ = [
    "BaselineTolerances",
    "CheckTask",
    "Outcome",
    "compare_baseline",
    "evaluate",
    "json_report",
    "junit_xml",
    "run_case",
    "scenario_files",
]
