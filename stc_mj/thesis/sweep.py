"""Sweeps: solve and validate many examples, each in its own run folder, on a local process
pool or a Dask cluster. One failing example never stops the others: its row says why.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from .examples import thesis_example

SCALING_PARTITIONS = (64, 128)  # extra MPA1 meshes for the time-vs-partitions figure


@dataclass(frozen=True)
class Task:
    """One example to solve: the run folder is out_dir / label."""

    example: str
    mode: str
    out_dir: str
    transcription: str = "hermite_simpson"
    backend: str = "mujoco"
    partitions: int | None = None

    @property
    def label(self) -> str:
        """The run folder's name: the example, with -N<partitions> when the mesh is overridden."""
        return self.example if self.partitions is None else f"{self.example}-N{self.partitions}"


def tasks_for(
    names: Iterable[str],
    mode: str,
    out_dir: str | Path,
    *,
    scaling: bool = False,
    transcription: str = "hermite_simpson",
    backend: str = "mujoco",
) -> list[Task]:
    """One task per example name (unknown or repeated names raise at once); scaling adds MPA1c
    meshes.
    """
    names = list(names)
    for k, n in enumerate(names):
        thesis_example(n)  # unknown names fail here, before anything runs
        if n in names[:k]:
            raise ValueError(f"example {n} is listed twice (each has one run folder)")
    out = [Task(n, mode, str(out_dir), transcription, backend) for n in names]
    if scaling:
        out += [
            Task("MPA1c", mode, str(out_dir), transcription, backend, n) for n in SCALING_PARTITIONS
        ]
    return out


def run_task(task: Task) -> dict:
    """Solve, validate and write one run folder; never raises (an error becomes the row)."""
    row = _task_row(task)
    start = time.perf_counter()
    try:
        row.update(_solve_and_write(task, row))
        if task.partitions is None:
            row.update(_thesis_table_row(task.example))
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - one example's failure is its row, not the sweep's
        row.update(_error_row(exc))
    row["wall_s"] = time.perf_counter() - start
    return row


def _task_row(task: Task) -> dict:
    """The row's fields known before solving: the task and the thesis's reported results."""
    ex = thesis_example(task.example)
    return {
        "name": task.label,
        "example": task.example,
        "objective": ex.objective,
        "mode": task.mode,
        "transcription": task.transcription,
        "backend": task.backend,
        "thesis_status": ex.thesis_status,
        "thesis_objective": ex.thesis_objective,
        "thesis_cpu_s": ex.thesis_cpu_s,
        "thesis_iterations": ex.thesis_iterations,
    }


def _solve_and_write(task: Task, row: dict) -> dict:
    """Solve and validate the task, write its run folder; the row's result fields.

    row["partitions"] is set as soon as the scenario is built, so an error row still has it.
    """
    from ..nlp.solve import solve
    from ..runs import save_run
    from ..validation import unpowered_reference, validate, write_validation
    from .examples import get_example

    scenario = get_example(
        task.example,
        mode=task.mode,
        transcription=task.transcription,
        backend=task.backend,
        partitions=task.partitions,
    )
    row["partitions"] = scenario.options.partitions
    sol = solve(scenario)
    v = validate(sol)
    ref = unpowered_reference(sol) if task.partitions is None else None
    folder = Path(task.out_dir) / task.label
    save_run(
        sol,
        folder,
        overwrite=True,
        extra=lambda d: write_validation(v, d, plots=False, reference=ref),
        summary_extra={"verdict": v.verdict.value},
    )
    return dict(
        status=sol.status.value,
        ipopt_status=sol.ipopt_status,
        iterations=sol.iterations,
        objective_value=sol.objective,
        objective_node_sum=sol.objective_node_sum,
        max_violation=sol.max_constraint_violation,
        solve_s=sol.solve_seconds,
        verdict=v.verdict.value,
        max_base_dev_m=v.max_base_deviation_m,
        max_angle_dev_deg=v.max_angle_deviation_deg,
        interval_base_m=v.max_interval_error["base_m"],
        interval_angle_deg=v.max_interval_error["angle_deg"],
        amplification=v.amplification,
        feedback="" if v.feedback is None else ("tracked" if v.feedback.tracked else "lost"),
        max_stiffness=float(sol.trajectory.ctrl.max()),
        unpowered_exists=ref.exists if ref is not None else "",
        run_dir=str(folder),
        error="",
    )


def _thesis_table_row(example: str) -> dict:
    """The thesis's published table of the example, validated the same way ({} if none)."""
    from ..validation import validate
    from .tables import table_names, table_solution

    if example not in table_names():
        return {}
    ts = table_solution(example)
    tv = validate(ts)
    return dict(
        thesis_verdict=tv.verdict.value,
        thesis_base_dev_m=tv.max_base_deviation_m,
        thesis_angle_dev_deg=tv.max_angle_deviation_deg,
        thesis_max_omega_h=float(tv.resolution.omega_h.max()),
        thesis_residual=ts.max_dynamics_residual,
        thesis_max_stiffness=float(ts.trajectory.ctrl.max()),
    )


