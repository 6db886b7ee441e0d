"""The `check` command: run scenario files on the sweep machinery and hold each to its
[expect] table (and, with --baseline, to an earlier run); JUnit XML and JSON for CI.

Exit codes: 0 every expectation holds; 1 one missed (or a case could not run); 2 bad input;
5 an output refused; 130 interrupted (nothing written).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from ..folders import CHECK, OutputError

EXIT_MISSED = 1
REPORT_NAME = "check.json"  # the JSON report inside --out
_MAX_REPORT_BYTES = 50_000_000  # a report of ours to be replaced is read, within reason


def add_check_parser(sub: argparse._SubParsersAction) -> None:
    """Add `check` (scenario files held to their expectations) to the subparsers."""
    c = sub.add_parser(
        "check",
        help="solve and validate scenario files, hold each to its [expect] table (for CI)",
    )
    c.add_argument(
        "paths",
        nargs="+",
        metavar="PATH",
        help="scenario files, or folders of them (their own .toml files, not subfolders)",
    )
    c.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    c.add_argument(
        "--dask-scheduler", metavar="ADDRESS", help="run on this Dask cluster (tcp://HOST:PORT)"
    )
    c.add_argument("--junit", metavar="FILE", help="write JUnit XML (one testcase per scenario)")
    c.add_argument("--json", metavar="FILE", help="write the JSON report")
    c.add_argument(
        "--baseline",
        metavar="DIR",
        help="compare each run with DIR/NAME (e.g. an earlier --out): motion, controls, objective",
    )
    c.add_argument("--out", metavar="DIR", help="write each case's run folder into DIR/NAME")
    c.add_argument("--overwrite", action="store_true", help="replace an earlier check's --out")
    from ..check.expectations import BaselineTolerances

    d = BaselineTolerances()
    g = c.add_argument_group("baseline tolerances")
    g.add_argument(
        "--baseline-position",
        type=float,
        default=d.position_m,
        metavar="M",
        help=f"largest difference of a position coordinate, m (default {d.position_m:g})",
    )
    g.add_argument(
        "--baseline-angle",
        type=float,
        default=d.angle_deg,
        metavar="DEG",
        help=f"largest difference of an angle, deg (default {d.angle_deg:g})",
    )
    g.add_argument(
        "--baseline-ctrl",
        type=float,
        default=d.ctrl_of_span,
        metavar="FRACTION",
        help=f"largest control difference, fraction of its span (default {d.ctrl_of_span:g})",
    )
    g.add_argument(
        "--baseline-objective-rtol",
        type=float,
        default=d.objective_rtol,
        metavar="R",
        help=f"largest relative objective difference (default {d.objective_rtol:g})",
    )


def _report_is_ours(path: Path, kind: str) -> bool:
    """Whether path holds a report an earlier check wrote (only such a file is replaced)."""
    if path.stat().st_size > _MAX_REPORT_BYTES:
        return False
    text = path.read_bytes()[:_MAX_REPORT_BYTES].decode("utf-8", "replace")
    if kind == "junit":
        return '<testsuites name="stc-mj check"' in text[:4096]
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):
        return False
    return isinstance(data, dict) and data.get("tool") == "stc_mj" and data.get("kind") == CHECK


def check_report_file(text: str | None, kind: str) -> Path | None:
    """The report file's absolute path, refused before any work when it is a folder or a
    link, or an existing file that is not a report of `stc-mj check` (never replaced)."""
    if text is None:
        return None
    path = Path(text).expanduser().absolute()
    if path.is_symlink() or path.is_dir():
        raise OutputError(f"--{kind} {path} is a folder or a symbolic link; give a file")
    if path.exists() and not _report_is_ours(path, kind):
        raise OutputError(
            f"--{kind} {path} exists and is not a report of stc-mj check; it is never "
            "replaced: choose another file"
        )
    return path


def _cases(args, tolerances) -> list:
    """The check tasks of the named scenario files (every file loaded and checked now)."""
    from ..check.cases import CheckTask, case_name, scenario_files
    from ..scenario import load_scenario

    tasks, seen = [], {}
    for file in scenario_files(args.paths):
        name = case_name(load_scenario(file), file)
        if name in seen:
            raise ValueError(
                f"{file}: name {name!r} is also {seen[name]}'s; each case names its run folder"
            )
        seen[name] = file
        tasks.append(CheckTask(str(file), name, tolerances=tolerances))
    return tasks


def check_command(args) -> int:
    """`stc-mj check`: run the cases, print a line each and a summary, write the reports."""
    from ..check.expectations import BaselineTolerances
    from ..thesis.dask_sweep import check_scheduler_address

    if not 1 <= args.workers <= 64:
        raise ValueError(f"--workers must be in [1, 64] (got {args.workers})")
    if args.dask_scheduler is not None:
        check_scheduler_address(args.dask_scheduler)
    tolerances = BaselineTolerances(
        position_m=args.baseline_position,
        angle_deg=args.baseline_angle,
        ctrl_of_span=args.baseline_ctrl,
        objective_rtol=args.baseline_objective_rtol,
    )
    tasks = _cases(args, tolerances)
    baseline = ""
    if args.baseline is not None:
        base = Path(args.baseline).expanduser().absolute()
        if not base.is_dir():
            raise FileNotFoundError(f"--baseline {base}: no such folder")
        baseline = str(base)
    junit = check_report_file(args.junit, "junit")
    report = check_report_file(args.json, "json")
    if junit is not None and junit == report:
        raise ValueError("--junit and --json name the same file")
    settings = {
        "paths": list(args.paths),
        "workers": args.workers,
        "dask_scheduler": args.dask_scheduler,
        "baseline": baseline or None,
        "baseline_tolerances": dataclasses.asdict(tolerances),
        "out": None,
    }
    tasks = [dataclasses.replace(t, baseline_dir=baseline) for t in tasks]
    if args.out is not None:
        out = Path(args.out).expanduser().absolute()
        settings["out"] = str(out)
        rows, wall = _run_into(args, tasks, out, settings)
    else:
        rows, wall = _run(args, tasks)
        _print_summary(rows, wall)
    from ..check.report import case_state

    _write_reports(rows, wall, settings, junit, report)
    return 0 if all(case_state(r) == "passed" for r in rows) else EXIT_MISSED


def _print_summary(rows: list, wall: float) -> None:
    from ..check.report import summary_line

    print(summary_line(rows, wall), flush=True)


def _run(args, tasks: list) -> tuple[list[dict[str, Any]], float]:
    """Run the tasks on the pool or Dask, printing a line as each case ends."""
    from ..check.report import case_line
    from ..thesis.sweep import SweepInterrupted, run_sweep
    from .solve import Interrupted

    def progress(done: int, total: int, row: dict) -> None:
        print(f"[{done}/{total}] {case_line(row)}", flush=True)

    start = time.perf_counter()
    try:
        rows = run_sweep(
            tasks, workers=args.workers, dask_scheduler=args.dask_scheduler, progress=progress
        )
    except SweepInterrupted as exc:
        raise Interrupted(
            f"check interrupted after {len(exc.rows)} of {len(tasks)} cases; no report written"
        ) from None
    return rows, time.perf_counter() - start


def _run_into(args, tasks: list, out: Path, settings: dict) -> tuple[list[dict], float]:
    """Run the tasks writing their run folders into a hidden sibling of out, then swap it in
    as one folder (out locked meanwhile; an earlier check's out replaced only with
    --overwrite, any other folder never). Prints the summary line."""
    from ..folders import check_output, install, output_lock, temporary_sibling, write_manifest
    from ..runs import atomic_write
    from .solve import reporting_written

    check_output(out, overwrite=args.overwrite, kind=CHECK)
    with output_lock(out), reporting_written(out):
        check_output(out, overwrite=args.overwrite, kind=CHECK)  # as it is now, under the lock
        tmp = temporary_sibling(out)
        try:
            rows, wall = _run(args, [dataclasses.replace(t, out_dir=str(tmp)) for t in tasks])
            for row in rows:  # where the run folders will be once swapped in
                if row.get("run_dir"):
                    row["run_dir"] = str(out / Path(row["run_dir"]).name)
            from ..check.report import json_report

            atomic_write(tmp / REPORT_NAME, json_report(rows, wall, settings))
            write_manifest(tmp, CHECK)
            install(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        _print_summary(rows, wall)
    return rows, wall


def _write_reports(rows, wall, settings, junit: Path | None, report: Path | None) -> None:
    from ..check.report import json_report, junit_xml
    from ..runs import atomic_write

    for path, data in ((junit, junit_xml(rows, wall)), (report, json_report(rows, wall, settings))):
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, data)
    if junit is not None or report is not None:
        written = ", ".join(str(p) for p in (junit, report) if p is not None)
        print(f"check: reports written to {written}", file=sys.stderr, flush=True)
