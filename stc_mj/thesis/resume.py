"""Sweep folders: what may be written (check_sweep_folder), resuming a stopped sweep from its
kept run folders (resume_rows, kept_row) and removing a previous sweep's stale run folders.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..solution import Solution
    from .sweep import Task


def sweep_settings(mode: str, transcription: str, backend: str) -> dict[str, str]:
    """What every run of one sweep shares (recorded in its manifest; --resume must match)."""
    return {"mode": mode, "transcription": transcription, "backend": backend}


def check_sweep_folder(
    out: Path, *, overwrite: bool, resume: bool, settings: dict[str, str]
) -> None:
    """Refuse, before any work, a sweep folder that must not be written (exit 5): one that is
    not a sweep of stc_mj (always, naming what is there), an existing sweep without --resume
    or --overwrite, or (with --resume) a sweep run with other settings. Creates nothing."""
    from ..folders import SWEEP, OutputExists, folder_kind
    from ..runs import check_writable

    if resume:
        check_writable(out, overwrite=True, kind=SWEEP)  # refuses what is not a sweep
        found = recorded_settings(out) if folder_kind(out) == SWEEP else None
        if found is not None and found != settings:
            theirs = " ".join(f"--{k} {v}" for k, v in found.items())
            raise OutputExists(
                f"output folder {out} holds a sweep run with {theirs}; --resume continues it "
                "only with the same settings (pass --overwrite to replace it instead)"
            )
        return
    try:
        check_writable(out, overwrite=overwrite, kind=SWEEP)
    except OutputExists:
        raise OutputExists(
            f"output folder {out} already holds a sweep; pass --resume to keep its finished "
            "examples and run the rest, or --overwrite to replace it"
        ) from None


def recorded_settings(out: Path) -> dict[str, str] | None:
    """The settings of the sweep in out: its manifest's, else (a sweep written before
    manifests) its results.csv's first row; None when unknown."""
    import csv

    from ..folders import read_manifest

    manifest = read_manifest(out)
    if manifest is not None and isinstance(manifest.get("settings"), dict):
        return {k: str(v) for k, v in manifest["settings"].items()}
    try:
        with (out / "results.csv").open(newline="") as f:
            row = next(csv.DictReader(f), None)
    except (OSError, UnicodeDecodeError, csv.Error):
        return None
    if not row or not all(row.get(k) for k in ("mode", "transcription", "backend")):
        return None
    return sweep_settings(row["mode"], row["transcription"], row["backend"])


def clear_report(out: Path, previous: dict | None) -> None:
    """Remove a previous sweep's results.csv, report.md and the figures its manifest lists
    (call at the start of a sweep, with the lock held: a stopped sweep then has no report that
    disagrees with its run folders; the report is rewritten at the end)."""
    listed = (previous or {}).get("files")
    names = ["results.csv", "report.md"]
    if isinstance(listed, dict):
        for name in listed:
            parts = Path(str(name)).parts
            if len(parts) == 2 and parts[0] == "figures" and not parts[1].startswith("."):
                names.append(str(name))
    for name in names:
        p = out / name
        if p.is_file() or p.is_symlink():
            p.unlink()


def resume_rows(tasks: list[Task], say: Callable[[str], None]) -> dict[int, dict]:
    """--resume: the rows of the tasks whose run folders are kept (index -> row); a task whose
    folder is damaged or is not this task's result is left to run, and say() tells why."""
    kept = {}
    for i, t in enumerate(tasks):
        folder = Path(t.out_dir) / t.label
        if not (folder.exists() or folder.is_symlink()):
            continue
        try:
            kept[i] = kept_row(t)
        except Exception as exc:  # noqa: BLE001 - any reason not to keep it means: run it again
            say(f"{t.label}: run again ({exc})")
    return kept


def kept_row(task: Task) -> dict:
    """The results row of a task from its existing run folder, as run_task made it (the
    thesis-table comparison recomputed; wall_s the time taken here): the folder is loaded and
    checked against its manifest (runs.load_run), and must be this task's run (example, mode,
    mesh, transcription, backend, problem and options) validated with the default thresholds.
    Raises ValueError (or OSError) saying why it cannot be kept."""
    from ..runs import load_run

    start = time.perf_counter()
    folder = Path(task.out_dir) / task.label
    if folder.is_symlink():
        raise ValueError(f"{folder} is a symbolic link")
    sol = load_run(folder)
    _check_same_task(task, folder, sol)
    v = _checked_validation(folder)
    row = _kept_row_values(task, folder, sol, v)
    row["wall_s"] = time.perf_counter() - start
    return row