def _error_row(exc: Exception) -> dict:
    """The row's fields for a task that raised exc (call inside its except block)."""
    return dict(
        status="error",
        verdict="",
        error=f"{type(exc).__name__}: {exc}",
        traceback=traceback.format_exc(limit=3),
    )


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM via the CLI) during a sweep, after the queued examples were cancelled
    and the local workers stopped; rows maps each finished task's index to its row.
    """

    def __init__(self, tasks: list[Task], rows: dict[int, dict], since: float, note: str) -> None:
        self.tasks, self.rows = tasks, rows
        super().__init__(_stopped_message("sweep interrupted", tasks, rows, since, note))


class NoWorkersError(ConnectionError):
    """The Dask cluster had no workers for too long; the queued examples were cancelled."""

    def __init__(
        self, message: str, tasks: list[Task], rows: dict[int, dict], since: float
    ) -> None:
        self.tasks, self.rows = tasks, rows
        super().__init__(_stopped_message(message, tasks, rows, since, ""))


def _stopped_message(
    what: str, tasks: list[Task], rows: dict[int, dict], since: float, note: str
) -> str:
    """One line: which run folders this sweep wrote before it stopped (those of its rows, and
    any written since `since` whose row was lost in the stop), and what did not run.
    """

    def written_now(t: Task) -> bool:
        summary = Path(t.out_dir, t.label, "summary.json")
        return summary.exists() and summary.stat().st_mtime >= since

    def wrote(i: int) -> bool:
        return bool(rows[i].get("run_dir")) if i in rows else written_now(tasks[i])

    written = [t.label for i, t in enumerate(tasks) if wrote(i)]
    failed = [t.label for i, t in enumerate(tasks) if i in rows and not wrote(i)]
    unrun = [t.label for i, t in enumerate(tasks) if i not in rows and not wrote(i)]
    where = f" in {Path(tasks[0].out_dir)}" if tasks else ""
    parts = [f"{what}; {len(written)} of {len(tasks)} run folders written{where}"]
    parts[0] += f" ({', '.join(written)})" if written else ""
    parts += [f"failed: {', '.join(failed)}"] if failed else []
    parts += [f"not run: {', '.join(unrun)}"] if unrun else []
    parts += [note] if note else []
    return "; ".join(parts + ["no results.csv or report.md written"])


def run_sweep(
    tasks: list[Task],
    *,
    workers: int = 2,
    dask_scheduler: str | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
    connect_timeout: float | None = None,
    no_workers_timeout: float | None = None,
) -> list[dict]:
    """Run tasks in parallel; rows come back in the order of tasks.

    Locally, a worker process that dies (e.g. killed by the OOM killer) makes its task an error
    row and is replaced; workers stop when this process dies. On Dask, the scheduler must answer
    within connect_timeout seconds (default CONNECT_TIMEOUT_S; else ConnectionError), and a
    cluster with no workers for no_workers_timeout seconds (default NO_WORKERS_TIMEOUT_S) ends
    the sweep (NoWorkersError). Ctrl-C cancels the queued tasks,
    stops the local workers and raises SweepInterrupted, which says which folders were written.
    """
    from .dask_sweep import (
        CONNECT_TIMEOUT_S,
        NO_WORKERS_TIMEOUT_S,
        _NoWorkers,
        _run_dask,
        check_scheduler_address,
    )
    from .pool import _run_local

    rows: dict[int, dict] = {}
    since = time.time() - 1.0  # file times may be rounded down

    def done(i: int, row: dict) -> None:
        rows[i] = row
        if progress:
            progress(len(rows), len(tasks), row)

    note = ""
    try:
        if dask_scheduler is not None:
            note = "examples already running on Dask workers may still write their folders"
            _run_dask(
                tasks,
                check_scheduler_address(dask_scheduler, inproc=True),
                done,
                CONNECT_TIMEOUT_S if connect_timeout is None else connect_timeout,
                NO_WORKERS_TIMEOUT_S if no_workers_timeout is None else no_workers_timeout,
            )
        elif workers <= 1:
            for i, t in enumerate(tasks):
                done(i, run_task(t))
        else:
            _run_local(tasks, workers, done)
    except SweepInterrupted:
        raise
    except KeyboardInterrupt:
        raise SweepInterrupted(tasks, rows, since, note) from None
    except _NoWorkers as exc:
        raise NoWorkersError(str(exc), tasks, rows, since) from None
    return [rows[i] for i in range(len(tasks))]


# --- sweep folders: what may be written, resuming, stale run folders ----------------------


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
    import dataclasses
    import json

    from ..runs import load_run
    from ..validation.verdict import Thresholds
    from .examples import get_example

    start = time.perf_counter()
    folder = Path(task.out_dir) / task.label
    if folder.is_symlink():
        raise ValueError(f"{folder} is a symbolic link")
    sol = load_run(folder)
    scenario = get_example(
        task.example,
        mode=task.mode,
        transcription=task.transcription,
        backend=task.backend,
        partitions=task.partitions,
    )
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
    summary = json.loads((folder / "summary.json").read_text())
    vpath = folder / "validation.json"
    if not vpath.is_file():
        raise ValueError(f"{folder} has no validation.json (not a sweep's run)")
    v = json.loads(vpath.read_text())
    if not isinstance(v, dict) or v.get("thresholds") != _plain(dataclasses.asdict(Thresholds())):
        raise ValueError(f"{vpath} was not validated with the default thresholds")
    if summary.get("verdict") != v.get("verdict"):
        raise ValueError(f"{vpath}'s verdict differs from summary.json's")
    ref = v["unpowered_reference"]
    feedback = v["feedback"]
    row = _task_row(task)
    row["partitions"] = sol.options.partitions
    row.update(
        status=sol.status.value,
        ipopt_status=sol.ipopt_status,
        iterations=sol.iterations,
        objective_value=sol.objective,
        objective_node_sum=sol.objective_node_sum,
        max_violation=sol.max_constraint_violation,
        solve_s=sol.solve_seconds,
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
        run_dir=str(folder),
        error="",
    )
    if task.partitions is None:
        row.update(_thesis_table_row(task.example))
    row["wall_s"] = time.perf_counter() - start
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
