"""The cases of `stc-mj check`: scenario files found under the given paths, and one case run
(solve, validate, hold to its expectations and baseline, write its run folder) as a task of
the sweep machinery (thesis/pool.py, thesis/dask_sweep.py).
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..options import Scenario
from .expectations import BaselineTolerances, Outcome, compare_baseline, evaluate

SCENARIO_SUFFIX = ".toml"


def scenario_files(paths: list[str]) -> list[Path]:
    """The scenario files named: a .toml file as given, a folder's own .toml files (sorted;
    not its subfolders, so a folder of models beside the scenarios is never read). ValueError
    for a path that is neither, a folder without any, or none at all."""
    found: list[Path] = []
    for text in paths:
        p = Path(text)
        if p.is_dir():
            inside = sorted(
                q for q in p.iterdir() if q.suffix == SCENARIO_SUFFIX and q.is_file()
                and not q.name.startswith(".")
            )  # fmt: skip
            if not inside:
                raise ValueError(f"{p}: no {SCENARIO_SUFFIX} scenario files in this folder")
            found += inside
        elif p.is_file():
            if p.suffix != SCENARIO_SUFFIX:
                raise ValueError(f"{p}: not a scenario file (expected a {SCENARIO_SUFFIX} file)")
            found.append(p)
        else:
            raise FileNotFoundError(f"{p}: no such scenario file or folder")
    unique = list(dict.fromkeys(q.resolve() for q in found))
    return unique


def case_name(scenario: Scenario, file: Path) -> str:
    """The case's name, which names its run folder: the scenario's name; ValueError for one
    that cannot name a folder."""
    name = scenario.problem.name
    if not name or name in (".", "..") or any(c in name for c in "/\\\0") or name.startswith("."):
        raise ValueError(
            f"{file}: name {name!r} cannot name a run folder (no '/', '\\', leading '.' or empty "
            "name); rename the scenario"
        )
    return name


def classname(file: Path) -> str:
    """JUnit's classname: the file's folder and stem, dotted ('examples.cartpole_swingup')."""
    return f"{file.parent.name}.{file.stem}" if file.parent.name else file.stem


@dataclass(frozen=True)
class CheckTask:
    """One scenario file to check. out_dir: where its run folder out_dir / label is written
    ("" for none); baseline_dir: the folder holding its baseline run baseline_dir / label
    ("" for none). Paths are absolute (pool and Dask workers have other working folders)."""

    file: str
    label: str
    out_dir: str = ""
    baseline_dir: str = ""
    tolerances: BaselineTolerances = field(default_factory=BaselineTolerances)

    def base_row(self) -> dict[str, Any]:
        """The row's fields known before running."""
        return {
            "name": self.label,
            "file": self.file,
            "classname": classname(Path(self.file)),
        }

    def run(self) -> dict[str, Any]:
        """Solve, validate, check and write: the case's row; never raises for the case."""
        return run_case(self)


def run_case(task: CheckTask) -> dict[str, Any]:
    """The case's row: its solve and validation numbers, every expectation's outcome
    ("checks"), "passed", and the path differences from its baseline; an exception becomes
    status "error" with the reason (a missed expectation is not an error)."""
    row = task.base_row()
    start = time.perf_counter()
    try:
        row.update(_run(task))
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - one case's failure is its row, not the check's
        row.update(
            status="error",
            verdict="",
            passed=False,
            checks=[],
            error=f"{type(exc).__name__}: {exc}",
            traceback=traceback.format_exc(limit=5),
        )
    row["wall_s"] = time.perf_counter() - start
    return row


def _run(task: CheckTask) -> dict[str, Any]:
    from ..nlp.solve import solve
    from ..runs import load_run, save_run
    from ..scenario import load_scenario
    from ..scenario.expect import Expectations
    from ..validation import validate, write_validation

    scenario = load_scenario(task.file)
    expect = scenario.expect or Expectations()
    sol = solve(scenario)
    v = validate(sol)
    outcomes: list[Outcome] = evaluate(expect, sol, v)
    baseline: dict[str, Any] | None = None
    if task.baseline_dir:
        folder = Path(task.baseline_dir) / task.label
        if folder.is_dir():
            more, diff = compare_baseline(sol, load_run(folder), task.tolerances, expect)
            outcomes += more
            baseline = {"run_dir": str(folder)} | (diff.to_dict() if diff is not None else {})
        else:
            baseline = {"run_dir": str(folder), "missing": True}
    if expect.max_solve_time_ratio is not None and not (baseline and "missing" not in baseline):
        outcomes.append(
            Outcome(
                "max_solve_time_ratio",
                True,
                expect.max_solve_time_ratio,
                None,
                "max_solve_time_ratio: not checked (no baseline run to compare with)",
            )
        )
    passed = all(o.passed for o in outcomes)
    run_dir = ""
    if task.out_dir:
        checks = [o.to_dict() for o in outcomes]
        out = Path(task.out_dir) / task.label
        save_run(
            sol,
            out,
            extra=lambda d: write_validation(v, d, plots=False),
            summary_extra={
                "verdict": v.verdict.value,
                "check": {"passed": passed, "checks": checks},
            },
        )
        run_dir = str(out)
    feedback = None if v.feedback is None else v.feedback.tracked
    return {
        "status": sol.status.value,
        "verdict": v.verdict.value,
        "iterations": sol.iterations,
        "objective": sol.objective,
        "solve_s": sol.solve_seconds,
        "max_position_deviation_m": v.max_base_deviation_m,
        "max_angle_deviation_deg": v.max_angle_deviation_deg,
        "max_interval_position_error_m": v.max_interval_error["base_m"],
        "max_interval_angle_error_deg": v.max_interval_error["angle_deg"],
        "realisable_with_feedback": v.verdict.value == "realisable" or bool(feedback),
        "reasons": list(v.reasons),
        "expect": expect.to_dict(),
        "checks": [o.to_dict() for o in outcomes],
        "passed": passed,
        "baseline": baseline,
        "run_dir": run_dir,
        "error": "",
    }