def _check_same_task(task: Task, folder: Path, sol: Solution) -> None:
    """Raise ValueError unless the loaded run sol in folder is task's run (example, mode, mesh,
    transcription, backend, problem and options)."""
    scenario = task.scenario()
    want = dict(
        example=task.example,
        mode=task.mode,
        partitions=scenario.options.partitions,
        transcription=task.transcription,
        backend=task.backend,
    )
    got = dict(
        example=sol.problem.name,
        mode=sol.problem.mode,
        partitions=sol.options.partitions,
        transcription=sol.options.transcription,
        backend=sol.options.backend,
    )
    differ = [f"{k} {got[k]}, not {want[k]}" for k in want if got[k] != want[k]]
    if differ:
        raise ValueError(f"{folder} is another task's run: {'; '.join(differ)}")
    if _plain(sol.problem.to_dict()) != _plain(scenario.problem.to_dict()):
        raise ValueError(f"{folder}'s problem differs from this sweep's {task.label}")
    if _plain(sol.options.to_dict()) != _plain(scenario.options.to_dict()):
        raise ValueError(f"{folder}'s solve options differ from this sweep's {task.label}")


def _checked_validation(folder: Path) -> dict:
    """folder's validation.json, checked to use the default thresholds and to agree with its
    summary.json's verdict (else ValueError)."""
    import dataclasses
    import json

    from ..validation.verdict import Thresholds

    summary = json.loads((folder / "summary.json").read_text())
    vpath = folder / "validation.json"
    if not vpath.is_file():
        raise ValueError(f"{folder} has no validation.json (not a sweep's run)")
    v = json.loads(vpath.read_text())
    if not isinstance(v, dict) or v.get("thresholds") != _plain(dataclasses.asdict(Thresholds())):
        raise ValueError(f"{vpath} was not validated with the default thresholds")
    if summary.get("verdict") != v.get("verdict"):
        raise ValueError(f"{vpath}'s verdict differs from summary.json's")
    return v


def _kept_row_values(task: Task, folder: Path, sol: Solution, v: dict) -> dict:
    """The results row of task from its loaded run sol and validation record v (no wall_s)."""
    from .sweep import _task_row, _thesis_table_row, refine_fields, solution_fields

    ref = v["unpowered_reference"]
    feedback = v["feedback"]
    row = _task_row(task)
    row["partitions"] = sol.options.partitions
    row.update(solution_fields(sol))
    row.update(
        verdict=str(v["verdict"]),
        max_base_dev_m=_number(v["max_base_deviation_m"]),
        max_angle_dev_deg=_number(v["max_angle_deviation_deg"]),
        interval_base_m=_number(v["max_interval_error"]["base_m"]),
        interval_angle_deg=_number(v["max_interval_error"]["angle_deg"]),
        amplification=_number(v["amplification"]),
        feedback="" if feedback is None else ("tracked" if feedback["tracked"] else "lost"),
        max_stiffness=float(sol.trajectory.ctrl.max()),
        unpowered_exists=""
        if task.partitions is not None or ref is None
        else ref["status"] == "converged",
        unpowered_objective=""
        if task.partitions is not None or ref is None or ref["status"] != "converged"
        else _number(ref["objective"]),
        run_dir=str(folder),
        error="",
    )
    row.update(refine_fields(v.get("refine_check")))
    if task.partitions is None:
        row.update(_thesis_table_row(task.example))
    return row


def _plain(x: object) -> object:
    """x as JSON would give it back (tuples as lists), for comparing records."""
    import json

    return json.loads(json.dumps(x))


def _number(x: object) -> float:
    """A validation.json number; None there is a non-finite value (a diverged replay: inf)."""
    return float("inf") if x is None else float(x)  # pyright: ignore[reportArgumentType]


def stale_runs(out: Path, tasks: list[Task]) -> list[Path]:
    """The run folders of stc_mj in out that are not this sweep's tasks' (sorted by name)."""
    from ..folders import RUN, folder_kind

    labels = {t.label for t in tasks}
    return [
        p
        for p in sorted(out.iterdir())
        if not p.name.startswith(".")
        and p.name not in labels
        and not p.is_symlink()
        and p.is_dir()
        and folder_kind(p) == RUN
    ]


def remove_stale_runs(out: Path, tasks: list[Task], say: Callable[[str], None]) -> list[str]:
    """After a sweep with --overwrite: remove the run folders in out that are runs of stc_mj
    but not this sweep's (a previous sweep's), so that results.csv, report.md and the folders
    agree; nothing that is not a run folder is touched. Each is moved to a hidden temporary
    (removed by its next writer if this is killed) under its own lock. The names removed."""
    import os
    import shutil

    from ..folders import RUN, OutputError, folder_kind, output_lock, sibling

    removed = []
    for p in stale_runs(out, tasks):
        try:
            with output_lock(p):
                if p.is_symlink() or folder_kind(p) != RUN:
                    continue
                trash = p.with_name(sibling(p, f".tmp-stale-{os.getpid()}"))
                p.rename(trash)
                shutil.rmtree(trash, ignore_errors=True)
        except OutputError as exc:
            say(f"{p.name}: not removed ({exc})")
            continue
        removed.append(p.name)
    return removed
